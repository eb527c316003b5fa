//! `puma-bench remote` end to end: the namespaces, the two bare round trips, the two loops.

use super::netns::{NetnsError, TwoHosts};
use super::{Goal, LoopRow, RemoteReport, RoundTrip, CONTROLLER_ADDR, PLANT_ADDR};
use puma_record::stats::Percentiles;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};

/// Why `puma-bench remote` could not measure.
#[derive(Debug, thiserror::Error)]
pub enum RemoteBenchError {
    /// The namespaces.
    #[error(transparent)]
    Netns(#[from] NetnsError),
    /// A process could not start or gave no answer.
    #[error("{what}: {detail}")]
    Part {
        /// Which part.
        what: String,
        /// What went wrong.
        detail: String,
    },
}

fn part(what: &str, detail: impl std::fmt::Display) -> RemoteBenchError {
    RemoteBenchError::Part {
        what: what.to_string(),
        detail: detail.to_string(),
    }
}

/// What the runs use.
pub struct RemoteOptions {
    /// This benchmark's binary (`remote-echo`, `remote-probe`).
    pub bench: PathBuf,
    /// Seconds per part.
    pub seconds: f64,
    /// The scenario of the loops.
    pub scenario: String,
    /// The rates, Hz (each measured in full: round trips and loops at its period).
    pub rates_hz: Vec<u32>,
}

fn spawn(mut c: std::process::Command, what: &str) -> Result<Child, RemoteBenchError> {
    c.stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| part(what, e))
}

