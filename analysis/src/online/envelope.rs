//! The plot envelope of a run ([`PlotEnvelope`]): its time series as fixed numbers of buckets of
//! first, last, lowest and highest values ([`Bands`]), its wrist-centre x-y paths as a fixed
//! number of points ([`Trace`]), and the exact bounds of both.

use super::wrist_centres;
use puma_model::{Puma560, N_JOINTS};
use puma_record::record::{RunMeta, RunRecord, TickRecord};

/// Buckets of a [`PlotEnvelope`] time series (between half of it and all of it are in use
/// once the run is longer than this many ticks).
pub const ENVELOPE_BUCKETS: usize = 2048;

/// Points kept of each x-y path of a [`PlotEnvelope`] (between half of it and all of it once
/// the run is longer).
pub const ENVELOPE_PATH_POINTS: usize = 4096;

/// A time series of a [`PlotEnvelope`]; joints are numbered from 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Series {
    /// Desired joint position `q_d`, rad, at `t_k`.
    DesiredQ(usize),
    /// Joint position `q`, rad, at `t_k`.
    Q(usize),
    /// Tracking error `e = q_d - q`, rad, at `t_k`.
    Error(usize),
    /// The voltage applied over step `j`, V, at `t_j` (reported in state `j + 1`).
    Voltage(usize),
    /// Wrist-centre distance `|x_d - x|`, mm, at `t_k` (NaN on ticks without a Cartesian
    /// reference).
    CartesianError,
}

/// An x-y path of a [`PlotEnvelope`] (wrist centre, mm).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum XyPath {
    /// The desired wrist centre.
    Desired,
    /// The actual wrist centre.
    Actual,
}

/// Series sampled at `t_k`: q_d, q, e per joint, then the Cartesian error.
const TICK_SERIES: usize = 3 * N_JOINTS + 1;
const CART_ERR: usize = 3 * N_JOINTS;

/// `Cell` flags: the minimum comes before (or with) the maximum; the bucket holds a
/// non-finite value.
const MIN_FIRST: u8 = 1;
const NON_FINITE: u8 = 2;

/// One bucket of one series: first, last, min and max (of the finite values; `+inf`, `-inf`
/// when there is none).
type Cell = [f64; 4];

const FIRST: usize = 0;
const LAST: usize = 1;
const MIN: usize = 2;
const MAX: usize = 3;

/// Series sharing their sample times, as `len` buckets of `width` samples (the last one may be
/// partial); when all are full, neighbouring pairs merge and the width doubles.
#[derive(Debug, Clone, PartialEq)]
struct Bands {
    series: usize,
    capacity: usize,
    len: usize,
    width: u64,
    in_last: u64,
    /// Time of the first and of the last sample of each bucket.
    times: Vec<[f64; 2]>,
    /// `cells[b * series + s]`.
    cells: Vec<Cell>,
    flags: Vec<u8>,
}

impl Bands {
    fn new(series: usize, capacity: usize) -> Self {
        Bands {
            series,
            capacity,
            len: 0,
            width: 1,
            in_last: 0,
            times: vec![[0.0; 2]; capacity],
            cells: vec![[0.0; 4]; capacity * series],
            flags: vec![0; capacity * series],
        }
    }

    fn heap_bytes(&self) -> usize {
        self.times.capacity() * std::mem::size_of::<[f64; 2]>()
            + self.cells.capacity() * std::mem::size_of::<Cell>()
            + self.flags.capacity()
    }

