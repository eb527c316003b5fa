//! Honest on every mode (issue #27, point 2): `review run.mcap` of a lock-step, a realtime and
//! an in-process run gives the figures of the run's own `summary.json`, value for value, and
//! says so when the run had no clock (no latency figures), as the summary does.

use serde_json::Value;
use std::path::Path;

mod common;
use common::{serial, summary, supervisor, tmp};

/// Review `dir/run.mcap` into `dir/review`: its stdout and `review.json`.
fn review(dir: &Path) -> (String, Value) {
    let out = dir.join("review");
    let (code, stdout, err) = supervisor(&[
        "review",
        dir.join("run.mcap").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{err}");
    let j =
        serde_json::from_str(&std::fs::read_to_string(out.join("review.json")).unwrap()).unwrap();
    (stdout, j)
}

/// The metrics (the keys of `RunSummary`, flattened into both files) agree value for value.
fn assert_same_metrics(s: &Value, r: &Value, what: &str) {
    for key in [
        "scenario",
        "controller",
        "mode",
        "ticks",
        "dt_s",
        "duration_s",
        "seed",
        "tracking",
        "control",
    ] {
        assert_eq!(
            s[key], r[key],
            "{what}: {key}: summary {} review {}",
            s[key], r[key]
        );
    }
}

/// Run `joint-nominal` for 2 s in `mode` (`None`: the default, realtime processes) and review
/// it: the summary, the review's stdout and its `review.json`.
fn run_and_review(name: &str, mode: Option<&str>) -> (Value, String, Value) {
    let dir = tmp("review-modes", name);
    let mut args = vec!["run", "joint-nominal", "--duration", "2", "--no-plots"];
    if let Some(m) = mode {
        args.extend(["--mode", m]);
    }
    let d = dir.to_str().unwrap().to_string();
    args.extend(["--out", &d]);
    let (code, out, err) = supervisor(&args);
    assert_eq!(code, 0, "{out}\n{err}");
    let s = summary(&dir);
    assert_eq!(
        s["recording"]["complete"], true,
        "{name}: {}",
        s["recording"]
    );
    let (stdout, r) = review(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    (s, stdout, r)
}

#[test]
fn review_gives_the_summary_in_every_mode_and_says_when_there_is_no_clock() {
    let _g = serial();

    let (s, stdout, r) = run_and_review("lockstep", Some("lockstep"));
    assert_same_metrics(&s, &r, "lock-step");
    common::assert_same_timing_figures(&s, &r, "lock-step");
    assert_eq!(
        s["timing"]["loop_latency_us"]["count"], 0,
        "{}",
        s["timing"]
    );
    assert!(
        stdout.contains("loop latency: no clock (lock-step)"),
        "lock-step:\n{stdout}"
    );
    assert!(!stdout.contains("loop latency p50"), "lock-step:\n{stdout}");

    let (s, stdout, r) = run_and_review("realtime", None);
    assert_same_metrics(&s, &r, "realtime");
    common::assert_same_timing_figures(&s, &r, "realtime");
    assert!(stdout.contains("loop latency p50"), "realtime:\n{stdout}");
    assert!(!stdout.contains("no clock"), "realtime:\n{stdout}");

    let (s, stdout, r) = run_and_review("inprocess", Some("inprocess"));
    assert_same_metrics(&s, &r, "in-process");
    assert!(
        s["timing"].is_null() && r["timing"].is_null(),
        "{} {}",
        s["timing"],
        r["timing"]
    );
    assert!(
        stdout.contains("loop latency: no clock (in-process)"),
        "in-process:\n{stdout}"
    );
}
