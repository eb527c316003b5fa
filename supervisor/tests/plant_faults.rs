//! Plant faults on purpose (issue 13, point 4): `plant-kill` and `plant-stall`, from `--inject`
//! and from `[[fault]]` tables, on the real binary with real processes. What the runs must say
//! is who did what: a dead plant applies no voltage and engages no brakes, a stalled one that
//! wakes does. Counts and invariants only, never timings.

use serde_json::Value;
use std::path::{Path, PathBuf};

mod common;
use common::{serial, summary, supervisor};

fn tmp(name: &str) -> PathBuf {
    common::tmp("plant-faults", name)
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

/// The summary's fault entry of `kind`.
fn fault<'a>(s: &'a Value, kind: &str) -> &'a Value {
    s["faults"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["kind"] == kind)
        .unwrap_or_else(|| panic!("no {kind} in {}", s["faults"]))
}

/// Every released tick decided once, by the recording's own count of its verdicts (not by the
/// accountant's totals), and no state out of order.
fn assert_every_tick_decided(s: &Value, dir: &Path) {
    assert_eq!(s["timing"]["reordered_states"], 0, "{}", s["timing"]);
    common::assert_accounted_by_the_recording(dir);
}

/// Run the supervisor; `(exit status, stdout, stderr)`.
fn run(
    scenario: &str,
    mode: &str,
    duration: &str,
    dir: &Path,
    injects: &[&str],
) -> (i32, String, String) {
    let out = dir.to_str().unwrap().to_string();
    let mut args = vec![
        "run",
        scenario,
        "--mode",
        mode,
        "--duration",
        duration,
        "--no-plots",
        "--out",
        &out,
    ];
    for inj in injects {
        args.extend(["--inject", inj]);
    }
    supervisor(&args)
}

/// A killed plant: safe stop naming the plant, no claim of V = 0 or brakes, the fault and the
/// kill in `/log`; lock-step from a `[[fault]]` table, realtime from `--inject`.
#[test]
fn a_killed_plant_leads_to_a_safe_stop_that_claims_no_brakes() {
    let _g = serial();
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/joint-uncertain.toml"),
    )
    .unwrap();
    let table_dir = tmp("kill-table");
    std::fs::create_dir_all(&table_dir).unwrap();
    let file = table_dir.join("plant-kill.toml");
    std::fs::write(
        &file,
        format!("{base}\n[[fault]]\nkind = \"plant-kill\"\nat = 1.0\n"),
    )
    .unwrap();
    let file = file.to_str().unwrap().to_string();
    for (mode, scenario, injects, origin) in [
        ("lockstep", file.as_str(), &[][..], "scenario fault[0]"),
        (
            "realtime",
            "joint-uncertain",
            &["plant-kill:at=1"][..],
            "--inject",
        ),
    ] {
        let dir = tmp(&format!("kill-{mode}"));
        let (code, out, err) = run(scenario, mode, "3", &dir, injects);
        let all = format!("{out}\n{err}");
        assert_eq!(code, 1, "{mode}: {all}");
        assert!(
            err.contains("safe stop") && err.contains("puma-plant") && err.contains("plant-kill"),
            "{mode}: {err}"
        );
        assert!(
            err.contains("nothing applies voltages any more"),
            "{mode}: {err}"
        );
        assert!(
            !all.contains("brakes engaged") && !all.contains("engaged its brakes"),
            "{mode}: a dead plant engages nothing: {all}"
        );
        let s = summary(&dir);
        assert_eq!(s["status"], "safe-stop", "{mode}");
        let reason = s["stop_reason"].as_str().unwrap();
        assert!(
            reason.contains("the plant process puma-plant")
                && reason.contains("killed by signal 9"),
            "{mode}: {reason}"
        );
        assert_eq!(s["brakes_engaged"], false, "{mode}");
        assert_every_tick_decided(&s, &dir);
        let kill = fault(&s, "plant-kill");
        assert_eq!(kill["origin"], origin, "{mode}");
        assert_eq!(kill["start_tick"], 1000, "{mode}");
        assert_eq!(kill["parameters"]["at"], "1", "{mode}");
        assert_eq!(
            kill["effect"]["recovery_time_s"], "not recovered",
            "{mode}: {kill}"
        );
        // The ticks released after the kill were never applied by anything.
        assert!(
            kill["effect"]["deadline_misses"].as_u64().unwrap() >= 1,
            "{mode}: {kill}"
        );
        // joint-uncertain's paper disturbance is a fault of the schedule too.
        let n = 1 + s["faults"]
            .as_array()
            .unwrap()
            .iter()
            .position(|f| f["kind"] == "plant-kill")
            .unwrap();
        let pid = s["processes"]["plant"].as_u64().unwrap();
        let log = log_lines(&dir.join("run.mcap"));
        let has = |needle: &str| log.iter().any(|l| l.contains(needle));
        assert!(
            has(&format!("fault {n} ({origin}) starts: plant-kill:at=1")),
            "{mode}: {log:?}"
        );
        assert!(
            has(&format!(
                "fault {n}: the supervisor kills puma-plant (pid {pid}) with SIGKILL"
            )),
            "{mode}: {log:?}"
        );
        let stop: Vec<&String> = log.iter().filter(|l| l.starts_with("safe stop")).collect();
        assert_eq!(stop.len(), 1, "{mode}: {log:?}");
        assert!(
            stop[0].contains("puma-plant") && stop[0].contains("nothing applies voltages"),
            "{mode}: {}",
            stop[0]
        );
        assert!(
            !log.iter().any(|l| l.contains("brakes engaged")),
            "{mode}: {log:?}"
        );
        // The controller was stopped in order, not by its watchdog.
        assert!(
            has("puma-controller (pid") && has("exited with status 0"),
            "{mode}: {log:?}"
        );
    }
}