    #[inline]
    fn push(&mut self, t: f64, values: &[f64]) {
        debug_assert_eq!(values.len(), self.series);
        let fresh = self.len == 0 || self.in_last == self.width;
        if fresh {
            if self.len == self.capacity {
                self.merge();
            }
            self.len += 1;
            self.in_last = 0;
            self.times[self.len - 1] = [t, t];
        }
        let b = self.len - 1;
        self.times[b][1] = t;
        let row = b * self.series;
        for (s, &x) in values.iter().enumerate() {
            let c = &mut self.cells[row + s];
            let f = &mut self.flags[row + s];
            if fresh {
                *c = [x, x, f64::INFINITY, f64::NEG_INFINITY];
                *f = 0;
            }
            c[LAST] = x;
            if x.is_finite() {
                let lower = x < c[MIN];
                let higher = x > c[MAX];
                if lower {
                    c[MIN] = x;
                }
                if higher {
                    c[MAX] = x;
                }
                // The extreme set last comes last (both at once: the first finite value).
                match (lower, higher) {
                    (true, true) | (false, true) => *f |= MIN_FIRST,
                    (true, false) => *f &= !MIN_FIRST,
                    (false, false) => {}
                }
            } else {
                *f |= NON_FINITE;
            }
        }
        self.in_last += 1;
    }

    /// Merge neighbouring pairs of the (full) buckets: half as many, twice as wide.
    fn merge(&mut self) {
        let n = self.series;
        for b in 0..self.len / 2 {
            let (i, j) = (2 * b, 2 * b + 1);
            self.times[b] = [self.times[i][0], self.times[j][1]];
            for s in 0..n {
                let (x, y) = (self.cells[i * n + s], self.cells[j * n + s]);
                let (fx, fy) = (self.flags[i * n + s], self.flags[j * n + s]);
                // Ties keep the earlier sample, as `push` does.
                let min_in_y = y[MIN] < x[MIN];
                let max_in_y = y[MAX] > x[MAX];
                let min_first = match (min_in_y, max_in_y) {
                    (false, false) => fx & MIN_FIRST != 0,
                    (true, true) => fy & MIN_FIRST != 0,
                    (false, true) => true,
                    (true, false) => false,
                };
                self.cells[b * n + s] = [
                    x[FIRST],
                    y[LAST],
                    if min_in_y { y[MIN] } else { x[MIN] },
                    if max_in_y { y[MAX] } else { x[MAX] },
                ];
                self.flags[b * n + s] =
                    (if min_first { MIN_FIRST } else { 0 }) | ((fx | fy) & NON_FINITE);
            }
        }
        self.len /= 2;
        self.width *= 2;
    }

    /// `(min, max)` of the finite values of series `s`, `None` if there is none.
    fn bounds(&self, s: usize) -> Option<(f64, f64)> {
        let mut out: Option<(f64, f64)> = None;
        for b in 0..self.len {
            let c = &self.cells[b * self.series + s];
            if c[MIN] <= c[MAX] {
                out = Some(match out {
                    None => (c[MIN], c[MAX]),
                    Some((lo, hi)) => (lo.min(c[MIN]), hi.max(c[MAX])),
                });
            }
        }
        out
    }

    /// Points `(t, value)` of series `s` to draw as a line: per bucket its first value, its
    /// extremes in the order they came and its last value (a NaN point breaks the line around a
    /// bucket that held a non-finite value).
    fn points(&self, s: usize) -> Vec<(f64, f64)> {
        let mut out: Vec<(f64, f64)> = Vec::with_capacity(4 * self.len);
        let mut put = |p: (f64, f64)| {
            let same = out
                .last()
                .is_some_and(|q| q.0 == p.0 && (q.1 == p.1 || (q.1.is_nan() && p.1.is_nan())));
            if !same {
                out.push(p);
            }
        };
        for b in 0..self.len {
            let [t0, t1] = self.times[b];
            let c = &self.cells[b * self.series + s];
            let f = self.flags[b * self.series + s];
            let (e1, e2) = if f & MIN_FIRST != 0 {
                (c[MIN], c[MAX])
            } else {
                (c[MAX], c[MIN])
            };
            let (ta, tb) = (t0 + (t1 - t0) / 3.0, t0 + 2.0 * (t1 - t0) / 3.0);
            if c[MIN] > c[MAX] {
                // Nothing finite.
                put((t0, f64::NAN));
            } else if f & NON_FINITE != 0 {
                put((t0, f64::NAN));
                put((ta, e1));
                put((tb, e2));
                put((t1, f64::NAN));
            } else {
                // Extremes at the ends when they are the first or the last value (a monotonic
                // stretch stays a straight line), inside the bucket otherwise.
                let ta = if e1 == c[FIRST] { t0 } else { ta };
                let tb = if e2 == c[LAST] { t1 } else { tb };
                put((t0, c[FIRST]));
                put((ta, e1));
                put((tb, e2));
                put((t1, c[LAST]));
            }
        }
        out
    }
}

