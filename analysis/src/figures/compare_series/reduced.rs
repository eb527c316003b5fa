//! A per-joint series reduced in one pass and fixed memory: the time axis cut into equal buckets,
//! each keeping its earliest, lowest, highest and latest finite sample and the times of its
//! non-finite values ([`Reduced`]), with the exact bounds and statistics of the samples; and the
//! differences of two series at their common times.

use puma_model::N_JOINTS;

use super::JointSeries;
use crate::draw::axis::{clamp_value, finite_bounds, Bounds};

/// The time axis of the samples of some series: their finite times, a window around a single
/// instant, `(0, 1)` when there is none.
pub(super) fn sample_time_range(series: &[&[(f64, [f64; N_JOINTS])]]) -> (f64, f64) {
    time_range_of(finite_bounds(
        series.iter().flat_map(|s| s.iter().map(|p| p.0)),
    ))
}

/// The time axis of samples whose finite times span `bounds` (see [`sample_time_range`]).
pub(super) fn time_range_of(bounds: Bounds) -> (f64, f64) {
    match bounds {
        None => (0.0, 1.0),
        Some((lo, hi)) if hi - lo > lo.abs().max(hi.abs()) * 1e-12 => (lo, hi),
        Some((lo, hi)) => {
            let pad = 1e-3f64.max(lo.abs() * 1e-9);
            (lo - pad, hi + pad)
        }
    }
}

/// `replayed - recorded` at the times found in both series (both in increasing time), per
/// joint (non-finite where either value is), computed as it is consumed.
pub(super) fn differences<'a>(
    recorded: &JointSeries<'a>,
    replayed: &JointSeries<'a>,
) -> impl Iterator<Item = (f64, [f64; N_JOINTS])> + 'a {
    let (a, b) = (recorded.points, replayed.points);
    let (mut i, mut k) = (0, 0);
    std::iter::from_fn(move || {
        while i < a.len() && k < b.len() {
            let (ta, tb) = (a[i].0, b[k].0);
            if !ta.is_finite() || ta < tb {
                i += 1;
            } else if !tb.is_finite() || tb < ta {
                k += 1;
            } else {
                let d = std::array::from_fn(|j| b[k].1[j] - a[i].1[j]);
                i += 1;
                k += 1;
                return Some((ta, d));
            }
        }
        None
    })
}

/// One bucket of a [`Reduced`] series: its earliest, lowest, highest and latest finite samples
/// `(t, value)`, and the times of its earliest and latest non-finite values.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Bucket {
    pub(super) finite: Option<[(f64, f64); 4]>,
    pub(super) non_finite: Option<(f64, f64)>,
}

/// A time series reduced to equal buckets of a time axis, with the exact bounds and
/// statistics of its samples.
#[derive(Debug, Clone)]
pub(super) struct Reduced {
    pub(super) t0: f64,
    /// Buckets per second.
    pub(super) per_s: f64,
    pub(super) buckets: Vec<Bucket>,
    /// `(min, max)` of the finite values (clamped to the plotted magnitudes).
    pub(super) bounds: Bounds,
    /// Finite samples.
    pub(super) finite: usize,
    /// Samples with a non-finite time or value.
    pub(super) non_finite: usize,
    /// The finite sample of largest magnitude, `(t, value)` (the earliest of equal ones).
    pub(super) peak: Option<(f64, f64)>,
    /// Time of the earliest finite non-zero sample.
    pub(super) first_nonzero: Option<f64>,
}

impl Reduced {
    pub(super) fn new((t0, t1): (f64, f64), n: usize) -> Self {
        Reduced {
            t0,
            per_s: n as f64 / (t1 - t0),
            buckets: vec![Bucket::default(); n],
            bounds: None,
            finite: 0,
            non_finite: 0,
            peak: None,
            first_nonzero: None,
        }
    }

    pub(super) fn push(&mut self, t: f64, v: f64) {
        if !t.is_finite() {
            self.non_finite += 1;
            return;
        }
        let n = self.buckets.len();
        // NaN (from huge times) goes to bucket 0; the cast saturates.
        let b = (((t - self.t0) * self.per_s).floor().max(0.0) as usize).min(n - 1);
        let bucket = &mut self.buckets[b];
        if !v.is_finite() {
            self.non_finite += 1;
            bucket.non_finite = Some(match bucket.non_finite {
                None => (t, t),
                Some((a, z)) => (a.min(t), z.max(t)),
            });
            return;
        }
        let v = clamp_value(v);
        let p = (t, v);
        self.finite += 1;
        self.bounds = Some(match self.bounds {
            None => (v, v),
            Some((lo, hi)) => (lo.min(v), hi.max(v)),
        });
        if self
            .peak
            .is_none_or(|q| v.abs() > q.1.abs() || (v.abs() == q.1.abs() && t < q.0))
        {
            self.peak = Some(p);
        }
        if v != 0.0 && self.first_nonzero.is_none_or(|f| t < f) {
            self.first_nonzero = Some(t);
        }
        bucket.finite = Some(match bucket.finite {
            None => [p; 4],
            Some([first, lo, hi, last]) => [
                if t < first.0 { p } else { first },
                if v < lo.1 { p } else { lo },
                if v > hi.1 { p } else { hi },
                if t >= last.0 { p } else { last },
            ],
        });
    }

