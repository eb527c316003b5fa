//! Helpers of the figures' tests: fresh directories, records of runs, PNG checks.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use puma_messages::{ControllerKind, State, Tick, TickMode, Voltage, NO_SEQ};
use puma_model::trajectory::ReferenceSample;
use puma_model::{Vec3, Vec6};
use puma_record::record::{RunMeta, RunRecord, TickRecord};

/// A fresh, empty directory under the system temp dir.
pub(super) fn temp_dir(name: &str) -> PathBuf {
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let dir = std::env::temp_dir().join(format!(
        "puma-plots-{name}-{}-{n}-{nanos}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub(super) fn tick(seq: u64, q_d: [f64; 6], x_d: Option<[f64; 3]>) -> Tick {
    let reference = ReferenceSample {
        q: Vec6::from(q_d),
        qd: Vec6::zeros(),
        qdd: Vec6::zeros(),
        cartesian: x_d.map(Vec3::from),
    };
    Tick::new(seq, TickMode::Run, seq * 1_000_000, &reference)
}

pub(super) fn state(seq: u64, q: [f64; 6], v: [f64; 6]) -> State {
    // SAFETY: `State` is a `#[repr(C)]` wire sample made of integers and floats only (no
    // pointers, references, enums or bools), so all-zero bytes are a valid value. Zeroing
    // and setting the fields used here keeps the tests independent of the sample's other
    // fields.
    let mut s: State = unsafe { std::mem::zeroed() };
    s.seq = seq;
    s.applied_voltage_seq = if seq == 0 { NO_SEQ } else { seq - 1 };
    s.q = q;
    s.v_applied = v;
    s
}

pub(super) fn meta(controller: ControllerKind, cartesian: bool) -> RunMeta {
    RunMeta {
        scenario: "test".into(),
        controller,
        mode: "inprocess".into(),
        dt_s: 1e-3,
        seed: 1,
        cartesian,
    }
}

/// `n` ticks with `f(k) = (q_d, q, v)`.
pub(super) fn record(
    controller: ControllerKind,
    cartesian: bool,
    n: u64,
    f: impl Fn(u64) -> ([f64; 6], [f64; 6], [f64; 6]),
) -> RunRecord {
    let mut r = RunRecord::with_capacity(meta(controller, cartesian), n as usize);
    for k in 0..n {
        let (q_d, q, v) = f(k);
        let x_d = cartesian.then_some([0.35 + 1e-4 * k as f64, 0.2, 1.1]);
        let mut voltage = Voltage::zeroed(k, controller);
        voltage.v = v;
        r.ticks.push(TickRecord {
            tick: tick(k, q_d, x_d),
            state: state(k, q, v),
            voltage: Some(voltage),
            withheld: false,
        });
    }
    r
}

pub(super) fn smooth(controller: ControllerKind, cartesian: bool, n: u64) -> RunRecord {
    record(controller, cartesian, n, |k| {
        let t = k as f64 * 1e-3;
        let q_d = [0.1 * t, 0.2 * t, -0.1 * t, 0.3 * t, 0.0, 0.5 * t];
        let mut q = q_d;
        for (j, x) in q.iter_mut().enumerate() {
            *x -= 1e-4 * (j as f64 + 1.0) * (-t).exp();
        }
        let v = [t.sin(), t.cos(), 2.0 * t, -t, 0.5, 3.0 * t.sin()];
        (q_d, q, v)
    })
}

pub(super) fn assert_pngs(paths: &[PathBuf], names: &[&str]) {
    let got: Vec<_> = paths
        .iter()
        .map(|p| p.file_name().unwrap().to_str().unwrap().to_string())
        .collect();
    assert_eq!(got, names);
    for p in paths {
        let bytes = std::fs::read(p).unwrap();
        assert!(bytes.len() > 1000, "{} is too small", p.display());
        assert_eq!(
            &bytes[..8],
            b"\x89PNG\r\n\x1a\n",
            "{} is not a PNG",
            p.display()
        );
    }
}