/// `[x, y]` of the desired and the actual wrist centre, mm.
type XyPoint = [f64; 4];

/// `XyPoint` flags: the line is broken between the previous kept point and this one.
const BREAK_DESIRED: u8 = 1;
const BREAK_ACTUAL: u8 = 2;

/// The x-y paths, one point kept every `stride` ticks; when full, every other point is dropped
/// and the stride doubles. The last point pushed is kept apart (the path ends where it ends),
/// and the bounds are exact.
#[derive(Debug, Clone, PartialEq)]
struct Trace {
    capacity: usize,
    stride: u64,
    seen: u64,
    points: Vec<XyPoint>,
    breaks: Vec<u8>,
    /// Breaks after the last kept point.
    pending: u8,
    last: Option<(u64, XyPoint)>,
    /// Per path, `(x_min, x_max, y_min, y_max)` of the points with both coordinates finite.
    bounds: [Option<[f64; 4]>; 2],
    desired_x_finite: bool,
}

impl Trace {
    fn new(capacity: usize) -> Self {
        Trace {
            capacity,
            stride: 1,
            seen: 0,
            points: Vec::with_capacity(capacity),
            breaks: Vec::with_capacity(capacity),
            pending: 0,
            last: None,
            bounds: [None; 2],
            desired_x_finite: false,
        }
    }

    fn heap_bytes(&self) -> usize {
        self.points.capacity() * std::mem::size_of::<XyPoint>() + self.breaks.capacity()
    }

    fn non_finite(p: &XyPoint) -> u8 {
        let bad = |x: f64, y: f64| !(x.is_finite() && y.is_finite());
        (if bad(p[0], p[1]) { BREAK_DESIRED } else { 0 })
            | (if bad(p[2], p[3]) { BREAK_ACTUAL } else { 0 })
    }

    #[inline]
    fn push(&mut self, p: XyPoint) {
        let k = self.seen;
        self.seen += 1;
        let bad = Self::non_finite(&p);
        for (path, b) in self.bounds.iter_mut().enumerate() {
            let (x, y) = (p[2 * path], p[2 * path + 1]);
            if x.is_finite() && y.is_finite() {
                *b = Some(match *b {
                    None => [x, x, y, y],
                    Some([x0, x1, y0, y1]) => [x0.min(x), x1.max(x), y0.min(y), y1.max(y)],
                });
            }
        }
        self.desired_x_finite |= p[0].is_finite();
        self.last = Some((k, p));
        if k % self.stride != 0 {
            self.pending |= bad;
            return;
        }
        if self.points.len() == self.capacity {
            self.decimate();
            // `k` is a multiple of the new stride: the capacity is even.
        }
        self.points.push(p);
        self.breaks.push(self.pending);
        self.pending = 0;
    }

    /// Keep every other point (the even ones), moving the breaks of the dropped ones on.
    fn decimate(&mut self) {
        let n = self.points.len();
        let mut carry = 0u8;
        let mut w = 0;
        for r in 0..n {
            if r % 2 == 0 {
                self.points[w] = self.points[r];
                self.breaks[w] = self.breaks[r] | carry;
                carry = 0;
                w += 1;
            } else {
                carry |= self.breaks[r] | Self::non_finite(&self.points[r]);
            }
        }
        self.pending |= carry;
        self.points.truncate(w);
        self.breaks.truncate(w);
        self.stride *= 2;
    }

