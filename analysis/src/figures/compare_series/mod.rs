//! The comparison of two per-joint series tick by tick (e.g. a replay's commands vs the recorded
//! ones, [`plot_comparison`]): six joint panels, each over the strip of its difference. The
//! series are reduced in one pass and fixed memory ([`reduced`]) and drawn panel by panel
//! ([`panels`]).

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use puma_model::N_JOINTS;

use crate::draw::axis::{clamp_value, padded_range, short_number};
use crate::draw::legend::{LegendEntry, BOX_W};
use crate::draw::line::Line;
use crate::draw::panel::Panel;
use crate::draw::render::{check_dir, PlotError};
use crate::draw::style::{over_white, LineStyle, BLUE_C, LINE_W, RED_C};
use panels::{comparison_grid, DiffStrip, JointPanel};
use reduced::{
    differences, non_finite_spans, push_joints, reduce_joints, sample_time_range, time_range_of,
    Reduced,
};

mod panels;
mod reduced;

/// One series of a comparison figure: a label and, per sample, the time (s) and six values.
#[derive(Debug, Clone, Copy)]
pub struct JointSeries<'a> {
    /// Legend label (e.g. "recorded command").
    pub label: &'a str,
    /// Per sample, `(t_s, values per joint)`, in increasing time.
    pub points: &'a [(f64, [f64; N_JOINTS])],
}

/// `file` (e.g. `replay_voltages.png`) in `dir` (which must exist): six panels (joint 1..6)
/// over time, each with the `recorded` series (blue, wide) and the `replayed` series drawn over
/// it (red: its min/max envelope dashed on top, the series itself in light red underneath), so
/// that identical curves, and identical chattering bands, both stay visible. Title: `title`; y
/// axis of the joint panels: `y_desc` (e.g. "u (V)"). Returns the path written.
///
/// With `show_difference`, each joint panel has a strip below it with Δ = `replayed -
/// recorded`, in the unit of `y_desc` (read from its last parentheses), on its own auto-scaled
/// axis that always includes zero, so that a difference of 1e-12 stands out when everything
/// else is zero. The strip's caption says when Δ first differs from zero and its largest
/// magnitude, or "identical" when every difference is exactly zero. The difference is taken
/// between samples of equal time (a replay's ticks are those of the recording); samples found
/// in one series only are not compared.
///
/// Long runs are reduced in one pass and fixed memory: the time axis is cut into
/// [`crate::online::ENVELOPE_BUCKETS`] equal buckets and each series keeps, per bucket, its
/// earliest, lowest, highest and latest finite sample, which is decimated again by pixel column
/// when drawn; a chattering signal keeps its envelope and a single-tick spike its height.
/// Non-finite values (NaN, infinities: a corrupted command) are skipped: not drawn (the line is
/// broken there), left out of the axis ranges, shaded in orange where they occur and counted in
/// the panel's caption. The axes are those of the full data.
pub fn plot_comparison(
    title: &str,
    y_desc: &str,
    recorded: JointSeries<'_>,
    replayed: JointSeries<'_>,
    show_difference: bool,
    dir: &Path,
    file: &str,
) -> Result<PathBuf, PlotError> {
    check_dir(dir)?;
    let t_range = sample_time_range(&[recorded.points, replayed.points]);
    let rec = reduce_joints(recorded.points.iter().copied(), t_range);
    let rep = reduce_joints(replayed.points.iter().copied(), t_range);
    let diff = show_difference.then(|| reduce_joints(differences(&recorded, &replayed), t_range));
    let labels = (recorded.label, replayed.label);
    draw_comparison(
        title,
        y_desc,
        labels,
        [rec, rep],
        diff,
        t_range,
        dir.join(file),
    )
}

