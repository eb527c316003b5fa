//! The echo process's command line ([`EchoArgs`]), which the initiator builds and the echo
//! parses.

use super::error::IpcError;
use super::options::Transport;
use super::protocol::ECHO_IDLE_TIMEOUT;
use clap::Parser;
use std::os::fd::RawFd;

/// The hidden argument that marks the echo process (index 1 of its argument list).
pub const ECHO_ARG: &str = "__ipc-echo";

/// Everything the echo process needs: `puma-bench __ipc-echo --transport ... [--core N] ...`
/// ([`ECHO_ARG`] in the place of the program name), built by [`EchoArgs::to_args`].
#[derive(Debug, Clone, PartialEq, Eq, Parser)]
#[command(name = ECHO_ARG, about = "(internal) The echo process of `puma-bench ipc`")]
pub(super) struct EchoArgs {
    /// The transport to echo.
    #[arg(long, value_parser = Transport::parse)]
    pub(super) transport: Transport,
    /// Pin to this core.
    #[arg(long)]
    pub(super) core: Option<usize>,
    /// SCHED_FIFO priority.
    #[arg(long)]
    pub(super) fifo: Option<i32>,
    /// Hold /dev/cpu_dma_latency at 0.
    #[arg(long)]
    pub(super) pm_qos: bool,
    /// sched_yield on every empty poll (busy-poll).
    #[arg(long = "yield")]
    pub(super) yield_spin: bool,
    /// The entry's id, which names its iceoryx2 services (iceoryx2 transports).
    #[arg(long)]
    pub(super) run_id: Option<String>,
    /// Inherited descriptors `R,W` (socket: the same one twice; socket and pipe).
    #[arg(long, value_parser = parse_fds)]
    pub(super) fds: Option<(RawFd, RawFd)>,
    /// Exit at once if this is no longer the parent.
    #[arg(long)]
    pub(super) parent_pid: Option<u32>,
    /// A spinning echo gives up after this long without a message, ms.
    #[arg(long, default_value_t = ECHO_IDLE_TIMEOUT.as_millis() as u64)]
    pub(super) idle_timeout_ms: u64,
    /// The initiator's period, µs (none: back to back); timed-poll's due times.
    #[arg(long)]
    pub(super) period_us: Option<u64>,
    /// timed-poll: start polling this long before a message is due, µs.
    #[arg(long, default_value_t = poll_defaults().0)]
    pub(super) poll_lead_us: u64,
    /// timed-poll: poll at most this long, then the event wait, µs.
    #[arg(long, default_value_t = poll_defaults().1)]
    pub(super) poll_window_us: u64,
}

/// The stack's timed-poll lead and window, µs (`realtime.poll_lead_us`, `poll_window_us`).
pub(super) fn poll_defaults() -> (u64, u64) {
    let r = puma_scenario::RealtimeSpec::default();
    (r.poll_lead_us, r.poll_window_us)
}

fn parse_fds(v: &str) -> Result<(RawFd, RawFd), String> {
    let bad = || format!("expected R,W, got {v:?}");
    let (r, w) = v.split_once(',').ok_or_else(bad)?;
    Ok((r.parse().map_err(|_| bad())?, w.parse().map_err(|_| bad())?))
}

impl EchoArgs {
    /// The echo's arguments, [`ECHO_ARG`] first.
    pub(super) fn to_args(&self) -> Vec<String> {
        let mut a = vec![
            ECHO_ARG.to_string(),
            "--transport".into(),
            self.transport.name().into(),
            "--idle-timeout-ms".into(),
            self.idle_timeout_ms.to_string(),
            "--poll-lead-us".into(),
            self.poll_lead_us.to_string(),
            "--poll-window-us".into(),
            self.poll_window_us.to_string(),
        ];
        for (flag, v) in [
            ("--core", self.core.map(|c| c.to_string())),
            ("--fifo", self.fifo.map(|p| p.to_string())),
            ("--run-id", self.run_id.clone()),
            ("--fds", self.fds.map(|(r, w)| format!("{r},{w}"))),
            ("--parent-pid", self.parent_pid.map(|p| p.to_string())),
            ("--period-us", self.period_us.map(|p| p.to_string())),
        ] {
            if let Some(v) = v {
                a.extend([flag.to_string(), v]);
            }
        }
        for (on, flag) in [(self.pm_qos, "--pm-qos"), (self.yield_spin, "--yield")] {
            if on {
                a.push(flag.to_string());
            }
        }
        a
    }

