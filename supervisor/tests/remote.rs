//! A controller on another host, tested as two hosts on one machine: two network namespaces
//! joined by a veth pair (a real kernel network path), supervisor and plant in one, the
//! controller (`puma-controller --remote`) in the other and also in a mount namespace of its
//! own with its own tmpfs `/dev/shm` and `/tmp`, so nothing can pass through shared memory or a
//! local socket. Needs root (`common::optional::NETNS`): without it the tests are ignored
//! (`ignored, SKIPPED: …`), unless `PUMA_REQUIRE_NETNS` is set (CI sets it).
//!
//! Each test makes its own pair of namespaces (named by the test's pid and name), so the tests
//! can run in parallel; the addresses are the same in every pair (10.77.0.1 and .2): the pairs
//! do not see each other.

mod common;

use common::optional::{NETNS, PYTHON_REMOTE};
use common::{assert_accounted_by_the_recording, summary, EXE};
use puma_scenario::ControllerChoice;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// The plant host's address on the veth pair, and the endpoint its supervisor listens on.
const PLANT_ADDR: &str = "10.77.0.1";
const ENDPOINT: &str = "tcp/10.77.0.1:7447";

/// Two "hosts": a network namespace each, joined by a veth pair; removed on drop.
struct TwoHosts {
    plant: String,
    controller: String,
}