/// A 5 ms stall in realtime: the run completes; the misses are counted, in `timing` and in the
/// fault's own report, and the recovery is measured.
#[test]
fn a_short_plant_stall_is_counted_as_misses_and_recovers() {
    let _g = serial();
    let dir = tmp("stall-short");
    let (code, out, err) = run(
        "joint-nominal",
        "realtime",
        "2",
        &dir,
        &["plant-stall:at=1,ms=5"],
    );
    assert_eq!(code, 0, "{out}\n{err}");
    let s = summary(&dir);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["brakes_engaged"], false);
    assert_every_tick_decided(&s, &dir);
    let t = &s["timing"];
    assert!(t["deadline_misses"].as_u64().unwrap() >= 1, "{t}");
    let stall = fault(&s, "plant-stall");
    assert_eq!(stall["origin"], "--inject");
    assert_eq!(
        (stall["start_tick"].as_u64(), stall["end_tick"].as_u64()),
        (Some(1000), Some(1005))
    );
    assert_eq!(stall["parameters"]["ms"], "5");
    let misses = stall["effect"]["deadline_misses"].as_u64().unwrap();
    assert!(misses >= 1, "{stall}");
    assert!(
        misses <= t["deadline_misses"].as_u64().unwrap(),
        "{stall}\n{t}"
    );
    assert!(
        stall["effect"]["recovery_time_s"].is_number(),
        "a 5 ms stall is recovered from: {stall}"
    );
    let log = log_lines(&dir.join("run.mcap"));
    let has = |needle: &str| log.iter().any(|l| l.contains(needle));
    assert!(
        has("fault 1 (--inject) starts: plant-stall:at=1,ms=5"),
        "{log:?}"
    );
    assert!(has("fault 1 ends: plant-stall"), "{log:?}");
    assert!(
        log.iter().any(|l| l.starts_with("deadline miss")),
        "{log:?}"
    );
    assert!(!log.iter().any(|l| l.starts_with("safe stop")), "{log:?}");
}

/// A 200 ms stall in realtime: more misses in a row than the limit, a safe stop that names the
/// stall and the silent plant; the plant, alive, confirms V = 0 and its brakes when it wakes.
#[test]
fn a_long_plant_stall_goes_to_a_safe_stop_the_waking_plant_confirms() {
    let _g = serial();
    let dir = tmp("stall-long");
    let (code, out, err) = run(
        "joint-nominal",
        "realtime",
        "3",
        &dir,
        &["plant-stall:at=1,ms=200"],
    );
    assert_eq!(code, 1, "{out}\n{err}");
    let s = summary(&dir);
    assert_eq!(s["status"], "safe-stop");
    let reason = s["stop_reason"].as_str().unwrap();
    assert!(
        reason.contains("consecutive deadline misses")
            && reason.contains("the plant has answered no tick since tick")
            && reason.contains("plant-stall:at=1,ms=200"),
        "{reason}"
    );
    assert_eq!(s["brakes_engaged"], true, "the plant woke and braked");
    assert!(
        err.contains("the plant set V = 0 and engaged its brakes"),
        "{err}"
    );
    assert_every_tick_decided(&s, &dir);
    let limit = 20; // realtime.max_consecutive_misses of the shipped scenarios
    let t = &s["timing"];
    assert!(
        t["max_consecutive_misses"].as_u64().unwrap() >= limit,
        "{t}"
    );
    let stall = fault(&s, "plant-stall");
    assert!(
        stall["effect"]["deadline_misses"].as_u64().unwrap() >= limit,
        "{stall}"
    );
    assert_eq!(stall["effect"]["recovery_time_s"], "not recovered");
    let log = log_lines(&dir.join("run.mcap"));
    let stop: Vec<&String> = log.iter().filter(|l| l.starts_with("safe stop")).collect();
    assert_eq!(stop.len(), 1, "{log:?}");
    assert!(
        stop[0].contains("the plant set V = 0 and engaged its brakes"),
        "{}",
        stop[0]
    );
    // Both children stopped in order (neither watchdog took the stall for a hung supervisor).
    for who in ["puma-plant", "puma-controller"] {
        assert!(
            log.iter()
                .any(|l| l.starts_with(who) && l.ends_with("exited with status 0")),
            "{who}: {log:?}"
        );
    }
}

