//! Hand-off modes (`--handoff`, `realtime.handoff`) on the real stack: a timed-poll run is
//! accounted and recorded like an event run, says which mode ran, and replays bit for bit;
//! bad modes and layouts are bad input. No timing assertions.

mod common;
use common::{assert_accounted_by_the_recording, run_metadata, serial, summary, supervisor, tmp};

#[test]
fn a_timed_poll_run_says_so_polls_and_replays_identically() {
    let _g = serial();
    let dir = tmp("handoff", "timed-poll");
    let out = dir.to_str().unwrap();
    let (code, stdout, stderr) = supervisor(&[
        "run",
        "joint-uncertain",
        "--handoff",
        "timed-poll",
        "--duration",
        "2",
        "--no-plots",
        // A host stall of this shared VM must not end the run: this test is about the mode.
        "--set",
        "realtime.max_consecutive_misses=100000",
        "--out",
        out,
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let s = summary(&dir);
    assert_eq!(s["status"], "completed", "{s}");
    let t = &s["timing"];
    assert_eq!(t["handoff"], "timed-poll", "{t}");
    let plant = t["poll_us_per_tick"]["plant"].as_f64().unwrap();
    let controller = t["poll_us_per_tick"]["controller"].as_f64().unwrap();
    assert!(plant > 0.0, "the plant polled: {t}");
    assert!(controller > 0.0, "the controller polled for its state: {t}");
    assert_accounted_by_the_recording(&dir);
    // The recording names the mode, and replays: the same commands from the same states.
    let mcap = dir.join("run.mcap");
    let meta = run_metadata(&mcap);
    assert_eq!(meta.get("handoff").map(String::as_str), Some("timed-poll"));
    let (rc, so, se) = supervisor(&["replay", mcap.to_str().unwrap(), "--no-plots"]);
    assert_eq!(rc, 0, "replay of a timed-poll recording: {so}\n{se}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_event_semaphore_run_says_so_accounts_every_tick_and_replays_identically() {
    let _g = serial();
    let dir = tmp("handoff", "event-semaphore");
    let (code, stdout, stderr) = supervisor(&[
        "run",
        "joint-uncertain",
        "--handoff",
        "event-semaphore",
        "--duration",
        "2",
        "--no-plots",
        "--set",
        "realtime.max_consecutive_misses=100000",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let s = summary(&dir);
    assert_eq!(s["status"], "completed", "{s}");
    let t = &s["timing"];
    assert_eq!(t["handoff"], "event-semaphore", "{t}");
    // Waits on a semaphore, polls nothing.
    assert_eq!(t["poll_us_per_tick"]["plant"].as_f64(), Some(0.0), "{t}");
    assert!(t["ticks_released"].as_u64().unwrap() > 0, "{t}");
    assert_accounted_by_the_recording(&dir);
    let mcap = dir.join("run.mcap");
    let meta = run_metadata(&mcap);
    assert_eq!(
        meta.get("handoff").map(String::as_str),
        Some("event-semaphore")
    );
    let (rc, so, se) = supervisor(&["replay", mcap.to_str().unwrap(), "--no-plots"]);
    assert_eq!(rc, 0, "replay of an event-semaphore recording: {so}\n{se}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_default_run_waits_on_semaphore_events_says_so_and_does_not_poll() {
    let _g = serial();
    let dir = tmp("handoff", "event");
    // The default.
    let (code, stdout, stderr) = supervisor(&[
        "run",
        "joint-nominal",
        "--duration",
        "1",
        "--no-plots",
        "--set",
        "realtime.max_consecutive_misses=100000",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let t = &summary(&dir)["timing"];
    assert_eq!(t["handoff"], "event-semaphore", "{t}");
    assert_eq!(t["poll_us_per_tick"]["plant"].as_f64(), Some(0.0), "{t}");
    assert_eq!(
        t["poll_us_per_tick"]["controller"].as_f64(),
        Some(0.0),
        "{t}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_modes_and_layouts_are_bad_input() {
    let _g = serial();
    let dir = tmp("handoff", "bad");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out");
    let (code, _, stderr) = supervisor(&[
        "run",
        "joint-nominal",
        "--handoff",
        "carrier-pigeon",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("--handoff") && stderr.contains("timed-poll"),
        "{stderr}"
    );
    // A layout timed polling cannot use: the plant and the controller on one core.
    let file = dir.join("shared-core.toml");
    std::fs::write(
        &file,
        "duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[realtime]\ncore_supervisor = 0\ncore_plant = 1\ncore_controller = 1\n",
    )
    .unwrap();
    let (code, _, stderr) = supervisor(&[
        "run",
        file.to_str().unwrap(),
        "--handoff",
        "timed-poll",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("shared-core.toml") && stderr.contains("realtime.core_plant"),
        "{stderr}"
    );
    // In the file: a poll window of a whole period.
    std::fs::write(
        &file,
        "duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[realtime]\nhandoff = \"timed-poll\"\npoll_window_us = 1000\n",
    )
    .unwrap();
    let (code, _, stderr) = supervisor(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("realtime.poll_window_us"), "{stderr}");
    assert!(!out.exists(), "no run folder for bad input");
    let _ = std::fs::remove_dir_all(&dir);
}
