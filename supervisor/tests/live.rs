//! `run --live` against a real client of the Foxglove WebSocket protocol that this project did not
//! write: Foxglove's own `@foxglove/ws-protocol` (npm, pinned in `live_client/package-lock.json`),
//! driven by `live_client/client.js` under Node.js. The client connects to a running stack, sees
//! the channels advertised with their schema names, subscribes, and every message it receives is
//! compared with the run's `run.mcap` by timestamp (the same positions, bit for bit).
//!
//! Needs `node` and `npm` (the test runs `npm ci` when `live_client/node_modules` is missing):
//! without them the tests are ignored (`ignored, SKIPPED: …`, `common::optional`), unless
//! `PUMA_REQUIRE_NODE` is set (CI sets it). No timing assertions (generous guards only stop a
//! hung child).

use serde_json::Value;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

mod common;
use common::optional::NODE;
use common::{serial, summary, tmp, EXE};

/// Only stops a child that hung; never a measure.
const HANG_GUARD: Duration = Duration::from_secs(300);

fn client_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/live_client")
}

/// The client ready to run: `node` there ([`NODE`], panics if not), its packages installed
/// (`npm ci`, once, if not).
fn node_ready() {
    NODE.require();
    static INSTALLED: std::sync::OnceLock<()> = std::sync::OnceLock::new();
    INSTALLED.get_or_init(|| {
        let dir = client_dir();
        if dir.join("node_modules/@foxglove/ws-protocol").exists() {
            return;
        }
        let out = Command::new("npm")
            .args(["ci", "--no-audit", "--no-fund"])
            .current_dir(&dir)
            .stdin(Stdio::null())
            .output()
            .expect("node is installed, so npm should be");
        assert!(
            out.status.success(),
            "`npm ci` in {} failed:\n{}{}",
            dir.display(),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    });
}

/// A supervisor run whose stderr is read line by line as it comes.
struct Running {
    child: Child,
    lines: Receiver<String>,
    err: Vec<String>,
}

impl Running {
    fn start(args: &[&str]) -> Self {
        let mut child = Command::new(EXE)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (tx, lines) = channel();
        let err = child.stderr.take().unwrap();
        std::thread::spawn(move || {
            for l in BufReader::new(err).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        Running {
            child,
            lines,
            err: Vec::new(),
        }
    }

    /// The first stderr line containing `needle` (waiting for it).
    fn wait_line(&mut self, needle: &str) -> String {
        let t0 = Instant::now();
        loop {
            match self.lines.recv_timeout(Duration::from_millis(200)) {
                Ok(l) => {
                    self.err.push(l.clone());
                    if l.contains(needle) {
                        return l;
                    }
                }
                Err(_) => {
                    if let Ok(Some(s)) = self.child.try_wait() {
                        panic!(
                            "the run exited ({s}) before printing {needle:?}:\n{}",
                            self.err.join("\n")
                        );
                    }
                    assert!(
                        t0.elapsed() < HANG_GUARD,
                        "no {needle:?}:\n{}",
                        self.err.join("\n")
                    );
                }
            }
        }
    }

    fn sigint(&self) {
        // SAFETY: our own child.
        unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGINT) };
    }

    /// Exit status, stdout, all of stderr.
    fn wait(mut self) -> (i32, String, String) {
        let t0 = Instant::now();
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if t0.elapsed() > HANG_GUARD {
                let _ = self.child.kill();
                panic!("the run hung:\n{}", self.err.join("\n"));
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        let mut out = String::new();
        std::io::Read::read_to_string(self.child.stdout.as_mut().unwrap(), &mut out).unwrap();
        while let Ok(l) = self.lines.recv_timeout(Duration::from_millis(500)) {
            self.err.push(l);
        }
        (status.code().unwrap_or(-1), out, self.err.join("\n"))
    }
}

/// The URL of the announce line `live: Foxglove WebSocket server on ws://HOST:PORT (...)`.
fn url_of(line: &str) -> String {
    line.split_whitespace()
        .find(|w| w.starts_with("ws://"))
        .unwrap_or_else(|| panic!("no URL in {line:?}"))
        .to_string()
}

/// Start the Foxglove client: `node client.js URL OUT [args]`.
fn client(url: &str, out: &Path, args: &[&str]) -> Child {
    Command::new("node")
        .arg(client_dir().join("client.js"))
        .arg(url)
        .arg(out)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_client(mut c: Child) -> Value {
    let t0 = Instant::now();
    loop {
        if let Some(s) = c.try_wait().unwrap() {
            let o = c.wait_with_output().unwrap();
            assert!(
                s.success(),
                "the live client failed ({s}):\n{}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
            eprintln!("{}", String::from_utf8_lossy(&o.stdout).trim());
            return Value::Null;
        }
        if t0.elapsed() > HANG_GUARD {
            let _ = c.kill();
            panic!("the live client hung");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// (log_time -> payload) of every message of `topic` in the recording, and the `/log` lines.
fn recording(dir: &Path, topic: &str) -> (BTreeMap<u64, Value>, Vec<String>) {
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let mut msgs = BTreeMap::new();
    let mut log = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == topic {
            msgs.insert(m.log_time, serde_json::from_slice(&m.data).unwrap());
        }
        if m.channel.topic == "/log" {
            let v: Value = serde_json::from_slice(&m.data).unwrap();
            log.push(v["message"].as_str().unwrap().to_string());
        }
    }
    (msgs, log)
}

/// Every `/joint_states` message the client got is the recording's message of that timestamp,
/// positions and velocities bit for bit; returns how many there were.
fn check_against_recording(got: &Value, dir: &Path) -> usize {
    let (rec, _) = recording(dir, "/joint_states");
    let msgs = got["messages"].as_array().unwrap();
    for m in msgs {
        assert_eq!(m["topic"], "/joint_states", "{m}");
        let t: u64 = m["timestamp"].as_str().unwrap().parse().unwrap();
        let r = rec
            .get(&t)
            .unwrap_or_else(|| panic!("live message at t = {t} ns is not in run.mcap"));
        let (a, b) = (
            m["data"]["joints"].as_array().unwrap(),
            r["joints"].as_array().unwrap(),
        );
        assert_eq!(a.len(), 6);
        for (x, y) in a.iter().zip(b) {
            assert_eq!(x["name"], y["name"]);
            assert_eq!(
                x["position"].as_f64().unwrap().to_bits(),
                y["position"].as_f64().unwrap().to_bits(),
                "t = {t}: live {x} vs recorded {y}"
            );
            assert_eq!(
                x["velocity"].as_f64().unwrap().to_bits(),
                y["velocity"].as_f64().unwrap().to_bits()
            );
        }
        // The message's own timestamp is the log time too.
        let ts = &m["data"]["timestamp"];
        assert_eq!(
            ts["sec"].as_u64().unwrap() * 1_000_000_000 + ts["nsec"].as_u64().unwrap(),
            t
        );
    }
    msgs.len()
}

/// Every topic of the recording advertised, with its schema name and encodings.
fn check_channels(got: &Value) {
    let channels = got["channels"].as_array().unwrap();
    let by_topic: BTreeMap<&str, &Value> = channels
        .iter()
        .map(|c| (c["topic"].as_str().unwrap(), c))
        .collect();
    for (topic, schema) in puma_recording::mcap_log::TOPIC_SCHEMAS {
        let c = by_topic
            .get(topic)
            .unwrap_or_else(|| panic!("{topic} not advertised: {channels:?}"));
        assert_eq!(c["schemaName"], schema, "{c}");
        assert_eq!(c["encoding"], "json");
        assert_eq!(c["schemaEncoding"], "jsonschema");
        let text = c["schema"].as_str().unwrap();
        assert!(
            serde_json::from_str::<Value>(text).is_ok(),
            "{topic}: schema not JSON"
        );
    }
}

#[test]
#[cfg_attr(
    no_node,
    ignore = "SKIPPED: needs Node.js 20 and npm: install them (the test runs npm ci in supervisor/tests/live_client); PUMA_REQUIRE_NODE=1 makes it fail instead"
)]
fn a_foxglove_client_gets_the_recordings_joint_states_live_in_realtime() {
    node_ready();
    let _g = serial();
    let dir = tmp("live", "realtime");
    let out = dir.with_extension("client.json");
    let mut run = Running::start(&[
        "run",
        "joint-nominal",
        "--duration",
        "4",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
        "--live",
        "127.0.0.1:0",
    ]);
    let line = run.wait_line("live: Foxglove WebSocket server on ws://");
    assert!(line.contains("every tick"), "{line}");
    let url = url_of(&line);
    let c = client(&url, &out, &["--topics", "/joint_states"]);
    wait_client(c);
    let (code, stdout, stderr) = run.wait();
    assert!(code == 0 || code == 3, "exit {code}\n{stdout}\n{stderr}");
    let got = read_json(&out);
    let s = summary(&dir);

    // The session: the run's metadata.
    let info = &got["serverInfo"];
    assert_eq!(info["sessionId"], s["run_id"], "{info}");
    let meta = &info["metadata"];
    assert_eq!(meta["scenario"], "joint-nominal");
    assert_eq!(meta["mode"], "realtime");
    assert_eq!(meta["live_rate"], "every tick");
    assert!(meta["effective_config"].as_str().unwrap().contains("dt_s"));
    check_channels(&got);
    // The shipped layout works live: every topic its panels read is served.
    let layout = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../foxglove/puma_layout.json"),
    )
    .unwrap();
    let served: Vec<&str> = got["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["topic"].as_str().unwrap())
        .collect();
    for topic in [
        "/tf",
        "/joint_states",
        "/joint_states/desired",
        "/tracking",
        "/control",
        "/timing",
        "/log",
    ] {
        assert!(
            layout.contains(&format!("\"{topic}")),
            "the layout no longer reads {topic}"
        );
        assert!(served.contains(&topic), "{topic} not served live");
    }

    // What it received is the recording.
    let n = check_against_recording(&got, &dir);
    assert!(n > 100, "only {n} /joint_states messages received");
    let live = &s["live"];
    assert_eq!(live["clients"], 1, "{live}");
    assert_eq!(live["messages_dropped"], 0, "{live}");
    assert_eq!(
        live["messages_sent"].as_u64().unwrap(),
        got["received"].as_u64().unwrap(),
        "every message sent arrived: {live}"
    );
    assert_eq!(live["url"], url.as_str());
    assert!(stdout.contains("live: served ws://"), "{stdout}");
    let (_, log) = recording(&dir, "/log");
    assert!(
        log.iter()
            .any(|l| l.contains("live: client") && l.contains("connected")),
        "{log:?}"
    );
    assert!(
        log.iter()
            .any(|l| l.starts_with("live: Foxglove WebSocket server")),
        "{log:?}"
    );
}

/// A run without an end, a client that takes `max` messages, then SIGINT: (exit status, stdout,
/// stderr, the run folder, what the client got, the announce line).
fn run_until_client_done(
    name: &str,
    mode: &str,
    extra: &[&str],
    client_args: &[&str],
) -> (i32, String, String, PathBuf, Value, String) {
    let dir = tmp("live", name);
    let out = dir.with_extension("client.json");
    let mut args = vec![
        "run",
        "joint-nominal",
        "--mode",
        mode,
        "--duration",
        "forever",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
        "--live",
        "127.0.0.1:0",
    ];
    args.extend_from_slice(extra);
    let mut run = Running::start(&args);
    let line = run.wait_line("live: Foxglove WebSocket server on ws://");
    let c = client(&url_of(&line), &out, client_args);
    wait_client(c);
    run.sigint();
    let (code, stdout, stderr) = run.wait();
    (code, stdout, stderr, dir, read_json(&out), line)
}

#[test]
#[cfg_attr(
    no_node,
    ignore = "SKIPPED: needs Node.js 20 and npm: install them (the test runs npm ci in supervisor/tests/live_client); PUMA_REQUIRE_NODE=1 makes it fail instead"
)]
fn lockstep_and_inprocess_runs_go_live_decimated_and_say_so() {
    node_ready();
    let _g = serial();
    for mode in ["lockstep", "inprocess"] {
        let t0 = Instant::now();
        let (code, stdout, stderr, dir, got, line) = run_until_client_done(
            mode,
            mode,
            &[],
            &["--topics", "/joint_states", "--max", "40"],
        );
        let wall_s = t0.elapsed().as_secs_f64();
        assert_eq!(code, 0, "{mode}: exit {code}\n{stdout}\n{stderr}");
        assert!(line.contains("decimated to at most 60 ticks/s"), "{line}");
        let meta = &got["serverInfo"]["metadata"];
        assert_eq!(meta["mode"], mode);
        assert!(
            meta["live_rate"]
                .as_str()
                .unwrap()
                .contains("at most 60 ticks/s"),
            "{meta}"
        );
        check_channels(&got);
        let n = check_against_recording(&got, &dir);
        assert!(n >= 40, "{mode}: {n} messages");
        // Decimated: ticks that carry /tf, at most 60 of them per second of wall time.
        let times: Vec<u64> = got["messages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["timestamp"].as_str().unwrap().parse().unwrap())
            .collect();
        for t in &times {
            assert_eq!(t % 10_000_000, 0, "{mode}: t = {t} ns is not a /tf tick");
        }
        assert!(
            (n as f64) <= 60.0 * wall_s + 1.0,
            "{mode}: {n} messages in {wall_s:.1} s of wall time: not decimated to 60/s"
        );
        let s = summary(&dir);
        assert_eq!(s["live"]["rate_hz"], 60.0, "{}", s["live"]);
        assert!(s["live"]["clients"].as_u64().unwrap() >= 1);
        let (_, log) = recording(&dir, "/log");
        assert!(
            log.iter()
                .any(|l| l.contains("live: Foxglove WebSocket server") && l.contains("decimated")),
            "{log:?}"
        );
    }
}

#[test]
#[cfg_attr(
    no_node,
    ignore = "SKIPPED: needs Node.js 20 and npm: install them (the test runs npm ci in supervisor/tests/live_client); PUMA_REQUIRE_NODE=1 makes it fail instead"
)]
fn a_stalled_client_is_dropped_with_a_log_line_and_the_run_goes_on() {
    node_ready();
    let _g = serial();
    let dir = tmp("live", "stalled");
    let out = dir.with_extension("client.json");
    // Lock-step, every /tf tick live: a heavy stream, so a client that stops reading is a
    // queue behind within a second or so.
    let mut run = Running::start(&[
        "run",
        "joint-nominal",
        "--mode",
        "lockstep",
        "--duration",
        "forever",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
        "--live",
        "127.0.0.1:0",
        "--live-rate-hz",
        "1000000",
    ]);
    let line = run.wait_line("live: Foxglove WebSocket server on ws://");
    let c = client(
        &url_of(&line),
        &out,
        &[
            "--topics",
            "all",
            "--stall-after",
            "100",
            "--seconds",
            "600",
        ],
    );
    let kicked = run.wait_line("behind");
    assert!(kicked.contains("disconnected"), "{kicked}");
    // The run went on: the recorder (which feeds the server) was never held up by it.
    let after = run.wait_line("live: client");
    let _ = after;
    std::thread::sleep(Duration::from_millis(500));
    run.sigint();
    let (code, stdout, stderr) = run.wait();
    let mut c = c;
    let _ = c.kill();
    let _ = c.wait();
    assert_eq!(code, 0, "exit {code}\n{stdout}\n{stderr}");
    let s = summary(&dir);
    let live = &s["live"];
    assert_eq!(live["clients_dropped_behind"], 1, "{live}");
    assert!(live["messages_dropped"].as_u64().unwrap() > 0, "{live}");
    assert_eq!(
        live["messages_dropped"].as_u64().unwrap(),
        live["dropped_feed"].as_u64().unwrap() + live["dropped_clients"].as_u64().unwrap()
    );
    assert_eq!(s["log_dropped"], 0, "the recording lost nothing: {s}");
    assert_eq!(s["recording"]["complete"], true);
    let (_, log) = recording(&dir, "/log");
    assert!(
        log.iter()
            .any(|l| l.contains("fell 8192 messages behind") && l.contains("disconnected")),
        "{log:?}"
    );
    assert!(
        stderr.contains("live stream incomplete"),
        "the drops are said at the end: {stderr}"
    );
}

#[test]
fn bad_live_flags_are_bad_input() {
    // No node needed: the server side only.
    let held = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let busy = held.local_addr().unwrap().to_string();
    let dir = tmp("live", "bad");
    for (args, needle) in [
        (vec!["--live", "nonsense"], "--live \"nonsense\""),
        (vec!["--live", &busy], "cannot listen"),
        (
            vec!["--live", "127.0.0.1:0", "--live-rate-hz", "0"],
            "--live-rate-hz",
        ),
        (vec!["--live-rate-hz", "10"], "needs --live"),
    ] {
        let mut a = vec![
            "run",
            "joint-nominal",
            "--duration",
            "0.1",
            "--mode",
            "inprocess",
            "--no-plots",
            "--out",
            dir.to_str().unwrap(),
        ];
        a.extend(args.iter().copied());
        let (code, o, e) = common::supervisor(&a);
        assert_eq!(code, 2, "{args:?}: {o}\n{e}");
        assert!(e.contains(needle), "{args:?}: {e}");
        assert!(!dir.exists(), "{args:?}: the run folder was written");
    }
}
