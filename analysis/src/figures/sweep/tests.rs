//! Tests of the sweep figures, on synthetic sweeps.

use std::path::Path;

use super::markers::{marker_key, marker_of_key, LAYER_TOP};
use super::scales::{grid_labels, grid_of, strip_x, SweepAxis, YAt, YScale};
use super::*;
use crate::draw::render::PlotError;
use crate::figures::testing::temp_dir;

/// A deterministic uniform generator in [0, 1) (SplitMix64).
struct Uniform(u64);

impl Uniform {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// One synthetic run: the varied keys and the outcome.
struct Run {
    controller: &'static str,
    delta_m: f64,
    disturbance: f64,
    eta: f64,
    status: &'static str,
    rms: f64,
}

/// `n` runs per controller (ANSMC, SMC): `plant.delta_m` uniform in [-0.3, 0.5],
/// `plant.disturbance_scale` uniform in [0, 3], `controller.ansmc.eta` from [10, 20, 30];
/// the worst RMS error grows with both, the SMC's is larger; some runs saturate, diverge (a
/// huge or NaN error) or have an unstable gain (NaN).
fn synthetic_sweep(n: usize) -> Vec<Run> {
    let mut u = Uniform(7);
    let mut runs = Vec::with_capacity(2 * n);
    for k in 0..n {
        let delta_m = -0.3 + 0.8 * u.next();
        let disturbance = 3.0 * u.next();
        let eta = [10.0, 20.0, 30.0][k % 3];
        for controller in ["ansmc", "smc"] {
            let smc = controller == "smc";
            let noise = (0.6 * (u.next() - 0.5)).exp();
            let mut rms = 4e-5
                * (1.0 + 4.0 * delta_m.abs())
                * (1.0 + disturbance)
                * (20.0 / eta)
                * noise
                * if smc { 4.0 } else { 1.0 };
            let mut status = "ok";
            if smc && delta_m > 0.35 && disturbance > 2.0 {
                status = "diverged";
                rms = if k % 2 == 0 {
                    f64::NAN
                } else {
                    10.0 + 1e3 * u.next()
                };
            } else if disturbance > 2.8 {
                status = "saturated";
                rms *= 3.0;
            } else if !smc && eta == 30.0 && delta_m < -0.25 {
                status = "unstable-gain";
                rms = f64::NAN;
            }
            runs.push(Run {
                controller,
                delta_m,
                disturbance,
                eta,
                status,
                rms,
            });
        }
    }
    runs
}

fn assert_png(path: &Path, min_bytes: usize) {
    let bytes = std::fs::read(path).unwrap();
    assert!(bytes.len() > min_bytes, "{} is too small", path.display());
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
}

fn axis_points(runs: &[Run], x: impl Fn(&Run) -> f64) -> Vec<SweepPoint<'static>> {
    runs.iter()
        .map(|r| SweepPoint {
            controller: r.controller,
            x: x(r),
            y: r.rms,
            status: r.status,
        })
        .collect()
}

