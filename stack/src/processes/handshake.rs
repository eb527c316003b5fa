//! The start-up handshake: the hello tick 0 repeated until both children answer it, the build
//! check, the fault schedule sent and acknowledged; then the run's first records.

use super::launch::{external, other_build};
use super::ports::Ports;
use super::{ipc, StackConfig, StackError};
use crate::accounting::{Accountant, RtSummary};
use crate::children::{describe, ChildProcess};
use puma_messages::{Role, RtGranted, State, Tick};
use puma_record::log::{Level, LogRecord, LogSink};
use puma_record::outcome::{Pids, RtByProcess};
use puma_record::record::TickSink;
use puma_record::schedule::Schedule;
use puma_runtime::clock::monotonic_ns;
use puma_scenario::Scenario;
use std::path::Path;
use std::time::{Duration, Instant};

/// What the handshake works with.
pub(super) struct Handshake<'a> {
    pub(super) ports: &'a Ports,
    pub(super) cfg: &'a StackConfig,
    pub(super) schedule: &'a Schedule,
    pub(super) stop: &'a super::StopFlag,
    pub(super) log: &'a dyn LogSink,
    pub(super) bins: &'a Path,
}

impl Handshake<'_> {
    /// Repeat `hello` until state 0 and voltage 0 are back, refuse a child of another build,
    /// send the fault schedule and wait until both acknowledge it. Returns the newest state.
    pub(super) fn run<S: TickSink>(
        &self,
        hello: &Tick,
        acc: &mut Accountant<S>,
        children: &mut [ChildProcess],
    ) -> Result<Option<State>, StackError> {
        let mut latest: Option<State> = None;
        let start = Instant::now();
        // Once the plant answers, the fault schedule goes out (disturbances and plant faults
        // over their own services, stack faults to the controller); the plant acknowledges the
        // count.
        let mut commands_sent = false;
        loop {
            self.ports.publish(hello, true)?;
            std::thread::sleep(Duration::from_millis(10));
            self.ports.drain(acc, &mut latest, self.log)?;
            // Both children are connected once state 0 and voltage 0 are back.
            if !commands_sent && acc.has_state(0) && acc.has_voltage(0) {
                self.same_build(&latest, acc)?;
                self.send_schedule()?;
                commands_sent = true;
                continue;
            }
            if commands_sent && self.acknowledged(&latest, acc) {
                return Ok(latest);
            }
            self.still_starting(&latest, acc, children, start)?;
        }
    }

    /// One build: a plant or a built-in controller of another build is refused.
    fn same_build<S: TickSink>(
        &self,
        latest: &Option<State>,
        acc: &Accountant<S>,
    ) -> Result<(), StackError> {
        let ours = puma_messages::build_id();
        let plant_build = latest.map_or(ours, |s| s.build_id);
        let controller_build = acc.voltage_of(0).map_or(ours, |v| v.build_id);
        for (role, build) in [
            (Role::Plant, plant_build),
            (Role::Controller, controller_build),
        ] {
            if build != ours && external(self.cfg, role).is_none() {
                return Err(StackError::Startup(other_build(
                    role, build, self.cfg, self.bins,
                )));
            }
        }
        Ok(())
    }

    /// The fault schedule's commands, to the plant and the controller.
    fn send_schedule(&self) -> Result<(), StackError> {
        let (c, s) = (&self.ports.commands, self.schedule);
        for d in &s.disturbances {
            let mut d = *d;
            d.t_sent_ns = monotonic_ns();
            c.disturbance.send_copy(d).map_err(ipc)?;
        }
        for f in &s.plant_faults {
            c.plant_fault.send_copy(*f).map_err(ipc)?;
        }
        for f in &s.controller_faults {
            c.controller_fault.send_copy(*f).map_err(ipc)?;
        }
        Ok(())
    }

    /// Whether the plant acknowledged the schedule's commands.
    fn plant_acked(&self, latest: &Option<State>) -> bool {
        latest.is_some_and(|s| s.commands_applied >= self.schedule.plant_commands())
    }

    /// Whether both children acknowledged the schedule's commands.
    fn acknowledged<S: TickSink>(&self, latest: &Option<State>, acc: &Accountant<S>) -> bool {
        let controller_acked = acc
            .voltage_of(0)
            .is_some_and(|v| v.faults_applied as usize >= self.schedule.controller_faults.len());
        self.plant_acked(latest) && controller_acked
    }

    /// The start-up goes on, unless a child ended, a signal came or the connect timeout ran
    /// out (an error naming what never answered).
    fn still_starting<S: TickSink>(
        &self,
        latest: &Option<State>,
        acc: &Accountant<S>,
        children: &mut [ChildProcess],
        start: Instant,
    ) -> Result<(), StackError> {
        for c in children.iter_mut() {
            if let Some(s) = c.poll() {
                return Err(StackError::Startup(format!(
                    "{} (pid {}) {} before it connected{}",
                    c.label(),
                    c.pid(),
                    describe(&s),
                    c.stderr_note()
                )));
            }
        }
        if let Some(sig) = self.stop.signal() {
            return Err(StackError::Startup(format!("interrupted by signal {sig}")));
        }
        let timeout = self.cfg.connect_timeout;
        if start.elapsed() <= timeout {
            return Ok(());
        }
        let controller = match &self.cfg.external {
            Some(c) => format!("the controller `{c}`"),
            None => "the controller".to_string(),
        };
        let state = acc.has_state(0);
        let voltage = acc.has_voltage(0);
        let missing = match (state, voltage, self.plant_acked(latest)) {
            (false, _, _) => "the plant never answered the hello tick".to_string(),
            (true, false, _) => format!("{controller} never answered the first state"),
            (true, true, false) => "the plant never acknowledged the fault schedule".into(),
            _ => format!("{controller} never acknowledged the fault schedule"),
        };
        Err(StackError::Startup(format!(
            "{missing} within {:.1} s",
            timeout.as_secs_f64()
        )))
    }
}

