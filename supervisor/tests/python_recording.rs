//! `puma_rt.recording` (python/: a run's `run.mcap` read from Python on the official `mcap`
//! reader) against the Rust reader: the paper's four cases are recorded (short runs, lock-step,
//! plus a realtime and an in-process run for the timing histograms and their absence), and the
//! figures Python recomputes from each file equal `puma-supervisor review`'s `review.json` and
//! the run's own `summary.json` number for number, to the last bit (floats compared by their
//! bits, so to the last printed digit), and the table Python prints is the one `review` prints.
//! The NumPy columns and the windows are checked against the same file.
//!
//! Needs python3 with `mcap` and NumPy (`tools/requirements.txt`); without them cargo lists the
//! tests as ignored (`SKIPPED: …`), unless `PUMA_REQUIRE_PYTHON_MCAP` is set (CI sets it), and
//! then they fail. The package is
//! imported from the repository (`PYTHONPATH=python`). No timing assertions.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::optional::{MATPLOTLIB, PYTHON_RECORDING};
use common::{serial, summary, supervisor, tmp};

fn python_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../python")
}

/// `python3 <args>` with the package on `PYTHONPATH`: stdout (panics on failure).
fn python(args: &[&str]) -> String {
    let out = Command::new("python3")
        .args(args)
        .env("PYTHONPATH", python_dir())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python3 {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Every difference between `a` and `b`, by path: numbers compared by value and kind (a float
/// by its bits, so `-0.0` is not `0.0`), everything else for equality.
fn differences(path: &str, a: &Value, b: &Value, out: &mut Vec<String>) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for k in x.keys().chain(y.keys().filter(|k| !x.contains_key(*k))) {
                match (x.get(k), y.get(k)) {
                    (Some(u), Some(v)) => differences(&format!("{path}.{k}"), u, v, out),
                    (u, v) => out.push(format!("{path}.{k}: {u:?} vs {v:?}")),
                }
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (u, v)) in x.iter().zip(y).enumerate() {
                differences(&format!("{path}[{i}]"), u, v, out);
            }
        }
        (Value::Number(x), Value::Number(y)) => {
            let same = match (x.as_u64(), y.as_u64(), x.as_i64(), y.as_i64()) {
                (Some(u), Some(v), _, _) => u == v,
                (_, _, Some(u), Some(v)) => u == v,
                _ => {
                    x.is_f64() == y.is_f64()
                        && x.as_f64().map(f64::to_bits) == y.as_f64().map(f64::to_bits)
                }
            };
            if !same {
                out.push(format!("{path}: {x} vs {y}"));
            }
        }
        _ if a == b => {}
        _ => out.push(format!("{path}: {a} vs {b}")),
    }
}

fn assert_same(what: &str, a: &Value, b: &Value) {
    let mut d = Vec::new();
    differences("", a, b, &mut d);
    assert!(
        d.is_empty(),
        "{what}: {} difference(s):\n{}",
        d.len(),
        d.join("\n")
    );
}

/// The columns and windows of one file, read by Python, against the review's counts.
const COLUMNS: &str = r#"
import sys, json
import numpy as np
import puma_rt.recording as pr
rec = pr.open(sys.argv[1])
t = rec.topic("/tracking")
c = rec.topic("/control")
q = rec.topic("/joint_states")
qd = rec.topic("/joint_states/desired")
assert t.e.shape == (len(t), 6) and q.position.shape == (len(q), 6), (t.e.shape, q.position.shape)
np.testing.assert_array_equal(t.tick, t.seq)
np.testing.assert_array_equal(q.tick, t.tick)
# e = q_d - q, as the writer computes it
np.testing.assert_array_equal(t.e, qd.position - q.position)
n = 0
rows = 0
last = -1
for w in rec.windows(seconds=0.25, topics=["/tracking", "/timing"]):
    assert np.all(w["/tracking"].tick > last)
    if len(w["/tracking"]):
        last = w["/tracking"].tick[-1]
    n += len(w["/tracking"])
    rows += len(w["/timing"])
timing = rec.topic("/timing") if "/timing" in rec.topics else None
print(json.dumps({
    "tracking": len(t), "windows_tracking": n, "windows_timing": rows,
    "timing": 0 if timing is None else len(timing),
    "sigma_finite": bool(np.isfinite(c.sigma).all()),
    "mode": rec.mode, "scenario": rec.scenario, "complete": rec.complete,
}))
"#;

