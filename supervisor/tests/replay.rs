//! Replay and re-simulation from real recordings (issue 14): a realtime run with a controller
//! stall (misses, maybe skipped releases) is reproduced bit for bit, open loop (`replay`) and
//! closed loop (`resim`); without its timing, or with another gain, it is not; lock-step and
//! in-process recordings reproduce too; a truncated file up to its last complete tick; files
//! that cannot be reproduced are refused or named. Counts and bits only, never timings.

use puma_recording::mcap_log::{self, LogInfo};
use puma_recording::mcap_read::load_run;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod common;
use common::{serial, summary, supervisor};

fn tmp(name: &str) -> PathBuf {
    common::tmp("replay", name)
}

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Record a run into `dir`.
fn record(dir: &Path, args: &[&str]) -> Value {
    let mut a = vec!["run"];
    a.extend_from_slice(args);
    a.extend_from_slice(&["--no-plots", "--out", s(dir)]);
    let (code, out, err) = supervisor(&a);
    assert!(code == 0, "{code}\n{out}\n{err}");
    summary(dir)
}

/// `replay`/`resim` of `file` into `out` with `extra` arguments: exit status, stdout, stderr.
fn again(cmd: &str, file: &Path, out: &Path, extra: &[&str]) -> (i32, String, String) {
    let mut a = vec![cmd, s(file), "--out", s(out)];
    a.extend_from_slice(extra);
    supervisor(&a)
}

fn max(v: &Value) -> f64 {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .fold(0.0, f64::max)
}

/// The messages on `topic`.
fn count(path: &Path, topic: &str) -> usize {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == topic)
        .count()
}

fn assert_identical(kind: &str, code: i32, out: &str, err: &str, file: &Value) {
    assert_eq!(code, 0, "{out}\n{err}");
    let n = file["ticks"].as_u64().unwrap();
    assert!(n > 0, "{file}");
    assert!(
        out.contains(&format!("identical: {n} of {n} ticks")),
        "{kind}: {out}\n{err}"
    );
    assert_eq!(file["identical"], true, "{file}");
    assert_eq!(file["first_divergent_tick"], Value::Null, "{file}");
    assert_eq!(file["same_build"], true, "{file}");
}