/// [`plot_comparison`] of two series sampled at the same times, read twice from `pairs` (once
/// for the time axis, once for the figure) instead of held in memory: per sample the time
/// (increasing), the recorded and the replayed values. The figure is the one
/// [`plot_comparison`] draws of the same samples.
pub fn plot_comparison_paired<I>(
    title: &str,
    y_desc: &str,
    labels: (&str, &str),
    pairs: impl Fn() -> std::io::Result<I>,
    show_difference: bool,
    dir: &Path,
    file: &str,
) -> Result<PathBuf, PlotError>
where
    I: Iterator<Item = std::io::Result<(f64, [f64; N_JOINTS], [f64; N_JOINTS])>>,
{
    check_dir(dir)?;
    let path = dir.join(file);
    let io = |e: std::io::Error| PlotError::Io {
        path: path.clone(),
        source: e,
    };
    let mut bounds: Option<(f64, f64)> = None;
    for p in pairs().map_err(io)? {
        let t = p.map_err(io)?.0;
        if t.is_finite() {
            let t = clamp_value(t);
            bounds = Some(bounds.map_or((t, t), |(lo, hi)| (lo.min(t), hi.max(t))));
        }
    }
    let t_range = time_range_of(bounds);
    let mut rec = reduce_joints(std::iter::empty(), t_range);
    let mut rep = rec.clone();
    let mut diff = show_difference.then(|| rec.clone());
    for p in pairs().map_err(io)? {
        let (t, a, b) = p.map_err(io)?;
        push_joints(&mut rec, t, a);
        push_joints(&mut rep, t, b);
        if let Some(d) = diff.as_mut().filter(|_| t.is_finite()) {
            push_joints(d, t, std::array::from_fn(|j| b[j] - a[j]));
        }
    }
    draw_comparison(title, y_desc, labels, [rec, rep], diff, t_range, path)
}

/// A sample of one series of [`plot_comparison_streams`]: the time (s) and six values.
type Sample = (f64, [f64; N_JOINTS]);

/// [`plot_comparison`] of two series each read twice from `recorded` and `replayed` (once for
/// the time axis, once for the figure) instead of held in memory: per sample the time
/// (increasing) and the values per joint. The series need not share their times (the
/// difference is taken between samples of equal time, as [`plot_comparison`] does). The
/// figure is the one [`plot_comparison`] draws of the same samples.
#[allow(clippy::too_many_arguments)] // plot_comparison_paired's, with two series
pub fn plot_comparison_streams<I, J>(
    title: &str,
    y_desc: &str,
    labels: (&str, &str),
    recorded: impl Fn() -> std::io::Result<I>,
    replayed: impl Fn() -> std::io::Result<J>,
    show_difference: bool,
    dir: &Path,
    file: &str,
) -> Result<PathBuf, PlotError>
where
    I: Iterator<Item = std::io::Result<Sample>>,
    J: Iterator<Item = std::io::Result<Sample>>,
{
    check_dir(dir)?;
    let path = dir.join(file);
    let io = |e: std::io::Error| PlotError::Io {
        path: path.clone(),
        source: e,
    };
    let mut bounds: Option<(f64, f64)> = None;
    let times = recorded()
        .map_err(io)?
        .map(|p| p.map(|p| p.0))
        .chain(replayed().map_err(io)?.map(|p| p.map(|p| p.0)));
    for t in times {
        let t = t.map_err(io)?;
        if t.is_finite() {
            let t = clamp_value(t);
            bounds = Some(bounds.map_or((t, t), |(lo, hi)| (lo.min(t), hi.max(t))));
        }
    }
    let t_range = time_range_of(bounds);
    let mut rec = reduce_joints(std::iter::empty(), t_range);
    let mut rep = rec.clone();
    let mut diff = show_difference.then(|| rec.clone());
    let (mut a, mut b) = (recorded().map_err(io)?, replayed().map_err(io)?);
    let (mut pa, mut pb) = (
        a.next().transpose().map_err(io)?,
        b.next().transpose().map_err(io)?,
    );
    // Both series in time order, the differences at the times found in both (as
    // `differences` pairs them).
    loop {
        let (take_a, take_b) = match (&pa, &pb) {
            (None, None) => break,
            (Some(_), None) => (true, false),
            (None, Some(_)) => (false, true),
            (Some((ta, _)), Some((tb, _))) => {
                if !ta.is_finite() || ta < tb {
                    (true, false)
                } else if !tb.is_finite() || tb < ta {
                    (false, true)
                } else {
                    (true, true)
                }
            }
        };
        if let (true, true, Some((t, x)), Some((_, y))) = (take_a, take_b, &pa, &pb) {
            if let Some(d) = diff.as_mut() {
                push_joints(d, *t, std::array::from_fn(|j| y[j] - x[j]));
            }
        }
        if take_a {
            if let Some((t, x)) = pa {
                push_joints(&mut rec, t, x);
            }
            pa = a.next().transpose().map_err(io)?;
        }
        if take_b {
            if let Some((t, y)) = pb {
                push_joints(&mut rep, t, y);
            }
            pb = b.next().transpose().map_err(io)?;
        }
    }
    draw_comparison(title, y_desc, labels, [rec, rep], diff, t_range, path)
}

