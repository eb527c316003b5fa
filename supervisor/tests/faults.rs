//! Fault injection and bad input (fault issue, points 6-7), on real processes (lock-step unless
//! said otherwise) and real MCAP files. No timing assertions.

use serde_json::Value;
use std::path::{Path, PathBuf};

mod common;
use common::{serial, summary, supervisor};

fn tmp(name: &str) -> PathBuf {
    common::tmp("faults", name)
}

/// Run `scenario` in `mode` for 2 s with `injects`, into `dir`; the run must complete.
fn run_with(scenario: &str, mode: &str, dir: &Path, injects: &[&str]) {
    let out = dir.to_str().unwrap().to_string();
    let mut args = vec![
        "run",
        scenario,
        "--mode",
        mode,
        "--duration",
        "2",
        "--no-plots",
        "--out",
        &out,
    ];
    for inj in injects {
        args.extend(["--inject", inj]);
    }
    let (code, o, e) = supervisor(&args);
    assert_eq!(code, 0, "{o}\n{e}");
}

/// (log_time, payload) of every message on `topic`.
fn topic(path: &Path, topic: &str) -> Vec<(u64, Value)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == topic)
        .map(|m| (m.log_time, serde_json::from_slice(&m.data).unwrap()))
        .collect()
}

fn log_lines(path: &Path) -> Vec<String> {
    topic(path, "/log")
        .into_iter()
        .map(|(_, v)| v["message"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn a_step_on_joint_2_acts_on_exactly_its_ticks_and_the_ansmc_recovers() {
    let _g = serial();
    let dir = tmp("step");
    let (code, out, err) = supervisor(&[
        "run",
        "joint-nominal",
        "--mode",
        "lockstep",
        "--duration",
        "4",
        "--no-plots",
        "--inject",
        "disturbance:joint=2,profile=step,amp=15,start=2,end=3",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}\n{err}");
    let d = topic(&dir.join("run.mcap"), "/plant/disturbance");
    assert_eq!(d.len(), 4000);
    for (k, (_, v)) in d.iter().enumerate() {
        let d: Vec<f64> = v["d"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let expected = if (2000..3000).contains(&k) { 15.0 } else { 0.0 };
        assert_eq!(d[1], expected, "tick {k}");
        for (j, x) in d.iter().enumerate() {
            if j != 1 {
                assert_eq!(*x, 0.0, "tick {k} joint {}", j + 1);
            }
        }
    }
    let s = summary(&dir);
    let f = &s["faults"][0];
    assert_eq!(f["kind"], "disturbance");
    assert_eq!(
        (f["start_tick"].as_u64(), f["end_tick"].as_u64()),
        (Some(2000), Some(3000))
    );
    assert_eq!(f["parameters"]["amp"], "15");
    assert!(
        f["effect"]["recovery_time_s"].is_number(),
        "the ANSMC recovers: {f}"
    );
    assert!(f["effect"]["peak_error_worst_rad"].as_f64().unwrap() > 0.0);
    let log = log_lines(&dir.join("run.mcap"));
    assert!(
        log.iter()
            .any(|l| l.contains("fault 1 (--inject) starts: disturbance")),
        "{log:?}"
    );
    assert!(log.iter().any(|l| l.contains("fault 1 ends")), "{log:?}");
}

#[test]
fn a_killed_controller_leads_to_safe_stop() {
    let _g = serial();
    let dir = tmp("kill");
    let (code, out, err) = supervisor(&[
        "run",
        "joint-uncertain",
        "--mode",
        "lockstep",
        "--duration",
        "3",
        "--no-plots",
        "--inject",
        "controller-kill:at=1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{out}\n{err}");
    assert!(
        err.contains("safe stop") && err.contains("puma-controller"),
        "{err}"
    );
    // The plant is alive: it set V = 0 and engaged its brakes, and confirmed it.
    assert!(
        err.contains("the plant set V = 0 and engaged its brakes"),
        "{err}"
    );
    let s = summary(&dir);
    assert_eq!(s["status"], "safe-stop");
    assert_eq!(s["brakes_engaged"], true);
    assert!(
        s["stop_reason"]
            .as_str()
            .unwrap()
            .contains(": controller-kill at t = 1.000 s)"),
        "{s}"
    );
    let kill = s["faults"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["kind"] == "controller-kill")
        .unwrap();
    assert_eq!(kill["effect"]["recovery_time_s"], "not recovered");
    assert!(
        kill["effect"]["deadline_misses"].as_u64().unwrap() >= 1,
        "{kill}"
    );
    let log = log_lines(&dir.join("run.mcap"));
    assert!(
        log.iter().any(|l| l.starts_with("safe stop")
            && l.ends_with("the plant set V = 0 and engaged its brakes")),
        "{log:?}"
    );
    assert!(
        log.iter()
            .any(|l| l.starts_with("fault 2: the supervisor kills puma-controller (pid")),
        "{log:?}"
    );
    // In-process there is no controller process to kill: bad input.
    let (code, _, err) = supervisor(&[
        "run",
        "joint-uncertain",
        "--mode",
        "inprocess",
        "--inject",
        "controller-kill:at=1",
        "--out",
        dir.join("x").to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("controller-kill needs the controller to be a process")
            && err.contains("--mode realtime or --mode lockstep"),
        "{err}"
    );
}

#[test]
fn bad_voltages_are_rejected_or_saturated_and_the_state_stays_finite() {
    let _g = serial();
    for (value, rejected) in [("nan", 1), ("inf", 1), ("-inf", 1), ("1e6", 0)] {
        let dir = tmp(&format!("corrupt-{value}"));
        let inject = format!("voltage-corrupt:value={value},at=1");
        let (code, out, err) = supervisor(&[
            "run",
            "joint-uncertain",
            "--mode",
            "lockstep",
            "--duration",
            "2",
            "--no-plots",
            "--inject",
            &inject,
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{out}\n{err}");
        let s = summary(&dir);
        assert_eq!(s["voltages_rejected"], rejected, "{value}");
        let path = dir.join("run.mcap");
        for (_, v) in topic(&path, "/joint_states") {
            for j in v["joints"].as_array().unwrap() {
                assert!(
                    j["position"].as_f64().unwrap().is_finite()
                        && j["velocity"].as_f64().unwrap().is_finite()
                );
            }
        }
        let control = topic(&path, "/control");
        let at = &control[1000].1;
        if rejected == 1 {
            // Logged as null (JSON has no NaN), rejected by the plant, which held the last voltage.
            assert!(
                at["v_cmd"].as_array().unwrap().iter().all(|x| x.is_null()),
                "{at}"
            );
            let log = log_lines(&path);
            assert!(
                log.iter()
                    .any(|l| l.contains("rejected 1 non-finite voltage")),
                "{log:?}"
            );
            assert_eq!(control[1001].1["v_applied"], control[1000].1["v_applied"]);
        } else {
            // A finite but absurd voltage saturates at the limit for that step.
            let next = &control[1001].1;
            assert!(
                next["saturated"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .all(|x| x == true),
                "{next}"
            );
            assert!(next["v_applied"]
                .as_array()
                .unwrap()
                .iter()
                .all(|x| x.as_f64().unwrap() == 40.0));
        }
        assert!(s["tracking"]["rms_rad"]
            .as_array()
            .unwrap()
            .iter()
            .all(|x| x.as_f64().unwrap().is_finite()));
    }
}

#[test]
fn the_same_faults_and_seed_reproduce_bit_for_bit() {
    let _g = serial();
    let injects = [
        "disturbance:joint=all,profile=noise,amp=3,freq=30,start=0.5,end=1.5",
        "voltage-drop:share=0.3,start=0.8,end=1.2,seed=11",
        "voltage-delay:ticks=2,start=1.3,end=1.6",
        "payload:mass=1.5,at=1.7",
    ];
    let mut runs = Vec::new();
    for i in 0..2 {
        let dir = tmp(&format!("repeat-{i}"));
        run_with("butterfly-uncertain", "lockstep", &dir, &injects);
        runs.push(dir);
    }
    let (a, b) = (summary(&runs[0]), summary(&runs[1]));
    for key in ["tracking", "control", "faults"] {
        assert_eq!(a[key], b[key], "{key} differs between two identical runs");
    }
    for t in ["/joint_states", "/control", "/plant/disturbance"] {
        let (x, y) = (
            topic(&runs[0].join("run.mcap"), t),
            topic(&runs[1].join("run.mcap"), t),
        );
        assert_eq!(x, y, "{t} differs");
    }
    // And the in-process runner, with the same schedule, gives the same numbers.
    let dir = tmp("repeat-inprocess");
    run_with("butterfly-uncertain", "inprocess", &dir, &injects);
    let c = summary(&dir);
    assert_eq!(a["tracking"], c["tracking"]);
    assert_eq!(a["control"], c["control"]);
}

#[test]
fn a_realtime_stall_is_counted_as_deadline_misses() {
    let _g = serial();
    let dir = tmp("stall");
    let (code, out, err) = supervisor(&[
        "run",
        "joint-nominal",
        "--duration",
        "2",
        "--no-plots",
        "--inject",
        "controller-stall:at=1,ms=8",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}\n{err}");
    let s = summary(&dir);
    let t = &s["timing"];
    let n = |k: &str| t[k].as_u64().unwrap();
    assert!(n("deadline_misses") >= 1, "{t}");
    common::assert_accounted_by_the_recording(&dir);
    let log = log_lines(&dir.join("run.mcap"));
    assert!(
        log.iter().any(|l| l.starts_with("deadline miss")),
        "{log:?}"
    );
    assert!(
        log.iter().any(|l| l.contains("controller-stall")),
        "{log:?}"
    );
}

/// Every kind of bad input: exit status 2, one message naming the file or flag, the key and what
/// is accepted; no panic, no backtrace, no child process, nothing written.
#[test]
fn bad_input_is_refused_with_exit_status_2_and_a_clear_message() {
    let _g = serial();
    let dir = tmp("bad-input");
    std::fs::create_dir_all(&dir).unwrap();
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/joint-nominal.toml"),
    )
    .unwrap();
    let file = |name: &str, text: String| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let syntax = file("syntax.toml", base.replace("[plant]", "[plant"));
    let unknown = file(
        "unknown.toml",
        base.replace("[plant]", "[plant]\nfriction_boost = 2"),
    );
    let wrong_type = file(
        "type.toml",
        base.replace("duration_s = 8.0", "duration_s = \"eight\""),
    );
    let negative = file(
        "negative.toml",
        base.replace("duration_s = 8.0", "duration_s = -8.0"),
    );
    let zero_step = file("step.toml", base.replace("dt_s = 0.001", "dt_s = 0.0"));
    let nan_gain = file("nan.toml", base.replace("d = 200.0", "d = nan"));
    let neg_gain = file(
        "neg.toml",
        base.replace("lambda = 40.0\nd", "lambda = -40.0\nd"),
    );
    let eta = file("eta.toml", base.replace("eta = 20.0", "eta = 400.0"));
    let profile = file(
        "profile.toml",
        format!("{base}\n[[fault]]\nkind = \"disturbance\"\njoint = 2\nprofile = \"square\"\n"),
    );
    let joint = file(
        "joint.toml",
        format!("{base}\n[[fault]]\nkind = \"disturbance\"\njoint = 9\nprofile = \"step\"\n"),
    );
    let missing = dir
        .join("does-not-exist.toml")
        .to_str()
        .unwrap()
        .to_string();
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (
            vec!["run", &missing],
            vec!["does-not-exist.toml", "no such file"],
        ),
        (
            vec!["run", &syntax],
            vec!["syntax.toml", "TOML syntax error"],
        ),
        (
            vec!["run", &unknown],
            vec![
                "unknown.toml",
                "plant.friction_boost",
                "unknown field",
                "expected one of",
            ],
        ),
        (
            vec!["run", &wrong_type],
            vec!["type.toml", "duration_s", "invalid type"],
        ),
        (
            vec!["run", &negative],
            vec!["negative.toml", "duration_s", "accepted > 0"],
        ),
        (
            vec!["run", &zero_step],
            vec!["step.toml", "dt_s", "accepted 0.0001 to 0.01 s"],
        ),
        (
            vec!["run", &nan_gain],
            vec![
                "nan.toml",
                "controller.ansmc.d",
                "accepted a finite number > 0",
            ],
        ),
        (
            vec!["run", &neg_gain],
            vec![
                "neg.toml",
                "controller.ansmc.lambda",
                "accepted a finite number > 0",
            ],
        ),
        (
            vec!["run", &eta],
            vec![
                "eta.toml",
                "controller.ansmc.eta",
                "stability limit",
                "accepted eta <",
            ],
        ),
        (
            vec!["run", &profile],
            vec!["profile.toml", "fault[0].profile", "accepted: paper"],
        ),
        (
            vec!["run", &joint],
            vec!["joint.toml", "fault[0].joint", "accepted: 1..6 or all"],
        ),
        (
            vec!["run", "joint-nominal", "--duration", "0"],
            vec!["--duration", "accepted > 0"],
        ),
        (
            vec!["run", "joint-nominal", "--inject", "disturbance:joint=2"],
            vec!["--inject", "profile", "missing"],
        ),
        (
            vec!["run", "joint-nominal", "--inject", "disturbance"],
            vec!["--inject", "KIND:key=value"],
        ),
        (
            vec![
                "run",
                "joint-nominal",
                "--inject",
                "disturbance:joint=2,profile=wave",
            ],
            vec!["--inject", "profile", "accepted: paper"],
        ),
        (
            vec![
                "run",
                "joint-nominal",
                "--inject",
                "disturbance:joint=0,profile=step",
            ],
            vec!["--inject", "joint", "accepted: 1..6 or all"],
        ),
        (
            vec!["run", "joint-nominal", "--inject", "warp:at=1"],
            vec!["--inject", "kind", "accepted: disturbance"],
        ),
        (
            vec!["run", "joint-nominal", "--inject", "controller-kill:at=99"],
            vec!["--inject", "after the end of the run"],
        ),
        (
            vec!["run", "joint-nominal", "--out", "/proc/puma-cannot-write"],
            vec!["--out", "cannot be written"],
        ),
        (
            vec!["run", "joint-nominal", "--mode", "warp"],
            vec!["--mode", "possible values"],
        ),
        (vec!["info", &missing], vec!["does-not-exist.toml"]),
    ];
    for (args, needles) in cases {
        let out_dir = dir.join("out");
        let mut full = args.clone();
        let out_s = out_dir.to_str().unwrap().to_string();
        if !args.contains(&"--out") && args[0] == "run" {
            full.extend(["--out", &out_s]);
        }
        let (code, stdout, stderr) = supervisor(&full);
        assert_eq!(
            code, 2,
            "{args:?}: exit status\nstdout: {stdout}\nstderr: {stderr}"
        );
        for n in &needles {
            assert!(stderr.contains(n), "{args:?}: {n:?} not in: {stderr}");
        }
        assert!(
            !stderr.contains("panicked")
                && !stderr.contains("backtrace")
                && !stderr.contains("RUST_BACKTRACE"),
            "{args:?}: {stderr}"
        );
        assert!(
            stderr.lines().filter(|l| !l.trim().is_empty()).count() <= 3,
            "{args:?}: one message, got: {stderr}"
        );
        assert!(!out_dir.exists(), "{args:?}: bad input must write nothing");
    }
}