    /// Points `(t, value)` to draw as a line, in time order: per bucket its earliest, lowest,
    /// highest and latest sample, and NaN points (breaking the line) at the times of its
    /// non-finite values.
    pub(super) fn points(&self) -> Vec<(f64, f64)> {
        let mut out: Vec<(f64, f64)> = Vec::with_capacity(4 * self.buckets.len());
        let mut events: Vec<(f64, f64)> = Vec::with_capacity(6);
        for bucket in &self.buckets {
            events.clear();
            if let Some(pts) = bucket.finite {
                events.extend(pts);
            }
            if let Some((a, z)) = bucket.non_finite {
                events.extend([(a, f64::NAN), (z, f64::NAN)]);
            }
            events.sort_by(|p, q| p.0.total_cmp(&q.0));
            for &p in &events {
                let same = out
                    .last()
                    .is_some_and(|q| q.0 == p.0 && (q.1 == p.1 || (q.1.is_nan() && p.1.is_nan())));
                if !same {
                    out.push(p);
                }
            }
        }
        out
    }

    /// The upper (`true`) or the lower edge of the series, over [`EDGE_GROUPS`] groups of
    /// buckets (about a pixel column each): per group its highest (lowest) sample, and NaN
    /// points at the times of its non-finite values. Where the series is a dense band
    /// (chattering), these are its edges; where it is a line, they run along it.
    pub(super) fn edge_points(&self, upper: bool) -> Vec<(f64, f64)> {
        let per_group = self.buckets.len().div_ceil(EDGE_GROUPS).max(1);
        let mut out: Vec<(f64, f64)> = Vec::with_capacity(3 * EDGE_GROUPS);
        let mut events: Vec<(f64, f64)> = Vec::with_capacity(3);
        for group in self.buckets.chunks(per_group) {
            events.clear();
            let extreme = group
                .iter()
                .filter_map(|b| b.finite.map(|p| if upper { p[2] } else { p[1] }))
                .reduce(|a, b| match (upper, b.1 > a.1, b.1 < a.1) {
                    (true, true, _) | (false, _, true) => b,
                    _ => a,
                });
            events.extend(extreme);
            let bad = group.iter().filter_map(|b| b.non_finite);
            if let Some(a) = bad.clone().map(|s| s.0).reduce(f64::min) {
                events.push((a, f64::NAN));
            }
            if let Some(z) = bad.map(|s| s.1).reduce(f64::max) {
                events.push((z, f64::NAN));
            }
            events.sort_by(|p, q| p.0.total_cmp(&q.0));
            out.extend_from_slice(&events);
        }
        out
    }
}

/// Groups of buckets over which the edges of a replayed series are taken (about one per pixel
/// column of a panel).
pub(super) const EDGE_GROUPS: usize = 512;

/// Each joint of `points` reduced over `t_range`, in one pass.
pub(super) fn reduce_joints(
    points: impl IntoIterator<Item = (f64, [f64; N_JOINTS])>,
    t_range: (f64, f64),
) -> Vec<Reduced> {
    let mut out = vec![Reduced::new(t_range, crate::online::ENVELOPE_BUCKETS); N_JOINTS];
    for (t, v) in points {
        push_joints(&mut out, t, v);
    }
    out
}

/// One sample of six joints into their reduced series.
pub(super) fn push_joints(out: &mut [Reduced], t: f64, v: [f64; N_JOINTS]) {
    for (r, x) in out.iter_mut().zip(v) {
        r.push(t, x);
    }
}

/// The time spans of the buckets of some series holding non-finite values, merged.
pub(super) fn non_finite_spans(series: &[&Reduced]) -> Vec<(f64, f64)> {
    let mut spans = series
        .iter()
        .flat_map(|r| r.buckets.iter().filter_map(|b| b.non_finite))
        .collect::<Vec<_>>();
    spans.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(spans.len());
    for (a, z) in spans {
        match out.last_mut() {
            Some(last) if a <= last.1 => last.1 = last.1.max(z),
            _ => out.push((a, z)),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_comparisons_are_reduced_to_fixed_size() {
        // 2 million samples of a chattering signal with one spike and some NaN.
        let n = 2_000_000usize;
        let mut r = Reduced::new((0.0, n as f64 * 1e-3), crate::online::ENVELOPE_BUCKETS);
        for k in 0..n {
            let t = k as f64 * 1e-3;
            let v = match k {
                1_234_567 => 50.0,
                k if k % 100_003 == 0 => f64::NAN,
                k if k % 2 == 0 => 1.0,
                _ => -1.0,
            };
            r.push(t, v);
        }
        let pts = r.points();
        assert!(
            pts.len() <= 6 * crate::online::ENVELOPE_BUCKETS,
            "{}",
            pts.len()
        );
        assert_eq!(r.bounds, Some((-1.0, 50.0)));
        assert_eq!(r.peak, Some((1_234_567.0 * 1e-3, 50.0)));
        assert!(pts.iter().any(|p| p.1 == 50.0));
        assert_eq!(r.non_finite, 20);
        assert_eq!(non_finite_spans(&[&r]).len(), 20);
        // Time order, NaN breaks included.
        assert!(pts.windows(2).all(|w| w[0].0 <= w[1].0));
        assert!(pts.iter().any(|p| p.1.is_nan()));
    }
}