fn ip(args: &[&str]) {
    let out = Command::new("ip").args(args).output().expect("ip runs");
    assert!(
        out.status.success(),
        "ip {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

impl TwoHosts {
    fn new(tag: &str) -> Self {
        NETNS.require();
        let pid = std::process::id();
        let h = TwoHosts {
            plant: format!("puma-p-{pid}-{tag}"),
            controller: format!("puma-c-{pid}-{tag}"),
        };
        // Interface names: at most 15 bytes.
        let short = format!("{}{}", pid % 100_000, &tag[..tag.len().min(3)]);
        let (va, vb) = (format!("pa{short}"), format!("pb{short}"));
        ip(&["netns", "add", &h.plant]);
        ip(&["netns", "add", &h.controller]);
        ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb]);
        ip(&["link", "set", &va, "netns", &h.plant]);
        ip(&["link", "set", &vb, "netns", &h.controller]);
        for (ns, dev, addr) in [
            (&h.plant, &va, format!("{PLANT_ADDR}/24")),
            (&h.controller, &vb, "10.77.0.2/24".to_string()),
        ] {
            ip(&["-n", ns, "addr", "add", &addr, "dev", dev]);
            ip(&["-n", ns, "link", "set", dev, "up"]);
            ip(&["-n", ns, "link", "set", "lo", "up"]);
        }
        h
    }

    /// `puma-supervisor ARGS` on the plant's host.
    fn supervisor(&self, args: &[&str]) -> (i32, String, String) {
        let out = Command::new("ip")
            .args(["netns", "exec", &self.plant, EXE])
            .args(args)
            .output()
            .unwrap();
        (
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    }

    /// `sh -c CMD` on the controller's host, in a mount namespace of its own (`CMD` mounts its
    /// tmpfs there).
    fn isolated(&self, cmd: &str) -> Child {
        Command::new("ip")
            .args([
                "netns",
                "exec",
                &self.controller,
                "unshare",
                "-m",
                "sh",
                "-c",
                cmd,
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    }

    /// `puma-supervisor run joint-uncertain --controller-remote ENDPOINT … --out DIR ARGS` on
    /// the plant's host.
    fn run(&self, dir: &Path, args: &[&str]) -> (i32, String, String) {
        let mut full = vec![
            "run",
            "joint-uncertain",
            "--controller-remote",
            ENDPOINT,
            "--no-plots",
            "--connect-timeout",
            "30",
            "--out",
            dir.to_str().unwrap(),
        ];
        full.extend_from_slice(args);
        self.supervisor(&full)
    }

    /// `puma-controller --remote ENDPOINT ARGS` on the controller's host, in a mount namespace
    /// of its own with an empty tmpfs on `/dev/shm` and on `/tmp`. The binary is opened (fd 3)
    /// before the mounts and run through `/proc/self/fd/3`: the checkout itself may be under
    /// `/tmp` (CI's clone is), which the empty tmpfs hides.
    fn controller(&self, args: &[&str]) -> Child {
        let exe = controller_exe();
        let mut cmd = format!(
            "exec 3<'{}' && mount -t tmpfs none /dev/shm && mount -t tmpfs none /tmp && exec /proc/self/fd/3 --remote {ENDPOINT} --connect-timeout-ms 30000",
            exe.display()
        );
        for a in args {
            cmd.push(' ');
            cmd.push_str(a);
        }
        self.isolated(&cmd)
    }
}

impl TwoHosts {
    /// `python3 python/examples/EXAMPLE --remote ENDPOINT` on the controller's host, in the
    /// same isolation as [`TwoHosts::controller`]. The package and the example are carried
    /// over the mounts in a shell variable (the checkout may be under `/tmp`) and unpacked into
    /// the empty `/tmp`, so this checkout's `puma_rt` runs, with the installed `zenoh`; the
    /// interpreter is found before the mounts (a pyenv shim looks at the working directory,
    /// which the tmpfs may hide), and the process starts in `/`.
    fn python_controller(&self, example: &str) -> Child {
        let py = Path::new(env!("CARGO_MANIFEST_DIR")).join("../python");
        let cmd = format!(
            "PKG=$(tar -C '{}' --exclude=__pycache__ -cf - puma_rt examples/{example} | base64 -w0) && PY=$(python3 -c 'import sys; print(sys.executable)') && mount -t tmpfs none /dev/shm && mount -t tmpfs none /tmp && cd / && echo \"$PKG\" | base64 -d | tar -C /tmp -xf - && PYTHONPATH=/tmp exec \"$PY\" /tmp/examples/{example} --remote {ENDPOINT} --connect-timeout-ms 30000",
            py.display()
        );
        self.isolated(&cmd)
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        for ns in [&self.plant, &self.controller] {
            let _ = Command::new("ip").args(["netns", "delete", ns]).output();
        }
    }
}

fn controller_exe() -> PathBuf {
    Path::new(EXE).with_file_name("puma-controller")
}

fn out_dir(name: &str) -> PathBuf {
    let d = common::tmp("remote", name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The controller's exit status and stderr.
fn finish(c: Child) -> (i32, String) {
    let out = c.wait_with_output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Run `puma-supervisor run joint-uncertain ARGS --controller-remote …` with the controller on
/// the other host; the supervisor's (status, stdout, stderr) and the controller's (status,
/// stderr).
fn remote_run(tag: &str, dir: &Path, args: &[&str]) -> ((i32, String, String), (i32, String)) {
    let hosts = TwoHosts::new(tag);
    // The controller first: it waits for the supervisor (up to its connect timeout).
    let c = hosts.controller(&[]);
    let sup = hosts.run(dir, args);
    (sup, finish(c))
}

#[test]
#[cfg_attr(
    no_netns,
    ignore = "SKIPPED: needs root able to create network namespaces (ip netns, veth) and unshare -m: run the tests as root, with iproute2 and util-linux installed; PUMA_REQUIRE_NETNS=1 makes it fail instead"
)]
fn a_10_s_realtime_run_over_the_link_accounts_for_every_tick() {
    let dir = out_dir("realtime");
    let ((code, out, err), (ccode, cerr)) = remote_run("rt", &dir, &["--duration", "10"]);
    assert_eq!(code, 0, "{out}\n{err}\ncontroller: {cerr}");
    assert_eq!(ccode, 0, "controller: {cerr}");
    let s = summary(&dir);
    assert_eq!(s["status"], "completed", "{s}");
    assert_eq!(s["link"]["kind"], "zenoh", "{}", s["link"]);
    assert_eq!(s["link"]["endpoint"], ENDPOINT);
    let p50 = s["link"]["rtt_us"]["p50"].as_f64().unwrap();
    let p99 = s["link"]["rtt_us"]["p99"].as_f64().unwrap();
    assert!(p50 > 0.0 && p99 >= p50, "{}", s["link"]);
    let t = &s["timing"];
    let (released, skipped) = (t["ticks_released"].as_u64(), t["skipped_ticks"].as_u64());
    assert_eq!(
        released.unwrap() + skipped.unwrap(),
        t["ticks_scheduled"].as_u64().unwrap(),
        "{t}"
    );
    assert_accounted_by_the_recording(&dir);
}

#[test]
#[cfg_attr(
    no_netns,
    ignore = "SKIPPED: needs root able to create network namespaces (ip netns, veth) and unshare -m: run the tests as root, with iproute2 and util-linux installed; PUMA_REQUIRE_NETNS=1 makes it fail instead"
)]
fn lockstep_over_the_link_equals_the_in_process_run_bit_for_bit() {
    let dir = out_dir("lockstep");
    let ((code, out, err), (ccode, cerr)) =
        remote_run("ls", &dir, &["--mode", "lockstep", "--duration", "1.5"]);
    assert_eq!(code, 0, "{out}\n{err}\ncontroller: {cerr}");
    assert_eq!(ccode, 0, "controller: {cerr}");
    let mut s = puma_stack::scenarios::resolve(Some("joint-uncertain")).unwrap();
    s.duration_s = 1.5;
    let expected = puma_analysis::metrics::RunSummary::of(
        &puma_stack::inprocess::run(&s, ControllerChoice::Ansmc).unwrap(),
        &s.nominal_model(),
    );
    let got = summary(&dir);
    assert_eq!(got["status"], "completed", "{got}");
    assert_eq!(
        got["tracking"],
        serde_json::to_value(expected.tracking).unwrap()
    );
    assert_eq!(
        got["control"],
        serde_json::to_value(expected.control).unwrap()
    );
    assert_eq!(got["link"]["kind"], "zenoh");
    assert!(
        got["link"]["rtt_us"].is_null(),
        "lock-step has no clock: {}",
        got["link"]
    );
}

/// The `/log` lines of a recording that name a deadline miss.
fn miss_lines(dir: &Path) -> u64 {
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let mut n = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/log" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            n += u64::from(
                v["message"]
                    .as_str()
                    .is_some_and(|t| t.starts_with("deadline miss: voltage ")),
            );
        }
    }
    n
}