/// The figure of [`plot_comparison`] from its reduced series.
fn draw_comparison(
    title: &str,
    y_desc: &str,
    (recorded_label, replayed_label): (&str, &str),
    [rec, rep]: [Vec<Reduced>; 2],
    diff: Option<Vec<Reduced>>,
    t_range: (f64, f64),
    path: PathBuf,
) -> Result<PathBuf, PlotError> {
    let show_difference = diff.is_some();
    let mut legend = vec![
        LegendEntry {
            label: recorded_label.to_string(),
            style: LineStyle::recorded(),
        },
        LegendEntry {
            label: replayed_label.to_string(),
            style: LineStyle::replayed(),
        },
    ];
    if show_difference {
        legend.push(LegendEntry {
            label: format!("Δ = {replayed_label} − {recorded_label}"),
            style: LineStyle::difference(),
        });
    }
    if rec.iter().chain(&rep).any(|r| r.non_finite > 0) {
        legend.push(LegendEntry {
            label: "non-finite (skipped)".into(),
            style: LineStyle::non_finite(),
        });
    }
    let joints = (0..N_JOINTS)
        .map(|j| JointPanel {
            panel: Panel {
                title: Some(joint_caption(j, &rec[j], &rep[j])),
                x_desc: "t (s)".into(),
                y_desc: y_desc.into(),
                lines: vec![
                    Line {
                        points: rep[j].points(),
                        style: LineStyle::replayed_fill(),
                    },
                    Line {
                        points: rec[j].points(),
                        style: LineStyle::recorded(),
                    },
                    Line {
                        points: rep[j].edge_points(false),
                        style: LineStyle::replayed(),
                    },
                    Line {
                        points: rep[j].edge_points(true),
                        style: LineStyle::replayed(),
                    },
                ],
            },
            non_finite: non_finite_spans(&[&rec[j], &rep[j]]),
        })
        .collect::<Vec<_>>();
    let unit = unit_of(y_desc);
    let strips = diff.map(|diff| {
        diff.iter()
            .map(|d| DiffStrip {
                caption: diff_caption(d, unit),
                y_desc: match unit {
                    Some(u) => format!("Δ ({u})"),
                    None => "Δ".into(),
                },
                y_range: padded_range(d.bounds.map(|(lo, hi)| (lo.min(0.0), hi.max(0.0)))),
                line: Line {
                    points: d.points(),
                    style: LineStyle::difference(),
                },
                non_finite: non_finite_spans(&[d]),
            })
            .collect::<Vec<_>>()
    });
    comparison_grid(&path, title, &legend, &joints, strips.as_deref(), t_range).map(|()| path)
}

const NON_FINITE_C: RGBColor = RGBColor(255, 150, 0);

impl LineStyle {
    /// The recorded series of a comparison: wide, underneath.
    fn recorded() -> Self {
        LineStyle {
            color: BLUE_C.to_rgba(),
            width: LINE_W + 1,
            dashed: false,
        }
    }

    /// The min/max envelope of the replayed series of a comparison: dashed, narrower, on top
    /// (the recorded one shows between the dashes and on both sides of them).
    fn replayed() -> Self {
        LineStyle {
            color: RED_C.to_rgba(),
            width: LINE_W,
            dashed: true,
        }
    }

    /// The replayed series itself, under the recorded one: shows where it leaves it.
    fn replayed_fill() -> Self {
        LineStyle {
            color: over_white(RED_C, 0.45),
            width: LINE_W,
            dashed: false,
        }
    }

    /// The difference of a comparison.
    fn difference() -> Self {
        LineStyle {
            color: BLACK.to_rgba(),
            width: LINE_W,
            dashed: false,
        }
    }

    /// The shading of the times of non-finite values (a box in the legend).
    fn non_finite() -> Self {
        LineStyle {
            color: over_white(NON_FINITE_C, 0.3),
            width: BOX_W,
            dashed: false,
        }
    }
}

/// Caption of a joint panel of a comparison: the joint and the non-finite values skipped.
fn joint_caption(j: usize, rec: &Reduced, rep: &Reduced) -> String {
    let mut caption = format!("joint {}", j + 1);
    let skipped = [("recorded", rec), ("replayed", rep)]
        .into_iter()
        .filter(|(_, r)| r.non_finite > 0)
        .map(|(name, r)| format!("{} {name}", r.non_finite))
        .collect::<Vec<_>>();
    if !skipped.is_empty() {
        caption.push_str(" · non-finite skipped: ");
        caption.push_str(&skipped.join(", "));
    }
    caption
}

