//! `puma-bench remote`: the loop across two hosts on one machine (and its two internal
//! halves, `remote-echo` and `remote-probe`, which it starts in the two namespaces).

use crate::cli::Cli;
use crate::output::{emit, pct_header, pct_row, progress_bar};
use anyhow::{bail, Result};
use puma_bench::remote::probe;
use puma_bench::remote::run::{self, RemoteOptions};
use puma_bench::remote::RemoteReport;
use std::fmt::Write as _;
use std::time::Duration;

/// How long an echo waits for its first and each further request.
const ECHO_IDLE: Duration = Duration::from_secs(30);

/// Runs `puma-bench remote`.
pub(crate) fn run(cli: &Cli, seconds: f64, scenario: &str, rates: &[u32]) -> Result<()> {
    let opts = RemoteOptions {
        bench: std::env::current_exe()?,
        seconds,
        scenario: scenario.to_string(),
        rates_hz: rates.to_vec(),
    };
    let pb = progress_bar(4.0 * seconds * rates.len() as f64);
    let report = run::run(&opts, &|f| {
        if let Some(pb) = &pb {
            pb.set_position((f * 1000.0) as u64)
        }
    })?;
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    emit(cli.json, "remote", cli.rt, report, table)
}

fn table(r: &RemoteReport) -> String {
    let mut s = format!(
        "two network namespaces joined by a veth pair, {} s per part\n",
        r.seconds
    );
    s.push_str(&pct_header());
    for t in &r.round_trips {
        let name = format!(
            "{} round trip ({}+{} B), 1 per {} us",
            t.link, t.bytes.0, t.bytes.1, t.cadence_us
        );
        s.push_str(&pct_row(&name, &t.rtt_us));
        if t.lost > 0 {
            let _ = writeln!(
                s,
                "  {} round trips without an answer within a period",
                t.lost
            );
        }
    }
    for l in &r.loops {
        s.push_str(&pct_row(
            &format!("loop, {}, {} us", l.loop_, l.cadence_us),
            &l.loop_latency_us,
        ));
        if let Some(rtt) = &l.link_rtt_us {
            s.push_str(&pct_row("  of which the link", rtt));
        }
        let _ = writeln!(
            s,
            "  {}: {} ticks, {} deadline misses{}",
            l.status,
            l.ticks_released,
            l.deadline_misses,
            l.link_share_p50
                .map(|x| format!(", the link {:.0} % of the loop's p50", 100.0 * x))
                .unwrap_or_default()
        );
    }
    for g in &r.goals {
        let _ = writeln!(
            s,
            "goal at {} us: {} misses (0), loop p50 {:.1} us (<= {:.1}: link p50 + same-host p50), p99 {:.1} us (<= {:.0}): {}",
            g.cadence_us,
            g.misses,
            g.loop_p50_us,
            g.p50_bound_us,
            g.loop_p99_us,
            g.p99_bound_us,
            if g.met { "met" } else { "MISSED" }
        );
    }
    s
}

/// `remote-echo`.
pub(crate) fn echo(udp: Option<&str>, zenoh: Option<&str>) -> Result<()> {
    match (udp, zenoh) {
        (Some(a), None) => probe::udp_echo(a, ECHO_IDLE)?,
        (None, Some(e)) => probe::zenoh_echo(e, ECHO_IDLE)?,
        _ => bail!("remote-echo: give one of --udp ADDR:PORT or --zenoh ENDPOINT"),
    }
    Ok(())
}

/// `remote-probe`: one JSON object on stdout.
pub(crate) fn probe(
    udp: Option<&str>,
    zenoh: Option<&str>,
    seconds: f64,
    cadence_us: u64,
) -> Result<()> {
    let cadence = Duration::from_micros(cadence_us.max(1));
    let n = (seconds / cadence.as_secs_f64()).round() as usize;
    let rt = match (udp, zenoh) {
        (Some(a), None) => probe::udp_probe(a, n, cadence)?,
        (None, Some(e)) => probe::zenoh_probe(e, n, cadence)?,
        _ => bail!("remote-probe: give one of --udp ADDR:PORT or --zenoh ENDPOINT"),
    };
    println!("{}", serde_json::to_string(&rt)?);
    Ok(())
}
