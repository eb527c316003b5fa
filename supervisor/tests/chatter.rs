//! The chattering measure `control.hf_rms_v` (issue #11, point 4) against scipy: the filter
//! designed in Rust has scipy's `butter(4, 50, "highpass", fs)` coefficients, and filtering the
//! test signals gives what `lfilter` gives. The reference values are in
//! `tests/data/butterworth_scipy.json` (made by `tests/data/butterworth_scipy.py`); scipy is not
//! needed to run these tests. A record with skipped ticks is measured on a uniformly sampled
//! series, and a real run's summary, its `review` and scipy on the recorded `/control` voltages
//! agree (the scipy test is ignored with `SKIPPED: …` when Python lacks scipy, NumPy or mcap,
//! unless `PUMA_REQUIRE_SCIPY` is set). No timing assertions.

use puma_analysis::chatter::{butterworth_highpass, ChatterFilter, HF_CUTOFF_HZ};
use puma_analysis::metrics::RunSummary;
use puma_analysis::online::hf_rms;
use puma_messages::{ControllerKind, State, Tick, TickMode};
use puma_model::trajectory::ReferenceSample;
use puma_model::{Vec6, N_JOINTS};
use puma_record::record::{RunMeta, RunRecord, TickRecord};
use serde_json::Value;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

mod common;
use common::optional::SCIPY;
use common::supervisor;

fn reference() -> Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/butterworth_scipy.json");
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// `|x - want| <= rel * max(|want|, floor)`.
fn close(x: f64, want: f64, rel: f64, floor: f64) -> bool {
    (x - want).abs() <= rel * want.abs().max(floor)
}

/// The test signals of `butterworth_scipy.py`, sample `k` of `n` at step `dt`.
fn signal(name: &str, dt: f64, n: usize, k: usize) -> f64 {
    let t = k as f64 * dt;
    match name {
        "step" => 2.5,
        "sines" => (2.0 * PI * 30.0 * t).sin() + 0.5 * (2.0 * PI * 200.0 * t).sin(),
        "chirp" => {
            let (f0, f1, duration) = (1.0, 0.8 * 0.5 / dt, n as f64 * dt);
            (2.0 * PI * (f0 * t + (f1 - f0) * t * t / (2.0 * duration))).sin()
        }
        "alternating" => 3.0 + if k % 2 == 0 { 1.0 } else { -1.0 },
        "low_frequency" => 4.0 + (2.0 * PI * 2.0 * t).sin(),
        other => panic!("unknown test signal {other}"),
    }
}

#[test]
fn the_reference_file_says_where_it_comes_from() {
    let r = reference();
    let p = &r["provenance"];
    for key in [
        "script", "command", "design", "filter", "scipy", "numpy", "date_utc",
    ] {
        assert!(p[key].as_str().is_some_and(|s| !s.is_empty()), "{key}");
    }
    assert_eq!(r["cutoff_hz"].as_f64(), Some(HF_CUTOFF_HZ));
    assert_eq!(r["order"].as_u64(), Some(4));
}

#[test]
fn coefficients_are_scipys() {
    let r = reference();
    let designs = r["designs"].as_array().unwrap();
    assert!(designs.len() >= 2);
    for d in designs {
        let dt = d["dt_s"].as_f64().unwrap();
        let (b, a) = butterworth_highpass(HF_CUTOFF_HZ, dt).unwrap();
        // The filter of the metric uses the same design.
        let f = ChatterFilter::new(dt);
        assert_eq!(f.coefficients(), (&b, &a));
        for (name, got, want) in [
            ("b", &b[..], floats(&d["b"])),
            ("a", &a[..], floats(&d["a"])),
        ] {
            assert_eq!(got.len(), want.len());
            // Relative to the largest coefficient of the polynomial.
            let scale = want.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    (g - w).abs() <= 1e-12 * scale,
                    "dt {dt}: {name} = {got:?}, scipy {want:?}"
                );
            }
        }
    }
}

