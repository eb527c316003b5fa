//! What a run keeps of its ticks, of a fixed size however long it runs: every complete tick goes
//! through [`RunTally::push`] once, in order of `seq`, from the in-process runner or from the
//! process stack's accountant. (A full [`RunRecord`] is kept only when asked for, by tests and
//! short runs that need every sample.)

use crate::faults::{FaultReport, FaultTracker, Schedule};
use crate::metrics::RunSummary;
use crate::online::{OnlineControl, OnlineSummary, OnlineTracking, PlotEnvelope};
use crate::record::{RunMeta, RunRecord, TickRecord};
use puma_model::Puma560;
use puma_runtime::stats::{LatencyHistogram, Percentiles};

/// The hops of a tick, from the samples' own stamps (realtime runs; `--verbose` prints them).
#[derive(Debug, Clone, Default)]
pub struct HopBreakdown {
    hops: [LatencyHistogram; 6],
}

/// The names of [`HopBreakdown`]'s hops, in order.
pub const HOP_NAMES: [&str; 6] = [
    "release -> tick sent",
    "tick sent -> plant woke",
    "plant step -> state sent",
    "state sent -> controller woke",
    "controller -> voltage sent",
    "voltage sent -> plant got it",
];

impl HopBreakdown {
    /// Account tick `prev` with the state of the tick after it (`next`).
    #[inline]
    fn push(&mut self, prev: &TickRecord, next: &TickRecord) {
        let (t, s) = (&prev.tick, &prev.state);
        let Some(v) = &prev.voltage else { return };
        if t.t_release_ns == 0 {
            return;
        }
        let d = |a: u64, b: u64| a.saturating_sub(b);
        self.hops[0].record_ns(d(t.t_sent_ns, t.t_release_ns));
        self.hops[1].record_ns(d(s.t_tick_received_ns, t.t_sent_ns));
        self.hops[2].record_ns(d(s.t_sent_ns, s.t_tick_received_ns));
        self.hops[3].record_ns(d(v.t_state_received_ns, s.t_sent_ns));
        self.hops[4].record_ns(d(v.t_sent_ns, v.t_state_received_ns));
        if next.state.t_voltage_received_ns != 0 {
            self.hops[5].record_ns(d(next.state.t_voltage_received_ns, v.t_sent_ns));
        }
    }

    /// Each hop's percentiles, µs, with its name.
    pub fn percentiles(&self) -> [(&'static str, Percentiles); 6] {
        core::array::from_fn(|i| (HOP_NAMES[i], self.hops[i].percentiles()))
    }
}

/// Everything a run keeps of its ticks.
pub struct RunTally {
    /// Identification.
    pub meta: RunMeta,
    /// The newest complete tick.
    pub last: Option<TickRecord>,
    /// Complete ticks so far.
    pub ticks: u64,
    /// Per-hop latencies.
    pub hops: HopBreakdown,
    /// Every tick, only when asked for ([`RunTally::keeping_record`]).
    pub record: Option<RunRecord>,
    /// Tracking and control metrics, on-line.
    pub online: OnlineSummary,
    /// Each fault's effect, on-line.
    pub faults: FaultTracker,
    /// What the plots show, decimated to a fixed size.
    pub envelope: PlotEnvelope,
}

/// The numbers of a run so far, copied out of the loop without allocating (every field is
/// `Copy`), for the summary a long run writes while it goes.
#[derive(Debug, Clone, Copy)]
pub struct Snapshot {
    /// Tracking metrics so far.
    pub tracking: OnlineTracking,
    /// Control metrics so far.
    pub control: OnlineControl,
    /// Ticks released so far (process runs).
    pub ticks_released: u64,
    /// Ticks skipped so far.
    pub skipped_ticks: u64,
    /// Deadline misses so far.
    pub deadline_misses: u64,
    /// Voltages that never reached the plant so far.
    pub voltages_lost: u64,
}

/// Where the loop leaves a [`Snapshot`] when asked (by the thread that writes the summary
/// during the run).
#[derive(Debug, Default)]
pub struct SnapshotSlot {
    requested: std::sync::atomic::AtomicBool,
    data: std::sync::Mutex<Option<Snapshot>>,
}

impl SnapshotSlot {
    /// Ask the loop for a snapshot.
    pub fn request(&self) {
        self.requested
            .store(true, std::sync::atomic::Ordering::Release);
    }