#[test]
fn sweep_figures_are_written_as_png() {
    let dir = temp_dir("sweep");
    let runs = synthetic_sweep(500);
    let th = Some((3e-4, "requirement 3e-4 rad"));
    let rms = "worst-joint RMS error (rad)";
    let delta_m = axis_points(&runs, |r| r.delta_m);
    let eta = axis_points(&runs, |r| r.eta);
    let files = [
        plot_sweep_axis(
            "test sweep · worst-joint RMS error over plant.delta_m",
            "plant.delta_m (relative mass error, -)",
            rms,
            &delta_m,
            true,
            th,
            &dir,
            "rms_delta_m.png",
        ),
        plot_sweep_axis(
            "test sweep · worst-joint RMS error over controller.ansmc.eta",
            "controller.ansmc.eta (-)",
            rms,
            &eta,
            true,
            th,
            &dir,
            "rms_eta.png",
        ),
        plot_sweep_axis(
            "test sweep · linear y",
            "plant.delta_m (-)",
            rms,
            &delta_m,
            false,
            None,
            &dir,
            "rms_delta_m_linear.png",
        ),
    ];
    for (f, name) in files
        .iter()
        .zip(["rms_delta_m.png", "rms_eta.png", "rms_delta_m_linear.png"])
    {
        let f = f.as_ref().unwrap();
        assert_eq!(*f, dir.join(name));
        assert_png(f, 30_000);
    }
    let map = |x: fn(&Run) -> f64, y: fn(&Run) -> f64| {
        runs.iter()
            .map(|r| SweepPoint {
                controller: r.controller,
                x: x(r),
                y: y(r),
                status: r.status,
            })
            .collect::<Vec<_>>()
    };
    let f = plot_success_map(
        "test sweep · success map",
        "plant.delta_m (-)",
        "plant.disturbance_scale (-)",
        &map(|r| r.delta_m, |r| r.disturbance),
        &dir,
        "success_delta_m_disturbance.png",
    )
    .unwrap();
    assert_png(&f, 30_000);
    let f = plot_success_map(
        "test sweep · success map over a grid axis",
        "controller.ansmc.eta (-)",
        "plant.delta_m (-)",
        &map(|r| r.eta, |r| r.delta_m),
        &dir,
        "success_eta_delta_m.png",
    )
    .unwrap();
    assert_png(&f, 30_000);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn degenerate_sweeps_give_valid_figures() {
    let dir = temp_dir("sweep-degenerate");
    let p = |controller, x, y, status| SweepPoint {
        controller,
        x,
        y,
        status,
    };
    let cases: [Vec<SweepPoint<'static>>; 5] = [
        Vec::new(),
        vec![p("ansmc", 0.1, 1e-4, "ok")],
        vec![p("smc", f64::NAN, f64::NAN, "diverged"); 10],
        vec![
            p("ansmc", 0.0, 0.0, "ok"),
            p("ansmc", 1.0, -1.0, "ok"),
            p("SMC", 2.0, f64::INFINITY, "diverged"),
            p("pid", 3.0, f64::NEG_INFINITY, "weird"),
            p("pid", f64::INFINITY, 1.0, "ok"),
        ],
        // The same value everywhere.
        vec![p("ansmc", 5.0, 2e-4, "ok"); 20],
    ];
    for (k, points) in cases.iter().enumerate() {
        for log_y in [true, false] {
            let f = plot_sweep_axis(
                "degenerate",
                "x (-)",
                "y (rad)",
                points,
                log_y,
                Some((3e-4, "threshold")),
                &dir,
                &format!("axis-{k}-{log_y}.png"),
            )
            .unwrap();
            assert_png(&f, 1000);
        }
        let f = plot_success_map(
            "degenerate",
            "x (-)",
            "y (-)",
            points,
            &dir,
            &format!("map-{k}.png"),
        )
        .unwrap();
        assert_png(&f, 1000);
    }
    let missing = dir.join("does-not-exist");
    assert!(matches!(
        plot_success_map("t", "x", "y", &cases[1], &missing, "m.png"),
        Err(PlotError::Io { .. })
    ));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_million_runs_are_drawn_in_bounded_time() {
    let dir = temp_dir("sweep-million");
    let runs = synthetic_sweep(500_000);
    assert_eq!(runs.len(), 1_000_000);
    let points = axis_points(&runs, |r| r.delta_m);
    let f = plot_sweep_axis(
        "a million runs",
        "plant.delta_m (-)",
        "worst-joint RMS error (rad)",
        &points,
        true,
        Some((3e-4, "requirement 3e-4 rad")),
        &dir,
        "million_axis.png",
    )
    .unwrap();
    assert_png(&f, 30_000);
    let points = axis_points(&runs, |r| r.eta);
    let f = plot_sweep_axis(
        "a million runs over a grid axis",
        "controller.ansmc.eta (-)",
        "worst-joint RMS error (rad)",
        &points,
        true,
        None,
        &dir,
        "million_eta.png",
    )
    .unwrap();
    assert_png(&f, 30_000);
    let points = runs
        .iter()
        .map(|r| SweepPoint {
            controller: r.controller,
            x: r.delta_m,
            y: r.disturbance,
            status: r.status,
        })
        .collect::<Vec<_>>();
    let f = plot_success_map(
        "a million runs · success map",
        "plant.delta_m (-)",
        "plant.disturbance_scale (-)",
        &points,
        &dir,
        "million_map.png",
    )
    .unwrap();
    assert_png(&f, 30_000);
    // Two grid axes: few large cells, their share written in them.
    let points = runs
        .iter()
        .map(|r| SweepPoint {
            controller: r.controller,
            x: r.eta,
            y: (r.delta_m * 5.0).round() / 5.0,
            status: r.status,
        })
        .collect::<Vec<_>>();
    let f = plot_success_map(
        "a million runs · success map over two grid axes",
        "controller.ansmc.eta (-)",
        "plant.delta_m, rounded to 0.2 (-)",
        &points,
        &dir,
        "million_map_grid.png",
    )
    .unwrap();
    assert_png(&f, 30_000);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sweep_axes_are_tidy() {
    // Log axis over 1e-6 .. 1e-2: labelled at the decades.
    let a = SweepAxis::log(Some((-6.0, -2.0)));
    let labels = a.ticks.iter().map(|t| t.1.as_str()).collect::<Vec<_>>();
    assert_eq!(labels, ["1e-6", "1e-5", "1e-4", "1e-3", "1e-2"]);
    assert!(a.light.len() >= 4 * 8);
    // Over 1e-4 .. 1e-2: at 1, 2, 5 x 10^k.
    let a = SweepAxis::log(Some((-4.0, -2.0)));
    let labels = a.ticks.iter().map(|t| t.1.as_str()).collect::<Vec<_>>();
    assert_eq!(
        labels,
        ["1e-4", "2e-4", "5e-4", "1e-3", "2e-3", "5e-3", "1e-2"]
    );
    // Within a decade: 1, 2, 5 x 10^k.
    let a = SweepAxis::log(Some((2e-4f64.log10(), 9e-4f64.log10())));
    let labels = a.ticks.iter().map(|t| t.1.as_str()).collect::<Vec<_>>();
    assert_eq!(
        labels,
        ["2e-4", "3e-4", "4e-4", "5e-4", "6e-4", "7e-4", "8e-4", "9e-4"]
    );
    // Plain numbers when they are all short.
    let a = SweepAxis::log(Some((1e-3f64.log10(), 0.5f64.log10())));
    let labels = a.ticks.iter().map(|t| t.1.as_str()).collect::<Vec<_>>();
    assert_eq!(
        labels,
        ["0.001", "0.002", "0.005", "0.01", "0.02", "0.05", "0.1", "0.2", "0.5"]
    );
    // A grid: labelled at its values.
    let g = grid_of([10.0, 20.0, 30.0, 10.0, 20.0, 30.0].into_iter()).unwrap();
    assert_eq!(g.values, [10.0, 20.0, 30.0]);
    assert_eq!(g.gap, 10.0);
    assert_eq!(g.index(20.0), Some(1));
    let a = SweepAxis::grid(g);
    assert_eq!(
        a.ticks.iter().map(|t| t.1.as_str()).collect::<Vec<_>>(),
        ["10", "20", "30"]
    );
    let labels = grid_labels(&[-0.2, 0.0, 0.25]);
    assert_eq!(
        labels.iter().map(|t| t.1.as_str()).collect::<Vec<_>>(),
        ["-0.20", "0.00", "0.25"]
    );
    // Random values are no grid, nor are a few values taken once each.
    assert!(grid_of((0..100).map(|k| k as f64 * 0.37)).is_none());
    assert!(grid_of([1.0, 2.0, 3.0].into_iter()).is_none());
    // The jitter stays in its strip and is deterministic.
    let g = grid_of([10.0, 20.0, 30.0, 10.0, 20.0, 30.0].into_iter()).unwrap();
    for i in 0..1000 {
        let x = strip_x(&g, 1, 0, 2, Some(i));
        assert!(x > 15.0 && x < 20.0, "{x}");
        assert_eq!(x, strip_x(&g, 1, 0, 2, Some(i)));
    }
    // Pinned runs.
    let s = YScale { log: true };
    assert_eq!(s.place(f64::NAN, (-5.0, -2.0)), YAt::Top);
    assert_eq!(s.place(0.0, (-5.0, -2.0)), YAt::Bottom);
    assert_eq!(s.place(1e3, (-5.0, -2.0)), YAt::Top);
    assert_eq!(s.place(1e-4, (-5.0, -2.0)), YAt::In(-4.0));
    assert_eq!(count(1_000_000), "1\u{2009}000\u{2009}000");
    assert_eq!(percent(999, 1000), "99.9 %");
    assert_eq!(percent(9999, 10000), "99.9 %");
    // Marker keys round-trip.
    for at in [(0, 0), (-12, 900), (1599, -3)] {
        assert_eq!(
            marker_of_key(marker_key(LAYER_TOP, 3, at)),
            (LAYER_TOP, 3, at)
        );
    }
}
