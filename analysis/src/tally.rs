//! What a run keeps of its ticks, of a fixed size however long it runs: every complete tick goes
//! through [`RunTally::push`] once, in order of `seq`, from the in-process runner or from the
//! process stack's accountant. (A full [`RunRecord`] is kept only when asked for, by tests and
//! short runs that need every sample.)

use crate::faults::{FaultReport, FaultTracker};
use crate::metrics::RunSummary;
use crate::online::{OnlineControl, OnlineSummary, OnlineTracking, PlotEnvelope};
use puma_model::Puma560;
use puma_record::record::{RunCounters, RunMeta, RunRecord, TickRecord, TickSink};
use puma_record::schedule::Schedule;
use std::sync::Arc;

/// Everything a run keeps of its ticks.
pub struct RunTally {
    /// Identification.
    pub meta: RunMeta,
    /// The newest complete tick.
    pub last: Option<TickRecord>,
    /// Complete ticks so far.
    pub ticks: u64,
    /// Every tick, only when asked for ([`RunTally::keeping_record`]).
    pub record: Option<RunRecord>,
    /// Tracking and control metrics, on-line.
    pub online: OnlineSummary,
    /// Each fault's effect, on-line.
    pub faults: FaultTracker,
    /// What the plots show, decimated to a fixed size.
    pub envelope: PlotEnvelope,
    /// Where to leave a [`Snapshot`] when the thread writing the summary during a run asks.
    pub snapshot_slot: Option<Arc<SnapshotSlot>>,
}

/// The numbers of a run so far, copied out of the loop without allocating (every field is
/// `Copy`), for the summary a long run writes while it goes.
#[derive(Debug, Clone, Copy)]
pub struct Snapshot {
    /// Tracking metrics so far.
    pub tracking: OnlineTracking,
    /// Control metrics so far.
    pub control: OnlineControl,
    /// The counters of a process run so far (zero in-process).
    pub counters: RunCounters,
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
            snapshot_slot: None,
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

    /// The numbers so far, without allocating (the counters of a process run come with
    /// [`TickSink::progress`]).
    #[inline]
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            tracking: *self.online.tracking(),
            control: *self.online.control(),
            counters: RunCounters::default(),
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

/// The tally is what the stack's accountant (and the in-process runner) feed.
impl TickSink for RunTally {
    #[inline]
    fn push(&mut self, rec: &TickRecord) {
        RunTally::push(self, rec);
    }

    #[inline]
    fn decided(&mut self, seq: u64, applied: bool) {
        self.faults.decided(seq, applied);
    }

    #[inline]
    fn progress(&mut self, counters: &RunCounters) {
        if let Some(slot) = &self.snapshot_slot {
            slot.offer(|| Snapshot {
                counters: *counters,
                ..self.snapshot()
            });
        }
    }
}