#[test]
fn a_realtime_run_with_a_controller_stall_is_reproduced_bit_for_bit() {
    let _g = serial();
    let dir = tmp("realtime");
    let sum = record(
        &dir,
        &[
            "joint-nominal",
            "--mode",
            "realtime",
            "--duration",
            "5",
            "--inject",
            "controller-stall:at=2,ms=15",
        ],
    );
    let t = &sum["timing"];
    assert!(t["deadline_misses"].as_u64().unwrap() > 0, "{t}");
    let mcap = dir.join("run.mcap");
    let complete = sum["log_dropped"] == 0;

    // Open loop: the same commands, on every state the recorded law ran on.
    let (code, out, err) = again("replay", &mcap, &dir.join("replay"), &[]);
    let r = json(&dir.join("replay/replay.json"));
    assert_identical("replay", code, &out, &err, &r);
    assert_eq!(max(&r["max_abs_dv_v"]), 0.0, "{r}");
    if complete {
        let answered: std::collections::BTreeSet<u64> = {
            let bytes = std::fs::read(&mcap).unwrap();
            mcap::MessageStream::new(&bytes)
                .unwrap()
                .map(|m| m.unwrap())
                .filter(|m| m.channel.topic == "/voltage")
                .map(|m| {
                    serde_json::from_slice::<Value>(&m.data).unwrap()["seq"]
                        .as_u64()
                        .unwrap()
                })
                .collect()
        };
        assert_eq!(r["ticks"].as_u64().unwrap(), answered.len() as u64, "{r}");
    }
    assert!(dir.join("replay/replay_voltages.png").is_file());

    // Closed loop, the recorded timing imposed: the same joint states, bit for bit.
    let (code, out, err) = again("resim", &mcap, &dir.join("resim"), &[]);
    let r = json(&dir.join("resim/resim.json"));
    assert_identical("resim", code, &out, &err, &r);
    assert_eq!(max(&r["max_abs_dq_rad"]), 0.0, "{r}");
    assert!(
        r["imposed"]["held_voltages"].as_u64().unwrap() > 0,
        "the stall's misses were imposed: {r}"
    );
    if complete {
        assert_eq!(
            r["ticks"].as_u64().unwrap() as usize,
            count(&mcap, "/joint_states"),
            "{r}"
        );
    }
    // The re-run's own recording reproduces in its turn.
    let rerun = dir.join("resim/run.mcap");
    assert_eq!(r["resim_mcap"], s(&rerun));
    let (code, out, err) = again("resim", &rerun, &dir.join("resim2"), &[]);
    assert_identical(
        "resim of the resim",
        code,
        &out,
        &err,
        &json(&dir.join("resim2/resim.json")),
    );
    let (code, out, err) = again("replay", &rerun, &dir.join("replay2"), &["--no-plots"]);
    assert_identical(
        "replay of the resim",
        code,
        &out,
        &err,
        &json(&dir.join("replay2/replay.json")),
    );

    // Without the recorded timing the run is another one: what the misses cost.
    let (code, out, err) = again("resim", &mcap, &dir.join("free"), &["--ignore-timing"]);
    assert_eq!(code, 0, "{out}\n{err}");
    let r = json(&dir.join("free/resim.json"));
    assert_eq!(r["identical"], false, "{r}");
    assert!(r["first_divergent_tick"].as_u64().is_some(), "{r}");
    assert!(max(&r["max_abs_dq_rad"]) > 0.0, "{r}");
    assert!(out.contains("not identical: first divergent tick"), "{out}");
    assert_eq!(r["ignore_timing"], true);

    // Another gain on the same data commands other voltages.
    let (code, out, err) = again(
        "replay",
        &mcap,
        &dir.join("eta"),
        &["--set", "controller.ansmc.eta=10"],
    );
    assert_eq!(code, 0, "{out}\n{err}");
    let r = json(&dir.join("eta/replay.json"));
    assert_eq!(r["identical"], false, "{r}");
    assert!(max(&r["max_abs_dv_v"]) > 0.0, "{r}");
    assert_eq!(r["overrides"][0], "controller.ansmc.eta=10");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn lockstep_and_inprocess_recordings_are_reproduced_withheld_commands_included() {
    let _g = serial();
    for mode in ["lockstep", "inprocess"] {
        let dir = tmp(mode);
        record(
            &dir,
            &[
                "butterfly-uncertain",
                "--mode",
                mode,
                "--duration",
                "1.5",
                "--inject",
                "voltage-drop:start=0.5,end=0.8,share=0.3",
            ],
        );
        let mcap = dir.join("run.mcap");
        let (code, out, err) = again("replay", &mcap, &dir.join("replay"), &["--no-plots"]);
        assert_identical(
            mode,
            code,
            &out,
            &err,
            &json(&dir.join("replay/replay.json")),
        );
        let (code, out, err) = again("resim", &mcap, &dir.join("resim"), &["--no-plots"]);
        let r = json(&dir.join("resim/resim.json"));
        assert_identical(mode, code, &out, &err, &r);
        assert!(
            r["imposed"]["withheld"].as_u64().unwrap() > 0,
            "the dropped commands were imposed: {r}"
        );
        assert_eq!(r["ticks"], 1500, "{r}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn a_truncated_recording_is_reproduced_up_to_its_last_complete_tick() {
    let _g = serial();
    let dir = tmp("truncated");
    record(
        &dir,
        &["joint-uncertain", "--mode", "lockstep", "--duration", "2"],
    );
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    for cmd in ["replay", "resim"] {
        let (code, out, err) = again(cmd, &cut, &dir.join(cmd), &["--no-plots"]);
        let r = json(&dir.join(format!("{cmd}/{cmd}.json")));
        assert_identical(cmd, code, &out, &err, &r);
        let last = r["last_tick"].as_u64().unwrap();
        assert!(last > 100 && last < 1999, "{r}");
        assert!(err.contains("the file is truncated"), "{err}");
        assert!(err.contains(&format!("ticks 0 to {last}")), "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_recording_that_scheduled_more_ticks_than_it_holds_is_re_simulated_on_those_it_holds() {
    let _g = serial();
    let dir = tmp("scheduled");
    record(
        &dir,
        &["joint-nominal", "--mode", "inprocess", "--duration", "1"],
    );
    // Its `run` metadata says 2000 ticks, it holds 1000: `resim` streams the file on the 2000
    // first, finds out at its end, and re-runs the 1000.
    let more = dir.join("more.mcap");
    rewrite(
        &dir.join("run.mcap"),
        &more,
        |m| {
            m.insert("ticks_scheduled".into(), "2000".into());
        },
        |_| {},
    );
    for (name, extra) in [("plain", &[][..]), ("free", &["--ignore-timing"][..])] {
        let out = dir.join(name);
        let (code, stdout, err) = again("resim", &more, &out, extra);
        let r = json(&out.join("resim.json"));
        assert_identical(name, code, &stdout, &err, &r);
        assert_eq!(r["ticks"], 1000, "{r}");
        assert_eq!(r["last_tick"], 999, "{r}");
        let rerun = load_run(&out.join("run.mcap")).unwrap();
        assert_eq!(rerun.metadata["ticks_scheduled"], "1000");
        assert_eq!(rerun.record.ticks.len(), 1000);
        assert!(!rerun.truncated);
        assert!(out.join("resim_errors.png").is_file());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Rewrite an in-process recording through the library, changing its metadata or a command.
fn rewrite(
    from: &Path,
    to: &Path,
    meta: impl FnOnce(&mut BTreeMap<String, String>),
    tamper: impl FnOnce(&mut puma_record::record::RunRecord),
) {
    let mut run = load_run(from).unwrap();
    meta(&mut run.metadata);
    tamper(&mut run.record);
    let info = LogInfo {
        metadata: run.metadata.clone(),
        dt_s: run.record.meta.dt_s,
        controller: run.record.meta.controller,
        wall_offset_ns: 0,
    };
    mcap_log::write_record(&run.record, to, &info, BTreeMap::new(), &[]).unwrap();
}

#[test]
fn another_build_an_older_recording_a_changed_command_and_bad_input_are_named() {
    let _g = serial();
    let dir = tmp("refused");
    record(
        &dir,
        &["joint-nominal", "--mode", "inprocess", "--duration", "1"],
    );
    let mcap = dir.join("run.mcap");

    // The rewrite itself changes nothing.
    let same = dir.join("same.mcap");
    rewrite(&mcap, &same, |_| {}, |_| {});
    let (code, out, err) = again("replay", &same, &dir.join("same"), &["--no-plots"]);
    assert_identical(
        "rewritten",
        code,
        &out,
        &err,
        &json(&dir.join("same/replay.json")),
    );

    // Another build: said, and re-run all the same.
    let other = dir.join("other-build.mcap");
    rewrite(
        &mcap,
        &other,
        |m| {
            m.insert("build_id".into(), "0123abcd".into());
        },
        |_| {},
    );
    let (code, out, err) = again("replay", &other, &dir.join("other"), &["--no-plots"]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(err.contains("recorded by build 0123abcd"), "{err}");
    assert!(
        err.contains("bit-for-bit identity is expected only from the build that recorded it"),
        "{err}"
    );
    let r = json(&dir.join("other/replay.json"));
    assert_eq!(r["same_build"], false);
    assert_eq!(r["recorded_build"], "0123abcd");

    // A recorded command changed by 1e-9 V at tick 500: the replay finds it and fails.
    let changed = dir.join("changed.mcap");
    rewrite(
        &mcap,
        &changed,
        |_| {},
        |rec| {
            let v = rec.ticks[500].voltage.as_mut().unwrap();
            v.v[2] += 1e-9;
        },
    );
    let (code, out, err) = again("replay", &changed, &dir.join("changed"), &["--no-plots"]);
    assert_eq!(
        code, 1,
        "a plain replay that differs did not reproduce the run: {out}\n{err}"
    );
    let r = json(&dir.join("changed/replay.json"));
    assert_eq!(r["identical"], false);
    assert_eq!(r["first_divergent_tick"], 500);
    assert_eq!(
        r["ticks_identical"],
        r["ticks"].as_u64().unwrap() - 1,
        "{r}"
    );
    let dv = r["max_abs_dv_v"][2].as_f64().unwrap();
    assert!(dv > 0.0 && dv < 1e-8, "{r}");

    // A recording made before replay data was recorded.
    let old = dir.join("old.mcap");
    rewrite(
        &mcap,
        &old,
        |m| {
            m.remove("replay_format");
        },
        |_| {},
    );
    for cmd in ["replay", "resim"] {
        let (code, _, err) = again(cmd, &old, &dir.join("old"), &[]);
        assert_eq!(code, 2, "{err}");
        assert!(
            err.contains("old.mcap") && err.contains("record the run again"),
            "{err}"
        );
    }

    // Bad input: exit status 2, naming what is wrong.
    let (code, _, err) = again(
        "replay",
        &mcap,
        &dir.join("bad"),
        &["--set", "controller.ansmc.etaa=1"],
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("controller.ansmc.etaa") && err.contains("eta"),
        "{err}"
    );
    let (code, _, err) = again("resim", &mcap, &dir.join("bad"), &["--set", "dt_s=-1"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("dt_s"), "{err}");
    let (code, _, err) = again("replay", &dir.join("nothing.mcap"), &dir.join("bad"), &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("nothing.mcap"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