    fn points(&self, path: usize) -> Vec<(f64, f64)> {
        let bit = if path == 0 {
            BREAK_DESIRED
        } else {
            BREAK_ACTUAL
        };
        let nan = (f64::NAN, f64::NAN);
        let mut out = Vec::with_capacity(self.points.len() + 2);
        for (p, b) in self.points.iter().zip(&self.breaks) {
            if b & bit != 0 {
                out.push(nan);
            }
            out.push((p[2 * path], p[2 * path + 1]));
        }
        if let Some((k, p)) = &self.last {
            if k % self.stride != 0 {
                if self.pending & bit != 0 {
                    out.push(nan);
                }
                out.push((p[2 * path], p[2 * path + 1]));
            }
        }
        out
    }
}

/// A fixed-size, decimated envelope of the series the plots of a run show, fed one tick at a
/// time (in order of `seq`). Each time series is kept as at most [`ENVELOPE_BUCKETS`] buckets
/// holding the first, last, lowest and highest value of the ticks they cover (when all are
/// full, neighbouring pairs merge and each bucket covers twice as many ticks); the wrist-centre
/// x-y paths as at most [`ENVELOPE_PATH_POINTS`] points, one every `2^n` ticks. The bounds of
/// every series and path are exact, so the plots' axes are those of the full data.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotEnvelope {
    meta: RunMeta,
    model: Puma560,
    ticks: u64,
    /// Time of the previous tick (the voltage it reports was held from then).
    prev_t: Option<f64>,
    /// Finite tick times: `(min t, max t + dt)`.
    time: Option<(f64, f64)>,
    at_ticks: Bands,
    voltages: Bands,
    trace: Trace,
}

impl PlotEnvelope {
    /// An empty envelope of the run `meta` with the default sizes; `model` gives the wrist
    /// centre of Cartesian references.
    pub fn new(meta: RunMeta, model: Puma560) -> Self {
        Self::with_sizes(meta, model, ENVELOPE_BUCKETS, ENVELOPE_PATH_POINTS)
    }

    /// An empty envelope with `buckets` buckets per time series and `path_points` points per
    /// x-y path (each rounded up to an even number, at least 2).
    pub fn with_sizes(meta: RunMeta, model: Puma560, buckets: usize, path_points: usize) -> Self {
        let even = |n: usize| n.max(2).next_multiple_of(2);
        PlotEnvelope {
            meta,
            model,
            ticks: 0,
            prev_t: None,
            time: None,
            at_ticks: Bands::new(TICK_SERIES, even(buckets)),
            voltages: Bands::new(N_JOINTS, even(buckets)),
            trace: Trace::new(even(path_points)),
        }
    }

    /// The envelope of a whole record (its ticks pushed in order).
    pub fn of_record(record: &RunRecord, model: Puma560) -> Self {
        let mut env = PlotEnvelope::new(record.meta.clone(), model);
        for t in &record.ticks {
            env.push(t);
        }
        env
    }

    /// Add the next tick (in order of `seq`). Never allocates.
    pub fn push(&mut self, rec: &TickRecord) {
        let dt = self.meta.dt_s;
        // `RunRecord::time`.
        let t = rec.tick.seq as f64 * dt;
        if t.is_finite() {
            let step = if dt.is_finite() && dt > 0.0 { dt } else { 0.0 };
            self.time = Some(match self.time {
                None => (t, t + step),
                Some((lo, hi)) => (lo.min(t), hi.max(t + step)),
            });
        }
        let mut v = [0.0; TICK_SERIES];
        for j in 0..N_JOINTS {
            v[j] = rec.tick.q_d[j];
            v[N_JOINTS + j] = rec.state.q[j];
            v[2 * N_JOINTS + j] = rec.tick.q_d[j] - rec.state.q[j];
        }
        let xy = match wrist_centres(&self.model, rec) {
            Some((d, a)) => {
                v[CART_ERR] = (d - a).norm() * 1e3;
                [d.x * 1e3, d.y * 1e3, a.x * 1e3, a.y * 1e3]
            }
            None => {
                // A tick without a Cartesian reference breaks the lines.
                v[CART_ERR] = f64::NAN;
                [f64::NAN; 4]
            }
        };
        self.at_ticks.push(t, &v);
        self.trace.push(xy);
        if let Some(prev) = self.prev_t {
            self.voltages.push(prev, &rec.state.v_applied);
        }
        self.prev_t = Some(t);
        self.ticks += 1;
    }

