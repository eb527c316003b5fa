//! Placement (issue #26, point 5): every thread of a run that is not the loop — the recorder,
//! the live server, the dead-node scan — runs on the cores the *effective* hand-off leaves free,
//! and `summary.json` says where each one ran (`timing.rt.threads`).

mod common;
use common::{serial, summary, supervisor, tmp};
use serde_json::Value;

/// The cores this test may run on (the supervisor it starts inherits them).
fn available() -> Vec<usize> {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .unwrap()
        .trim()
        .to_string();
    let mut cpus = Vec::new();
    for part in line.split(',') {
        match part.split_once('-') {
            Some((a, b)) => cpus.extend(a.parse::<usize>().unwrap()..=b.parse().unwrap()),
            None => cpus.push(part.parse().unwrap()),
        }
    }
    cpus
}

/// A 1 s run of `joint-nominal` with `extra` arguments: its `summary.json` and stdout.
fn run_1s(name: &str, extra: &[&str]) -> (Value, String) {
    let dir = tmp("placement", name);
    let mut args = vec![
        "run",
        "joint-nominal",
        "--duration",
        "1",
        "--no-plots",
        "--set",
        "realtime.max_consecutive_misses=100000",
        "--out",
        dir.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let (code, out, err) = supervisor(&args);
    assert_eq!(code, 0, "{out}\n{err}");
    let s = summary(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    (s, out)
}

/// A 1 s realtime run served live, with `extra` arguments; its `timing.rt.threads`.
fn threads_of(name: &str, extra: &[&str]) -> Value {
    let mut args = vec!["--live", "127.0.0.1:0"];
    args.extend_from_slice(extra);
    run_1s(name, &args).0["timing"]["rt"]["threads"].clone()
}

fn cpus(threads: &Value, name: &str) -> Vec<usize> {
    threads[name]["cpus"]
        .as_array()
        .unwrap_or_else(|| panic!("timing.rt.threads.{name} missing: {threads}"))
        .iter()
        .map(|c| c.as_u64().unwrap() as usize)
        .collect()
}

/// The cores the side threads must be on when the loop takes `control`: the others, or all of
/// them when the loop takes every one (never the loop's cores alone).
fn expected_side(control: &[usize]) -> Vec<usize> {
    let all = available();
    let side: Vec<usize> = all
        .iter()
        .copied()
        .filter(|c| !control.contains(c))
        .collect();
    if side.is_empty() {
        all
    } else {
        side
    }
}

fn assert_side_threads(threads: &Value, control: &[usize]) {
    let side = expected_side(control);
    for name in ["recorder", "live", "dead-node-scan"] {
        assert_eq!(cpus(threads, name), side, "{name}: {threads}");
    }
}

#[test]
fn side_threads_leave_the_loop_its_core() {
    let _g = serial();
    assert!(
        available().contains(&1),
        "this test needs core 1 (the default control core): {:?}",
        available()
    );
    let t = threads_of("default", &[]);
    // The default hand-off: supervisor, plant and controller on core 1.
    assert_eq!(cpus(&t, "loop"), vec![1], "{t}");
    assert_side_threads(&t, &[1]);
}

#[test]
fn side_threads_follow_the_hand_off_given_on_the_command_line() {
    let _g = serial();
    // `timed-poll`: the plant polls on core 0, supervisor and controller on core 1. The
    // scenario says `event-semaphore` (core 1 only): the side threads must not land on the
    // plant's polling core on the strength of the scenario's hand-off.
    let t = threads_of("timed-poll", &["--handoff", "timed-poll"]);
    assert_eq!(cpus(&t, "loop"), vec![1], "{t}");
    assert_side_threads(&t, &[0, 1]);
}

/// A 1 s run with `extra` arguments: its `timing.rt` and the `rt:` line it printed.
fn rt_of(name: &str, extra: &[&str]) -> (Value, String) {
    let (s, out) = run_1s(name, extra);
    let line = out
        .lines()
        .find(|l| l.starts_with("rt: "))
        .unwrap_or_else(|| panic!("no rt: line in {out}"))
        .to_string();
    (s["timing"]["rt"].clone(), line)
}

#[test]
fn keep_awake_spins_at_sched_idle_on_the_control_core_only_when_asked_or_useful() {
    let _g = serial();
    // On: a SCHED_IDLE thread on the control core (core 1), said in summary.json and the line.
    let (rt, line) = rt_of("keep-awake-on", &["--keep-awake", "on"]);
    let k = &rt["keep_awake"];
    assert_eq!(k["on"], true, "{rt}");
    assert_eq!(k["cpus"], serde_json::json!([1]), "{rt}");
    assert!(line.contains("keep_awake on (cpu 1"), "{line}");
    let t = &rt["threads"]["keep-awake-1"];
    assert_eq!(t["policy"], "SCHED_IDLE", "{rt}");
    assert_eq!(t["cpus"], serde_json::json!([1]), "{rt}");
    // Off: none.
    let (rt, line) = rt_of("keep-awake-off", &["--keep-awake", "off"]);
    assert_eq!(rt["keep_awake"]["on"], false, "{rt}");
    assert!(rt["threads"].get("keep-awake-1").is_none(), "{rt}");
    assert!(line.contains("keep_awake off"), "{line}");
    // Auto: on exactly where idle is a halt the stack cannot switch off another way.
    let (rt, _) = rt_of("keep-awake-auto", &[]);
    let driver = std::fs::read_to_string("/sys/devices/system/cpu/cpuidle/current_driver")
        .map(|d| d.trim().to_string())
        .unwrap_or_default();
    let halt = driver.is_empty()
        || driver == "none"
        || driver == "haltpoll"
        || std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/cpu_dma_latency")
            .is_err();
    assert_eq!(rt["keep_awake"]["on"], halt, "{rt}");
    // Lock-step never: no deadline.
    let (rt, _) = rt_of(
        "keep-awake-lockstep",
        &["--mode", "lockstep", "--keep-awake", "on"],
    );
    assert_eq!(rt["keep_awake"]["on"], false, "{rt}");
    assert!(
        rt["keep_awake"]["why"]
            .as_str()
            .unwrap()
            .contains("lock-step"),
        "{rt}"
    );
}

#[test]
fn a_lock_step_run_keeps_every_thread_off_the_realtime_core() {
    let _g = serial();
    // Lock-step pins its processes to the first core the realtime loop leaves (core 0 on the
    // default layout); its recorder, live server and scan go there too, never onto core 1.
    let t = threads_of("lockstep", &["--mode", "lockstep"]);
    for name in ["loop", "recorder", "live", "dead-node-scan"] {
        assert_eq!(cpus(&t, name), vec![0], "{name}: {t}");
    }
}
