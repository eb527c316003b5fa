//! What the tick loop checks at each release: a signal, a dead child or node, the run of
//! misses against the safe-stop limit, a plant whose integration failed; and the schedule's
//! actions due (fault lines, kills).

use super::dead_nodes::DEAD_PLANT;
use super::tick_loop::Loop;
use crate::children::describe;
use puma_messages::{Role, STATE_FLAG_FAULT};
use puma_record::outcome::{Outcome, PlantAtStop};
use puma_record::record::TickSink;
use puma_runtime::topology::scan_dead_nodes;
use puma_scenario::faults::FaultSpec;
use std::sync::atomic::Ordering;

impl<S: TickSink> Loop<'_, S> {
    /// A child that ended, or a node of this run iceoryx2 reports dead: which, and the reason
    /// to stop.
    pub(super) fn dead_peer(&mut self, scan: bool) -> Option<(Role, String)> {
        let dt = self.scenario.dt_s;
        for c in self.children.iter_mut() {
            if let Some(status) = c.poll() {
                // Confirm with iceoryx2 and clean its resources.
                let dead = scan_dead_nodes();
                let confirmed = dead.iter().any(|d| {
                    d.name
                        .as_deref()
                        .and_then(Role::parse_node_name)
                        .is_some_and(|(r, run)| r == c.role() && run == self.run_id)
                });
                // Killed on purpose (a fault of the schedule): say so.
                let by_us = self.schedule.kills[..self.killed]
                    .iter()
                    .find(|k| k.role == c.role())
                    .map(|k| {
                        format!(
                            " (fault {}: {} at t = {:.3} s)",
                            k.fault + 1,
                            self.schedule.faults[k.fault].spec.kind(),
                            k.tick as f64 * dt
                        )
                    })
                    .unwrap_or_default();
                let what = match c.role() {
                    Role::Plant => "the plant process",
                    _ => "the controller process",
                };
                return Some((
                    c.role(),
                    format!(
                        "{what} {} (pid {}) {}{by_us}{}{}",
                        c.label(),
                        c.pid(),
                        describe(&status),
                        if confirmed {
                            "; iceoryx2 reports its node dead"
                        } else {
                            ""
                        },
                        c.stderr_note()
                    ),
                ));
            }
        }
        if scan {
            // The scan itself runs (and allocates) on the watcher's thread, not here.
            self.dead_nodes.request();
        }
        match self.dead_nodes.found() {
            0 => None,
            bits => {
                let role = if bits & DEAD_PLANT != 0 {
                    Role::Plant
                } else {
                    Role::Controller
                };
                Some((
                    role,
                    format!(
                        "{} stopped answering; iceoryx2 reports its node dead",
                        role.name()
                    ),
                ))
            }
        }
    }

    /// The schedule's actions due at tick `k`: `/log` lines of faults starting or ending, and
    /// killing the controller or the plant. (The log lines were built before the loop; they are
    /// moved, not copied.)
    #[inline]
    pub(super) fn scheduled(&mut self, k: u64) {
        if let Some(p) = self.progress {
            p.store(k, Ordering::Relaxed);
        }
        while self.fault_log.front().is_some_and(|(t, _)| *t <= k) {
            if let Some((_, r)) = self.fault_log.pop_front() {
                self.log.send(r);
            }
        }
        // The supervisor's own stall (`supervisor-stall`): it stops here, before the release.
        let stalls = &self.schedule.supervisor_stalls;
        while self.stalled < stalls.len() && stalls[self.stalled].tick <= k {
            let ms = stalls[self.stalled].ms;
            self.stalled += 1;
            std::thread::sleep(std::time::Duration::from_secs_f64(ms * 1e-3));
        }
        let kills = &self.schedule.kills;
        while self.killed < kills.len() && kills[self.killed].tick <= k {
            let role = kills[self.killed].role;
            self.killed += 1;
            for c in self.children.iter_mut().filter(|c| c.role() == role) {
                // SIGKILL, without reaping: the next release must notice it like any death.
                c.signal_kill();
            }
        }
    }

    /// Checks at each release: signals, dead peers, misses, plant faults.
    pub(super) fn check(&mut self, k: u64, misses: u32) -> Option<Outcome> {
        if let Some(signal) = self.stop.signal() {
            return Some(Outcome::Interrupted { tick: k, signal });
        }
        let scan = misses >= 3 && misses >= self.scanned_at_run + 3;
        if scan {
            self.scanned_at_run = misses;
        }
        if misses > 0 || scan {
            if let Some((role, reason)) = self.dead_peer(scan) {
                return Some(Outcome::SafeStop {
                    tick: k,
                    reason,
                    plant: if role == Role::Plant {
                        PlantAtStop::Dead
                    } else {
                        PlantAtStop::Unconfirmed
                    },
                });
            }
        }
        if misses >= self.max_misses {
            return Some(Outcome::SafeStop {
                tick: k,
                reason: self.misses_reason(k, misses),
                plant: PlantAtStop::Unconfirmed,
            });
        }
        if let Some(s) = &self.latest {
            if s.flags & STATE_FLAG_FAULT != 0 {
                return Some(Outcome::SafeStop {
                    tick: k,
                    reason: format!(
                        "the plant's integration failed at tick {} (non-finite state)",
                        s.seq
                    ),
                    plant: PlantAtStop::Unconfirmed,
                });
            }
        }
        None
    }

    /// Why `held` periods in a row without a new command stop the run at tick `k`: who did not
    /// answer (the supervisor that released no tick, the plant that answered none, or the
    /// voltages that came late), and the stall fault acting then, if any (once, at the stop: it
    /// may allocate).
    pub(super) fn misses_reason(&self, k: u64, held: u32) -> String {
        let dt = self.scenario.dt_s;
        let skipped = self.acc.skips_undecided();
        // The tick whose state is due by now: the one released last.
        let due = self.acc.last_released().unwrap_or(0);
        let who = match self.acc.last_state_seq() {
            _ if skipped > 0 => format!(
                "the supervisor released no tick for {skipped} period(s) before tick {k} (t = {:.3} s): it stalled, and the plant held the last voltage",
                k as f64 * dt
            ),
            Some(s) if s >= due => "no voltage reached the plant in time".to_string(),
            Some(s) => format!(
                "the plant has answered no tick since tick {s} (t = {:.3} s)",
                s as f64 * dt
            ),
            None => "the plant has answered no tick".to_string(),
        };
        let what = if skipped > 0 {
            "periods in a row without a new command"
        } else {
            "consecutive deadline misses"
        };
        format!(
            "{held} {what} (limit realtime.max_consecutive_misses = {}): {who}{}",
            self.max_misses,
            self.stall_acting(k)
        )
    }

    /// The stall fault whose effect reaches tick `k`, if any: " (fault N: ...)".
    fn stall_acting(&self, k: u64) -> String {
        let dt = self.scenario.dt_s;
        self.schedule
            .faults
            .iter()
            .enumerate()
            .find(|(_, f)| {
                let (start, end) = f.spec.interval();
                let stall = matches!(
                    f.spec,
                    FaultSpec::PlantStall { .. }
                        | FaultSpec::ControllerStall { .. }
                        | FaultSpec::SupervisorStall { .. }
                );
                // Its misses come after it, up to the limit's worth of ticks.
                let t = k as f64 * dt;
                stall && start <= t && t < end + (self.max_misses as f64 + 2.0) * dt
            })
            .map(|(i, f)| format!(" (fault {}: {})", i + 1, f.spec.describe()))
            .unwrap_or_default()
    }
}
