//! The figures of a sweep: the worst-joint RMS error over each numeric axis, and the map of
//! the runs that tracked over the first two axes; drawn from a bounded sample of the rows
//! ([`FigureSample`]), so that a sweep of any length draws them in the same memory.

use super::aggregate::Aggregates;
use super::{Row, Status};
use puma_analysis::plots::{self, SweepPoint};
use std::path::{Path, PathBuf};

/// Rows drawn whose run ended `ok`, at most (beyond: a sample of them).
pub const FIGURE_OK_ROWS: usize = 16_384;
/// Rows drawn whose run did not end `ok`, at most (beyond: a sample of them).
pub const FIGURE_FAILED_ROWS: usize = 4_096;

/// What the figures draw of a row.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Point {
    index: u64,
    /// In [`FigureSample::controllers`].
    controller: usize,
    status: Status,
    tracked: bool,
    /// Worst-joint RMS error, rad (NaN: not run).
    rms: f64,
}

/// The rows the figures draw: every row, up to [`FIGURE_OK_ROWS`] runs that ended `ok` and
/// [`FIGURE_FAILED_ROWS`] that did not; beyond, of each of the two a deterministic sample (the
/// rows whose run index hashes below a threshold halved each time the sample would grow past
/// the bound: the same rows whatever the shards, threads or order), kept in index order. Up to
/// the bounds the figures are those of all the rows; beyond, their titles say how many were
/// drawn of how many, and their legends count the rows drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct FigureSample {
    /// Varied axes.
    k: usize,
    controllers: Vec<String>,
    points: Vec<Point>,
    /// The axes' values of each point (NaN: not a number), `k` per point.
    xs: Vec<f64>,
    /// Rows seen and kept, ok and not (`[ok, failed]`).
    seen: [u64; 2],
    kept: [usize; 2],
    /// Rows kept: those whose hash has this many leading zero bits.
    level: [u32; 2],
}

/// A hash of a run index (splitmix64's finaliser).
fn hash(index: u64) -> u64 {
    let mut z = index.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Whether run `index` is in a sample of `level`.
fn in_sample(index: u64, level: u32) -> bool {
    level == 0 || hash(index).leading_zeros() >= level
}

impl FigureSample {
    /// Empty, of rows of `k` varied axes.
    pub(super) fn new(k: usize) -> Self {
        FigureSample {
            k,
            controllers: Vec::new(),
            points: Vec::new(),
            xs: Vec::new(),
            seen: [0; 2],
            kept: [0; 2],
            level: [0; 2],
        }
    }

    /// Row `r` (`tracked` or not), in index order.
    pub(super) fn push(&mut self, r: &Row, tracked: bool) {
        let class = usize::from(r.status != Status::Ok);
        self.seen[class] += 1;
        if !in_sample(r.index, self.level[class]) {
            return;
        }
        let controller = match self.controllers.iter().position(|c| *c == r.controller) {
            Some(c) => c,
            None => {
                self.controllers.push(r.controller.clone());
                self.controllers.len() - 1
            }
        };
        self.points.push(Point {
            index: r.index,
            controller,
            status: r.status,
            tracked,
            rms: r.summary.map_or(f64::NAN, |m| m.worst_rms()),
        });
        self.xs.extend((0..self.k).map(|i| {
            r.values
                .get(i)
                .and_then(|v| v.parse().ok())
                .unwrap_or(f64::NAN)
        }));
        self.kept[class] += 1;
        let bound = [FIGURE_OK_ROWS, FIGURE_FAILED_ROWS][class];
        while self.kept[class] > bound && self.level[class] < 64 {
            self.level[class] += 1;
            self.thin(class);
        }
    }

    /// Drop the points of `class` no longer in its sample.
    fn thin(&mut self, class: usize) {
        let (k, level) = (self.k, self.level[class]);
        let mut w = 0;
        for p in 0..self.points.len() {
            let pt = self.points[p];
            if usize::from(pt.status != Status::Ok) == class && !in_sample(pt.index, level) {
                continue;
            }
            self.points[w] = pt;
            self.xs.copy_within(p * k..(p + 1) * k, w * k);
            w += 1;
        }
        self.kept[class] -= self.points.len() - w;
        self.points.truncate(w);
        self.xs.truncate(w * k);
    }

    /// Whether some rows were left out.
    fn sampled(&self) -> bool {
        self.seen[0] + self.seen[1] > self.points.len() as u64
    }

    /// What a figure's title adds: how many rows were drawn of how many, when not all.
    pub(super) fn title_note(&self) -> String {
        if self.sampled() {
            format!(
                " · a sample of {} of {} runs drawn",
                self.points.len(),
                self.seen[0] + self.seen[1]
            )
        } else {
            String::new()
        }
    }

    /// The points on axis `x_axis` as (controller, x, y, status): [`FigureSample::sweep_points`].
    #[cfg(test)]
    pub(super) fn tuples(
        &self,
        x_axis: usize,
        y_axis: Option<usize>,
    ) -> Vec<(String, f64, f64, String)> {
        self.sweep_points(x_axis, y_axis)
            .into_iter()
            .map(|p| (p.controller.to_string(), p.x, p.y, p.status.to_string()))
            .collect()
    }

    /// Rows drawn, and rows seen.
    pub fn drawn_of(&self) -> (usize, u64) {
        (self.points.len(), self.seen[0] + self.seen[1])
    }

    /// The points on axis `i` (x) and, with `y_axis`, the second axis (y) or else the RMS.
    fn sweep_points(&self, x_axis: usize, y_axis: Option<usize>) -> Vec<SweepPoint<'_>> {
        self.points
            .iter()
            .enumerate()
            .map(|(p, pt)| SweepPoint {
                controller: self.controllers[pt.controller].as_str(),
                x: self.xs[p * self.k + x_axis],
                y: y_axis.map_or(pt.rms, |j| self.xs[p * self.k + j]),
                status: match (y_axis, pt.status) {
                    (Some(_), _) if pt.tracked => "ok",
                    (Some(_), Status::Ok) => "untracked",
                    (_, s) => s.name(),
                },
            })
            .collect()
    }
}

