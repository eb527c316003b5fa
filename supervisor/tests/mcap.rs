//! `run.mcap` read back with the mcap crate: one message per tick per per-tick topic, Foxglove's
//! schema names, every message valid against its schema; a SIGKILLed run leaves a file that
//! streams up to its last closed chunk and that `recover` makes valid; `review` reproduces the
//! summary numbers (MCAP issue, point 5); Python's mcap reader reads a killed run's file and its
//! recovered one (ignored with `SKIPPED: …` without it, unless `PUMA_REQUIRE_PYTHON_MCAP` is
//! set). No timing assertions.

use mcap::read::Options;
use puma_recording::mcap_log::{PER_TICK_TOPICS, SCHEMAS, TF_DECIMATION, TOPIC_SCHEMAS};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::Duration;

mod common;
use common::optional::PYTHON_MCAP;
use common::{serial, supervisor, EXE};

fn tmp(name: &str) -> PathBuf {
    common::tmp("mcap", name)
}

fn run(scenario: &str, mode: &str, duration: &str, dir: &Path) {
    let (code, out, err) = supervisor(&[
        "run",
        scenario,
        "--mode",
        mode,
        "--duration",
        duration,
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}\n{err}");
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Every message of a complete file, checked: topic -> (schema, encodings, log_times, payloads).
fn read_complete(path: &Path) -> BTreeMap<String, Vec<(u64, Value)>> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a complete file has a summary");
    assert!(summary.stats.is_some());
    let validators: BTreeMap<&str, jsonschema::Validator> = SCHEMAS
        .iter()
        .map(|(name, text)| {
            (
                *name,
                jsonschema::validator_for(&serde_json::from_str(text).unwrap()).unwrap(),
            )
        })
        .collect();
    let expected: BTreeMap<&str, &str> = TOPIC_SCHEMAS.iter().copied().collect();
    let mut by_topic: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(m.channel.message_encoding, "json");
        assert_eq!(
            expected[m.channel.topic.as_str()],
            schema.name,
            "schema of {}",
            m.channel.topic
        );
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        let validator = &validators[schema.name.as_str()];
        if let Err(e) = validator.validate(&v) {
            panic!(
                "{} message at {} ns does not validate against {}: {e}\n{v}",
                m.channel.topic, m.log_time, schema.name
            );
        }
        by_topic
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, v));
    }
    by_topic
}

fn check_per_tick(topics: &BTreeMap<String, Vec<(u64, Value)>>, ticks: u64, with_timing: bool) {
    let mut per_tick: Vec<&str> = PER_TICK_TOPICS.to_vec();
    if with_timing {
        per_tick.push("/timing");
    }
    for t in per_tick {
        let msgs = &topics[t];
        assert_eq!(msgs.len() as u64, ticks, "{t}: one message per tick");
        for (k, (log_time, _)) in msgs.iter().enumerate() {
            assert_eq!(
                *log_time,
                k as u64 * 1_000_000,
                "{t}: log_time is the simulated time of tick {k}"
            );
        }
    }
    assert_eq!(topics.contains_key("/timing"), with_timing);
    assert_eq!(topics["/tf"].len() as u64, ticks.div_ceil(TF_DECIMATION));
    let tf = &topics["/tf"][0].1["transforms"];
    let frames: Vec<(&str, &str)> = tf
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            (
                t["parent_frame_id"].as_str().unwrap(),
                t["child_frame_id"].as_str().unwrap(),
            )
        })
        .collect();
    assert_eq!(frames[0], ("world", "base_link"));
    assert_eq!(frames.last().unwrap(), &("link6", "flange"));
    assert_eq!(frames.len(), 8);
    let log: Vec<&str> = topics["/log"]
        .iter()
        .map(|(_, v)| v["message"].as_str().unwrap())
        .collect();
    assert!(log.iter().any(|l| l.starts_with("run start")), "{log:?}");
    assert!(log.iter().any(|l| l.starts_with("run stop")), "{log:?}");
}