    /// The run's identification.
    pub fn meta(&self) -> &RunMeta {
        &self.meta
    }

    /// Ticks pushed so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// `(min t, max (t + dt))` over the ticks with a finite time, s (tick `k` covers
    /// `[t_k, t_k + dt)`), `None` before the first.
    pub fn time_bounds(&self) -> Option<(f64, f64)> {
        self.time
    }

    /// Ticks per bucket of the tick-time series now.
    pub fn bucket_width(&self) -> u64 {
        self.at_ticks.width
    }

    fn bands(&self, s: Series) -> (&Bands, usize) {
        match s {
            Series::DesiredQ(j) => (&self.at_ticks, j),
            Series::Q(j) => (&self.at_ticks, N_JOINTS + j),
            Series::Error(j) => (&self.at_ticks, 2 * N_JOINTS + j),
            Series::CartesianError => (&self.at_ticks, CART_ERR),
            Series::Voltage(j) => (&self.voltages, j),
        }
    }

    /// `(min, max)` of the finite values of a series (exact), `None` if there is none.
    pub fn bounds(&self, s: Series) -> Option<(f64, f64)> {
        let (b, i) = self.bands(s);
        b.bounds(i)
    }

    /// The points `(t, value)` to draw a series as a line: per bucket the first value, the
    /// extremes in their order and the last value; NaN points break the line.
    pub fn points(&self, s: Series) -> Vec<(f64, f64)> {
        let (b, i) = self.bands(s);
        b.points(i)
    }

    /// The kept points `(x, y)` of a wrist-centre path, mm, the last one included; NaN points
    /// break the line.
    pub fn path_points(&self, p: XyPath) -> Vec<(f64, f64)> {
        self.trace.points(p as usize)
    }

    /// `((x_min, x_max), (y_min, y_max))` of a wrist-centre path over the points with both
    /// coordinates finite (exact), mm.
    pub fn path_bounds(&self, p: XyPath) -> Option<((f64, f64), (f64, f64))> {
        self.trace.bounds[p as usize].map(|[x0, x1, y0, y1]| ((x0, x1), (y0, y1)))
    }

    /// Whether some tick had a desired wrist centre with a finite x.
    pub fn has_desired_path(&self) -> bool {
        self.trace.desired_x_finite
    }

