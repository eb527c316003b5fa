//! The command line of the plant and controller processes, defined once: the supervisor builds
//! it, the children parse it, and a user can type it to start one process by hand.

use crate::clock::monotonic_ns;
use crate::rt::RtRequest;
use clap::Parser;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Options of `puma-plant` and `puma-controller`.
#[derive(Debug, Clone, PartialEq, Parser)]
#[command(
    version,
    about = "A process of a puma-rt run (normally started by puma-supervisor)"
)]
pub struct ChildArgs {
    /// The run id (the supervisor prints it); names every service of the run.
    #[arg(long)]
    pub run_id: String,
    /// The scenario file of the run.
    #[arg(long)]
    pub scenario: PathBuf,
    /// Control law (controller only): ansmc or smc.
    #[arg(long)]
    pub controller: Option<String>,
    /// Run with SCHED_FIFO at this priority.
    #[arg(long)]
    pub fifo_priority: Option<i32>,
    /// Pin to this core.
    #[arg(long)]
    pub core: Option<usize>,
    /// Lock memory (mlockall) once every port exists.
    #[arg(long)]
    pub mlockall: bool,
    /// Timer slack 1 ns.
    #[arg(long)]
    pub timer_slack: bool,
    /// Hold /dev/cpu_dma_latency at 0 while running.
    #[arg(long)]
    pub pm_qos: bool,
    /// Exit when no tick came for this long after the run started, ms (a hung supervisor).
    #[arg(long, default_value_t = 1000)]
    pub watchdog_ms: u64,
    /// Exit when this process is no longer the parent (the supervisor died).
    #[arg(long)]
    pub parent_pid: Option<u32>,
    /// How long to keep trying to open the run's services, ms.
    #[arg(long, default_value_t = 10_000)]
    pub connect_timeout_ms: u64,
}

impl ChildArgs {
    /// The RT knobs asked for.
    pub fn rt(&self) -> RtRequest {
        RtRequest {
            fifo_priority: self.fifo_priority,
            core: self.core,
            mlockall: self.mlockall,
            timer_slack: self.timer_slack,
            pm_qos: self.pm_qos,
        }
    }

    /// As command-line arguments (without the program name).
    pub fn to_args(&self) -> Vec<String> {
        let mut a = vec![
            "--run-id".to_string(),
            self.run_id.clone(),
            "--scenario".to_string(),
            self.scenario.display().to_string(),
            "--watchdog-ms".to_string(),
            self.watchdog_ms.to_string(),
            "--connect-timeout-ms".to_string(),
            self.connect_timeout_ms.to_string(),
        ];
        if let Some(c) = &self.controller {
            a.extend(["--controller".to_string(), c.clone()]);
        }
        if let Some(p) = self.fifo_priority {
            a.extend(["--fifo-priority".to_string(), p.to_string()]);
        }
        if let Some(c) = self.core {
            a.extend(["--core".to_string(), c.to_string()]);
        }
        if let Some(p) = self.parent_pid {
            a.extend(["--parent-pid".to_string(), p.to_string()]);
        }
        for (on, flag) in [
            (self.mlockall, "--mlockall"),
            (self.timer_slack, "--timer-slack"),
            (self.pm_qos, "--pm-qos"),
        ] {
            if on {
                a.push(flag.to_string());
            }
        }
        a
    }
}

/// Name the calling process/thread (what `ps` and `top` show).
pub fn set_process_name(name: &str) {
    let mut buf = [0u8; 16];
    let n = name.len().min(15);
    buf[..n].copy_from_slice(&name.as_bytes()[..n]);
    // SAFETY: PR_SET_NAME reads a NUL-terminated string of at most 16 bytes.
    unsafe { libc::prctl(libc::PR_SET_NAME, buf.as_ptr() as libc::c_ulong, 0, 0, 0) };
}

/// The parent process id.
pub fn parent_pid() -> u32 {
    // SAFETY: no arguments.
    unsafe { libc::getppid() as u32 }
}

/// A watchdog thread: the process exits if its parent is gone or, once armed, when no tick came
/// for `timeout`. (PR_SET_PDEATHSIG, set by the supervisor, normally ends it at once.)
pub struct Watchdog {
    last_tick_ns: Arc<AtomicU64>,
    armed: Arc<AtomicBool>,
}

impl Watchdog {
    /// Start the watchdog of process `who`.
    pub fn spawn(who: &'static str, parent: Option<u32>, timeout: Duration) -> Self {
        let last_tick_ns = Arc::new(AtomicU64::new(monotonic_ns()));
        let armed = Arc::new(AtomicBool::new(false));
        let (last, arm) = (last_tick_ns.clone(), armed.clone());
        let timeout_ns = timeout.as_nanos() as u64;
        std::thread::Builder::new()
            .name("watchdog".into())
            .spawn(move || loop {
                std::thread::sleep(Duration::from_millis(10));
                if let Some(p) = parent {
                    if parent_pid() != p {
                        eprintln!("{who}: the supervisor (pid {p}) is gone; exiting");
                        std::process::exit(3);
                    }
                }
                let idle = monotonic_ns().saturating_sub(last.load(Ordering::Relaxed));
                if arm.load(Ordering::Relaxed) && idle > timeout_ns {
                    eprintln!(
                        "{who}: no tick for {} ms; the supervisor hangs; exiting",
                        idle / 1_000_000
                    );
                    std::process::exit(3);
                }
            })
            .expect("spawn the watchdog thread");
        Watchdog {
            last_tick_ns,
            armed,
        }
    }

    /// A tick came.
    #[inline]
    pub fn feed(&self, now_ns: u64) {
        self.last_tick_ns.store(now_ns, Ordering::Relaxed);
        self.armed.store(true, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arguments_round_trip() {
        let a = ChildArgs {
            run_id: "12-ab".into(),
            scenario: "runs/x/scenario.toml".into(),
            controller: Some("smc".into()),
            fifo_priority: Some(70),
            core: Some(1),
            mlockall: true,
            timer_slack: false,
            pm_qos: true,
            watchdog_ms: 500,
            parent_pid: Some(42),
            connect_timeout_ms: 3000,
        };
        let mut argv = vec!["puma-plant".to_string()];
        argv.extend(a.to_args());
        assert_eq!(ChildArgs::try_parse_from(argv).unwrap(), a);
    }
}
