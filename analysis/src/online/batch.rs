//! The metrics of a whole record: its ticks pushed through the same on-line accumulators a
//! run keeps (the one implementation of every metric).

use super::{OnlineControl, OnlineSummary, OnlineTracking};
use crate::metrics::{Control, RunSummary, Tracking};
use puma_model::{Puma560, N_JOINTS};
use puma_record::record::RunRecord;

/// The tracking error of a record (its ticks through [`OnlineTracking`]).
pub fn tracking(record: &RunRecord, model: &Puma560) -> Tracking {
    let mut t = OnlineTracking::new(record.meta.cartesian, *model);
    for r in &record.ticks {
        t.push(r);
    }
    t.tracking()
}

/// The control-effort metrics of a record (its ticks through [`OnlineControl`]).
pub fn control(record: &RunRecord) -> Control {
    let mut c = OnlineControl::new(record.meta.dt_s);
    for r in &record.ticks {
        c.push(r);
    }
    c.control()
}

impl RunSummary {
    /// Compute the summary of a record: its ticks pushed through an [`OnlineSummary`] (the one
    /// implementation of the metrics; a run can read the same numbers at any moment).
    pub fn of(record: &RunRecord, model: &Puma560) -> Self {
        OnlineSummary::of_record(record, *model).summary()
    }
}

/// `control.hf_rms_v` of a record: the applied voltage reported by every state (`v_applied`,
/// from the first recorded tick, normally tick 0 at rest), skipped ticks filled with the held
/// voltage, through [`ChatterMeter`](crate::chatter::ChatterMeter) (the one [`OnlineControl`] holds, so a run's
/// on-line summary and this agree).
pub fn hf_rms(record: &RunRecord) -> [f64; N_JOINTS] {
    let mut control = OnlineControl::new(record.meta.dt_s);
    for t in &record.ticks {
        control.push(t);
    }
    control.hf_rms()
}
