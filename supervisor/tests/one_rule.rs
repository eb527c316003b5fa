//! One rule, one implementation (issue #25): `review run.mcap` gives, for a realtime run, the
//! same loop and state latencies, deadline misses and hops as the run's own `summary.json`,
//! value for value — on a run with misses and on a run with skipped releases.

use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{serial, summary, supervisor, tmp, EXE};

/// Review `dir/run.mcap`: its stdout and `review.json`.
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

/// The figures both must agree on, value for value.
fn assert_same_timing(s: &Value, r: &Value, what: &str) {
    assert_eq!(
        s["recording"]["complete"], true,
        "{what}: {}",
        s["recording"]
    );
    common::assert_same_timing_figures(s, r, what);
    let st = &s["timing"];
    // Every released tick is one sample of each latency, in both.
    assert_eq!(
        st["loop_latency_us"]["count"], st["ticks_released"],
        "{what}"
    );
    assert_eq!(
        st["state_latency_us"]["count"], st["ticks_released"],
        "{what}"
    );
}

/// What `review` prints of the timing carries the summary's own numbers.
fn assert_printed(stdout: &str, s: &Value, what: &str) {
    let t = &s["timing"];
    let f = |v: &Value| format!("{:.1}", v.as_f64().unwrap());
    let line = format!(
        "loop latency p50 {} us, p99 {} us; state latency p50 {} us, p99 {} us; {} deadline misses, {} skipped ticks",
        f(&t["loop_latency_us"]["p50"]),
        f(&t["loop_latency_us"]["p99"]),
        f(&t["state_latency_us"]["p50"]),
        f(&t["state_latency_us"]["p99"]),
        t["deadline_misses"],
        t["skipped_ticks"]
    );
    assert!(stdout.contains(&line), "{what}: {line:?} not in\n{stdout}");
    let hops = format!(
        "release -> plant {}, plant step {}",
        f(&t["hops_us"]["release_to_plant"]["p50"]),
        f(&t["hops_us"]["plant_step"]["p50"])
    );
    assert!(stdout.contains(&hops), "{what}: {hops:?} not in\n{stdout}");
}

#[test]
fn review_of_a_run_with_misses_gives_its_summary_value_for_value() {
    let _g = serial();
    let dir = tmp("one-rule", "misses");
    let (code, out, err) = supervisor(&[
        "run",
        "joint-nominal",
        "--duration",
        "3",
        "--inject",
        "controller-stall:at=1,ms=8",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}\n{err}");
    let s = summary(&dir);
    let misses = s["timing"]["deadline_misses"].as_u64().unwrap();
    assert!(
        misses >= 5,
        "an 8 ms controller stall misses: {}",
        s["timing"]
    );
    assert!(
        s["timing"]["voltages_lost"].as_u64().unwrap() > 0
            || s["timing"]["loop_latency_us"]["max"].as_f64().unwrap() > 1000.0,
        "the stall's voltages are late or lost, in the loop latency: {}",
        s["timing"]
    );
    let (stdout, r) = review(&dir);
    assert_same_timing(&s, &r, "controller-stall");
    assert_printed(&stdout, &s, "controller-stall");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn review_of_a_run_with_skipped_releases_gives_its_summary_value_for_value() {
    let _g = serial();
    let dir = tmp("one-rule", "skips");
    let mut run = Command::new(EXE)
        .args([
            "run",
            "joint-nominal",
            "--duration",
            "4",
            "--no-plots",
            "--out",
        ])
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Once the loop runs (the start-up handshake is done well within a second), the
    // supervisor itself stalls for 12 ms: a real stall of the process that owns the clock,
    // which finds its next releases more than a period late and skips them.
    let start = Instant::now();
    while !dir.join("run.mcap").exists() {
        assert!(start.elapsed() < Duration::from_secs(20), "no run started");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(1500));
    let pid = run.id().to_string();
    assert!(Command::new("kill")
        .args(["-STOP", &pid])
        .status()
        .unwrap()
        .success());
    std::thread::sleep(Duration::from_millis(12));
    assert!(Command::new("kill")
        .args(["-CONT", &pid])
        .status()
        .unwrap()
        .success());
    let status = run.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(run.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(0), "{err}");
    let s = summary(&dir);
    assert!(
        s["timing"]["skipped_ticks"].as_u64().unwrap() >= 5,
        "a 12 ms stall of the supervisor skips releases: {}",
        s["timing"]
    );
    let (stdout, r) = review(&dir);
    assert_same_timing(&s, &r, "supervisor stall");
    assert_printed(&stdout, &s, "supervisor stall");
    let _ = std::fs::remove_dir_all(&dir);
}
