//! `puma-bench remote`: the loop across two hosts, on one machine. Two network namespaces
//! joined by a veth pair ([`netns::TwoHosts`]: a real kernel network path, no shared memory
//! between the sides); at the 1 kHz cadence, in one run: the bare round trip of a raw UDP echo
//! (the floor), of the Zenoh link (`puma-link`, a State-sized frame down and a Voltage-sized
//! one back, plant side listening as in a run), and the stack's loop over the link
//! (`puma-supervisor run --controller-remote` on one side, `puma-controller --remote` on the
//! other, in a mount namespace of its own) next to the same-host loop.

pub mod netns;
pub mod probe;
pub mod run;

use puma_record::stats::Percentiles;
use serde::{Deserialize, Serialize};

/// The plant host's address on the veth pair.
pub const PLANT_ADDR: &str = "10.77.0.1";
/// The controller host's.
pub const CONTROLLER_ADDR: &str = "10.77.0.2";

/// One bare round trip measured at the cadence.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RoundTrip {
    /// `udp` or `zenoh`.
    pub link: String,
    /// One round trip per this many µs.
    #[serde(default)]
    pub cadence_us: u64,
    /// Bytes down and back.
    pub bytes: (usize, usize),
    /// Round trips that got no answer within a period.
    pub lost: u64,
    /// µs.
    pub rtt_us: Percentiles,
}

/// The stack's loop, from one run's `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct LoopRow {
    /// `same host` or `over the link`.
    pub loop_: String,
    /// The loop's period, µs (`dt_s`).
    pub cadence_us: u64,
    /// Release -> voltage at the plant, µs.
    pub loop_latency_us: Percentiles,
    /// The link's round trip inside the loop (state sent -> voltage back), µs (over the link).
    pub link_rtt_us: Option<Percentiles>,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// Ticks released.
    pub ticks_released: u64,
    /// The link's share of the loop's median, 0..1 (over the link).
    pub link_share_p50: Option<f64>,
    /// How the run ended.
    pub status: String,
}

/// Everything `puma-bench remote` measured.
#[derive(Debug, Clone, Serialize)]
pub struct RemoteReport {
    /// Seconds per part.
    pub seconds: f64,
    /// The cadence of the first rate, µs (each row names its own).
    pub cadence_us: u64,
    /// The bare round trips.
    pub round_trips: Vec<RoundTrip>,
    /// The loops.
    pub loops: Vec<LoopRow>,
    /// The goals, per rate.
    pub goals: Vec<Goal>,
}

/// The goals of one rate: 0 misses, loop p50 ≤ the link's bare round-trip p50 + the same-host
/// loop's p50, loop p99 ≤ 500 µs.
#[derive(Debug, Clone, Serialize)]
pub struct Goal {
    /// The period, µs.
    pub cadence_us: u64,
    /// The loop over the link's deadline misses.
    pub misses: u64,
    /// Its p50, µs.
    pub loop_p50_us: f64,
    /// The bound on it: Zenoh round-trip p50 + same-host loop p50, µs.
    pub p50_bound_us: f64,
    /// Its p99, µs.
    pub loop_p99_us: f64,
    /// The bound on it, µs.
    pub p99_bound_us: f64,
    /// All three hold.
    pub met: bool,
}

impl Goal {
    /// The goals of `cadence_us` from its rows (`None` if one is missing).
    pub fn of(cadence_us: u64, trips: &[RoundTrip], loops: &[LoopRow]) -> Option<Goal> {
        let zenoh = trips
            .iter()
            .find(|t| t.cadence_us == cadence_us && t.link == "zenoh")?;
        let at = |remote: bool| {
            loops
                .iter()
                .find(|l| l.cadence_us == cadence_us && l.link_rtt_us.is_some() == remote)
        };
        let (local, remote) = (at(false)?, at(true)?);
        let p50_bound_us = zenoh.rtt_us.p50 + local.loop_latency_us.p50;
        let (loop_p50_us, loop_p99_us) = (remote.loop_latency_us.p50, remote.loop_latency_us.p99);
        Some(Goal {
            cadence_us,
            misses: remote.deadline_misses,
            loop_p50_us,
            p50_bound_us,
            loop_p99_us,
            p99_bound_us: 500.0,
            met: remote.deadline_misses == 0 && loop_p50_us <= p50_bound_us && loop_p99_us <= 500.0,
        })
    }
}

/// The percentiles of `samples_ns`, µs.
pub fn percentiles(samples_ns: &[u64]) -> Percentiles {
    let mut h = puma_record::stats::LatencyHistogram::new();
    for &s in samples_ns {
        h.record_ns(s);
    }
    h.percentiles()
}