#[test]
fn filtered_test_signals_match_lfilter() {
    let r = reference();
    let cases = r["cases"].as_array().unwrap();
    assert!(cases.len() >= 6);
    for c in cases {
        let name = c["signal"].as_str().unwrap();
        let dt = c["dt_s"].as_f64().unwrap();
        let n = c["samples"].as_u64().unwrap() as usize;
        let head = floats(&c["y_head"]);
        let want_rms = c["rms"].as_f64().unwrap();
        let mut f = ChatterFilter::new(dt);
        let mut last = 0.0;
        for k in 0..n {
            let x = signal(name, dt, n, k);
            // Joint i gets the signal scaled by (i + 1): the joints are independent.
            let v: [f64; N_JOINTS] = core::array::from_fn(|i| x * (i + 1) as f64);
            let y = if k % 2 == 0 {
                f.push(&v)
            } else {
                f.push_vec(&Vec6::from(v))
            };
            for i in 0..N_JOINTS {
                let s = (i + 1) as f64;
                if let Some(w) = head.get(k) {
                    assert!(
                        close(y[i], w * s, 1e-11, s),
                        "{name} dt {dt}: y[{k}] joint {i} = {}, scipy {}",
                        y[i],
                        w * s
                    );
                }
            }
            last = y[0];
        }
        let want_last = c["y_last"].as_f64().unwrap();
        assert!(
            close(last, want_last, 1e-9, 1.0),
            "{name} dt {dt}: last {last}, scipy {want_last}"
        );
        assert_eq!(f.samples(), n as u64);
        let rms = f.rms();
        for i in 0..N_JOINTS {
            let want = want_rms * (i + 1) as f64;
            assert!(
                close(rms[i], want, 1e-10, 0.0),
                "{name} dt {dt}: rms joint {i} = {}, scipy {want}",
                rms[i]
            );
        }
    }
}

#[test]
fn the_measure_of_a_slow_signal_does_not_depend_on_where_the_run_ends() {
    // The reference file's 2 s "low_frequency" case (4 V + a 2 Hz sine) and the same signal
    // continued to 8 s: the sum of squares is the start transient's, whatever the end.
    let dt = 1e-3;
    let mut f = ChatterFilter::new(dt);
    let mut sums = Vec::new();
    for k in 0..8000usize {
        let y = f.push(&[signal("low_frequency", dt, 2000, k); N_JOINTS]);
        if k >= 300 {
            assert!(y[0].abs() < 1e-5, "y[{k}] = {}", y[0]);
        }
        if (k + 1) % 1000 == 0 {
            sums.push(f.sum_of_squares()[0]);
        }
    }
    for s in &sums {
        assert!((s - sums[0]).abs() <= 1e-6 * sums[0], "{sums:?}");
    }
}

fn record(dt: f64, samples: &[(u64, f64)]) -> RunRecord {
    let r = ReferenceSample {
        q: Vec6::zeros(),
        qd: Vec6::zeros(),
        qdd: Vec6::zeros(),
        cartesian: None,
    };
    let meta = RunMeta {
        scenario: "test".into(),
        controller: ControllerKind::Ansmc,
        mode: "realtime".into(),
        dt_s: dt,
        seed: 0,
        cartesian: false,
    };
    let mut rec = RunRecord::with_capacity(meta, samples.len());
    for &(seq, v) in samples {
        rec.ticks.push(TickRecord {
            tick: Tick::new(seq, TickMode::Run, seq * 1_000_000, &r),
            state: State {
                v_applied: core::array::from_fn(|i| v * (i + 1) as f64),
                ..State::zeroed(seq)
            },
            voltage: None,
            withheld: false,
        });
    }
    rec
}

