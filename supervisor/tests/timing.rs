//! Honest timing (issue 11) on real processes: every released tick is a loop-latency sample, a
//! stall shows in the tail, the wake-up is the timer's own overshoot, and `compare` runs each
//! controller in a clean scheduling context. No test asserts a maximum run time or latency.

mod common;

use common::{serial, summary, supervisor, tmp};
use serde_json::Value;

/// A joint-uncertain scenario that tolerates long miss runs (host stalls on a shared VM must not
/// end a test about accounting in a safe stop).
fn tolerant_scenario(dir: &std::path::Path) -> std::path::PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/joint-uncertain.toml"),
    )
    .unwrap();
    let path = dir.join("tolerant.toml");
    std::fs::write(
        &path,
        format!("{text}\n[realtime]\nmax_consecutive_misses = 100000\n"),
    )
    .unwrap();
    path
}

fn pct(t: &Value, key: &str, field: &str) -> f64 {
    t[key][field]
        .as_f64()
        .unwrap_or_else(|| panic!("{key}.{field}: {t}"))
}

#[test]
fn a_controller_stall_is_in_the_loop_latency_tail_and_every_tick_is_counted() {
    let _g = serial();
    let dir = tmp("timing", "stall");
    let scenario = tolerant_scenario(&dir);
    let out = dir.join("run");
    let (code, stdout, stderr) = supervisor(&[
        "run",
        scenario.to_str().unwrap(),
        "--duration",
        "3",
        "--no-plots",
        "--inject",
        "controller-stall:at=1,ms=15",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let s = summary(&out);
    let t = &s["timing"];
    let n = |k: &str| t[k].as_u64().unwrap_or_else(|| panic!("{k}: {t}"));
    let period_us = 1000.0;
    // One sample per released tick, in both latency figures.
    assert_eq!(
        t["loop_latency_us"]["count"].as_u64(),
        Some(n("ticks_released")),
        "{t}"
    );
    assert_eq!(
        t["state_latency_us"]["count"].as_u64(),
        Some(n("ticks_released")),
        "{t}"
    );
    // The 15 ms stall: at least 14 voltages never reach the plant, each a sample of at least a
    // period, out of at most 3000: more than 0.1 % of the samples, so p99.9 is above a period.
    assert!(n("voltages_lost") >= 14, "{t}");
    assert!(n("deadline_misses") >= n("voltages_lost"), "{t}");
    assert!(
        pct(t, "loop_latency_us", "p999") > period_us,
        "p99.9 {} us: {t}",
        pct(t, "loop_latency_us", "p999")
    );
    assert!(pct(t, "loop_latency_us", "max") >= 14.0 * period_us, "{t}");
    // The invariants of the one deadline rule, counted from the recording's verdicts.
    common::assert_accounted_by_the_recording(&out);
    // The wake-up is the timer's own overshoot (never 0 by construction: a sleep returns after
    // its deadline), and the spin's result is reported apart.
    assert!(pct(t, "wake_latency_us", "p50") > 0.0, "{t}");
    assert!(t["release_error_us"]["count"].as_u64().unwrap() > 0, "{t}");
    assert!(t["wake_over_100us"].as_u64().is_some(), "{t}");
}

#[test]
fn compare_runs_each_controller_in_a_clean_scheduling_context() {
    let _g = serial();
    let out = tmp("timing", "compare");
    let (code, stdout, stderr) = supervisor(&[
        "compare",
        "joint-nominal",
        "--duration",
        "0.5",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    for c in ["ansmc", "smc"] {
        let s = summary(&out.join(c));
        let threads = &s["timing"]["rt"]["threads"];
        let rec = &threads["recorder"];
        assert_eq!(rec["policy"], "SCHED_OTHER", "{c}: {threads}");
        assert_eq!(rec["priority"], 0, "{c}: {threads}");
        // Not confined to the loop's core when the loop is pinned.
        let loop_cpus = threads["loop"]["cpus"].as_array().unwrap();
        let rec_cpus = rec["cpus"].as_array().unwrap();
        if loop_cpus.len() == 1 {
            assert!(
                rec_cpus.iter().any(|c| c != &loop_cpus[0]),
                "{c}: recorder pinned to the control core: {threads}"
            );
        }
        assert!(threads["loop"]["policy"].is_string(), "{c}: {threads}");
    }
}
