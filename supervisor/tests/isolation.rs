//! Runs among other processes and users (issue 13): a stray process of the same user cannot
//! join a running stack, a second user runs beside root in a root of their own and cannot reach
//! root's run, the files of a run are its owner's only, and a run killed as a whole (supervisor,
//! plant and controller by SIGKILL) leaves nothing behind once the next run has started.
//! Real processes, real iceoryx2 shared memory; no test asserts a run time. The second-user test
//! needs root and `setpriv` (`common::optional::SECOND_USER`): without them it is ignored
//! (`ignored, SKIPPED: …`), unless `PUMA_REQUIRE_SECOND_USER` is set (CI sets it).

mod common;

use common::{serial, summary, supervisor, tmp, EXE};
use iceoryx2::prelude::*;
use puma_runtime::topology::{self, Topology, Wake};
use std::collections::BTreeSet;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The names of the alive nodes of this user (`"<role>/<run id>"`).
fn alive_nodes() -> Vec<String> {
    let cfg = topology::config().unwrap();
    let mut names = Vec::new();
    let _ = Node::<topology::Ipc>::list(&cfg, |state| {
        if let NodeState::Alive(view) = state {
            use iceoryx2::node::NodeView;
            if let Some(d) = view.details() {
                names.push(d.name().to_string());
            }
        }
        CallbackProgression::Continue
    });
    names
}