/// The run is started: the supervisor's memory locked (if asked), what every process was
/// granted, the warnings and the start line in `/log`.
#[allow(clippy::too_many_arguments)] // the run's facts, said once
pub(super) fn started<S: TickSink>(
    scenario: &Scenario,
    cfg: &StackConfig,
    log: &dyn LogSink,
    acc: &Accountant<S>,
    latest: &Option<State>,
    run_id: &str,
    pids: &Pids,
    rt_by: &mut RtByProcess,
    warnings: &mut Vec<String>,
) {
    if cfg.rt.supervisor.mlockall {
        let (ok, w) = puma_runtime::rt::lock_memory(Role::Supervisor.name());
        rt_by.supervisor.mlockall = Some(ok);
        warnings.extend(w);
    }
    if let Some(s) = latest {
        rt_by.plant = RtGranted::from_bits(s.rt_granted);
    }
    if let Some(v) = acc.voltage_of(0) {
        rt_by.controller = RtGranted::from_bits(v.rt_granted);
    }
    log.send(LogRecord::Granted(
        serde_json::to_string(&RtSummary::of(rt_by)).unwrap_or_default(),
    ));
    for w in warnings.iter() {
        log.send(LogRecord::Message {
            tick: 0,
            level: Level::Warning,
            text: w.clone(),
            flush: false,
        });
    }
    log.send(LogRecord::Message {
        tick: 0,
        level: Level::Info,
        text: format!(
            "run start: {} with {} ({}), run id {run_id}, supervisor pid {}, plant pid {}, controller pid {}",
            scenario.name,
            match &cfg.external {
                Some(c) => format!("the external controller `{c}`"),
                None => cfg.controller.kind().name().to_string(),
            },
            cfg.mode.name(),
            pids.supervisor,
            pids.plant,
            pids.controller
        ),
        flush: false,
    });
}

/// The `/log` lines of the schedule, with the supervisor's own kills and their pids (built
/// here, off the loop), in tick order.
pub(super) fn fault_log(schedule: &Schedule, pids: &Pids) -> Vec<(u64, LogRecord)> {
    let mut fault_log: Vec<(u64, LogRecord)> = schedule.log.clone();
    for kill in &schedule.kills {
        let pid = match kill.role {
            Role::Plant => pids.plant,
            _ => pids.controller,
        };
        fault_log.push((
            kill.tick,
            LogRecord::Message {
                tick: kill.tick,
                level: Level::Warning,
                text: format!(
                    "fault {}: the supervisor kills {} (pid {pid}) with SIGKILL",
                    kill.fault + 1,
                    kill.role.name()
                ),
                flush: true,
            },
        ));
    }
    // Stable: a fault's start line stays before its kill line.
    fault_log.sort_by_key(|(t, _)| *t);
    fault_log
}