fn wait(c: Child, what: &str) -> Result<String, RemoteBenchError> {
    let out = c.wait_with_output().map_err(|e| part(what, e))?;
    if !out.status.success() {
        return Err(part(
            what,
            format!(
                "{}: {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        ));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// One bare round trip: the echo in the controller's namespace, the probe in the plant's.
fn round_trip(
    h: &TwoHosts,
    o: &RemoteOptions,
    kind: &str,
    cadence_us: u64,
) -> Result<RoundTrip, RemoteBenchError> {
    let (echo_at, probe_at) = match kind {
        "udp" => (
            format!("{CONTROLLER_ADDR}:7500"),
            format!("{CONTROLLER_ADDR}:7500"),
        ),
        _ => (
            format!("tcp/{PLANT_ADDR}:7501"),
            format!("tcp/{PLANT_ADDR}:7501"),
        ),
    };
    let mut e = TwoHosts::exec(&h.controller, &o.bench);
    e.args(["remote-echo", &format!("--{kind}"), &echo_at]);
    let echo = spawn(e, "remote-echo")?;
    let mut p = TwoHosts::exec(&h.plant, &o.bench);
    p.args(["remote-probe", &format!("--{kind}"), &probe_at])
        .args(["--seconds", &o.seconds.to_string()])
        .args(["--cadence-us", &cadence_us.to_string()]);
    let probe = wait(spawn(p, "remote-probe")?, "remote-probe");
    let echoed = wait(echo, "remote-echo");
    let text = probe?;
    echoed?;
    serde_json::from_str(&text).map_err(|e| part("remote-probe's answer", e))
}

/// A number of `summary.json`.
fn num(v: &serde_json::Value, path: &[&str]) -> f64 {
    path.iter().fold(v, |v, k| &v[*k]).as_f64().unwrap_or(0.0)
}

fn pct(v: &serde_json::Value) -> Percentiles {
    Percentiles {
        p50: num(v, &["p50"]),
        p90: num(v, &["p90"]),
        p99: num(v, &["p99"]),
        p999: num(v, &["p999"]),
        max: num(v, &["max"]),
        count: num(v, &["count"]) as u64,
    }
}

/// The scenario of the loops at `cadence_us`, written to `dir`: `dt_s` set to the period and,
/// at a period longer than the scenario's, the ANSMC's learning rate `eta` scaled by the
/// ratio of the periods (`Ts * eta` kept, the quantity of its discrete-time stability limit
/// `Ts * eta * h^2 < 2`: the scenario's own `eta` is beyond it at 500 Hz).
fn scenario_at(
    o: &RemoteOptions,
    cadence_us: u64,
    dir: &Path,
) -> Result<PathBuf, RemoteBenchError> {
    let what = "the scenario of the loops";
    let s = puma_stack::scenarios::resolve(Some(&o.scenario)).map_err(|e| part(what, e))?;
    let dt = cadence_us as f64 * 1e-6;
    let mut sets = vec![("dt_s".to_string(), toml::Value::Float(dt))];
    if dt > s.dt_s {
        let eta = s
            .controller
            .ansmc
            .eta
            .0
            .map(|e| toml::Value::Float(e * s.dt_s / dt));
        sets.push((
            "controller.ansmc.eta".to_string(),
            toml::Value::Array(eta.to_vec()),
        ));
    }
    let s = s
        .with_overrides(&sets, "puma-bench remote")
        .map_err(|e| part(what, e))?;
    std::fs::create_dir_all(dir).map_err(|e| part(what, e))?;
    let file = dir.join(format!("scenario-{cadence_us}us.toml"));
    std::fs::write(&file, &s.source).map_err(|e| part(what, e))?;
    Ok(file)
}

/// One loop: `puma-supervisor run` in the plant's namespace, with the controller beside it or
/// (`remote`) on the other side, isolated.
fn stack_loop(
    h: &TwoHosts,
    o: &RemoteOptions,
    remote: bool,
    cadence_us: u64,
) -> Result<LoopRow, RemoteBenchError> {
    let supervisor = o.bench.with_file_name("puma-supervisor");
    let out = std::env::temp_dir().join(format!(
        "puma-bench-remote-{}-{}",
        std::process::id(),
        remote
    ));
    let _ = std::fs::remove_dir_all(&out);
    let scenario = scenario_at(
        o,
        cadence_us,
        &std::env::temp_dir().join(format!("puma-bench-remote-{}", std::process::id())),
    )?;
    let endpoint = format!("tcp/{PLANT_ADDR}:7447");
    let controller = if remote {
        let exe = o.bench.with_file_name("puma-controller");
        let cmd = format!(
            "{} --remote {endpoint} --connect-timeout-ms 30000",
            exe.display()
        );
        Some(spawn(
            h.isolated_controller(&cmd),
            "puma-controller --remote",
        )?)
    } else {
        None
    };
    let mut s = TwoHosts::exec(&h.plant, &supervisor);
    s.arg("run")
        .arg(&scenario)
        .args(["--no-plots", "--connect-timeout", "30"])
        .args(["--duration", &o.seconds.to_string()])
        .arg("--out")
        .arg(&out);
    if remote {
        s.args(["--controller-remote", &endpoint]);
    }
    let ran = wait(spawn(s, "puma-supervisor run")?, "puma-supervisor run");
    if let Some(c) = controller {
        wait(c, "puma-controller --remote")?;
    }
    ran?;
    row(&out.join("summary.json"), remote, cadence_us)
}

fn row(path: &Path, remote: bool, cadence_us: u64) -> Result<LoopRow, RemoteBenchError> {
    let text = std::fs::read_to_string(path).map_err(|e| part("summary.json", e))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| part("summary.json", e))?;
    let t = &v["timing"];
    let loop_latency_us = pct(&t["loop_latency_us"]);
    let link_rtt_us = remote.then(|| pct(&t["hops_us"]["controller_step"]));
    Ok(LoopRow {
        loop_: if remote { "over the link" } else { "same host" }.into(),
        cadence_us,
        link_share_p50: link_rtt_us
            .map(|l| l.p50 / loop_latency_us.p50)
            .filter(|x| x.is_finite()),
        loop_latency_us,
        link_rtt_us,
        deadline_misses: num(t, &["deadline_misses"]) as u64,
        ticks_released: num(t, &["ticks_released"]) as u64,
        status: v["status"].as_str().unwrap_or("?").to_string(),
    })
}

/// Measure everything, `progress(done_share)` after each part.
pub fn run(o: &RemoteOptions, progress: &dyn Fn(f64)) -> Result<RemoteReport, RemoteBenchError> {
    let h = TwoHosts::new("remote")?;
    let (mut round_trips, mut loops, mut goals) = (Vec::new(), Vec::new(), Vec::new());
    let parts = 4.0 * o.rates_hz.len() as f64;
    let mut done = 0.0;
    for &hz in &o.rates_hz {
        let cadence_us = 1_000_000 / u64::from(hz.max(1));
        for kind in ["udp", "zenoh"] {
            round_trips.push(round_trip(&h, o, kind, cadence_us)?);
            done += 1.0;
            progress(done / parts);
        }
        for remote in [false, true] {
            loops.push(stack_loop(&h, o, remote, cadence_us)?);
            done += 1.0;
            progress(done / parts);
        }
        goals.extend(Goal::of(cadence_us, &round_trips, &loops));
    }
    Ok(RemoteReport {
        seconds: o.seconds,
        cadence_us: o
            .rates_hz
            .first()
            .map_or(1000, |&hz| 1_000_000 / u64::from(hz.max(1))),
        round_trips,
        loops,
        goals,
    })
}
