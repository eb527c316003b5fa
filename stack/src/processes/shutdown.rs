//! The end of a process run: a safe stop first if asked, then the shutdown tick; the final
//! state (the accounting of the last voltage), the children reaped, every tick accounted.
//!
//! A safe stop asks the plant for V = 0 and its brakes and says in its `/log` line what the
//! plant confirmed: a dead plant applies nothing and brakes nothing, and a living one counts as
//! braked only once a state of its own says so (`STATE_FLAG_BRAKED`), the outcome's `plant`
//! too.

use super::ports::log_misses;
use super::tick_loop::Loop;
use super::StackError;
use crate::children::describe;
use puma_messages::{Role, State, TickMode, STATE_FLAG_BRAKED};
use puma_record::log::{Level, LogRecord};
use puma_record::outcome::{Outcome, PlantAtStop};
use puma_record::record::TickSink;
use puma_runtime::clock::monotonic_ns;
use std::time::{Duration, Instant};

fn braked(l: &Option<State>) -> bool {
    l.is_some_and(|s| s.flags & STATE_FLAG_BRAKED != 0)
}

impl<S: TickSink> Loop<'_, S> {
    /// End the run (see the module).
    pub(super) fn shutdown(&mut self, outcome: &mut Option<Outcome>) -> Result<(), StackError> {
        let n = self.ticks.scheduled;
        // After every tick released so far (whether or not its state came back).
        let next = self
            .acc
            .last_released()
            .max(self.latest.map(|s| s.seq))
            .map_or(1, |s| s + 1);
        let plant_dead = matches!(
            outcome,
            Some(Outcome::SafeStop {
                plant: PlantAtStop::Dead,
                ..
            })
        );
        match outcome {
            Some(Outcome::SafeStop { .. }) => self.safe_stop(next, plant_dead)?,
            Some(Outcome::Interrupted { tick, signal }) => self.log.send(LogRecord::Message {
                tick: *tick,
                level: Level::Warning,
                text: format!(
                    "interrupted by signal {signal}: stopping plant and controller in order"
                ),
                flush: true,
            }),
            _ => {}
        }
        let final_seq = match outcome {
            None => n,
            Some(Outcome::SafeStop { .. }) => next + 1,
            Some(_) => next,
        };
        self.shutdown_tick(final_seq, outcome.is_none(), plant_dead)?;
        if let Some(Outcome::SafeStop {
            tick,
            reason,
            plant,
        }) = outcome
        {
            *plant = self.plant_at_stop(final_seq, plant_dead);
            self.log.send(LogRecord::Message {
                tick: *tick,
                level: Level::Error,
                text: format!("safe stop: {reason}; {}", plant.consequence()),
                flush: true,
            });
        }
        self.reap(final_seq);
        self.ports
            .drain(&mut self.acc, &mut self.latest, self.log)?;
        // The ticks no state ever decided (a dead or stalled plant), said in `/log` as any miss.
        self.acc.finish(monotonic_ns());
        for m in self.acc.take_misses() {
            log_misses(self.log, &m);
        }
        Ok(())
    }

    /// The safe-stop tick `seq`: the controller stops commanding; a living plant sets V = 0
    /// and brakes. Waits (briefly; a stalled plant: until it wakes) for it to confirm.
    fn safe_stop(&mut self, seq: u64, plant_dead: bool) -> Result<(), StackError> {
        let t = self.ticks.make(seq, TickMode::SafeStop)?;
        let sent = self.ports.publish(&t, true)?;
        self.acc.released(&sent, 0, false, None);
        let until = Instant::now() + self.brake_wait;
        while !plant_dead && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(1));
            self.ports
                .drain(&mut self.acc, &mut self.latest, self.log)?;
            if braked(&self.latest) {
                break;
            }
        }
        Ok(())
    }

    /// The shutdown tick `seq` (after a full realtime run it carries the release the last
    /// voltage was due by), and the wait for its final state (none from a dead plant).
    fn shutdown_tick(&mut self, seq: u64, full: bool, plant_dead: bool) -> Result<(), StackError> {
        let mut t = self.ticks.make(seq, TickMode::Shutdown)?;
        if full {
            t.t_release_ns = self.final_release_ns;
        }
        let sent = self.ports.publish(&t, true)?;
        // The final state accounts for the last voltage; the shutdown tick itself is not one
        // of the run's ticks.
        self.acc.released(&sent, 0, false, None);
        let until = Instant::now() + Duration::from_millis(if plant_dead { 0 } else { 500 });
        while Instant::now() < until {
            self.ports
                .drain(&mut self.acc, &mut self.latest, self.log)?;
            if self.acc.last_state_seq() == Some(seq) {
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(())
    }

    /// What the plant did at a safe stop, by its own states (`final_seq`: the shutdown tick).
    fn plant_at_stop(&mut self, final_seq: u64, plant_dead: bool) -> PlantAtStop {
        // Gone without answering the shutdown tick (a plant that answered it exits in order).
        let plant_exited = self.acc.last_state_seq() != Some(final_seq)
            && self
                .children
                .iter_mut()
                .any(|c| c.role() == Role::Plant && c.poll().is_some());
        if braked(&self.latest) {
            // Its own state says so (possibly the final one, after a stall).
            PlantAtStop::Braked
        } else if plant_dead || plant_exited {
            PlantAtStop::Dead
        } else {
            PlantAtStop::Unconfirmed
        }
    }

    /// Wait for every child to exit (killing one that does not) and say how each ended.
    fn reap(&mut self, final_seq: u64) {
        for c in self.children.iter_mut() {
            let status = c.finish(Duration::from_millis(500));
            self.log.send(LogRecord::Message {
                tick: final_seq,
                level: Level::Info,
                text: format!(
                    "{} (pid {}) {}{}",
                    c.label(),
                    c.pid(),
                    describe(&status),
                    c.stderr_note()
                ),
                flush: false,
            });
        }
    }
}
