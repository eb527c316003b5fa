//! The three-process stack on real processes and real iceoryx2 shared memory (processes issue,
//! point 11). No timing assertions: counts, invariants, `seq` integrity, exit statuses.

use puma_messages::ControllerKind;
use puma_record::outcome::Outcome;
use puma_record::record::{RunMeta, RunRecord, TickRecord};
use puma_record::schedule::Schedule;
use puma_recording::mcap_log::LogSender;
use puma_runtime::rt::{RtOverrides, RtPlan};
use puma_scenario::{ControllerChoice, Handoff, Scenario};
use puma_stack::inprocess;
use puma_stack::processes::{self as stack, ProcessMode, StackConfig, StopFlag};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{serial, summary, EXE};

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(format!("{name}.toml"))
}

fn scenario(name: &str, duration: f64) -> Scenario {
    Scenario::load(&scenario_path(name))
        .unwrap()
        .with_duration(duration, "test")
        .unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = common::tmp("test", name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn config(s: &Scenario, mode: ProcessMode, controller: ControllerChoice) -> StackConfig {
    StackConfig {
        mode,
        controller,
        rt: RtPlan::from_scenario(s, &RtOverrides::default()),
        scenario_file: s.path.clone(),
        attach: None,
        connect_timeout: Duration::from_secs(20),
        verbose: false,
        wake_lead_us: s.realtime.wake_lead_us,
        bin_dir: None,
        run_id: None,
        progress: None,
        external: None,
        remote: None,
        remote_external: false,
    }
}

/// A sink that keeps every tick of a run of `s`.
fn record_of(s: &Scenario) -> RunRecord {
    RunRecord::with_capacity(
        RunMeta::of(s, ControllerKind::Ansmc, "test"),
        s.ticks() as usize,
    )
}

/// A tick's physics and control, without the timestamps and compute times of a process run.
fn physics(t: &TickRecord) -> impl PartialEq + std::fmt::Debug {
    let v = t.voltage.map(|v| {
        (
            v.seq,
            v.controller,
            v.v,
            v.sigma,
            v.u_eq,
            v.corrective,
            v.weight_norm,
        )
    });
    let s = &t.state;
    (
        (
            t.tick.seq,
            t.tick.q_d,
            t.tick.qd_d,
            t.tick.qdd_d,
            t.tick.x_d,
        ),
        (
            s.seq,
            s.applied_voltage_seq,
            s.flags,
            s.saturated_mask,
            s.q,
            s.qd,
        ),
        (s.v_applied, s.tau_motor, s.disturbance),
        v,
    )
}

fn assert_same_physics(a: &RunRecord, b: &RunRecord, what: &str) {
    assert_eq!(a.ticks.len(), b.ticks.len(), "{what}: tick count");
    for (x, y) in a.ticks.iter().zip(&b.ticks) {
        assert_eq!(
            physics(x),
            physics(y),
            "{what}: tick {} differs",
            x.tick.seq
        );
    }
}

#[test]
fn lockstep_reproduces_the_in_process_run_bit_for_bit() {
    let _g = serial();
    for (name, c) in [
        ("joint-uncertain", ControllerChoice::Ansmc),
        ("butterfly-uncertain", ControllerChoice::Ansmc),
        ("joint-nominal", ControllerChoice::Smc),
    ] {
        let s = scenario(name, 1.5);
        let run = stack::run(
            &s,
            &config(&s, ProcessMode::Lockstep, c),
            &StopFlag::default(),
            &LogSender::disabled(),
            &Schedule::build(&s, &[]),
            record_of(&s),
        )
        .unwrap();
        assert_eq!(run.outcome, Outcome::Completed);
        let reference = inprocess::run(&s, c).unwrap();
        assert_same_physics(&run.accountant.sink, &reference, name);
        assert_eq!(run.accountant.deadline_misses, 0);
        assert_eq!(run.accountant.voltages_applied, run.accountant.released);
    }
}

#[test]
fn a_realtime_run_accounts_for_every_tick() {
    for handoff in Handoff::ALL {
        realtime_run_accounts_for_every_tick(handoff);
    }
}

fn realtime_run_accounts_for_every_tick(handoff: Handoff) {
    let _g = serial();
    let mut s = scenario("joint-uncertain", 2.0);
    // Host stalls of tens of ms happen on this VM; this test is about accounting, not about
    // surviving them, so a long miss run must not end it.
    s.realtime.max_consecutive_misses = 100_000;
    let mut cfg = config(&s, ProcessMode::Realtime, ControllerChoice::Ansmc);
    cfg.rt = RtPlan::from_scenario(
        &s,
        &RtOverrides {
            handoff: Some(handoff),
            ..RtOverrides::default()
        },
    );
    let run = stack::run(
        &s,
        &cfg,
        &StopFlag::default(),
        &LogSender::disabled(),
        &Schedule::build(&s, &[]),
        record_of(&s),
    )
    .unwrap();
    assert_eq!(run.accountant.handoff, Some(handoff));
    // Only timed polling polls (the plant polls for every tick it is not woken for).
    assert_eq!(
        run.accountant.plant_poll_ns > 0,
        handoff == Handoff::TimedPoll,
        "{handoff}: plant polled {} ns",
        run.accountant.plant_poll_ns
    );
    assert_eq!(run.outcome, Outcome::Completed);
    let a = &run.accountant;
    assert_eq!(run.ticks_scheduled, 2000);
    assert_eq!(
        a.voltages_applied + a.deadline_misses,
        a.released,
        "voltages received + misses = released"
    );
    assert_eq!(
        a.released + a.skipped,
        run.ticks_scheduled,
        "released + skipped = scheduled"
    );
    assert_eq!(a.reordered_states, 0);
    // Every released tick has its state, in order, none twice — but for the ticks a stalled
    // plant merged into a later step, which are counted as states lost.
    let record = &run.accountant.sink;
    assert_eq!(record.ticks.len() as u64 + a.timing.states_lost, a.released);
    for w in record.ticks.windows(2) {
        assert!(
            w[1].state.seq > w[0].state.seq,
            "state {} after {}",
            w[1].state.seq,
            w[0].state.seq
        );
        assert_eq!(w[0].tick.seq, w[0].state.seq);
    }
    // Latencies were measured on every released tick.
    assert!(a.wake.percentiles().count >= a.released - 1);
    assert!(a.timing.loop_latency.percentiles().count > 0);
    eprintln!(
        "realtime 2 s, {handoff}: {} released, {} skipped, {} misses; loop p50 {:.1} us",
        a.released,
        a.skipped,
        a.deadline_misses,
        a.timing.loop_latency.percentiles().p50
    );
}

fn spawn_supervisor(args: &[&str]) -> Child {
    Command::new(EXE)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Pids of the processes whose parent is `parent` and whose name is `name`.
fn children_named(parent: u32, name: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // pid (comm) state ppid ...
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        let comm = &stat[open + 1..close];
        let ppid: u32 = stat[close + 2..]
            .split_whitespace()
            .nth(1)
            .and_then(|p| p.parse().ok())
            .unwrap_or(0);
        if ppid == parent && comm == name {
            out.push(pid);
        }
    }
    out
}

/// Every live process (not a zombie) whose command line contains `needle`, but this one.
fn processes_mentioning(needle: &str) -> Vec<(u32, String)> {
    let me = std::process::id();
    let mut found = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        if pid == me || !alive(pid) {
            continue;
        }
        if let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) {
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if cmd.contains(needle) {
                found.push((pid, cmd));
            }
        }
    }
    found
}

