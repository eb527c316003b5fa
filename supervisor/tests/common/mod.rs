//! Helpers the multi-process test files share.
// Each test binary uses a different subset of them.
#![allow(dead_code)]

pub mod optional;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, MutexGuard};

/// The supervisor binary under test.
pub const EXE: &str = env!("CARGO_BIN_EXE_puma-supervisor");

static SERIAL: Mutex<()> = Mutex::new(());

/// The process tests of one binary share the cores: run them one at a time.
pub fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// A fresh, empty-named temporary folder `puma-<group>-<pid>-<name>` (not created).
pub fn tmp(group: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("puma-{group}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Run the supervisor to completion: exit status, stdout, stderr.
pub fn supervisor(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(EXE).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The `summary.json` of a run folder.
pub fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The `run` metadata of a recording.
pub fn run_metadata(path: &Path) -> std::collections::BTreeMap<String, String> {
    let bytes = std::fs::read(path).unwrap();
    for rec in mcap::read::LinearReader::new(&bytes).unwrap() {
        if let mcap::records::Record::Metadata(m) = rec.unwrap() {
            if m.name == "run" {
                return m.metadata;
            }
        }
    }
    panic!("no run metadata in {}", path.display());
}

/// The accounting of a process run checked against its recording, not against the
/// accountant's own totals: every released tick has one `/timing` row (its verdict), and the
/// summary's counts are the rows' — released ticks, voltages applied on time, deadline misses,
/// skipped releases. The recording must be complete for that (it says so in the summary).
pub fn assert_accounted_by_the_recording(dir: &Path) {
    let s = summary(dir);
    let t = &s["timing"];
    assert_eq!(s["recording"]["complete"], true, "{}", s["recording"]);
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let (mut released, mut missed, mut skipped) = (0u64, 0u64, 0u64);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let msg: Value = serde_json::from_slice(&m.data).unwrap();
        match m.channel.topic.as_str() {
            "/timing" if msg["counted"] == true => {
                released += 1;
                missed += u64::from(msg["miss"] == true);
            }
            // "release more than a period late: N tick(s) skipped from tick F"
            "/log" => {
                let text = msg["message"].as_str().unwrap_or("");
                if let Some(rest) = text.strip_prefix("release more than a period late: ") {
                    skipped += rest
                        .split_whitespace()
                        .next()
                        .unwrap()
                        .parse::<u64>()
                        .unwrap();
                }
            }
            _ => {}
        }
    }
    let n = |k: &str| t[k].as_u64().unwrap();
    assert_eq!(n("ticks_released"), released, "released ticks: {t}");
    assert_eq!(n("deadline_misses"), missed, "misses: {t}");
    assert_eq!(n("voltages_received"), released - missed, "on time: {t}");
    assert_eq!(n("skipped_ticks"), skipped, "skipped releases: {t}");
    if s["status"] == "completed" {
        assert_eq!(
            n("ticks_released") + n("skipped_ticks"),
            n("ticks_scheduled"),
            "{t}"
        );
    }
}

/// The timing figures `summary.json` (`s`) and `review.json` (`r`) of one run share, value for
/// value (not the wake latency and the release error: `summary.json` counts the skipped
/// releases' too, the recording only the released ticks').
pub fn assert_same_timing_figures(s: &Value, r: &Value, what: &str) {
    let (st, rt) = (&s["timing"], &r["timing"]);
    for key in [
        "loop_latency_us",
        "state_latency_us",
        "hops_us",
        "hops_lost",
        "deadline_misses",
        "skipped_ticks",
        "voltages_lost",
        "states_lost",
        "plant_compute_us",
        "controller_compute_us",
    ] {
        assert_eq!(
            st[key], rt[key],
            "{what}: {key}: summary {} review {}",
            st[key], rt[key]
        );
    }
}
