//! Latency statistics: an allocation-free nanosecond histogram (hdrhistogram) and the
//! percentiles every report prints, in microseconds.

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

/// Highest value a histogram holds, ns (100 s; larger values saturate).
pub const HIST_MAX_NS: u64 = 100_000_000_000;

/// Percentiles of one latency, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest value.
    pub max: f64,
    /// Number of values.
    pub count: u64,
}

/// A latency histogram in ns with µs percentiles.
#[derive(Debug, Clone)]
pub struct LatencyHistogram(Histogram<u64>);

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    /// An empty histogram (1 ns .. 100 s, 3 significant digits).
    pub fn new() -> Self {
        LatencyHistogram(Histogram::new_with_bounds(1, HIST_MAX_NS, 3).expect("valid bounds"))
    }

    /// Record a value in ns (saturating; never allocates).
    #[inline]
    pub fn record_ns(&mut self, ns: u64) {
        self.0.saturating_record(ns.max(1));
    }

    /// The percentiles, µs.
    pub fn percentiles(&self) -> Percentiles {
        let h = &self.0;
        let us = |v: u64| v as f64 / 1000.0;
        if h.is_empty() {
            return Percentiles::default();
        }
        Percentiles {
            p50: us(h.value_at_quantile(0.5)),
            p90: us(h.value_at_quantile(0.9)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            max: us(h.max()),
            count: h.len(),
        }
    }
}

impl LatencyHistogram {
    /// The underlying histogram (ns).
    pub fn histogram(&self) -> &Histogram<u64> {
        &self.0
    }

    /// Add every value of `other`.
    pub fn merge(&mut self, other: &LatencyHistogram) {
        let _ = self.0.add(&other.0);
    }

    /// Forget every value (keeps the allocation).
    pub fn clear(&mut self) {
        self.0.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_convert_ns_to_us() {
        let mut h = LatencyHistogram::new();
        for v in 1..=1000u64 {
            h.record_ns(v * 1000);
        }
        let p = h.percentiles();
        assert_eq!(p.count, 1000);
        // 3 significant digits: within 0.1 %.
        let close = |a: f64, b: f64| (a - b).abs() <= b * 1e-3 + 1e-9;
        assert!(close(p.p50, 500.0), "{p:?}");
        assert!(close(p.p90, 900.0), "{p:?}");
        assert!(close(p.p99, 990.0), "{p:?}");
        assert!(close(p.p999, 999.0), "{p:?}");
        assert!(close(p.max, 1000.0), "{p:?}");
    }

    #[test]
    fn empty_histogram_gives_zeros() {
        assert_eq!(
            LatencyHistogram::new().percentiles(),
            Percentiles::default()
        );
    }

    #[test]
    fn huge_values_saturate_and_merge_adds() {
        let mut h = LatencyHistogram::new();
        h.record_ns(u64::MAX);
        assert_eq!(h.percentiles().count, 1);
        assert!(h.percentiles().max >= HIST_MAX_NS as f64 / 1000.0 * 0.999);
        let mut other = LatencyHistogram::new();
        other.record_ns(0);
        h.merge(&other);
        assert_eq!(h.percentiles().count, 2);
        h.clear();
        assert_eq!(h.percentiles(), Percentiles::default());
    }
}