    /// Parse `argv` ([`ECHO_ARG`] first) and check that the transport has what it needs.
    pub(super) fn from_argv(argv: &[String]) -> Result<Self, IpcError> {
        let a = EchoArgs::try_parse_from(argv).map_err(|e| IpcError::Args(e.to_string()))?;
        if a.transport.is_iceoryx2() && a.run_id.is_none() {
            return Err(IpcError::Args("--run-id missing".into()));
        }
        if !a.transport.is_iceoryx2() && a.fds.is_none() {
            return Err(IpcError::Args("--fds missing".into()));
        }
        Ok(a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ipc::maybe_run_echo;

    #[test]
    fn echo_args_round_trip() {
        let a = EchoArgs {
            transport: Transport::Iceoryx2Event,
            core: Some(1),
            fifo: Some(80),
            pm_qos: true,
            yield_spin: false,
            run_id: Some("1-2-3".into()),
            fds: None,
            parent_pid: Some(77),
            idle_timeout_ms: 1234,
            period_us: Some(1000),
            poll_lead_us: 40,
            poll_window_us: 160,
        };
        let args = a.to_args();
        assert_eq!(args[0], ECHO_ARG);
        assert_eq!(EchoArgs::try_parse_from(&args).unwrap(), a);
        assert_eq!(EchoArgs::from_argv(&args).unwrap(), a);
        let b = EchoArgs {
            transport: Transport::Pipe,
            core: None,
            fifo: None,
            pm_qos: false,
            yield_spin: true,
            run_id: None,
            fds: Some((5, 8)),
            parent_pid: None,
            idle_timeout_ms: 10,
            period_us: None,
            poll_lead_us: 50,
            poll_window_us: 150,
        };
        assert_eq!(EchoArgs::from_argv(&b.to_args()).unwrap(), b);
        // The idle timeout has its default.
        let c = EchoArgs::from_argv(&s(&[
            ECHO_ARG,
            "--transport",
            "unix-socket",
            "--fds",
            "3,3",
        ]))
        .unwrap();
        assert_eq!(c.idle_timeout_ms, ECHO_IDLE_TIMEOUT.as_millis() as u64);
        assert_eq!(c.fds, Some((3, 3)));
        // No period: back to back; lead and window are the stack's defaults.
        assert_eq!(c.period_us, None);
        assert_eq!((c.poll_lead_us, c.poll_window_us), poll_defaults());
        assert_eq!(poll_defaults(), (50, 150));
        // The new transports parse and need a run id like every iceoryx2 transport.
        for t in ["iceoryx2-event-semaphore", "iceoryx2-timed-poll"] {
            let d = EchoArgs::from_argv(&s(&[
                ECHO_ARG,
                "--transport",
                t,
                "--run-id",
                "1-a",
                "--period-us",
                "500",
            ]))
            .unwrap();
            assert_eq!(d.transport.name(), t);
            assert_eq!(d.period_us, Some(500));
            assert!(EchoArgs::from_argv(&s(&[ECHO_ARG, "--transport", t])).is_err());
        }
    }
    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }
    #[test]
    fn echo_args_reject_garbage() {
        let parse = |v: &[&str]| {
            let mut argv = s(&[ECHO_ARG]);
            argv.extend(s(v));
            EchoArgs::from_argv(&argv)
        };
        assert!(parse(&["--transport", "carrier-pigeon"]).is_err());
        assert!(parse(&["--transport", "pipe"]).is_err()); // no --fds
        assert!(parse(&["--transport", "iceoryx2-event"]).is_err()); // no --run-id
        assert!(parse(&["--transport", "pipe", "--fds", "3"]).is_err());
        assert!(parse(&["--transport"]).is_err());
        assert!(parse(&["--transport", "pipe", "--fds", "3,4", "--core", "x"]).is_err());
        assert!(parse(&["--transport", "pipe", "--fds", "3,4", "--bogus"]).is_err());
        assert!(matches!(parse(&[]), Err(IpcError::Args(_))));
        assert!(maybe_run_echo(&s(&["puma-bench", "ipc"])).is_none());
        assert_eq!(
            maybe_run_echo(&s(&["puma-bench", ECHO_ARG, "--transport", "pipe"])),
            Some(2)
        );
    }
}