/// In lock-step there is no deadline: a stall longer than the children's default watchdog
/// (1 s) only slows the run down. The controller, woken by nobody meanwhile, must not take it
/// for a hung supervisor.
#[test]
fn a_lockstep_plant_stall_longer_than_the_watchdog_completes() {
    let _g = serial();
    let dir = tmp("stall-lockstep");
    let (code, out, err) = run(
        "joint-nominal",
        "lockstep",
        "2",
        &dir,
        &["plant-stall:at=1,ms=1500"],
    );
    assert_eq!(code, 0, "{out}\n{err}");
    let s = summary(&dir);
    assert_eq!(s["status"], "completed");
    assert_every_tick_decided(&s, &dir);
    assert_eq!(s["timing"]["ticks_released"], 2000);
    assert_eq!(fault(&s, "plant-stall")["effect"]["deadline_misses"], 0);
    let log = log_lines(&dir.join("run.mcap"));
    for who in ["puma-plant", "puma-controller"] {
        assert!(
            log.iter()
                .any(|l| l.starts_with(who) && l.ends_with("exited with status 0")),
            "{who}: {log:?}"
        );
    }
}

/// Bad plant faults: exit status 2, one message naming the key and what is accepted, nothing
/// written; in-process (no processes) they are refused.
#[test]
fn bad_plant_faults_are_refused_naming_the_key() {
    let _g = serial();
    let dir = tmp("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/joint-nominal.toml"),
    )
    .unwrap();
    let table = dir.join("table.toml");
    std::fs::write(
        &table,
        format!("{base}\n[[fault]]\nkind = \"plant-stall\"\nat = 1.0\nms = 5\njoint = 2\n"),
    )
    .unwrap();
    let table = table.to_str().unwrap().to_string();
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (
            vec!["--inject", "plant-stall:at=1"],
            vec![
                "--inject",
                "ms",
                "missing",
                "accepted: ms, > 0 and <= 10000",
            ],
        ),
        (
            vec!["--inject", "plant-stall:at=1,ms=0"],
            vec!["--inject", "ms", "out of range", "> 0 and <= 10000"],
        ),
        (
            vec!["--inject", "plant-stall:at=1,ms=soon"],
            vec!["--inject", "ms", "not a number"],
        ),
        (
            vec!["--inject", "plant-stall:ms=5"],
            vec!["--inject", "at", "missing", "accepted: s, >= 0"],
        ),
        (
            vec!["--inject", "plant-kill:at=1,ms=5"],
            vec![
                "--inject",
                "ms",
                "unknown key for plant-kill",
                "accepted: at",
            ],
        ),
        (
            vec!["--inject", "plant-kill:at=-2"],
            vec!["--inject", "at", "out of range", "accepted: s, >= 0"],
        ),
        (
            vec!["--inject", "plant-kill:at=99"],
            vec![
                "--inject",
                "plant-kill starts at 99 s, after the end of the run",
            ],
        ),
        (
            vec!["--inject", "plant-explode:at=1"],
            vec!["--inject", "kind", "plant-kill, plant-stall"],
        ),
        (
            vec!["--mode", "inprocess", "--inject", "plant-kill:at=1"],
            vec![
                "plant-kill needs the plant to be a process",
                "--mode realtime or --mode lockstep",
            ],
        ),
        (
            vec!["--mode", "inprocess", "--inject", "plant-stall:at=1,ms=5"],
            vec![
                "plant-stall needs the plant to be a process",
                "--mode realtime or --mode lockstep",
            ],
        ),
    ];
    let out_dir = dir.join("out");
    let out_s = out_dir.to_str().unwrap().to_string();
    let mut all = cases
        .into_iter()
        .map(|(extra, needles)| {
            let mut args = vec!["run", "joint-nominal", "--out", &out_s];
            args.extend(extra);
            (args, needles)
        })
        .collect::<Vec<_>>();
    all.push((
        vec!["run", &table, "--out", &out_s],
        vec![
            "table.toml",
            "fault[0].joint",
            "unknown key for plant-stall",
            "accepted: at, ms",
        ],
    ));
    for (args, needles) in all {
        let (code, stdout, stderr) = supervisor(&args);
        assert_eq!(code, 2, "{args:?}\nstdout: {stdout}\nstderr: {stderr}");
        for n in &needles {
            assert!(stderr.contains(n), "{args:?}: {n:?} not in: {stderr}");
        }
        assert!(
            stderr.lines().filter(|l| !l.trim().is_empty()).count() <= 3,
            "{args:?}: one message, got: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(!out_dir.exists(), "{args:?}: bad input must write nothing");
    }
    // `puma-supervisor faults` lists both, with their keys and an example.
    let (code, out, _) = supervisor(&["faults"]);
    assert_eq!(code, 0);
    for needle in [
        "plant-kill: the supervisor kills the plant process",
        "plant-stall: the plant process stops answering",
        "--inject plant-kill:at=2",
        "--inject plant-stall:at=2,ms=5",
    ] {
        assert!(out.contains(needle), "{needle:?} not in:\n{out}");
    }
}