#[test]
#[cfg_attr(
    no_netns,
    ignore = "SKIPPED: needs root able to create network namespaces (ip netns, veth) and unshare -m: run the tests as root, with iproute2 and util-linux installed; PUMA_REQUIRE_NETNS=1 makes it fail instead"
)]
fn a_link_delay_of_2_ms_safe_stops() {
    let dir = out_dir("delay");
    let inject = ["--duration", "3", "--inject", "link-delay:at=1,ms=2"];
    let ((code, out, err), (ccode, cerr)) = remote_run("dl", &dir, &inject);
    let s = summary(&dir);
    assert_eq!(s["status"], "safe-stop", "{out}\n{err}\ncontroller: {cerr}");
    assert_ne!(code, 0);
    assert_eq!(ccode, 0, "controller: {cerr}");
    let stop_tick = s["timing"]["ticks_released"].as_u64().unwrap();
    assert!(
        stop_tick >= 1000,
        "stopped before the delay: {}",
        s["timing"]
    );
    let faults = s["faults"].as_array().unwrap();
    let f = faults.iter().find(|f| f["kind"] == "link-delay");
    let misses = f.map(|f| f["effect"]["deadline_misses"].as_u64().unwrap_or(0));
    assert!(misses.is_some_and(|m| m >= 20), "{}", s["faults"]);
}

