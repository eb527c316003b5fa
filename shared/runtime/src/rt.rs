//! The real-time knobs of one process: SCHED_FIFO priority, core pinning, mlockall, timer slack
//! and holding `/dev/cpu_dma_latency` at 0 (PM QoS). Each is optional; a refused knob gives one
//! warning naming it and how to grant it, and the run goes on. What was granted is reported.

use puma_scenario::{Handoff, KeepAwake, Scenario};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::Write;

/// What a process asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RtRequest {
    /// SCHED_FIFO with this priority (1..99).
    pub fifo_priority: Option<i32>,
    /// Pin the process to this core.
    pub core: Option<usize>,
    /// Lock all current and future memory (call [`lock_memory`] after every port exists).
    pub mlockall: bool,
    /// Set the timer slack to 1 ns.
    pub timer_slack: bool,
    /// Hold `/dev/cpu_dma_latency` at 0 while the returned guard lives.
    pub pm_qos: bool,
}

pub use puma_messages::RtGranted;

/// How a thread is scheduled, as the kernel reports it for the calling thread.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ThreadSched {
    /// `SCHED_OTHER`, `SCHED_FIFO`, `SCHED_RR`, `SCHED_BATCH`, `SCHED_IDLE` or a number.
    pub policy: String,
    /// The real-time priority (0 for the normal policies).
    pub priority: i32,
    /// The cores it may run on.
    pub cpus: Vec<usize>,
}

impl ThreadSched {
    /// The calling thread's scheduling (reads the kernel; allocates: call it off the tick path).
    pub fn current() -> Self {
        // SAFETY: pid 0 is the calling thread; `param` is a valid out-pointer.
        let policy = unsafe { libc::sched_getscheduler(0) };
        let mut param = libc::sched_param { sched_priority: 0 };
        // SAFETY: as above.
        unsafe { libc::sched_getparam(0, &mut param) };
        // SAFETY: a zeroed cpu_set_t is a valid empty set; the size is its own.
        let mut set: libc::cpu_set_t = unsafe { core::mem::zeroed() };
        // SAFETY: valid set pointer and size.
        let ok = unsafe {
            libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut set)
        } == 0;
        let cpus = if ok { cpus_of(&set) } else { Vec::new() };
        let policy = match policy {
            libc::SCHED_OTHER => "SCHED_OTHER".to_string(),
            libc::SCHED_FIFO => "SCHED_FIFO".to_string(),
            libc::SCHED_RR => "SCHED_RR".to_string(),
            libc::SCHED_BATCH => "SCHED_BATCH".to_string(),
            libc::SCHED_IDLE => "SCHED_IDLE".to_string(),
            p => p.to_string(),
        };
        ThreadSched {
            policy,
            priority: param.sched_priority,
            cpus,
        }
    }
}

/// Keeps `/dev/cpu_dma_latency` at 0 while it lives (closing the file restores the default).
#[derive(Debug)]
pub struct PmQosGuard(#[allow(dead_code)] File);

fn os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Apply the knobs of `req` (all but mlockall) to the calling process/thread. Returns what was
/// granted, the PM QoS guard to keep, and one warning per refused knob.
/// Put every thread of this process (those born before it asked: e.g. a networking library's
/// workers) under SCHED_FIFO at `priority`. Returns how many threads were raised and how many
/// refused.
pub fn raise_all_threads(priority: i32) -> (usize, usize) {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return (0, 0);
    };
    let (mut ok, mut refused) = (0, 0);
    for t in tasks.flatten() {
        let Some(tid) = t
            .file_name()
            .to_str()
            .and_then(|s| s.parse::<libc::pid_t>().ok())
        else {
            continue;
        };
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: a thread id of this process and a valid sched_param.
        if unsafe { libc::sched_setscheduler(tid, libc::SCHED_FIFO, &param) } == 0 {
            ok += 1;
        } else {
            refused += 1;
        }
    }
    (ok, refused)
}

