//! Every gap in control counted (issue #26, point 1): a period the plant integrates with a held
//! voltage is a held tick whoever caused it (a missed voltage, a release the supervisor
//! skipped, a tick the plant merged), and the safe stop acts on the run of them — so a stall of
//! the supervisor itself is counted, and stops the arm when it lasts too long.

mod common;
use common::{serial, summary, supervisor, tmp};

fn run_with_stall(name: &str, ms: u32) -> (i32, String, serde_json::Value) {
    let dir = tmp("held", name);
    let (code, out, err) = supervisor(&[
        "run",
        "joint-nominal",
        "--duration",
        "2",
        "--no-plots",
        "--inject",
        &format!("supervisor-stall:at=1,ms={ms}"),
        "--out",
        dir.to_str().unwrap(),
    ]);
    let s = summary(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    (code, format!("{out}\n{err}"), s)
}

#[test]
fn a_short_supervisor_stall_is_counted_in_held_ticks_and_the_run_completes() {
    let _g = serial();
    let (code, all, s) = run_with_stall("short", 5);
    assert_eq!(code, 0, "{all}");
    assert_eq!(s["status"], "completed", "{s}");
    let t = &s["timing"];
    let n = |k: &str| t[k].as_u64().unwrap();
    // A 5 ms stop before a release: its next releases are more than a period late, skipped;
    // the plant holds the last voltage over each of those periods.
    assert!(n("skipped_ticks") >= 5, "{t}");
    assert_eq!(
        n("held_ticks"),
        n("deadline_misses") + n("skipped_ticks"),
        "held: the misses and the skipped releases: {t}"
    );
    let run = n("max_consecutive_held");
    assert!(
        (5..20).contains(&run),
        "the stall's run of held periods: {t}"
    );
    assert!(run >= n("max_consecutive_misses"), "{t}");
    assert!(all.contains("periods held (longest run"), "{all}");
}

#[test]
fn a_long_supervisor_stall_safe_stops_naming_the_supervisor() {
    let _g = serial();
    let (code, all, s) = run_with_stall("long", 50);
    assert_eq!(code, 1, "{all}");
    assert_eq!(s["status"], "safe-stop", "{s}");
    let reason = s["stop_reason"].as_str().unwrap();
    assert!(
        reason.contains("periods in a row without a new command")
            && reason.contains("the supervisor released no tick for")
            && reason.contains("supervisor-stall:at=1,ms=50"),
        "{reason}"
    );
    assert_eq!(s["brakes_engaged"], true, "the plant braked: {s}");
    assert!(
        s["timing"]["max_consecutive_held"].as_u64().unwrap() >= 20,
        "{s}"
    );
    // Not a deadline miss of a released tick: the supervisor released none.
    assert!(
        s["timing"]["deadline_misses"].as_u64().unwrap() < 20,
        "{}",
        s["timing"]
    );
}

#[test]
fn a_supervisor_stall_needs_the_supervisor_as_a_process() {
    let _g = serial();
    let dir = tmp("held", "inprocess");
    let (code, _, err) = supervisor(&[
        "run",
        "joint-nominal",
        "--mode",
        "inprocess",
        "--inject",
        "supervisor-stall:at=1,ms=5",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("supervisor-stall needs the supervisor to be a process"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