#[test]
#[cfg_attr(
    no_netns,
    ignore = "SKIPPED: needs root able to create network namespaces (ip netns, veth) and unshare -m: run the tests as root, with iproute2 and util-linux installed; PUMA_REQUIRE_NETNS=1 makes it fail instead"
)]
fn a_link_drop_of_1_percent_completes_with_its_misses_counted() {
    let dir = out_dir("drop");
    let inject = ["--duration", "5", "--inject", "link-drop:at=1,p=0.01,for=3"];
    let ((code, out, err), (ccode, cerr)) = remote_run("dr", &dir, &inject);
    assert_eq!(code, 0, "{out}\n{err}\ncontroller: {cerr}");
    assert_eq!(ccode, 0, "controller: {cerr}");
    let s = summary(&dir);
    assert_eq!(s["status"], "completed", "{s}");
    let misses = s["timing"]["deadline_misses"].as_u64().unwrap();
    // About 30 of the 3000 voltages of the window are lost, every one a miss.
    assert!(misses >= 10, "{}", s["timing"]);
    assert_eq!(miss_lines(&dir), misses, "each miss has its /log line");
    assert_accounted_by_the_recording(&dir);
    // The link's round trip is the controller hop of the timing, on a run with misses.
    let hop = &s["timing"]["hops_us"]["controller_step"];
    for k in ["p50", "p99", "max", "count"] {
        assert_eq!(
            s["link"]["rtt_us"][k], hop[k],
            "{k}: {} vs {hop}",
            s["link"]
        );
    }
}

#[test]
#[cfg_attr(
    no_python_remote,
    ignore = "SKIPPED: needs root able to create network namespaces and python3 with puma_rt and zenoh: run the tests as root, with iproute2 and util-linux installed, and python3 -m pip install ./python -r tools/requirements.txt; PUMA_REQUIRE_NETNS=1 makes it fail instead"
)]
fn a_python_controller_over_the_link_equals_the_built_in_pd_and_a_built_in_one_is_refused() {
    PYTHON_REMOTE.require();
    let dir = out_dir("python");
    let hosts = TwoHosts::new("py");
    // Both wait for the supervisor; the run lets in only the controller of the user's own.
    let builtin = hosts.controller(&[]);
    let python = hosts.python_controller("pd.py");
    let (code, out, err) = hosts.run(
        &dir,
        &[
            "--mode",
            "lockstep",
            "--duration",
            "1.5",
            "--controller",
            "external",
        ],
    );
    let (pcode, perr) = finish(python);
    let (bcode, berr) = finish(builtin);
    assert_eq!(code, 0, "{out}\n{err}\npython: {perr}\nbuilt-in: {berr}");
    assert_eq!(pcode, 0, "python: {perr}");
    assert_eq!(bcode, 1, "the built-in controller must be refused: {berr}");
    assert!(
        berr.contains("refused by the supervisor") && berr.contains("a controller of your own"),
        "{berr}"
    );
    let got = summary(&dir);
    assert_eq!(got["status"], "completed", "{got}");
    assert_eq!(got["controller"], "external");
    assert_eq!(
        got["controller_command"],
        format!("--remote {ENDPOINT}").as_str()
    );
    assert_eq!(got["link"]["kind"], "zenoh");
    let mut s = puma_stack::scenarios::resolve(Some("joint-uncertain")).unwrap();
    s.duration_s = 1.5;
    let expected = puma_analysis::metrics::RunSummary::of(
        &puma_stack::inprocess::run(&s, ControllerChoice::Pd).unwrap(),
        &s.nominal_model(),
    );
    // The Python PD over the link is the built-in PD, bit for bit.
    assert_eq!(
        got["tracking"],
        serde_json::to_value(expected.tracking).unwrap()
    );
    assert_eq!(
        got["control"],
        serde_json::to_value(expected.control).unwrap()
    );
    assert_eq!(got["timing"]["deadline_misses"], 0, "{}", got["timing"]);
}