#[test]
#[cfg_attr(
    no_python_recording,
    ignore = "SKIPPED: needs python3 with mcap and NumPy (for puma_rt.recording): python3 -m pip install -r tools/requirements.txt; PUMA_REQUIRE_PYTHON_MCAP=1 makes it fail instead"
)]
fn python_recomputes_the_review_of_the_four_cases_to_the_last_digit() {
    PYTHON_RECORDING.require();
    let _g = serial();
    let cases = [
        ("joint-nominal", "lockstep", "ansmc"),
        ("joint-uncertain", "lockstep", "ansmc"),
        ("butterfly-nominal", "lockstep", "ansmc"),
        ("butterfly-uncertain", "lockstep", "ansmc"),
        ("joint-uncertain", "realtime", "smc"),
        ("butterfly-uncertain", "inprocess", "smc"),
    ];
    for (scenario, mode, controller) in cases {
        let what = format!("{scenario} {controller} {mode}");
        let dir = tmp("pyrec", &format!("{scenario}-{mode}-{controller}"));
        let (code, out, err) = supervisor(&[
            "run",
            scenario,
            "--mode",
            mode,
            "--controller",
            controller,
            "--duration",
            "0.8",
            "--no-plots",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{what}: {out}\n{err}");
        let mcap = dir.join("run.mcap");
        let mcap_s = mcap.to_str().unwrap();
        let (code, printed, err) = supervisor(&[
            "review",
            mcap_s,
            "--out",
            dir.join("review").to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{what}: {printed}\n{err}");
        let review = json(&dir.join("review/review.json"));
        let py: Value =
            serde_json::from_str(&python(&["-m", "puma_rt.recording", "summary", mcap_s])).unwrap();
        // Every figure of review.json, bit for bit (and no key more or less).
        assert_same(&format!("{what}: Python vs review.json"), &py, &review);
        // The summary.json figures of the run itself.
        let s = summary(&dir);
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
            assert_same(
                &format!("{what}: Python vs summary.json {key}"),
                &py[key],
                &s[key],
            );
        }
        assert_eq!(
            py["tracking"]["cartesian_rms_mm"].is_null(),
            !scenario.starts_with("butterfly"),
            "{what}"
        );
        assert_eq!(py["timing"].is_null(), mode == "inprocess", "{what}");
        // What review prints before "wrote ...": the table and the timing lines.
        let table = python(&["-m", "puma_rt.recording", "review", mcap_s]);
        let printed =
            printed
                .lines()
                .filter(|l| !l.starts_with("wrote "))
                .fold(String::new(), |mut s, l| {
                    s.push_str(l);
                    s.push('\n');
                    s
                });
        assert_eq!(table, printed, "{what}: the printed review");
        // The columns and windows.
        let cols: Value = serde_json::from_str(&python(&["-c", COLUMNS, mcap_s])).unwrap();
        let ticks = review["ticks"].as_u64().unwrap();
        assert_eq!(cols["tracking"], ticks, "{what}: {cols}");
        assert_eq!(cols["windows_tracking"], ticks, "{what}: {cols}");
        assert_eq!(cols["windows_timing"], cols["timing"], "{what}: {cols}");
        assert_eq!(cols["mode"], mode);
        assert_eq!(cols["scenario"], scenario);
        assert_eq!(cols["complete"], true);
        if mode != "inprocess" {
            // One /timing row per released tick.
            assert_eq!(
                cols["timing"].as_u64().unwrap(),
                s["timing"]["ticks_released"].as_u64().unwrap(),
                "{what}"
            );
        }
        eprintln!("{what}: {ticks} ticks, Python = review = summary.json");
    }
}

#[test]
#[cfg_attr(
    no_python_recording,
    ignore = "SKIPPED: needs python3 with mcap and NumPy (for puma_rt.recording): python3 -m pip install -r tools/requirements.txt; PUMA_REQUIRE_PYTHON_MCAP=1 makes it fail instead"
)]
fn python_reads_a_cut_file_as_review_does_and_names_bad_files() {
    PYTHON_RECORDING.require();
    let _g = serial();
    let dir = tmp("pyrec", "cut");
    let (code, out, err) = supervisor(&[
        "run",
        "joint-uncertain",
        "--mode",
        "lockstep",
        "--duration",
        "1.5",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}\n{err}");
    // The file of a killed writer: cut in the middle of its data section.
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 5]).unwrap();
    let cut_s = cut.to_str().unwrap();
    let (code, printed, err) = supervisor(&[
        "review",
        cut_s,
        "--out",
        dir.join("review").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{printed}\n{err}");
    let review = json(&dir.join("review/review.json"));
    assert_eq!(review["truncated"], true);
    let py: Value =
        serde_json::from_str(&python(&["-m", "puma_rt.recording", "summary", cut_s])).unwrap();
    assert_same("cut file: Python vs review.json", &py, &review);
    // A missing file and a file that is not MCAP: exit 1, the file named, no traceback.
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file").unwrap();
    for bad in [dir.join("missing.mcap"), junk] {
        let out = Command::new("python3")
            .args(["-m", "puma_rt.recording", "summary"])
            .arg(&bad)
            .env("PYTHONPATH", python_dir())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert!(err.contains(bad.to_str().unwrap()), "{err}");
        assert!(!err.contains("Traceback"), "{err}");
    }
}

#[test]
#[cfg_attr(
    no_matplotlib,
    ignore = "SKIPPED: needs python3 with matplotlib, mcap and NumPy: python3 -m pip install -r tools/requirements.txt; PUMA_REQUIRE_PYTHON_MCAP=1 makes it fail instead"
)]
fn the_plot_example_draws_the_tracking_error() {
    MATPLOTLIB.require();
    let _g = serial();
    let dir = tmp("pyrec", "plot");
    let (code, out, err) = supervisor(&[
        "run",
        "butterfly-uncertain",
        "--mode",
        "inprocess",
        "--duration",
        "1.0",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}\n{err}");
    let png = dir.join("errors.png");
    python(&[
        python_dir().join("examples/plot_run.py").to_str().unwrap(),
        dir.join("run.mcap").to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
        "--window",
        "0.3",
    ]);
    let bytes = std::fs::read(&png).unwrap();
    assert!(
        bytes.starts_with(b"\x89PNG") && bytes.len() > 10_000,
        "{}",
        bytes.len()
    );
}
