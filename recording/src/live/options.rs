//! `--live [ADDR]` and `--live-rate-hz HZ` of a `run`, checked ([`options`]), and which ticks
//! go live ([`Decimation`]).

use super::{DEFAULT_ADDR, DEFAULT_DECIMATED_RATE_HZ};
use crate::schemas::TF_DECIMATION;
use puma_scenario::BadInput;
use std::net::{SocketAddr, ToSocketAddrs};

/// Which ticks go live.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decimation {
    /// Every message of every tick.
    EveryTick,
    /// At most this many ticks per second of wall-clock time.
    AtMost(f64),
}

impl Decimation {
    /// As the run says it.
    pub fn describe(&self, mode: &str) -> String {
        match self {
            Decimation::EveryTick => "every tick".into(),
            Decimation::AtMost(hz) => format!(
                "decimated to at most {hz} ticks/s of wall-clock time: the {mode} run goes faster than real time; every {TF_DECIMATION}th tick is a candidate, run.mcap has every tick"
            ),
        }
    }
}

/// `--live` and `--live-rate-hz`, checked.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// Where to listen.
    pub addr: SocketAddr,
    /// The text of `--live` (for messages).
    pub addr_text: String,
    /// Which ticks go live.
    pub decimation: Decimation,
    /// The run's mode name.
    pub mode: &'static str,
}

/// The live options of a `run` (`None`: no `--live`). Bad values are [`BadInput`] (exit 2),
/// naming the flag and what it accepts.
pub fn options(
    live: Option<&str>,
    rate_hz: Option<f64>,
    mode: &'static str,
) -> Result<Option<LiveOptions>, BadInput> {
    let Some(text) = live else {
        if rate_hz.is_some() {
            return Err(BadInput(
                "--live-rate-hz needs --live [ADDR]; accepted: --live --live-rate-hz HZ".into(),
            ));
        }
        return Ok(None);
    };
    let addr = parse_addr(text)?;
    if let Some(hz) = rate_hz {
        if !(hz.is_finite() && hz > 0.0) {
            return Err(BadInput(format!(
                "--live-rate-hz {hz}: accepted a number of ticks per second > 0 (default {DEFAULT_DECIMATED_RATE_HZ} in lock-step and in-process, every tick in realtime)"
            )));
        }
    }
    let decimation = match (mode, rate_hz) {
        (_, Some(hz)) => Decimation::AtMost(hz),
        ("realtime", None) => Decimation::EveryTick,
        (_, None) => Decimation::AtMost(DEFAULT_DECIMATED_RATE_HZ),
    };
    Ok(Some(LiveOptions {
        addr,
        addr_text: text.to_string(),
        decimation,
        mode,
    }))
}

fn parse_addr(text: &str) -> Result<SocketAddr, BadInput> {
    let bad = |why: &str| {
        BadInput(format!(
            "--live {text:?}: {why}; accepted HOST:PORT with a port 0..=65535 (e.g. {DEFAULT_ADDR}, the default; port 0: any free port); a scenario goes before --live, or write --live={DEFAULT_ADDR}"
        ))
    };
    if let Ok(a) = text.parse::<SocketAddr>() {
        return Ok(a);
    }
    let Some((host, port)) = text.rsplit_once(':') else {
        return Err(bad("no port"));
    };
    if host.is_empty() || port.parse::<u16>().is_err() {
        return Err(bad("not a host and port"));
    }
    match text.to_socket_addrs() {
        Ok(mut a) => a.next().ok_or_else(|| bad("the host has no address")),
        Err(e) => Err(bad(&format!("cannot resolve the host ({e})"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_flags_name_the_flag_and_what_is_accepted() {
        for bad in ["nonsense", "127.0.0.1", "127.0.0.1:99999", ":8765"] {
            let e = options(Some(bad), None, "realtime").unwrap_err();
            assert!(
                e.0.contains("--live") && e.0.contains("HOST:PORT"),
                "{}",
                e.0
            );
        }
        for hz in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = options(Some(DEFAULT_ADDR), Some(hz), "lockstep").unwrap_err();
            assert!(
                e.0.contains("--live-rate-hz") && e.0.contains("> 0"),
                "{}",
                e.0
            );
        }
        assert!(options(None, Some(10.0), "lockstep").is_err());
        assert!(options(None, None, "lockstep").unwrap().is_none());
    }

    #[test]
    fn decimation_defaults_by_mode() {
        let d = |m| {
            options(Some(DEFAULT_ADDR), None, m)
                .unwrap()
                .unwrap()
                .decimation
        };
        assert_eq!(d("realtime"), Decimation::EveryTick);
        assert_eq!(d("lockstep"), Decimation::AtMost(60.0));
        assert_eq!(d("inprocess"), Decimation::AtMost(60.0));
        let o = options(Some("localhost:0"), Some(5.0), "realtime")
            .unwrap()
            .unwrap();
        assert_eq!(o.decimation, Decimation::AtMost(5.0));
    }
}
