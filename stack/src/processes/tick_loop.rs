//! The tick loop of a process run: realtime (the supervisor's clock releases tick `k` at its
//! absolute time, no catch-up burst after a late wake-up) and lock-step (tick `k + 1` as soon as
//! tick `k` is answered).

use super::dead_nodes::DeadNodeWatch;
use super::ports::Ports;
use super::ticks::Ticks;
use super::{ipc, StackError, StopFlag};
use crate::accounting::Accountant;
use crate::children::ChildProcess;
use puma_messages::{State, TickMode};
use puma_record::log::{LogRecord, LogSink};
use puma_record::outcome::Outcome;
use puma_record::record::TickSink;
use puma_record::schedule::Schedule;
use puma_record::timing::Woke;
use puma_runtime::clock::{monotonic_ns, sleep_until_ns};
use puma_scenario::Scenario;
use std::time::Duration;

/// The state of the tick loop.
pub(super) struct Loop<'a, S> {
    pub(super) scenario: &'a Scenario,
    pub(super) ports: &'a Ports,
    pub(super) acc: Accountant<S>,
    pub(super) latest: Option<State>,
    pub(super) children: &'a mut Vec<ChildProcess>,
    pub(super) stop: &'a StopFlag,
    pub(super) run_id: &'a str,
    pub(super) max_misses: u32,
    /// The run's ticks.
    pub(super) ticks: &'a Ticks<'a>,
    /// Miss run length at the last dead-node scan.
    pub(super) scanned_at_run: u32,
    /// Early wake before each release, spun off (realtime).
    pub(super) wake_lead_ns: u64,
    /// The recorder.
    pub(super) log: &'a dyn LogSink,
    /// Fault log lines still to send, in tick order.
    pub(super) fault_log: std::collections::VecDeque<(u64, LogRecord)>,
    /// The fault schedule (the kills to carry out, in order; the faults to name at a stop).
    pub(super) schedule: &'a Schedule,
    /// The tick the loop is at, for a progress indicator.
    pub(super) progress: Option<&'a std::sync::atomic::AtomicU64>,
    /// Kills done.
    pub(super) killed: usize,
    /// Stalls of the supervisor done.
    pub(super) stalled: usize,
    /// How long a safe stop waits for the plant to confirm its brakes.
    pub(super) brake_wait: Duration,
    /// Release time of the shutdown tick after a full realtime run (0: none).
    pub(super) final_release_ns: u64,
    /// The dead-node scans of a miss streak.
    pub(super) dead_nodes: &'a DeadNodeWatch,
}

impl<S: TickSink> Loop<'_, S> {
    /// The run's counters to the sink (for the summary written while the run goes).
    #[inline]
    pub(super) fn progress(&mut self) {
        let counters = self.acc.counters();
        self.acc.sink.progress(&counters);
    }

    pub(super) fn realtime(&mut self) -> Result<Option<Outcome>, StackError> {
        let period = puma_runtime::clock::dt_ns(self.scenario.dt_s);
        let n = self.ticks.scheduled;
        let t0 = monotonic_ns() + period;
        let release = |k: u64| t0 + (k - 1) * period;
        let lead = self.wake_lead_ns;
        let mut prev = 0u64;
        let mut k = 1u64;
        while k < n {
            let r = release(k);
            let asked = r.saturating_sub(lead);
            sleep_until_ns(asked);
            let slept = monotonic_ns();
            // The timer's own overshoot (what `puma-bench timer` measures for a bare timer).
            self.acc.woke(slept.saturating_sub(asked));
            self.progress();
            let late = slept >= r + period;
            if !late {
                // The release's bookkeeping runs in the lead, before the spin, so none of it
                // delays the tick: the samples so far, the plant's decisions plus the states
                // overdue, and the schedule's actions due at this tick.
                self.ports
                    .drain(&mut self.acc, &mut self.latest, self.log)?;
                let misses = self.acc.held_streak(prev);
                if let Some(o) = self.check(k, misses) {
                    return Ok(Some(o));
                }
                self.scheduled(k);
            }
            // The reference of tick k, in the lead too: after the previous release the loop
            // only sleeps, so plant and controller have the control core to themselves.
            let mut tick = self.ticks.make(k, TickMode::Run)?;
            let mut woke = monotonic_ns();
            while woke < r {
                core::hint::spin_loop();
                woke = monotonic_ns();
            }
            // What the bounded spin leaves: actual minus scheduled release.
            self.acc.release_error.record_ns(woke.saturating_sub(r));
            if late || woke >= r + period {
                // More than a period late: no catch-up burst, go to the first future release.
                let next = ((woke - t0) / period + 2).min(n);
                self.acc.skip(k, next - k);
                self.log.send(LogRecord::Skipped {
                    first: k,
                    count: next - k,
                });
                k = next;
                continue;
            }
            tick.t_release_ns = r;
            let sent = self.ports.publish(&tick, false)?;
            let wake = Woke {
                overshoot_ns: slept.saturating_sub(asked),
                released_ns: woke,
            };
            self.acc.released(&sent, r, true, Some(wake));
            prev = k;
            k += 1;
        }
        // The last voltage gets its full period too: the shutdown tick carries this release,
        // so the plant applies the same deadline rule to it.
        self.final_release_ns = release(n);
        sleep_until_ns(release(n));
        self.ports
            .drain(&mut self.acc, &mut self.latest, self.log)?;
        Ok(None)
    }

    pub(super) fn lockstep(&mut self) -> Result<Option<Outcome>, StackError> {
        let n = self.ticks.scheduled;
        let watchdog = Duration::from_millis(100);
        for k in 1..n {
            // Every tick, not only when the chain falls silent: a lock-step run that never
            // waits twice must stop on SIGINT/SIGTERM too.
            if let Some(signal) = self.stop.signal() {
                return Ok(Some(Outcome::Interrupted { tick: k, signal }));
            }
            self.scheduled(k);
            let tick = self.ticks.make(k, TickMode::Run)?;
            let sent = self.ports.publish(&tick, false)?;
            self.acc.released(&sent, 0, true, None);
            self.progress();
            let mut silent = 0u32;
            loop {
                let woke = self.ports.listener.timed_wait(watchdog).map_err(ipc)?;
                self.ports
                    .drain(&mut self.acc, &mut self.latest, self.log)?;
                if self.acc.has_answer(k) && self.acc.has_state(k) {
                    break;
                }
                if woke == 0 {
                    silent += 1;
                    // A lock-step chain that fell silent is woken again: seen stuck (about 1 in
                    // 2 runs of 600 s with plant and controller at SCHED_OTHER on one core)
                    // although the tick was out; a spare wake-up only makes a process drain
                    // its inputs, so the run stays bit for bit the same.
                    let _ = self.ports.wake_plant.notify();
                    let _ = self.ports.wake_controller.notify();
                    if let Some(o) = self.check(k, silent) {
                        return Ok(Some(o));
                    }
                }
                if let Some(signal) = self.stop.signal() {
                    return Ok(Some(Outcome::Interrupted { tick: k, signal }));
                }
            }
        }
        Ok(None)
    }
}
