//! What a measurement yields: an [`IpcEntry`] per transport x placement x cadence, and the
//! real-time knobs each entry's processes were granted ([`RtReport`], kept per process for
//! [`last_rt_granted`]).

use super::options::{Placement, Transport};
use puma_runtime::rt::RtGranted;
use std::sync::Mutex;

/// Latency percentiles in microseconds (the same type every report of the project uses).
pub use puma_record::stats::Percentiles;

/// The result of one transport in one placement.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct IpcEntry {
    /// The transport.
    pub transport: Transport,
    /// The core placement.
    pub placement: Placement,
    /// Send stamp in the initiator to receipt in the echo, µs.
    pub one_way_us: Percentiles,
    /// Send stamp to receipt of the echo's reply in the initiator, µs.
    pub round_trip_us: Percentiles,
    /// One round trip per this many µs, the receivers idle in between (the loop's cadence);
    /// `None`: back to back.
    pub period_us: Option<u64>,
    /// A `SCHED_IDLE` spinner kept the echo's core out of halt ([`IpcOptions::keep_awake`]).
    ///
    /// [`IpcOptions::keep_awake`]: super::IpcOptions::keep_awake
    pub keep_awake: bool,
}

/// The real-time knobs granted to both processes of one entry (see [`last_rt_granted`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RtReport {
    /// The transport.
    pub transport: Transport,
    /// The placement.
    pub placement: Placement,
    /// Whether both processes were pinned as the placement asks (false: cores missing, both
    /// ran unpinned).
    pub pinned: bool,
    /// Whether the polling receivers yielded on every empty poll (busy-poll and timed-poll,
    /// same core).
    pub yielding: bool,
    /// The entry's cadence ([`IpcEntry::period_us`]): timed-poll's knobs depend on it.
    pub period_us: Option<u64>,
    /// The entry's keep-awake ([`IpcEntry::keep_awake`]).
    pub keep_awake: bool,
    /// The initiator's knobs; `None` where nothing was asked.
    pub initiator: RtGranted,
    /// The echo's knobs, as it reported them in its replies.
    pub echo: RtGranted,
}

impl RtReport {
    pub(super) fn same_entry(
        &self,
        transport: Transport,
        placement: Placement,
        period: Option<u64>,
        keep_awake: bool,
    ) -> bool {
        self.transport == transport
            && self.placement == placement
            && self.period_us == period
            && self.keep_awake == keep_awake
    }
}

static LAST_REPORTS: Mutex<Vec<RtReport>> = Mutex::new(Vec::new());

/// The real-time knobs granted in the latest entry of each transport x placement x cadence that
/// [`run`] measured in this process, in the order first measured (empty before the first; a
/// back-to-back [`run`] followed by one at the cadence yields the reports of both).
///
/// [`run`]: super::run
pub fn last_rt_granted() -> Vec<RtReport> {
    LAST_REPORTS.lock().map(|v| v.clone()).unwrap_or_default()
}

/// Record `r`, replacing an earlier report of the same entry.
pub(super) fn record_report(r: RtReport) {
    if let Ok(mut all) = LAST_REPORTS.lock() {
        match all
            .iter_mut()
            .find(|o| o.same_entry(r.transport, r.placement, r.period_us, r.keep_awake))
        {
            Some(o) => *o = r,
            None => all.push(r),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use puma_record::stats::LatencyHistogram;

    #[test]
    fn histograms_are_the_runtime_percentiles() {
        let mut h = LatencyHistogram::new();
        for v in 1..=1000u64 {
            h.record_ns(v * 1000);
        }
        let p: Percentiles = h.percentiles();
        assert_eq!(p.count, 1000);
        assert!((p.p50 - 500.0).abs() <= 0.5, "{p:?}");
        assert_eq!(
            LatencyHistogram::new().percentiles(),
            Percentiles::default()
        );
    }
}