impl Aggregates {
    /// The figures of a sweep in `dir` (`title` names the campaign): the worst-joint RMS error
    /// over each numeric axis of at least two values, and with two axes or more the map of the
    /// runs that tracked over the first two; the files written and what failed.
    pub fn figures(&self, title: &str, dir: &Path) -> (Vec<PathBuf>, Vec<String>) {
        let (mut wrote, mut failed) = (Vec::new(), Vec::new());
        let mut keep = |r: Result<PathBuf, plots::PlotError>| match r {
            Ok(p) => wrote.push(p),
            Err(e) => failed.push(e.to_string()),
        };
        let note = self.sample.title_note();
        for (i, col) in self.columns.iter().enumerate() {
            if self.axes[i].plotted.len() < 2 {
                // Not numbers, or one value: nothing to plot over.
                continue;
            }
            keep(plots::plot_sweep_axis(
                &format!("{title} · worst-joint RMS error over {col}{note}"),
                col,
                "worst-joint RMS error (rad)",
                &self.sample.sweep_points(i, None),
                true,
                Some((self.tracking_rms_rad, "tracking criterion")),
                dir,
                &format!("rms_over_{}.png", file_stem(col)),
            ));
        }
        if self.columns.len() >= 2 {
            keep(plots::plot_success_map(
                &format!(
                    "{title} · runs that tracked (worst-joint RMS <= {:e} rad, no saturation){note}",
                    self.tracking_rms_rad
                ),
                &self.columns[0],
                &self.columns[1],
                &self.sample.sweep_points(0, Some(1)),
                dir,
                "success_map.png",
            ));
        }
        (wrote, failed)
    }
}

/// The figures of `rows` (in memory) in `dir`: [`Aggregates::figures`] of them.
pub fn figures(
    title: &str,
    columns: &[String],
    rows: &[Row],
    tracking_rms_rad: f64,
    dir: &Path,
) -> (Vec<PathBuf>, Vec<String>) {
    Aggregates::of_rows(columns, rows, tracking_rms_rad).figures(title, dir)
}

fn file_stem(key: &str) -> String {
    key.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}