/// Apply `req` to the calling thread.
pub fn apply(req: &RtRequest, who: &str) -> (RtGranted, Option<PmQosGuard>, Vec<String>) {
    let mut granted = RtGranted::default();
    let mut warnings = Vec::new();
    if req.timer_slack {
        // SAFETY: PR_SET_TIMERSLACK takes an unsigned long; no pointers.
        let ok = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) } == 0;
        if !ok {
            warnings.push(format!(
                "{who}: timer slack 1 ns refused ({}); continuing with the default 50 us",
                os_error()
            ));
        }
        granted.timer_slack = Some(ok);
    }
    if let Some(core) = req.core {
        // Pinned on the machine's cores, not on the mask this thread inherited (a run's side
        // threads keep off the loop's cores, and the processes it starts inherit that mask).
        let ok = core_affinity::set_for_current(core_affinity::CoreId { id: core });
        if !ok {
            warnings.push(format!(
                "{who}: pinning to core {core} refused ({}; cores online: {}); continuing unpinned",
                os_error(),
                online_cores()
                    .iter()
                    .map(|c| c.to_string())
                    .collect::<Vec<_>>()
                    .join(",")
            ));
        }
        granted.affinity = Some(ok);
    }
    if let Some(priority) = req.fifo_priority {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: valid sched_param; pid 0 is the calling thread.
        let ok = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0;
        if !ok {
            warnings.push(format!(
                "{who}: SCHED_FIFO priority {priority} refused ({}); grant CAP_SYS_NICE or an rtprio limit (ulimit -r) to use it; continuing with SCHED_OTHER",
                os_error()
            ));
        }
        granted.sched_fifo = Some(ok);
    }
    let mut guard = None;
    if req.pm_qos {
        let r = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/cpu_dma_latency")
            .and_then(|mut f| f.write_all(&0i32.to_ne_bytes()).map(|_| f));
        match r {
            Ok(f) => {
                guard = Some(PmQosGuard(f));
                granted.pm_qos = Some(true);
                let driver =
                    std::fs::read_to_string("/sys/devices/system/cpu/cpuidle/current_driver")
                        .map(|s| s.trim().to_string())
                        .unwrap_or_default();
                if driver == "none" {
                    warnings.push(format!(
                        "{who}: /dev/cpu_dma_latency is held at 0, but this machine has no cpuidle driver (idle is a plain halt), so it has no effect here"
                    ));
                }
            }
            Err(e) => {
                warnings.push(format!(
                    "{who}: holding /dev/cpu_dma_latency at 0 refused ({e}); needs write access to it (root); continuing with the default idle states"
                ));
                granted.pm_qos = Some(false);
            }
        }
    }
    (granted, guard, warnings)
}

/// mlockall(MCL_CURRENT | MCL_FUTURE): call after every port exists. Returns whether it was
/// granted and a warning if not.
pub fn lock_memory(who: &str) -> (bool, Option<String>) {
    // SAFETY: no pointers.
    let ok = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0;
    let warning = (!ok).then(|| {
        format!(
            "{who}: mlockall refused ({}); raise RLIMIT_MEMLOCK (ulimit -l) or grant CAP_IPC_LOCK; continuing with pageable memory",
            os_error()
        )
    });
    (ok, warning)
}

/// Set the calling thread back to SCHED_OTHER (e.g. a helper thread of an RT process).
pub fn reset_to_normal_scheduling() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: valid sched_param.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
}

/// The RT knobs of the three processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RtPlan {
    /// The supervisor's.
    pub supervisor: RtRequest,
    /// The plant's.
    pub plant: RtRequest,
    /// The controller's.
    pub controller: RtRequest,
    /// How plant and controller wait for their inputs.
    pub handoff: Handoff,
    /// Whether the control cores are kept out of halt ([`crate::keep_awake`]).
    pub keep_awake: KeepAwake,
}

impl RtPlan {
    /// The plan of a scenario's `[realtime]` section, with `overrides` applied.
    pub fn from_scenario(s: &Scenario, o: &RtOverrides) -> Self {
        let r = &s.realtime;
        let fifo = o.sched_fifo.unwrap_or(r.sched_fifo);
        let pin = o.pin.unwrap_or(r.pin);
        let mlock = o.mlockall.unwrap_or(r.mlockall);
        let slack = o.timer_slack.unwrap_or(r.timer_slack);
        let pm_qos = o.pm_qos.unwrap_or(r.pm_qos);
        let [core_supervisor, core_plant, core_controller] = r.cores(o.handoff(s));
        let req = |prio: i32, core: usize, qos: bool| RtRequest {
            fifo_priority: fifo.then_some(prio),
            core: pin.then_some(core),
            mlockall: mlock,
            timer_slack: slack,
            pm_qos: qos,
        };
        RtPlan {
            // One process holding /dev/cpu_dma_latency is enough for the whole machine.
            supervisor: req(r.priority_supervisor, core_supervisor, pm_qos),
            plant: req(r.priority_plant, core_plant, false),
            controller: req(r.priority_controller, core_controller, false),
            handoff: o.handoff(s),
            keep_awake: o.keep_awake.unwrap_or(r.keep_awake),
        }
    }
}

impl RtPlan {
    /// The plan of a run without deadlines (lock-step): it must never take the machine from a
    /// realtime run beside it. Unless the command line asks otherwise (`overrides`): no
    /// SCHED_FIFO, no PM QoS, and every process pinned to the first of the `cores` cores that
    /// the scenario's realtime loop does not use (unpinned if there is none). mlockall and the
    /// timer slack are the scenario's: they take nothing from anyone.
    pub fn without_deadline(s: &Scenario, o: &RtOverrides, cores: usize) -> Self {
        let mut plan = RtPlan::from_scenario(
            s,
            &RtOverrides {
                sched_fifo: Some(o.sched_fifo.unwrap_or(false)),
                pm_qos: Some(o.pm_qos.unwrap_or(false)),
                pin: Some(o.pin.unwrap_or(false)),
                ..*o
            },
        );
        // No clock, nothing due: the event wait, and no core kept awake for it.
        plan.handoff = Handoff::Event;
        plan.keep_awake = KeepAwake::Off;
        if o.pin.is_none() {
            let control = s.realtime.cores(o.handoff(s));
            let off_control = (0..cores).find(|c| !control.contains(c));
            for r in [&mut plan.supervisor, &mut plan.plant, &mut plan.controller] {
                r.core = off_control;
            }
        }
        plan
    }
}

