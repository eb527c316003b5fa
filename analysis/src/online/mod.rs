//! Constant-memory forms of what a run produces at its end (issue #12, point 1): the summary
//! numbers and the data of the plots, fed one [`TickRecord`] at a time, in order of `seq`, so a
//! run can last hours without keeping its ticks.
//!
//! - [`OnlineSummary`] accumulates the metrics of [`crate::metrics`]: its
//!   [`OnlineSummary::summary`], readable at any moment, is exactly (bit for bit) the
//!   [`RunSummary`] of the record of the ticks pushed so far. It is the only implementation:
//!   [`RunSummary::of`], [`tracking`], [`control`] and [`hf_rms`] push a whole record's ticks
//!   through it (or through its parts [`OnlineTracking`] and [`OnlineControl`]), in the
//!   modules `summary` and `batch`.
//! - [`PlotEnvelope`] keeps a fixed-size, decimated envelope of the series the plots show
//!   (per joint q_d, q, e and the applied voltage; the wrist-centre error and x-y paths of
//!   Cartesian runs). [`crate::plots::plot_envelope`] draws the figures from it;
//!   [`crate::plots::plot_run`] builds one from a record; in the module `envelope`.
//!
//! Neither allocates in `push`: their buffers are allocated once, in `new`.
//!
//! [`RunSummary`]: crate::metrics::RunSummary
//! [`RunSummary::of`]: crate::metrics::RunSummary::of

use puma_model::kinematics::wrist_centre;
use puma_model::{Puma560, Vec3, Vec6};
use puma_record::record::TickRecord;

mod batch;
mod envelope;
mod summary;
#[cfg(test)]
mod testing;

pub use batch::{control, hf_rms, tracking};
pub use envelope::{PlotEnvelope, Series, XyPath, ENVELOPE_BUCKETS, ENVELOPE_PATH_POINTS};
pub use summary::{OnlineControl, OnlineSummary, OnlineTracking};

/// Desired and actual wrist centre of a tick, m (Cartesian references only), as
/// [`RunRecord::wrist_centres`](puma_record::record::RunRecord::wrist_centres) computes them.
fn wrist_centres(model: &Puma560, rec: &TickRecord) -> Option<(Vec3, Vec3)> {
    let desired = rec.tick.reference().cartesian?;
    Some((desired, wrist_centre(model, &Vec6::from(rec.state.q))))
}

#[cfg(test)]
mod tests {
    use super::testing::record;
    use super::*;
    use puma_record::alloc_counter::count_allocations;

    #[test]
    fn pushing_never_allocates() {
        let full = record(true, &(0..2000u64).collect::<Vec<_>>());
        let mut online = OnlineSummary::new(full.meta.clone(), Puma560::plant());
        let mut env = PlotEnvelope::with_sizes(full.meta.clone(), Puma560::plant(), 64, 32);
        let heap = env.heap_bytes();
        let (_, n) = count_allocations(|| {
            for t in &full.ticks {
                online.push(t);
                env.push(t);
            }
        });
        assert_eq!(n, 0);
        assert_eq!(env.heap_bytes(), heap);
        assert!(env.bucket_width() >= 2000 / 64);
    }
}