#[test]
fn skipped_ticks_hold_the_voltage_and_the_summary_uses_the_same_function() {
    let dt = 1e-3;
    // Ticks 0..200 with a 150 Hz voltage on an offset, ticks 60..63 and 120 skipped: the state
    // after a gap reports the voltage held over the whole gap.
    let v = |k: u64| 2.0 + (2.0 * PI * 150.0 * k as f64 * dt).sin();
    let kept: Vec<(u64, f64)> = (0..200u64)
        .filter(|k| !(60..63).contains(k) && *k != 120)
        .map(|k| (k, if k == 0 { 0.0 } else { v(k) }))
        .collect();
    let rec = record(dt, &kept);
    let mut uniform = ChatterFilter::new(dt);
    let mut prev: Option<u64> = None;
    for &(seq, x) in &kept {
        let count = prev.map_or(1, |p| seq - p);
        for _ in 0..count {
            uniform.push(&core::array::from_fn(|i| x * (i + 1) as f64));
        }
        prev = Some(seq);
    }
    assert_eq!(uniform.samples(), 200);
    let got = hf_rms(&rec);
    assert_eq!(got, uniform.rms());
    assert!(got[0] > 0.1, "{got:?}");
    let model = puma_model::Puma560::plant();
    assert_eq!(RunSummary::of(&rec, &model).control.hf_rms_v, got);
}

fn tmp(name: &str) -> PathBuf {
    common::tmp("chatter", name)
}

fn hf(v: &Value) -> Vec<f64> {
    floats(&v["control"]["hf_rms_v"])
}

/// scipy on the `/control` `v_applied` of `run.mcap` (one message per tick).
fn scipy_hf_rms(mcap: &Path, dt: f64) -> Vec<f64> {
    let script = r#"
import sys, json
import numpy as np
import scipy.signal
from mcap.reader import make_reader
rows = {}
with open(sys.argv[1], "rb") as f:
    for _, _, m in make_reader(f).iter_messages(topics=["/control"]):
        d = json.loads(m.data)
        rows[d["seq"]] = d["v_applied"]
seqs = sorted(rows)
assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "gaps in /control"
v = np.array([rows[s] for s in seqs])
b, a = scipy.signal.butter(4, 50, "highpass", fs=1 / float(sys.argv[2]))
y = scipy.signal.lfilter(b, a, v, axis=0)
print(json.dumps(np.sqrt(np.mean(y * y, axis=0)).tolist()))
"#;
    let out = Command::new("python3")
        .args(["-c", script, mcap.to_str().unwrap(), &dt.to_string()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    floats(&serde_json::from_slice(&out.stdout).unwrap())
}

/// A real run of 1 s in-process, made once: its folder and its `hf_rms_v`.
fn real_run() -> &'static (PathBuf, Vec<f64>) {
    static RUN: OnceLock<(PathBuf, Vec<f64>)> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = tmp("run");
        let (code, out, err) = supervisor(&[
            "run",
            "joint-nominal",
            "--mode",
            "inprocess",
            "--duration",
            "1",
            "--no-plots",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{out}\n{err}");
        let got = hf(&common::summary(&dir));
        assert_eq!(got.len(), N_JOINTS);
        assert!(got.iter().all(|x| x.is_finite() && *x >= 0.0), "{got:?}");
        (dir, got)
    })
}

#[test]
fn a_run_and_its_review_agree() {
    let (dir, got) = real_run();
    let review = dir.join("review");
    let (code, out, err) = supervisor(&[
        "review",
        dir.join("run.mcap").to_str().unwrap(),
        "--out",
        review.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}\n{err}");
    let reviewed: Value =
        serde_json::from_str(&std::fs::read_to_string(review.join("review.json")).unwrap())
            .unwrap();
    assert_eq!(&hf(&reviewed), got);
}

#[test]
#[cfg_attr(
    no_scipy,
    ignore = "SKIPPED: needs python3 with scipy, NumPy and mcap: python3 -m pip install -r tools/requirements.txt; PUMA_REQUIRE_SCIPY=1 makes it fail instead"
)]
fn a_run_and_scipy_agree() {
    SCIPY.require();
    let (dir, got) = real_run();
    let dt = common::summary(dir)["dt_s"].as_f64().unwrap();
    let want = scipy_hf_rms(&dir.join("run.mcap"), dt);
    for i in 0..N_JOINTS {
        assert!(
            close(got[i], want[i], 1e-9, 1e-9),
            "joint {i}: {got:?}, scipy {want:?}"
        );
    }
}
