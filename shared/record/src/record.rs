//! What a run produced, tick by tick: copies of the samples exchanged on each tick. The metrics,
//! the plots and the offline review all read this one structure, whichever way it was filled
//! (in-process runner, the processes' channels, or an MCAP file).

use puma_messages::{ControllerKind, State, Tick, Voltage};
use puma_model::kinematics::wrist_centre;
use puma_model::{Puma560, Vec3, Vec6, N_JOINTS};

/// Identification of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunMeta {
    /// Scenario name.
    pub scenario: String,
    /// Control law.
    pub controller: ControllerKind,
    /// `inprocess`, `lockstep` or `realtime`.
    pub mode: String,
    /// Step, s.
    pub dt_s: f64,
    /// Seed of every random choice of the run.
    pub seed: u64,
    /// Whether the reference is Cartesian (the butterfly).
    pub cartesian: bool,
}

impl RunMeta {
    /// The identification of a run of `scenario` with `controller` in `mode`.
    pub fn of(scenario: &puma_scenario::Scenario, controller: ControllerKind, mode: &str) -> Self {
        RunMeta {
            scenario: scenario.name.clone(),
            controller,
            mode: mode.to_string(),
            dt_s: scenario.dt_s,
            seed: scenario.seed,
            cartesian: scenario.reference().is_cartesian(),
        }
    }
}

/// The samples of one tick `k`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord {
    /// Tick `k` with the reference at `k * dt`.
    pub tick: Tick,
    /// State `k` (produced with voltage `k - 1` held over the step).
    pub state: State,
    /// Voltage `k`, if the controller answered in time.
    pub voltage: Option<Voltage>,
    /// The controller ran its law on state `k` but withheld the command (a `voltage-drop`
    /// fault): no voltage, yet the law's own state moved on (replay must know).
    pub withheld: bool,
}

/// A whole run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// Identification.
    pub meta: RunMeta,
    /// One entry per tick, in order of `seq`.
    pub ticks: Vec<TickRecord>,
}

impl RunRecord {
    /// An empty record with room for `capacity` ticks (allocated once, before the loop).
    pub fn with_capacity(meta: RunMeta, capacity: usize) -> Self {
        RunRecord {
            meta,
            ticks: Vec::with_capacity(capacity),
        }
    }

    /// Simulated time of tick `k`, s.
    pub fn time(&self, k: usize) -> f64 {
        self.ticks[k].tick.seq as f64 * self.meta.dt_s
    }

    /// Simulated time of a tick record of this run, s.
    pub fn time_of(&self, r: &TickRecord) -> f64 {
        r.tick.seq as f64 * self.meta.dt_s
    }

    /// Simulated duration covered by the ticks, s.
    pub fn duration_s(&self) -> f64 {
        self.ticks.len() as f64 * self.meta.dt_s
    }

    /// Tracking error `e = q_d - q` of tick `k`, rad.
    pub fn error(&self, k: usize) -> Vec6 {
        let r = &self.ticks[k];
        Vec6::from(r.tick.q_d) - Vec6::from(r.state.q)
    }

    /// Velocity error `ed = qd_d - qd` of tick `k`, rad/s.
    pub fn velocity_error(&self, k: usize) -> Vec6 {
        let r = &self.ticks[k];
        Vec6::from(r.tick.qd_d) - Vec6::from(r.state.qd)
    }

    /// Desired and actual wrist centre of tick `k`, m (Cartesian references only).
    pub fn wrist_centres(&self, model: &Puma560, k: usize) -> Option<(Vec3, Vec3)> {
        let r = &self.ticks[k];
        let desired = r.tick.reference().cartesian?;
        Some((desired, wrist_centre(model, &Vec6::from(r.state.q))))
    }

    /// The voltage applied to the motors over each step, as the plant reports it: element `j`
    /// is the voltage held from `t_j` to `t_{j+1}` (reported in state `j + 1`), with `t_j`.
    pub fn applied_voltages(&self) -> impl Iterator<Item = (f64, [f64; N_JOINTS], u32)> + '_ {
        self.ticks.windows(2).map(move |w| {
            (
                w[0].tick.seq as f64 * self.meta.dt_s,
                w[1].state.v_applied,
                w[1].state.saturated_mask,
            )
        })
    }
}

/// A run's counters so far (process runs), copied out of the loop without allocating.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RunCounters {
    /// Ticks released so far.
    pub ticks_released: u64,
    /// Ticks skipped so far.
    pub skipped_ticks: u64,
    /// Deadline misses so far.
    pub deadline_misses: u64,
    /// Voltages that never reached the plant so far.
    pub voltages_lost: u64,
}

/// Where a run's complete ticks go, in order of `seq`, from the in-process runner or the
/// process stack's accountant: the on-line tally of the analysis, a full record, or nothing.
/// Every method runs on the tick path: none may block, allocate or touch a file.
pub trait TickSink {
    /// One complete tick.
    fn push(&mut self, rec: &TickRecord);
    /// The plant's deadline decision for released tick `seq` (`applied`: its voltage was
    /// applied on time), in order of `seq` (the faults' reports count the misses).
    fn decided(&mut self, _seq: u64, _applied: bool) {}
    /// The run's counters, once per release (for a summary written while the run goes).
    fn progress(&mut self, _counters: &RunCounters) {}
    /// The timing verdict of a settled tick, in order of `seq` (process runs; the recorder
    /// writes it as the tick's `/timing` row).
    fn timing(&mut self, _t: &crate::timing::TickTiming) {}
}

/// Discards every tick.
impl TickSink for () {
    fn push(&mut self, _: &TickRecord) {}
}

/// Keeps every tick (memory grows with the run: tests and short runs).
impl TickSink for RunRecord {
    fn push(&mut self, rec: &TickRecord) {
        self.ticks.push(*rec);
    }
}