fn metadata(path: &Path) -> BTreeMap<String, BTreeMap<String, String>> {
    let bytes = std::fs::read(path).unwrap();
    let mut out = BTreeMap::new();
    for r in mcap::read::LinearReader::new_with_options(
        &bytes,
        enumset::enum_set!(Options::IgnoreEndMagic),
    )
    .unwrap()
    {
        match r {
            Ok(mcap::records::Record::Metadata(m)) => {
                out.insert(m.name, m.metadata);
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }
    out
}

#[test]
fn a_lockstep_run_records_every_channel_valid_against_its_schema() {
    let _g = serial();
    for (scenario, duration, ticks) in [
        ("joint-uncertain", "1.5", 1500),
        ("butterfly-uncertain", "1.0", 1000),
    ] {
        let dir = tmp(&format!("lockstep-{scenario}"));
        run(scenario, "lockstep", duration, &dir);
        let path = dir.join("run.mcap");
        let topics = read_complete(&path);
        check_per_tick(&topics, ticks, true);
        // Cartesian runs carry the wrist centres.
        let t0 = &topics["/tracking"][0].1;
        assert_eq!(
            t0.get("distance_mm").is_some(),
            scenario.starts_with("butterfly")
        );
        let meta = metadata(&path);
        let run = &meta["run"];
        for key in [
            "scenario_toml",
            "effective_config",
            "git_revision",
            "crate_versions",
            "host",
            "kernel",
            "rt_granted",
            "mode",
            "controller",
            "dt_s",
        ] {
            assert!(run.contains_key(key), "run metadata lacks {key}");
        }
        assert!(run["scenario_toml"].contains("[reference]"));
        let s = json(&dir.join("summary.json"));
        assert_eq!(s["log_dropped"], 0);
        assert_eq!(
            s["mcap_messages"].as_u64().unwrap(),
            topics.values().map(|v| v.len() as u64).sum::<u64>()
        );
    }
}

#[test]
fn every_mode_writes_run_mcap() {
    let _g = serial();
    let dir = tmp("inprocess");
    run("joint-nominal", "inprocess", "0.5", &dir);
    let topics = read_complete(&dir.join("run.mcap"));
    check_per_tick(&topics, 500, false);
    let dir = tmp("realtime");
    run("joint-nominal", "realtime", "0.5", &dir);
    let s = json(&dir.join("summary.json"));
    let released = s["timing"]["ticks_released"].as_u64().unwrap();
    let topics = read_complete(&dir.join("run.mcap"));
    for t in PER_TICK_TOPICS.iter().chain(["/timing"].iter()) {
        assert_eq!(
            topics[*t].len() as u64,
            released,
            "{t}: one message per released tick"
        );
    }
}

#[test]
fn review_reproduces_the_summary_of_the_run_that_wrote_the_file() {
    let _g = serial();
    for (scenario, mode) in [
        ("butterfly-uncertain", "lockstep"),
        ("joint-uncertain", "realtime"),
        ("joint-nominal", "inprocess"),
    ] {
        let dir = tmp(&format!("review-{scenario}-{mode}"));
        run(scenario, mode, "1.0", &dir);
        let (code, out, err) = supervisor(&[
            "review",
            dir.join("run.mcap").to_str().unwrap(),
            "--out",
            dir.join("review").to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{out}\n{err}");
        let summary = json(&dir.join("summary.json"));
        let review = json(&dir.join("review/review.json"));
        for key in [
            "tracking",
            "control",
            "ticks",
            "scenario",
            "controller",
            "mode",
            "dt_s",
        ] {
            assert_eq!(
                summary[key], review[key],
                "{scenario} {mode}: {key} differs"
            );
        }
        for png in ["joints.png", "errors.png", "voltages.png"] {
            assert!(dir.join("review").join(png).exists());
        }
        let report = std::fs::read_to_string(dir.join("review/report.md")).unwrap();
        assert!(report.contains("## Tracking and control") && report.contains(scenario));
    }
}

/// A SIGKILLed run's file, and the file `recover` made of it.
struct Killed {
    path: PathBuf,
    fixed: PathBuf,
    /// The messages a streaming read accepts, and the last log time among them.
    streamed: u64,
    last_log_time: u64,
}

/// The killed run, made once (the test of the mcap crate's reading and the Python reader's read
/// the same files).
fn killed() -> &'static Killed {
    static KILLED: OnceLock<Killed> = OnceLock::new();
    KILLED.get_or_init(|| {
        let dir = tmp("sigkill");
        let mut child = Command::new(EXE)
            .args([
                "run",
                "joint-uncertain",
                "--duration",
                "30",
                "--no-plots",
                "--out",
                dir.to_str().unwrap(),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let path = dir.join("run.mcap");
        // Wait until the run is well under way (the file has grown past a few chunks).
        for _ in 0..600 {
            if std::fs::metadata(&path)
                .map(|m| m.len() > 3_000_000)
                .unwrap_or(false)
            {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        child.kill().unwrap();
        child.wait().unwrap();
        std::thread::sleep(Duration::from_millis(200));
        let bytes = std::fs::read(&path).unwrap();
        // A streaming read accepts everything up to the last closed chunk, then stops with an
        // error (or cleanly, if the kill hit a chunk boundary).
        let (mut streamed, mut last_log_time) = (0u64, 0);
        let options = enumset::enum_set!(Options::IgnoreEndMagic);
        for m in mcap::MessageStream::new_with_options(&bytes, options).unwrap() {
            match m {
                Ok(m) => {
                    streamed += 1;
                    last_log_time = last_log_time.max(m.log_time);
                }
                Err(_) => break,
            }
        }
        let fixed = dir.join("recovered.mcap");
        let (code, out, err) =
            supervisor(&["recover", path.to_str().unwrap(), fixed.to_str().unwrap()]);
        assert_eq!(code, 0, "{out}\n{err}");
        Killed {
            path,
            fixed,
            streamed,
            last_log_time,
        }
    })
}

#[test]
fn a_killed_run_streams_to_its_last_closed_chunk_and_recovers() {
    let _g = serial();
    let k = killed();
    let bytes = std::fs::read(&k.path).unwrap();
    assert!(
        mcap::Summary::read(&bytes)
            .map(|s| s.is_none())
            .unwrap_or(true),
        "a killed writer leaves no summary"
    );
    assert!(k.streamed > 5000, "only {} messages survived", k.streamed);
    let (code, out, err) = supervisor(&["info", k.path.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("looks truncated") && out.contains("recover"),
        "{out}"
    );
    let fixed_bytes = std::fs::read(&k.fixed).unwrap();
    let summary = mcap::Summary::read(&fixed_bytes)
        .unwrap()
        .expect("the recovered file is complete");
    assert_eq!(
        summary.stats.unwrap().message_count,
        k.streamed,
        "every message of the closed chunks is kept"
    );
    assert!(
        metadata(&k.fixed).contains_key("run"),
        "recover keeps the run metadata"
    );
    // The recovered file reviews like any other.
    let review = k.path.with_file_name("review");
    let (code, out, err) = supervisor(&[
        "review",
        k.fixed.to_str().unwrap(),
        "--out",
        review.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}\n{err}");
    eprintln!(
        "killed run: {} messages kept, last log time {:.3} s",
        k.streamed,
        k.last_log_time as f64 * 1e-9
    );
}

/// The Python mcap reader (what Foxglove users script with) reads both files of the killed run.
#[test]
#[cfg_attr(
    no_python_mcap,
    ignore = "SKIPPED: needs python3 with the mcap package: python3 -m pip install -r tools/requirements.txt; PUMA_REQUIRE_PYTHON_MCAP=1 makes it fail instead"
)]
fn the_python_mcap_reader_reads_a_killed_run_and_its_recovered_file() {
    PYTHON_MCAP.require();
    let _g = serial();
    let k = killed();
    python_check(&k.path, &k.fixed);
}

fn python_check(truncated: &Path, complete: &Path) {
    let script = r#"
import sys, json
from mcap.reader import make_reader, NonSeekingReader
with open(sys.argv[2], "rb") as f:
    r = make_reader(f)
    n = sum(1 for _ in r.iter_messages())
    assert n == r.get_summary().statistics.message_count
    for schema, channel, msg in make_reader(open(sys.argv[2], "rb")).iter_messages(topics=["/joint_states"]):
        json.loads(msg.data)
        break
m = 0
with open(sys.argv[1], "rb") as f:
    try:
        for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
            m += 1
    except Exception:
        pass
print(n, m)
"#;
    let out = Command::new("python3")
        .args([
            "-c",
            script,
            truncated.to_str().unwrap(),
            complete.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "Python mcap failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let nums: Vec<u64> = text
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(
        nums[0], nums[1],
        "Python streams as many messages from the truncated file as recover kept"
    );
}