/// The run id of the supervisor with pid `pid`, once its plant and controller are up too.
fn wait_for_run(pid: u32, child: &mut Child) -> String {
    let start = Instant::now();
    loop {
        let nodes = alive_nodes();
        let run = nodes.iter().find_map(|n| {
            n.strip_prefix("puma-supervisor/")
                .filter(|r| r.starts_with(&format!("{pid}-")))
                .map(str::to_string)
        });
        if let Some(run) = run {
            let has = |role: &str| nodes.iter().any(|n| n == &format!("{role}/{run}"));
            if has("puma-plant") && has("puma-controller") {
                return run;
            }
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("the run ended ({status}) before its processes were seen");
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no run of pid {pid} among {nodes:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn spawn(args: &[&str]) -> Child {
    Command::new(EXE)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finish(child: Child) -> (i32, String, String) {
    let out = child.wait_with_output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The binary of `role` (`puma-plant`, `puma-controller`), beside the supervisor's.
fn child_binary(role: &str) -> PathBuf {
    Path::new(EXE).with_file_name(role)
}

/// Start `role` (`puma-plant` or `puma-controller`) for run `run` by hand, as a stray would.
fn stray(role: &str, run: &str, scenario: &Path) -> (i32, String) {
    let out = Command::new(child_binary(role))
        .args(["--run-id", run, "--scenario"])
        .arg(scenario)
        .args(["--connect-timeout-ms", "300", "--watchdog-ms", "1000"])
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn tracking_and_control(s: &serde_json::Value) -> (String, String) {
    (s["tracking"].to_string(), s["control"].to_string())
}

#[test]
fn strays_are_refused_and_the_run_is_unaffected() {
    let _g = serial();
    let lone = tmp("isolation", "lone");
    let (code, _, err) = supervisor(&[
        "run",
        "joint-nominal",
        "--mode",
        "lockstep",
        "--duration",
        "150",
        "--out",
        lone.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");

    let dir = tmp("isolation", "joined");
    let mut run = spawn(&[
        "run",
        "joint-nominal",
        "--mode",
        "lockstep",
        "--duration",
        "150",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let pid = run.id();
    let run_id = wait_for_run(pid, &mut run);
    let scenario = dir.join("scenario.toml");

    // A second controller and a second plant of the same user, started by hand for this run.
    for role in ["puma-controller", "puma-plant"] {
        let (code, err) = stray(role, &run_id, &scenario);
        assert_ne!(code, 0, "a stray {role} joined the run: {err}");
        assert!(
            err.contains("admits only the processes of its run"),
            "{role}: {err}"
        );
    }
    // A foreign iceoryx2 node in this process: the run's services turn it away, with the
    // project's properties and with iceoryx2's defaults alike.
    let topo = Topology::new(&run_id);
    let node = topo.named_node("pumatest-stray").unwrap();
    let e = topo.voltage(&node).expect_err("voltage service opened");
    assert!(e.to_string().contains("ExceedsMaxNumberOfNodes"), "{e}");
    assert!(e.hint().unwrap().contains("admits only"), "{e}");
    assert!(topo.tick(&node).is_err());
    assert!(topo.wake(&node, Wake::Plant).is_err());
    let name = ServiceName::new(&format!("puma/{run_id}/voltage")).unwrap();
    assert!(node
        .service_builder(&name)
        .publish_subscribe::<puma_messages::Voltage>()
        .open()
        .is_err());
    drop(node);

    let (code, _, err) = finish(run);
    assert_eq!(code, 0, "{err}");
    let (joined, alone) = (summary(&dir), summary(&lone));
    assert_eq!(joined["status"], "completed");
    assert_eq!(joined["voltages_rejected"], 0);
    assert_eq!(joined["voltages_stale"], 0);
    // Bit for bit the run it would have been alone.
    assert_eq!(tracking_and_control(&joined), tracking_and_control(&alone));
    let _ = std::fs::remove_dir_all(&lone);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every file of this user's iceoryx2 root and shared memory: path and mode.
fn user_files() -> BTreeSet<(PathBuf, u32)> {
    let cfg = topology::config().unwrap();
    let root = PathBuf::from(cfg.global.root_path().to_string());
    let prefix = String::from_utf8_lossy(cfg.global.prefix.as_bytes()).into_owned();
    let mut files = BTreeSet::new();
    fn walk(dir: &Path, out: &mut BTreeSet<(PathBuf, u32)>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let Ok(m) = std::fs::symlink_metadata(e.path()) else {
                continue;
            };
            if m.is_dir() {
                walk(&e.path(), out);
            } else {
                out.insert((e.path(), m.mode()));
            }
        }
    }
    walk(&root, &mut files);
    for e in std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
    {
        if e.file_name().to_string_lossy().starts_with(&prefix) {
            if let Ok(m) = e.metadata() {
                files.insert((e.path(), m.mode()));
            }
        }
    }
    files
}

fn paths(s: &BTreeSet<(PathBuf, u32)>) -> BTreeSet<PathBuf> {
    s.iter().map(|(p, _)| p.clone()).collect()
}

/// The processes whose parent is `pid`.
fn children_of(pid: u32) -> Vec<u32> {
    // Any thread may have spawned them.
    let mut kids = Vec::new();
    for task in std::fs::read_dir(format!("/proc/{pid}/task"))
        .into_iter()
        .flatten()
        .flatten()
    {
        let text = std::fs::read_to_string(task.path().join("children")).unwrap_or_default();
        kids.extend(
            text.split_whitespace()
                .filter_map(|p| p.parse::<u32>().ok()),
        );
    }
    kids
}

#[test]
fn a_run_killed_as_a_whole_leaves_nothing_after_the_next_run() {
    let _g = serial();
    let before = user_files();
    let dir = tmp("isolation", "killed");
    let mut run = spawn(&[
        "run",
        "joint-nominal",
        "--duration",
        "60",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let pid = run.id();
    let run_id = wait_for_run(pid, &mut run);
    // Going, not starting: each process makes its second node (the semaphore trigger's) right
    // after its first, and a process killed between the two leaves a half-made node that
    // iceoryx2 reports as not existing (so no scan removes it).
    std::thread::sleep(Duration::from_millis(500));
    let during = user_files();
    // Owner only: the root is 0700 and no file of the run is open to group or others.
    let root = PathBuf::from(topology::config().unwrap().global.root_path().to_string());
    assert_eq!(std::fs::metadata(&root).unwrap().mode() & 0o777, 0o700);
    for (path, mode) in &during {
        if path.starts_with("/dev/shm") {
            assert_eq!(
                mode & 0o077,
                0,
                "{} has mode {:o}",
                path.display(),
                mode & 0o777
            );
        } else {
            assert_eq!(
                mode & 0o007,
                0,
                "{} has mode {:o}",
                path.display(),
                mode & 0o777
            );
        }
    }
    let mut group = children_of(pid);
    assert_eq!(group.len(), 2, "plant and controller of {pid}: {group:?}");
    group.push(pid);
    for p in &group {
        // SAFETY: plain kill(2) of processes this test started (directly or through the run).
        unsafe { libc::kill(*p as libc::pid_t, libc::SIGKILL) };
    }
    let _ = run.wait();
    // The children are not ours to reap: wait until they are gone.
    let start = Instant::now();
    while group
        .iter()
        .any(|p| Path::new(&format!("/proc/{p}/stat")).exists() && !zombie(*p))
    {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "{group:?} still alive"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let left = paths(&user_files());
    let before = paths(&before);
    let new: Vec<_> = left.difference(&before).collect();
    assert!(
        !new.is_empty(),
        "the killed run {run_id} left nothing, so this test shows nothing"
    );

    let next = tmp("isolation", "next");
    let (code, _, err) = supervisor(&[
        "run",
        "joint-nominal",
        "--mode",
        "lockstep",
        "--duration",
        "1",
        "--out",
        next.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let after = paths(&user_files());
    let remaining: Vec<_> = after.difference(&before).collect();
    assert!(
        remaining.is_empty(),
        "left by the killed run {run_id} after the next run: {remaining:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&next);
}

fn zombie(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| {
            s.rsplit_once(')')
                .is_some_and(|(_, rest)| rest.trim_start().starts_with('Z'))
        })
        .unwrap_or(true)
}

const NOBODY: u32 = 65534;

/// Run `args` as uid/gid [`NOBODY`] with a clean environment plus `env`.
fn as_nobody(exe: &Path, args: &[&str], env: &[(&str, &str)]) -> Command {
    let mut c = Command::new("setpriv");
    c.args([
        format!("--reuid={NOBODY}"),
        format!("--regid={NOBODY}"),
        "--clear-groups".to_string(),
        "env".to_string(),
        "-i".to_string(),
        "PATH=/usr/bin:/bin".to_string(),
    ]);
    for (k, v) in env {
        c.arg(format!("{k}={v}"));
    }
    c.arg(exe).args(args).current_dir("/");
    c
}

#[test]
#[cfg_attr(
    no_second_user,
    ignore = "SKIPPED: needs root and setpriv to run as uid 65534: run the tests as root, with util-linux installed; PUMA_REQUIRE_SECOND_USER=1 makes it fail instead"
)]
fn a_second_user_runs_beside_root_and_cannot_reach_roots_run() {
    common::optional::SECOND_USER.require();
    let _g = serial();
    // The binaries where the second user can reach them, and a folder of theirs for the output.
    let bin = tmp("isolation", "bin");
    std::fs::create_dir_all(&bin).unwrap();
    std::fs::set_permissions(&bin, std::fs::Permissions::from_mode(0o755)).unwrap();
    let exe = bin.join("puma-supervisor");
    for (from, to) in [
        (PathBuf::from(EXE), exe.clone()),
        (child_binary("puma-plant"), bin.join("puma-plant")),
        (child_binary("puma-controller"), bin.join("puma-controller")),
    ] {
        std::fs::copy(&from, &to).unwrap();
        std::fs::set_permissions(&to, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    let theirs = tmp("isolation", "nobody");
    std::fs::create_dir_all(&theirs).unwrap();
    std::os::unix::fs::chown(&theirs, Some(NOBODY), Some(NOBODY)).unwrap();

    // Root's run, going.
    let dir = tmp("isolation", "root");
    let mut run = spawn(&[
        "run",
        "joint-nominal",
        "--duration",
        "8",
        // About isolation, not timing: a host stall must not end it.
        "--set",
        "realtime.max_consecutive_misses=100000",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let pid = run.id();
    let run_id = wait_for_run(pid, &mut run);
    let scenario = dir.join("scenario.toml");
    let root_root = PathBuf::from(topology::config().unwrap().global.root_path().to_string());

    // The second user's own run of the README's main command (shorter), beside root's.
    let out = theirs.join("run");
    let second = as_nobody(
        &exe,
        &[
            "run",
            "--duration",
            "2",
            // Without RT priority (not root) a loaded host stalls it: not what this tests.
            "--set",
            "realtime.max_consecutive_misses=100000",
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    )
    .output()
    .unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(0), "second user's run: {err}");
    let s = summary(&out);
    assert_eq!(s["status"], "completed", "{err}");
    assert_ne!(s["run_id"], serde_json::Value::from(run_id.clone()));
    let their_root = PathBuf::from(format!("/tmp/puma-rt-{NOBODY}"));
    let m = std::fs::metadata(&their_root).unwrap();
    assert_eq!((m.uid(), m.mode() & 0o777), (NOBODY, 0o700));

    // Pointed at root's root, the second user's controller is refused by the permissions;
    // in their own root, root's run does not exist for them.
    std::fs::copy(&scenario, theirs.join("scenario.toml")).unwrap();
    let their_scenario = theirs.join("scenario.toml");
    let controller = bin.join("puma-controller");
    let join = [
        "--run-id",
        &run_id,
        "--scenario",
        their_scenario.to_str().unwrap(),
        "--connect-timeout-ms",
        "1000",
    ];
    let intruder = as_nobody(
        &controller,
        &join,
        &[("PUMA_IPC_ROOT", root_root.to_str().unwrap())],
    )
    .output()
    .unwrap();
    let err = String::from_utf8_lossy(&intruder.stderr);
    assert_ne!(intruder.status.code(), Some(0), "{err}");
    assert!(err.contains("belongs to uid 0"), "{err}");
    let lost = as_nobody(&controller, &join, &[]).output().unwrap();
    let err = String::from_utf8_lossy(&lost.stderr);
    assert_ne!(lost.status.code(), Some(0), "{err}");
    assert!(err.contains("nothing created it"), "{err}");

    let (code, _, err) = finish(run);
    assert_eq!(code, 0, "root's run: {err}");
    assert_eq!(summary(&dir)["status"], "completed");
    for d in [&bin, &theirs, &dir] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn two_realtime_runs_and_a_lockstep_run_together_all_complete() {
    let _g = serial();
    let args = |mode: &str, scenario: &str, duration: &str, dir: &Path| -> Vec<String> {
        [
            "run",
            scenario,
            "--mode",
            mode,
            "--duration",
            duration,
            "--out",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([dir.to_string_lossy().into_owned()])
        .collect()
    };
    let lone = tmp("isolation", "lockstep-lone");
    let a = args("lockstep", "joint-uncertain", "30", &lone);
    let (code, _, err) = supervisor(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{err}");

    let runs = [
        ("realtime", "joint-nominal", "5", tmp("isolation", "rt-a")),
        (
            "realtime",
            "butterfly-nominal",
            "5",
            tmp("isolation", "rt-b"),
        ),
        (
            "lockstep",
            "joint-uncertain",
            "30",
            tmp("isolation", "lockstep"),
        ),
    ];
    let children: Vec<Child> = runs
        .iter()
        .map(|(mode, scenario, duration, dir)| {
            let a = args(mode, scenario, duration, dir);
            spawn(&a.iter().map(String::as_str).collect::<Vec<_>>())
        })
        .collect();
    let mut ids = BTreeSet::new();
    for ((mode, scenario, _, dir), child) in runs.iter().zip(children) {
        let (code, _, err) = finish(child);
        assert_eq!(code, 0, "{mode} {scenario}: {err}");
        let s = summary(dir);
        assert_eq!(s["status"], "completed", "{mode} {scenario}: {err}");
        assert_eq!(s["scenario"], *scenario);
        assert_eq!(s["mode"], *mode);
        // No cross-talk: every voltage the plant saw was its own run's, in order.
        assert_eq!(s["voltages_rejected"], 0, "{mode} {scenario}");
        assert_eq!(s["voltages_stale"], 0, "{mode} {scenario}");
        let t = &s["timing"];
        assert_eq!(
            t["ticks_released"].as_u64().unwrap() + t["skipped_ticks"].as_u64().unwrap(),
            t["ticks_scheduled"].as_u64().unwrap(),
            "{mode} {scenario}"
        );
        assert!(ids.insert(s["run_id"].to_string()), "two runs share an id");
        if *mode == "lockstep" {
            // No deadline, so no priority and off the control core.
            let rt = &t["rt"]["per_process"];
            for p in ["supervisor", "plant", "controller"] {
                assert!(rt[p]["sched_fifo"].is_null(), "{p}: {rt}");
            }
            if std::thread::available_parallelism().map_or(1, |n| n.get()) >= 2 {
                let cpus = &t["rt"]["threads"]["loop"]["cpus"];
                assert_eq!(cpus, &serde_json::json!([0]), "{t}");
            }
            assert_eq!(
                tracking_and_control(&s),
                tracking_and_control(&summary(&lone)),
                "the lock-step run beside two realtime runs differs from the lone one"
            );
        }
        let _ = std::fs::remove_dir_all(dir);
    }
    let _ = std::fs::remove_dir_all(&lone);
}