fn alive(pid: u32) -> bool {
    // A zombie counts as gone.
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| !s[s.rfind(')').unwrap() + 2..].starts_with('Z'))
        .unwrap_or(false)
}

fn wait_for_children(sup: u32) -> (u32, u32) {
    let start = Instant::now();
    loop {
        let p = children_named(sup, "puma-plant");
        let c = children_named(sup, "puma-controller");
        if p.len() == 1 && c.len() == 1 {
            return (p[0], c[0]);
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the children never appeared"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn finish(child: Child) -> (i32, String, String) {
    let out = child.wait_with_output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn killing_the_controller_ends_in_a_safe_stop_naming_it() {
    let _g = serial();
    let dir = tmp("kill-controller");
    let sup = spawn_supervisor(&[
        "run",
        "joint-uncertain",
        "--duration",
        "20",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let (plant, controller) = wait_for_children(sup.id());
    std::thread::sleep(Duration::from_millis(1000));
    unsafe { libc::kill(controller as i32, libc::SIGKILL) };
    let (code, stdout, stderr) = finish(sup);
    assert_eq!(code, 1, "exit status\nstdout: {stdout}\nstderr: {stderr}");
    assert!(
        stderr.contains("safe stop") && stderr.contains("puma-controller"),
        "{stderr}"
    );
    let s = summary(&dir);
    assert_eq!(s["status"], "safe-stop");
    assert!(
        s["stop_reason"]
            .as_str()
            .unwrap()
            .contains("puma-controller"),
        "{s}"
    );
    assert_eq!(s["brakes_engaged"], true);
    let t = &s["timing"];
    assert!(t["deadline_misses"].as_u64().unwrap() >= 1, "{t}");
    common::assert_accounted_by_the_recording(&dir);
    assert!(!alive(plant), "the plant must be stopped and reaped");
}

#[test]
fn sigterm_stops_all_three_in_order() {
    let _g = serial();
    let dir = tmp("sigterm");
    let sup = spawn_supervisor(&[
        "run",
        "butterfly-nominal",
        "--duration",
        "20",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let (plant, controller) = wait_for_children(sup.id());
    std::thread::sleep(Duration::from_millis(500));
    unsafe { libc::kill(sup.id() as i32, libc::SIGTERM) };
    let (code, stdout, stderr) = finish(sup);
    assert_eq!(
        code,
        128 + libc::SIGTERM,
        "stdout: {stdout}\nstderr: {stderr}"
    );
    assert!(stderr.contains("interrupted by signal 15"), "{stderr}");
    let s = summary(&dir);
    assert_eq!(s["status"], "interrupted");
    assert!(!alive(plant) && !alive(controller));
    // SIGTERM finishes the recording: it has its summary section.
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "run.mcap was not finished"
    );
}

#[test]
fn a_killed_supervisor_leaves_no_orphan_and_the_next_run_cleans_up() {
    let _g = serial();
    let dir = tmp("kill-supervisor");
    let mut sup = spawn_supervisor(&[
        "run",
        "joint-nominal",
        "--duration",
        "20",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let (plant, controller) = wait_for_children(sup.id());
    std::thread::sleep(Duration::from_millis(500));
    sup.kill().unwrap();
    let killed = Instant::now();
    sup.wait().unwrap();
    while alive(plant) || alive(controller) {
        assert!(
            killed.elapsed() < Duration::from_secs(10),
            "orphans left running"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    eprintln!(
        "children gone {:.1} ms after the supervisor was killed",
        killed.elapsed().as_secs_f64() * 1e3
    );
    // The next run removes what the killed one left, through iceoryx2's dead-node cleanup.
    let dir2 = tmp("after-kill");
    let next = spawn_supervisor(&[
        "run",
        "joint-nominal",
        "--duration",
        "0.2",
        "--no-plots",
        "-v",
        "--out",
        dir2.to_str().unwrap(),
    ]);
    let (code, _, stderr) = finish(next);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains("cleaned up") && stderr.contains("dead iceoryx2 node"),
        "{stderr}"
    );
}

#[test]
fn two_runs_started_at_the_same_time_do_not_interfere() {
    let _g = serial();
    let (d1, d2) = (tmp("twin-a"), tmp("twin-b"));
    let a = spawn_supervisor(&[
        "run",
        "joint-uncertain",
        "--mode",
        "lockstep",
        "--duration",
        "1.5",
        "--no-plots",
        "--out",
        d1.to_str().unwrap(),
    ]);
    let b = spawn_supervisor(&[
        "run",
        "joint-uncertain",
        "--mode",
        "lockstep",
        "--controller",
        "smc",
        "--duration",
        "1.5",
        "--no-plots",
        "--out",
        d2.to_str().unwrap(),
    ]);
    let (ca, _, ea) = finish(a);
    let (cb, _, eb) = finish(b);
    assert_eq!((ca, cb), (0, 0), "{ea}\n{eb}");
    let s = scenario("joint-uncertain", 1.5);
    for (dir, c) in [(&d1, ControllerChoice::Ansmc), (&d2, ControllerChoice::Smc)] {
        let expected = puma_analysis::metrics::RunSummary::of(
            &inprocess::run(&s, c).unwrap(),
            &s.nominal_model(),
        );
        let got = summary(dir);
        let rms: Vec<f64> = got["tracking"]["rms_rad"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(
            rms,
            expected.tracking.rms_rad.to_vec(),
            "{}",
            c.kind().name()
        );
        let tv: Vec<f64> = got["control"]["total_variation_v_per_s"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(tv, expected.control.total_variation_v_per_s.to_vec());
        assert_ne!(got["run_id"], serde_json::Value::Null);
    }
    assert_ne!(summary(&d1)["run_id"], summary(&d2)["run_id"]);
}

#[test]
fn bad_input_and_failed_start_ups_leave_no_child_process() {
    let _g = serial();
    let dir = tmp("bad");
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\nbogus = 3\n",
    )
    .unwrap();
    let sup = spawn_supervisor(&[
        "run",
        bad.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    let pid = sup.id();
    let (code, _, stderr) = finish(sup);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("bad.toml") && stderr.contains("bogus"),
        "{stderr}"
    );
    // After the supervisor has exited its children would have been re-parented, so look for
    // any process of the machine whose command line names this test's folder (a child's
    // `--scenario` does).
    let _ = pid;
    let stray = processes_mentioning(dir.to_str().unwrap());
    assert!(stray.is_empty(), "processes left behind: {stray:?}");
    // A start-up that fails after the children were spawned: the plant is never started (it is
    // "attached" by hand and nobody starts it), the connect timeout expires, and the controller
    // that was spawned must be stopped and reaped.
    let sup = spawn_supervisor(&[
        "run",
        "joint-nominal",
        "--attach",
        "plant",
        "--connect-timeout",
        "1",
        "--no-plots",
        "--out",
        dir.join("out2").to_str().unwrap(),
    ]);
    let pid = sup.id();
    let (_, controller) = loop {
        let c = children_named(pid, "puma-controller");
        if let Some(c) = c.first() {
            break (0, *c);
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let (code, _, stderr) = finish(sup);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("the plant never answered"), "{stderr}");
    assert!(
        !alive(controller),
        "the spawned controller must not outlive the failed start-up"
    );
    let stray = processes_mentioning(dir.join("out2").to_str().unwrap());
    assert!(stray.is_empty(), "processes left behind: {stray:?}");
}

#[test]
fn a_child_binary_of_another_build_is_refused_with_a_message_naming_it() {
    let _g = serial();
    // The three binaries in a folder of their own, the controller "of another build": the bytes
    // of its build id (held once in its data) changed.
    let bin = tmp("other-build-bin");
    let ours = puma_messages::build_id();
    for name in ["puma-supervisor", "puma-plant", "puma-controller"] {
        let mut bytes = std::fs::read(Path::new(EXE).with_file_name(name)).unwrap();
        if name == "puma-controller" {
            let (needle, other) = (ours.to_le_bytes(), (ours ^ 0xff).to_le_bytes());
            let at: Vec<usize> = bytes
                .windows(8)
                .enumerate()
                .filter(|(_, w)| *w == needle)
                .map(|(i, _)| i)
                .collect();
            assert_eq!(at.len(), 1, "the build id is in the controller binary once");
            bytes[at[0]..at[0] + 8].copy_from_slice(&other);
        }
        let to = bin.join(name);
        std::fs::write(&to, &bytes).unwrap();
        std::fs::set_permissions(&to, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    }
    let out = tmp("other-build-out");
    let run = Command::new(bin.join("puma-supervisor"))
        .args([
            "run",
            "joint-nominal",
            "--mode",
            "lockstep",
            "--duration",
            "0.5",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{err}");
    let want = format!(
        "{} is of another build (build id {:016x}; this supervisor's is {ours:016x})",
        bin.join("puma-controller").display(),
        ours ^ 0xff
    );
    assert!(err.contains(&want), "{err}");
    assert!(err.contains("cargo build --release --workspace"), "{err}");
    // The same three binaries, the controller's bytes as built: the run goes.
    std::fs::copy(
        Path::new(EXE).with_file_name("puma-controller"),
        bin.join("puma-controller"),
    )
    .unwrap();
    let again = Command::new(bin.join("puma-supervisor"))
        .args([
            "run",
            "joint-nominal",
            "--mode",
            "lockstep",
            "--duration",
            "0.5",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(
        again.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    let _ = std::fs::remove_dir_all(&bin);
    let _ = std::fs::remove_dir_all(&out);
}