    /// The loop's side: if asked, leave `make()`'s snapshot (never blocks, never allocates).
    #[inline]
    pub fn offer(&self, make: impl FnOnce() -> Snapshot) {
        use std::sync::atomic::Ordering;
        if !self.requested.load(Ordering::Relaxed) {
            return;
        }
        if let Ok(mut g) = self.data.try_lock() {
            *g = Some(make());
            self.requested.store(false, Ordering::Release);
        }
    }

    /// Take the snapshot left, if any.
    pub fn take(&self) -> Option<Snapshot> {
        self.data.lock().ok().and_then(|mut g| g.take())
    }
}

impl RunTally {
    /// A tally of fixed size for a run of `meta` with the nominal `model` and fault `schedule`.
    pub fn new(meta: RunMeta, model: Puma560, schedule: &Schedule) -> Self {
        RunTally {
            record: None,
            online: OnlineSummary::new(meta.clone(), model),
            envelope: PlotEnvelope::new(meta.clone(), model),
            faults: FaultTracker::new(schedule, meta.dt_s),
            meta,
            last: None,
            ticks: 0,
            hops: HopBreakdown::default(),
        }
    }

    /// Also keep every tick (memory grows with the run: tests and short runs only), with room
    /// for `capacity` ticks allocated now.
    pub fn keeping_record(mut self, capacity: usize) -> Self {
        self.record = Some(RunRecord::with_capacity(
            self.meta.clone(),
            capacity.min(1 << 22),
        ));
        self
    }

    /// One complete tick, in order of `seq`.
    #[inline]
    pub fn push(&mut self, rec: &TickRecord) {
        if let Some(prev) = &self.last {
            self.hops.push(prev, rec);
        }
        if let Some(r) = &mut self.record {
            r.ticks.push(*rec);
        }
        self.online.push(rec);
        self.faults.push(rec);
        self.envelope.push(rec);
        self.last = Some(*rec);
        self.ticks += 1;
    }

    /// The run's summary so far.
    pub fn summary(&self) -> RunSummary {
        self.online.summary()
    }

    /// The numbers so far, without allocating (counters of a process run are the caller's).
    #[inline]
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            tracking: *self.online.tracking(),
            control: *self.online.control(),
            ticks_released: 0,
            skipped_ticks: 0,
            deadline_misses: 0,
            voltages_lost: 0,
        }
    }

    /// The summary of a [`Snapshot`] of this run.
    pub fn summary_of(&self, s: &Snapshot) -> RunSummary {
        OnlineSummary::from_parts(self.meta.clone(), s.tracking, s.control).summary()
    }

    /// Each fault's effect so far (`completed`: the run ran to its end).
    pub fn fault_reports(&self, completed: bool) -> Vec<FaultReport> {
        self.faults.reports(completed)
    }

    /// The plots of the run into `dir`.
    pub fn plot(
        &self,
        dir: &std::path::Path,
    ) -> Result<Vec<std::path::PathBuf>, crate::plots::PlotError> {
        crate::plots::plot_envelope(&self.envelope, dir)
    }

    /// The comparison plots of two runs into `dir`.
    pub fn plot_compare(
        a: &RunTally,
        b: &RunTally,
        dir: &std::path::Path,
    ) -> Result<Vec<std::path::PathBuf>, crate::plots::PlotError> {
        crate::plots::plot_compare_envelopes(&a.envelope, &b.envelope, dir)
    }
}