/// The unit in the last parentheses of an axis description ("u (V)" gives "V").
fn unit_of(desc: &str) -> Option<&str> {
    let open = desc.rfind('(')?;
    let close = open + desc[open..].find(')')?;
    Some(desc[open + 1..close].trim()).filter(|u| !u.is_empty())
}

/// Caption of a difference strip: when Δ first differs from zero and its largest magnitude,
/// or "identical".
fn diff_caption(d: &Reduced, unit: Option<&str>) -> String {
    let unit = unit.map(|u| format!(" {u}")).unwrap_or_default();
    let skipped = if d.non_finite > 0 {
        format!(", {} non-finite skipped", d.non_finite)
    } else {
        String::new()
    };
    let compared = match d.finite {
        1 => "the only sample compared".to_string(),
        n => format!("all {n} samples compared"),
    };
    match (d.peak, d.first_nonzero) {
        (None, _) => format!("Δ: no sample in common{skipped}"),
        (Some(_), None) => format!("identical: Δ = 0 at {compared}{skipped}"),
        (Some((t, v)), Some(t0)) => format!(
            "Δ ≠ 0 from t = {} s · max |Δ| = {}{unit} at t = {} s",
            short_number(t0),
            short_number(v.abs()),
            short_number(t)
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::testing::temp_dir;

    /// One series of a comparison: per sample, the time and six values.
    type Rows = Vec<(f64, [f64; 6])>;

    /// Samples of a replay comparison, 1 kHz over `secs` s: `(t, recorded, replayed)` from `f`.
    fn replay_rows(secs: f64, f: impl Fn(f64) -> ([f64; 6], [f64; 6])) -> (Rows, Rows) {
        let n = (secs * 1e3).round() as usize + 1;
        (0..n)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let (a, b) = f(t);
                ((t, a), (t, b))
            })
            .unzip()
    }

    /// Voltages like a controller's: smooth, with some chatter on joints 4-6.
    fn command(t: f64) -> [f64; 6] {
        let chatter = |k: f64| if ((t * 1e3) as u64) % 2 == 0 { k } else { -k };
        [
            2.0 * (1.5 * t).sin(),
            -1.0 + 0.5 * t,
            0.8 * (3.0 * t).cos(),
            0.3 + chatter(0.4),
            -0.2 + chatter(0.05) + 0.1 * t,
            0.5 * (t * 2.0).sin() + chatter(0.02),
        ]
    }

    fn compare(dir: &Path, file: &str, rows: &(Rows, Rows), show_difference: bool) -> PathBuf {
        let path = plot_comparison(
            "test · replay of the recorded states · motor voltages",
            "u (V)",
            JointSeries {
                label: "recorded command",
                points: &rows.0,
            },
            JointSeries {
                label: "replayed command",
                points: &rows.1,
            },
            show_difference,
            dir,
            file,
        )
        .unwrap();
        assert_eq!(path, dir.join(file));
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.len() > 20_000, "{} is too small", path.display());
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
        path
    }

    #[test]
    fn comparison_plots_are_written_as_png() {
        let dir = temp_dir("replay");
        // (a) Identical.
        let same = replay_rows(2.0, |t| (command(t), command(t)));
        compare(&dir, "replay_identical.png", &same, true);
        compare(&dir, "replay_identical_no_diff.png", &same, false);
        // (b) Different after t = 1 s: by 1e-12 V (joint 1), not at all (joint 2), by an offset
        // (joint 3), by a sign flip of the chatter (joint 4), by a drift (joints 5, 6).
        let differ = replay_rows(2.0, |t| {
            let rec = command(t);
            let mut rep = rec;
            if t > 1.0 {
                rep[0] += 1e-12;
                rep[2] += 0.3;
                rep[3] = 0.6 - rep[3];
                rep[4] += 0.02 * (t - 1.0);
                rep[5] *= 1.0 + 1e-6;
            }
            (rec, rep)
        });
        compare(&dir, "replay_differ.png", &differ, true);
        // (c) Corrupted commands: NaN and infinities in the replay (and one in the recording).
        let corrupted = replay_rows(2.0, |t| {
            let rec = command(t);
            let mut rep = rec;
            let k = (t * 1e3).round() as u64;
            if k % 97 == 0 {
                rep[1] = f64::NAN;
            }
            if (500..=520).contains(&k) {
                rep = [f64::NAN; 6];
            }
            if k == 1500 {
                rep[2] = f64::INFINITY;
                rep[3] = f64::NEG_INFINITY;
            }
            let mut rec = rec;
            if k == 1200 {
                rec[5] = f64::NAN;
            }
            (rec, rep)
        });
        compare(&dir, "replay_nan.png", &corrupted, true);
        // Degenerate: nothing at all, a single sample, everything NaN.
        let empty = (Vec::new(), Vec::new());
        plot_comparison(
            "empty",
            "u (V)",
            JointSeries {
                label: "a",
                points: &empty.0,
            },
            JointSeries {
                label: "b",
                points: &empty.1,
            },
            true,
            &dir,
            "empty.png",
        )
        .unwrap();
        let one = replay_rows(0.0, |t| (command(t), command(t)));
        compare(&dir, "one.png", &one, true);
        let all_nan = replay_rows(0.1, |_| ([f64::NAN; 6], [f64::INFINITY; 6]));
        compare(&dir, "all_nan.png", &all_nan, true);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn streams_draw_the_figure_of_plot_comparison() {
        let dir = temp_dir("streams");
        // One series read as a file would give it.
        let read = |rows: &Rows| -> std::io::Result<std::vec::IntoIter<std::io::Result<Sample>>> {
            Ok(rows.iter().map(|&r| Ok(r)).collect::<Vec<_>>().into_iter())
        };
        // The same times; a replayed series that stops early; one shifted by half a sample (no
        // time in common), with NaNs; one empty.
        let (rec, rep) = replay_rows(2.0, |t| {
            let mut b = command(t);
            b[2] += 0.1 * t;
            if ((t * 1e3).round() as u64) % 101 == 0 {
                b[1] = f64::NAN;
            }
            (command(t), b)
        });
        let shifted: Rows = rep.iter().map(|&(t, v)| (t + 5e-4, v)).collect();
        let cases: [(&str, &Rows, &Rows); 4] = [
            ("same", &rec, &rep),
            ("prefix", &rec, &rep[..1200].to_vec()),
            ("shifted", &rec, &shifted),
            ("empty", &rec, &Vec::new()),
        ];
        for (name, a, b) in cases {
            for diff in [true, false] {
                let (one, two) = (
                    format!("{name}-{diff}-a.png"),
                    format!("{name}-{diff}-b.png"),
                );
                let labels = ("recorded", "re-run");
                let p = plot_comparison(
                    "t",
                    "e (mrad)",
                    JointSeries {
                        label: labels.0,
                        points: a,
                    },
                    JointSeries {
                        label: labels.1,
                        points: b,
                    },
                    diff,
                    &dir,
                    &one,
                )
                .unwrap();
                let q = plot_comparison_streams(
                    "t",
                    "e (mrad)",
                    labels,
                    || read(a),
                    || read(b),
                    diff,
                    &dir,
                    &two,
                )
                .unwrap();
                assert!(
                    std::fs::read(&p).unwrap() == std::fs::read(&q).unwrap(),
                    "{name}, difference {diff}: the streamed figure differs"
                );
            }
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_difference_of_1e_12_is_not_zero() {
        let rows = replay_rows(2.0, |t| {
            let v = command(t);
            let mut w = v;
            if t > 1.0 {
                w[0] += 1e-12;
            }
            (v, w)
        });
        let (rec, rep) = (
            JointSeries {
                label: "recorded",
                points: &rows.0,
            },
            JointSeries {
                label: "replayed",
                points: &rows.1,
            },
        );
        let d = reduce_joints(
            differences(&rec, &rep),
            sample_time_range(&[&rows.0, &rows.1]),
        );
        let (lo, hi) = d[0].bounds.unwrap();
        assert!(lo >= 0.0 && (hi - 1e-12).abs() < 1e-15);
        let range = padded_range(Some((lo.min(0.0), hi.max(0.0))));
        assert!(
            range.0 < 0.0 && range.1 > hi && range.1 < 2e-12,
            "{range:?}"
        );
        let caption = diff_caption(&d[0], Some("V"));
        assert_eq!(
            caption,
            "Δ ≠ 0 from t = 1.001 s · max |Δ| = 1e-12 V at t = 1.001 s"
        );
        assert_eq!(
            diff_caption(&d[1], Some("V")),
            "identical: Δ = 0 at all 2001 samples compared"
        );
        assert_eq!(short_number(0.30000000001), "0.3");
        assert_eq!(short_number(-4.7381e-7), "-4.738e-7");
        assert_eq!(short_number(1234.6), "1235");
        assert_eq!(unit_of("u (V)"), Some("V"));
        assert_eq!(unit_of("q"), None);
    }
}
