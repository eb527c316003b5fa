//! Runs as long as a control system runs (issue 12), on real processes and files: flat memory,
//! a complete recording in lock-step, `--duration forever` ended by a signal as a normal stop,
//! and a summary on disk during the run. No test asserts a run time.

mod common;

use common::{serial, summary, tmp, EXE};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Run the supervisor to its end; exit status, stderr and the peak RSS (KiB) of it and the
/// processes it waited for (plant and controller are far smaller than the supervisor).
// The child is reaped by `wait4` (which also gives its peak RSS), not by `Child::wait`.
#[allow(clippy::zombie_processes)]
fn run_measured(args: &[&str]) -> (i32, String, i64) {
    let child = Command::new(EXE)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id() as libc::pid_t;
    let stderr = child.stderr.unwrap();
    let reader = std::thread::spawn(move || std::io::read_to_string(stderr).unwrap_or_default());
    let mut status = 0;
    // SAFETY: a zeroed rusage is a valid out-parameter; pid is our own child.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(r, pid, "wait4");
    let code = if libc::WIFEXITED(status) {
        libc::WEXITSTATUS(status)
    } else {
        -1
    };
    (code, reader.join().unwrap(), usage.ru_maxrss)
}

/// Messages per topic of a recording, from `puma-supervisor info`.
fn topic_count(mcap: &Path, topic: &str) -> u64 {
    let out = Command::new(EXE).arg("info").arg(mcap).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .find(|l| l.split_whitespace().next() == Some(topic))
        .and_then(|l| {
            l.split_whitespace()
                .filter_map(|w| w.parse::<u64>().ok())
                .next()
        })
        .unwrap_or_else(|| panic!("no {topic} in\n{text}"))
}

#[test]
fn memory_stays_flat_and_a_long_lockstep_recording_is_complete() {
    let _g = serial();
    // Peak RSS per length, the lower of two runs: the kernel's accounting of a process's
    // high-water mark varies from run to run on these shared VMs (a growth with the run's length
    // shows in both).
    let mut rss = [f64::INFINITY; 2];
    for (i, seconds) in ["60", "60", "600", "600"].into_iter().enumerate() {
        let dir = tmp("long", &format!("lockstep-{seconds}-{i}"));
        let (code, stderr, peak) = run_measured(&[
            "run",
            "joint-uncertain",
            "--mode",
            "lockstep",
            "--duration",
            seconds,
            "--no-plots",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{stderr}");
        let s = summary(&dir);
        let ticks = s["ticks"].as_u64().unwrap();
        assert_eq!(s["log_dropped"], 0, "lock-step drops nothing: {stderr}");
        assert_eq!(
            topic_count(&dir.join("run.mcap"), "/joint_states"),
            ticks,
            "every tick is in the recording"
        );
        eprintln!("lock-step {seconds} s: peak RSS {peak} KiB, {ticks} ticks");
        rss[i / 2] = rss[i / 2].min(peak as f64);
        let _ = std::fs::remove_dir_all(&dir);
    }
    assert!(
        rss[1] <= 1.2 * rss[0],
        "peak RSS grew from {} KiB (60 s) to {} KiB (600 s)",
        rss[0],
        rss[1]
    );
}

#[test]
fn a_run_forever_ends_on_sigint_as_a_normal_stop_with_its_summary_and_recording() {
    let _g = serial();
    let dir = tmp("long", "forever");
    let mut child = Command::new(EXE)
        .args([
            "run",
            "joint-nominal",
            "--duration",
            "forever",
            "--no-plots",
            "--out",
            dir.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The summary is on disk while the run goes (rewritten at least every 10 s).
    let start = Instant::now();
    let file = dir.join("summary.json");
    while !file.exists() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no summary.json during the run"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let running = summary(&dir);
    assert_eq!(running["status"], "running", "{running}");
    assert!(running["ticks"].as_u64().unwrap() > 0, "{running}");
    // SAFETY: our own child.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    let s = summary(&dir);
    // A normal stop: 0, or 3 when the realtime recorder had to drop records (said loudly).
    let expected = if s["log_dropped"].as_u64() == Some(0) {
        0
    } else {
        3
    };
    assert_eq!(status.code(), Some(expected), "{err}");
    assert_eq!(s["status"], "stopped", "{s}");
    let ticks = s["ticks"].as_u64().unwrap();
    assert!(ticks >= running["ticks"].as_u64().unwrap(), "{s}");
    assert!(s["tracking"]["rms_rad"].as_array().unwrap().len() == 6);
    // A finished recording with every tick of the run, or a loud account of what it lacks (the
    // realtime loop never waits for the writer).
    let recorded = topic_count(&dir.join("run.mcap"), "/joint_states");
    let dropped = s["log_dropped"].as_u64().unwrap();
    if dropped == 0 {
        assert_eq!(recorded, ticks, "{s}");
    } else {
        assert!(
            recorded + dropped >= ticks,
            "{recorded} recorded, {dropped} dropped: {s}"
        );
    }
}