/// Command-line overrides of the scenario's RT knobs (`None`: the scenario's value).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RtOverrides {
    /// SCHED_FIFO.
    pub sched_fifo: Option<bool>,
    /// Core pinning.
    pub pin: Option<bool>,
    /// mlockall.
    pub mlockall: Option<bool>,
    /// Timer slack 1 ns.
    pub timer_slack: Option<bool>,
    /// /dev/cpu_dma_latency at 0.
    pub pm_qos: Option<bool>,
    /// The hand-off mode (`--handoff`), instead of the scenario's `realtime.handoff`.
    pub handoff: Option<Handoff>,
    /// `--keep-awake`, instead of the scenario's `realtime.keep_awake`.
    pub keep_awake: Option<KeepAwake>,
}

impl RtOverrides {
    /// Every knob on or off.
    pub fn all(on: bool) -> Self {
        RtOverrides {
            sched_fifo: Some(on),
            pin: Some(on),
            mlockall: Some(on),
            timer_slack: Some(on),
            pm_qos: Some(on),
            handoff: None,
            keep_awake: (!on).then_some(KeepAwake::Off),
        }
    }

    /// The hand-off mode of a realtime run of `s`.
    pub fn handoff(&self, s: &Scenario) -> Handoff {
        self.handoff.unwrap_or(s.realtime.handoff)
    }
}

/// The machine's online cores (whatever mask the calling thread has).
pub fn online_cores() -> Vec<usize> {
    // SAFETY: sysconf has no memory arguments.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    (0..n.max(0) as usize).collect()
}

/// The cores of a kernel CPU set.
pub(crate) fn cpus_of(set: &libc::cpu_set_t) -> Vec<usize> {
    (0..libc::CPU_SETSIZE as usize)
        // SAFETY: `c` is below CPU_SETSIZE; `set` is a valid set.
        .filter(|c| unsafe { libc::CPU_ISSET(*c, set) })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_without_deadline_stay_off_the_control_core_and_take_no_priority() {
        let s = Scenario::from_toml(
            "duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[realtime]\nhandoff = \"event\"\n",
            std::path::Path::new("t.toml"),
        )
        .unwrap();
        let p = RtPlan::without_deadline(&s, &RtOverrides::default(), 2);
        for r in [p.supervisor, p.plant, p.controller] {
            assert_eq!(r.fifo_priority, None);
            assert_eq!(r.core, Some(0));
            assert!(!r.pm_qos);
        }
        // Every core is a control core: nowhere else to go, so unpinned.
        let mut busy = s.clone();
        busy.realtime.core_supervisor = 0;
        let one = RtPlan::without_deadline(&busy, &RtOverrides::default(), 2);
        assert_eq!(one.plant.core, None);
        // Asked for explicitly, it is granted.
        // (Never a core kept awake: no deadline.)
        let asked = RtPlan::without_deadline(&s, &RtOverrides::all(true), 2);
        assert_eq!(asked.keep_awake, KeepAwake::Off);
        assert_eq!(
            asked,
            RtPlan {
                keep_awake: KeepAwake::Off,
                ..RtPlan::from_scenario(&s, &RtOverrides::all(true))
            }
        );
        let realtime = RtPlan::from_scenario(&s, &RtOverrides::default());
        assert!(realtime.plant.fifo_priority.is_some());
        assert_eq!(realtime.plant.core, Some(1));
        // Timed polling gives the plant a core of its own.
        let polled = RtPlan::from_scenario(
            &s,
            &RtOverrides {
                handoff: Some(Handoff::TimedPoll),
                ..RtOverrides::default()
            },
        );
        assert_eq!(polled.plant.core, Some(0));
        assert_eq!(polled.controller.core, Some(1));
        // A timed-poll scenario: both cores are the loop's, so a run without deadline is
        // unpinned, and waits on events (it has no clock).
        let mut polling = s.clone();
        polling.realtime.handoff = Handoff::TimedPoll;
        let free = RtPlan::without_deadline(&polling, &RtOverrides::default(), 2);
        assert_eq!(free.plant.core, None);
        assert_eq!(free.handoff, Handoff::Event);
        assert_eq!(
            RtPlan::from_scenario(&polling, &RtOverrides::default()).handoff,
            Handoff::TimedPoll
        );
    }

    #[test]
    fn granted_bits_round_trip() {
        let g = RtGranted {
            sched_fifo: Some(true),
            affinity: Some(false),
            mlockall: None,
            timer_slack: Some(true),
            pm_qos: None,
        };
        assert_eq!(RtGranted::from_bits(g.to_bits()), g);
        assert_eq!(RtGranted::from_bits(0), RtGranted::default());
    }
}