    /// Heap memory held (allocated once, in `new`), bytes; `size_of::<PlotEnvelope>()` is the
    /// rest (plus the two strings of the identification).
    pub fn heap_bytes(&self) -> usize {
        self.at_ticks.heap_bytes() + self.voltages.heap_bytes() + self.trace.heap_bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::online::testing::record;

    #[test]
    fn the_envelope_keeps_the_extremes_and_the_bounds() {
        let seqs: Vec<u64> = (0..5000u64).collect();
        let full = record(true, &seqs);
        let model = Puma560::plant();
        let mut env = PlotEnvelope::with_sizes(full.meta.clone(), model, 16, 10);
        for t in &full.ticks {
            env.push(t);
        }
        // 5000 ticks in at most 16 buckets.
        assert_eq!(env.bucket_width(), 512);
        assert_eq!(env.ticks(), 5000);
        assert_eq!(env.time_bounds(), Some((0.0, 4999.0 * 1e-3 + 1e-3)));
        let exact = |f: &dyn Fn(&TickRecord) -> f64, skip_first: bool| {
            full.ticks
                .iter()
                .skip(usize::from(skip_first))
                .map(f)
                .filter(|v| v.is_finite())
                .fold(None, |acc: Option<(f64, f64)>, v| match acc {
                    None => Some((v, v)),
                    Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
                })
        };
        for j in 0..N_JOINTS {
            assert_eq!(
                env.bounds(Series::Error(j)),
                exact(&|t| t.tick.q_d[j] - t.state.q[j], false)
            );
            assert_eq!(env.bounds(Series::Q(j)), exact(&|t| t.state.q[j], false));
            assert_eq!(
                env.bounds(Series::Voltage(j)),
                exact(&|t| t.state.v_applied[j], true)
            );
            // The polyline passes through every bucket's extremes: the square wave of joint 0
            // is a band from -10 to 10 over the whole run.
            let pts = env.points(Series::Voltage(j));
            assert!(pts.len() <= 4 * 16);
            let (lo, hi) = env.bounds(Series::Voltage(j)).unwrap();
            assert!(pts.iter().any(|p| p.1 == lo) && pts.iter().any(|p| p.1 == hi));
            assert_eq!(pts.first().unwrap().0, 0.0);
            assert_eq!(pts.last().unwrap().0, 4998.0 * 1e-3);
        }
        let volt0 = env.points(Series::Voltage(0));
        assert!(volt0.iter().filter(|p| p.1 == 10.0).count() >= 8);
        assert!(volt0.iter().filter(|p| p.1 == -10.0).count() >= 8);
        // The Cartesian error starts at tick 3: a break first, then exact bounds.
        let cart = env.points(Series::CartesianError);
        assert!(cart[0].1.is_nan());
        let d = |t: &TickRecord| {
            full.wrist_centres(&model, t.tick.seq as usize)
                .map_or(f64::NAN, |(d, a)| (d - a).norm() * 1e3)
        };
        assert_eq!(env.bounds(Series::CartesianError), exact(&d, false));
        // The paths: at most 10 kept points and the last one, exact bounds, a break after the
        // first (non-Cartesian) ticks has been carried on.
        let path = env.path_points(XyPath::Actual);
        assert!(path.len() <= 12, "{}", path.len());
        let last = full.wrist_centres(&model, 4999).unwrap().1 * 1e3;
        assert_eq!(*path.last().unwrap(), (last.x, last.y));
        assert!(path[0].0.is_nan() || path[1].0.is_nan());
        let ((x0, x1), (y0, y1)) = env.path_bounds(XyPath::Actual).unwrap();
        let xs = exact(
            &|t| {
                full.wrist_centres(&model, t.tick.seq as usize)
                    .map_or(f64::NAN, |(_, a)| a.x * 1e3)
            },
            false,
        );
        let ys = exact(
            &|t| {
                full.wrist_centres(&model, t.tick.seq as usize)
                    .map_or(f64::NAN, |(_, a)| a.y * 1e3)
            },
            false,
        );
        assert_eq!((Some((x0, x1)), Some((y0, y1))), (xs, ys));
        assert!(env.has_desired_path());
    }

    #[test]
    fn a_short_run_is_kept_whole() {
        // Fewer ticks than buckets: every sample is a point, at its own time.
        let full = record(false, &(0..100u64).collect::<Vec<_>>());
        let env = PlotEnvelope::of_record(&full, Puma560::plant());
        assert_eq!(env.bucket_width(), 1);
        let want: Vec<(f64, f64)> = (0..100)
            .map(|k| (full.time(k), full.ticks[k].state.q[2]))
            .collect();
        assert_eq!(env.points(Series::Q(2)), want);
        let volts: Vec<(f64, f64)> = full.applied_voltages().map(|(t, v, _)| (t, v[1])).collect();
        assert_eq!(env.points(Series::Voltage(1)), volts);
        assert!(!env.has_desired_path());
        assert_eq!(env.path_bounds(XyPath::Desired), None);
    }
}
