//! The command line of the plant and controller processes, defined once: the supervisor builds
//! it, the children parse it, and a user can type it to start one process by hand.

use crate::clock::monotonic_ns;
use crate::rt::RtRequest;
use clap::Parser;
use puma_scenario::Handoff;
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
    /// The run id (the supervisor prints it); names every service of the run. Required, except
    /// for a controller on another host (`--remote` alone).
    #[arg(long, default_value = "", hide_default_value = true)]
    pub run_id: String,
    /// The scenario file of the run. Required, except with `--remote` alone (the controller
    /// then takes the scenario from the supervisor).
    #[arg(long, default_value = "", hide_default_value = true, value_parser = any_path)]
    pub scenario: PathBuf,
    /// Control law (controller only): ansmc, smc or pd.
    #[arg(long)]
    pub controller: Option<String>,
    /// Controller only: the loop across hosts over Zenoh, e.g. `tcp/10.0.0.1:7447`. Alone:
    /// this is the controller on another host; it connects to the supervisor listening there
    /// (`puma-supervisor run --controller-remote ENDPOINT`), waiting up to
    /// `--connect-timeout-ms`. With `--run-id` and `--scenario` (the supervisor starts it so):
    /// the plant side's bridge, listening there.
    #[arg(long, value_parser = |s: &str| parse_endpoint("--remote", s).map_err(|e| e.to_string()))]
    pub remote: Option<String>,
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
    /// How the process waits for its input (event, event-semaphore, timed-poll); the
    /// supervisor passes its run's. `timed-poll` takes its lead and window from the scenario.
    #[arg(long, value_parser = parse_handoff, default_value = "event")]
    pub handoff: Handoff,
}

/// A path, empty allowed (clap's own path parser refuses the empty default of `--scenario`).
fn any_path(s: &str) -> Result<PathBuf, String> {
    Ok(PathBuf::from(s))
}

/// `--handoff`'s value.
pub fn parse_handoff(s: &str) -> Result<Handoff, String> {
    Handoff::from_name(s)
        .ok_or_else(|| format!("{s:?} is not a hand-off mode; accepted: {}", Handoff::NAMES))
}

/// The command line of a child lacks what it needs.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--run-id and --scenario are required (the supervisor passes them), unless --remote ENDPOINT alone starts a controller on another host")]
pub struct MissingRunArgs;

/// `--remote` / `--controller-remote` named no Zenoh endpoint.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{flag}: {value:?} is not a Zenoh endpoint; accepted: tcp/HOST:PORT (e.g. tcp/10.0.0.1:7447)"
)]
pub struct EndpointError {
    /// The flag.
    pub flag: &'static str,
    /// What it was given.
    pub value: String,
}

/// Check the value of `flag`, a Zenoh locator this project accepts: `tcp/HOST:PORT` (the
/// only transport built in).
pub fn parse_endpoint(flag: &'static str, value: &str) -> Result<String, EndpointError> {
    let err = || EndpointError {
        flag,
        value: value.to_string(),
    };
    let rest = value.strip_prefix("tcp/").ok_or_else(err)?;
    let (host, port) = rest.rsplit_once(':').ok_or_else(err)?;
    let port_ok = port.parse::<u16>().is_ok_and(|p| p != 0);
    if host.is_empty() || !port_ok || host.contains(['/', ' ']) {
        return Err(err());
    }
    Ok(value.to_string())
}

impl ChildArgs {
    /// A controller on another host: `--remote` without a run (no `--run-id`).
    pub fn is_remote_controller(&self) -> bool {
        self.remote.is_some() && self.run_id.is_empty()
    }

    /// `--run-id` and `--scenario` are there, unless this is a controller on another host.
    pub fn check(&self) -> Result<(), MissingRunArgs> {
        let has_run = !self.run_id.is_empty() && !self.scenario.as_os_str().is_empty();
        if has_run || self.is_remote_controller() {
            Ok(())
        } else {
            Err(MissingRunArgs)
        }
    }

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
            "--handoff".to_string(),
            self.handoff.name().to_string(),
        ];
        if let Some(c) = &self.controller {
            a.extend(["--controller".to_string(), c.clone()]);
        }
        if let Some(r) = &self.remote {
            a.extend(["--remote".to_string(), r.clone()]);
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

/// The environment of an external process that joins the run as `role` (`--controller-cmd`,
/// e.g. a controller written in Python with the `puma_rt` package): what [`ChildArgs`] says,
/// plus where the run's iceoryx2 resources are, so that a process that shares none of this
/// code needs nothing else. The names are a contract with `python/puma_rt`.
pub fn external_env(
    args: &ChildArgs,
    role: crate::topology::Role,
) -> Result<Vec<(String, String)>, crate::topology::TopologyError> {
    let topo = crate::topology::Topology::new(&args.run_id);
    let root = crate::ipc_root::user_root()?;
    let mut env = vec![
        ("PUMA_RUN_ID", args.run_id.clone()),
        ("PUMA_SCENARIO", args.scenario.display().to_string()),
        ("PUMA_IPC_ROOT", root.display().to_string()),
        ("PUMA_IPC_PREFIX", crate::topology::user_prefix_text()?),
        ("PUMA_SERVICE_PREFIX", topo.service_prefix()),
        ("PUMA_NODE_NAME", topo.node_name(role)),
        (
            "PUMA_CONNECT_TIMEOUT_MS",
            args.connect_timeout_ms.to_string(),
        ),
        ("PUMA_WATCHDOG_MS", args.watchdog_ms.to_string()),
        ("PUMA_HANDOFF", args.handoff.name().to_string()),
    ];
    if let Some(p) = args.parent_pid {
        env.push(("PUMA_PARENT_PID", p.to_string()));
    }
    if let Some(c) = args.core {
        env.push(("PUMA_CORE", c.to_string()));
    }
    if let Some(p) = args.fifo_priority {
        env.push(("PUMA_FIFO_PRIORITY", p.to_string()));
    }
    if args.mlockall {
        env.push(("PUMA_MLOCKALL", "1".to_string()));
    }
    Ok(env.into_iter().map(|(k, v)| (k.to_string(), v)).collect())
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
///
/// [`Watchdog::builder`] makes other watchdogs: one that also watches a child process, is armed
/// from the start, or runs its own action instead of exiting (and can be stopped).
pub struct Watchdog {
    last_tick_ns: Arc<AtomicU64>,
    armed: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// Why a watchdog fired.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expiry {
    /// This process is no longer the child of `pid` (the parent died).
    ParentGone {
        /// The parent that was watched.
        pid: u32,
    },
    /// The watched child exited. It is not reaped: its owner still collects its status.
    ChildExited {
        /// The child.
        pid: u32,
    },
    /// Armed and not fed for `idle` (more than the timeout).
    Idle {
        /// Time since the last feed (or since the start, for a watchdog armed from the start).
        idle: Duration,
    },
}

/// Builds a [`Watchdog`] (see [`Watchdog::builder`]).
pub struct WatchdogBuilder {
    who: String,
    parent: Option<u32>,
    child: Option<u32>,
    timeout: Option<Duration>,
    armed: bool,
    normal_scheduling: bool,
    on_expiry: Option<Box<dyn FnOnce(Expiry) + Send>>,
}

/// How often a watchdog looks.
const WATCHDOG_PERIOD: Duration = Duration::from_millis(10);

impl WatchdogBuilder {
    /// Fire when this process is no longer the child of `pid`.
    pub fn parent(mut self, pid: Option<u32>) -> Self {
        self.parent = pid;
        self
    }

    /// Fire when child process `pid` exits (peeked with `waitid(WNOWAIT)`, so the exit status
    /// stays to be collected by whoever owns the child; stop the watchdog before reaping it).
    pub fn child(mut self, pid: u32) -> Self {
        self.child = Some(pid);
        self
    }

    /// Fire when, armed, it was not fed for longer than `timeout` (default: never).
    pub fn timeout(mut self, timeout: Duration) -> Self {
        self.timeout = Some(timeout);
        self
    }

    /// Armed from the start, as if fed at its birth (default: armed by the first feed).
    pub fn armed(mut self) -> Self {
        self.armed = true;
        self
    }

    /// The thread runs SCHED_OTHER whatever the spawning thread's policy.
    pub fn normal_scheduling(mut self) -> Self {
        self.normal_scheduling = true;
        self
    }

    /// Run `f` in the watchdog thread when it fires, then end the thread (default: print why
    /// on stderr and exit the process with status 3).
    pub fn on_expiry(mut self, f: impl FnOnce(Expiry) + Send + 'static) -> Self {
        self.on_expiry = Some(Box::new(f));
        self
    }

    /// Start the thread.
    pub fn spawn(self) -> std::io::Result<Watchdog> {
        let last_tick_ns = Arc::new(AtomicU64::new(monotonic_ns()));
        let armed = Arc::new(AtomicBool::new(self.armed));
        let stop = Arc::new(AtomicBool::new(false));
        let (last, arm, stopped) = (last_tick_ns.clone(), armed.clone(), stop.clone());
        let WatchdogBuilder {
            who,
            parent,
            child,
            timeout,
            normal_scheduling,
            on_expiry,
            ..
        } = self;
        let timeout_ns = timeout.map_or(u64::MAX, |t| t.as_nanos().min(u64::MAX as u128) as u64);
        let thread = std::thread::Builder::new()
            .name("watchdog".into())
            .spawn(move || {
                if normal_scheduling {
                    crate::rt::reset_to_normal_scheduling();
                }
                let expiry = loop {
                    std::thread::sleep(WATCHDOG_PERIOD);
                    if stopped.load(Ordering::Relaxed) {
                        return;
                    }
                    if let Some(pid) = parent.filter(|&p| parent_pid() != p) {
                        break Expiry::ParentGone { pid };
                    }
                    if let Some(pid) = child.filter(|&c| child_exited(c)) {
                        break Expiry::ChildExited { pid };
                    }
                    let idle = monotonic_ns().saturating_sub(last.load(Ordering::Relaxed));
                    if arm.load(Ordering::Relaxed) && idle > timeout_ns {
                        break Expiry::Idle {
                            idle: Duration::from_nanos(idle),
                        };
                    }
                };
                match on_expiry {
                    Some(f) => f(expiry),
                    None => exit_on(&who, expiry),
                }
            })?;
        Ok(Watchdog {
            last_tick_ns,
            armed,
            stop,
            thread: Some(thread),
        })
    }
}

/// The default action: say why and exit with status 3.
fn exit_on(who: &str, expiry: Expiry) -> ! {
    match expiry {
        Expiry::ParentGone { pid } => {
            eprintln!("{who}: the supervisor (pid {pid}) is gone; exiting")
        }
        Expiry::ChildExited { pid } => eprintln!("{who}: child process {pid} exited; exiting"),
        Expiry::Idle { idle } => eprintln!(
            "{who}: no tick for {} ms; the supervisor hangs; exiting",
            idle.as_millis()
        ),
    }
    std::process::exit(3)
}

/// Whether child `pid` exited (or is no child of ours), without reaping it.
fn child_exited(pid: u32) -> bool {
    // SAFETY: an all-zero siginfo_t is valid; waitid writes into it.
    let mut info: libc::siginfo_t = unsafe { core::mem::zeroed() };
    // SAFETY: valid out-pointer; WNOWAIT leaves the child waitable.
    let r = unsafe {
        libc::waitid(
            libc::P_PID,
            pid as libc::id_t,
            &mut info,
            libc::WEXITED | libc::WNOHANG | libc::WNOWAIT,
        )
    };
    // SAFETY: waitid filled `info` (si_pid stays 0 while the child runs).
    r != 0 || unsafe { info.si_pid() } != 0
}

impl Watchdog {
    /// Start the watchdog of process `who`: it exits the process (status 3) when `parent` is no
    /// longer its parent or, once fed, no feed came for `timeout`.
    pub fn spawn(who: &'static str, parent: Option<u32>, timeout: Duration) -> Self {
        Watchdog::builder(who)
            .parent(parent)
            .timeout(timeout)
            .spawn()
            .expect("spawn the watchdog thread")
    }

    /// A watchdog of process (or part) `who` that watches nothing yet.
    pub fn builder(who: &str) -> WatchdogBuilder {
        WatchdogBuilder {
            who: who.to_string(),
            parent: None,
            child: None,
            timeout: None,
            armed: false,
            normal_scheduling: false,
            on_expiry: None,
        }
    }

    /// A tick came.
    #[inline]
    pub fn feed(&self, now_ns: u64) {
        self.last_tick_ns.store(now_ns, Ordering::Relaxed);
        self.armed.store(true, Ordering::Relaxed);
    }

    /// End the watchdog and wait for its thread (within one period, or once its expiry action
    /// returned). A watchdog that is merely dropped keeps watching.
    pub fn stop(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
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
            handoff: Handoff::TimedPoll,
            remote: Some("tcp/10.77.0.1:7447".into()),
        };
        let mut argv = vec!["puma-plant".to_string()];
        argv.extend(a.to_args());
        assert_eq!(ChildArgs::try_parse_from(argv).unwrap(), a);
        assert!(a.check().is_ok() && !a.is_remote_controller());
    }

    #[test]
    fn a_remote_controller_needs_no_run_id_others_do() {
        let remote = ChildArgs::try_parse_from(["c", "--remote", "tcp/10.0.0.1:7447"]).unwrap();
        assert!(remote.is_remote_controller() && remote.check().is_ok());
        let none = ChildArgs::try_parse_from(["c"]).unwrap();
        let e = none.check().unwrap_err().to_string();
        assert!(e.contains("--run-id and --scenario are required"), "{e}");
        let bad = ChildArgs::try_parse_from(["c", "--remote", "10.0.0.1"]).unwrap_err();
        assert!(bad.to_string().contains("accepted: tcp/HOST:PORT"), "{bad}");
    }

    #[test]
    fn endpoints_are_checked_by_name() {
        assert!(parse_endpoint("--remote", "tcp/10.0.0.1:7447").is_ok());
        assert!(parse_endpoint("--remote", "tcp/localhost:7000").is_ok());
        for bad in [
            "10.0.0.1:7447",
            "tcp/10.0.0.1",
            "tcp/:7447",
            "udp/a:1",
            "tcp/a:0",
        ] {
            let e = parse_endpoint("--remote", bad).unwrap_err().to_string();
            assert!(e.starts_with("--remote: "), "{e}");
            assert!(e.contains("accepted: tcp/HOST:PORT"), "{e}");
        }
    }

    fn fired(b: WatchdogBuilder) -> (Watchdog, std::sync::mpsc::Receiver<Expiry>) {
        let (tx, rx) = std::sync::mpsc::channel();
        let wd = b
            .on_expiry(move |e| {
                let _ = tx.send(e);
            })
            .spawn()
            .unwrap();
        (wd, rx)
    }

    #[test]
    fn watchdog_fires_when_idle_and_armed() {
        let (wd, rx) = fired(
            Watchdog::builder("test")
                .timeout(Duration::from_millis(30))
                .armed(),
        );
        match rx.recv_timeout(Duration::from_secs(5)).unwrap() {
            Expiry::Idle { idle } => assert!(idle > Duration::from_millis(30)),
            e => panic!("{e:?}"),
        }
        wd.stop();
        // Not armed: nothing fires until the first feed.
        let (wd, rx) = fired(Watchdog::builder("test").timeout(Duration::from_millis(20)));
        assert!(rx.recv_timeout(Duration::from_millis(100)).is_err());
        wd.feed(monotonic_ns());
        assert!(matches!(
            rx.recv_timeout(Duration::from_secs(5)),
            Ok(Expiry::Idle { .. })
        ));
        wd.stop();
    }

    #[test]
    fn fed_or_stopped_watchdog_stays_quiet() {
        let (wd, rx) = fired(
            Watchdog::builder("test")
                .parent(Some(parent_pid()))
                .timeout(Duration::from_millis(200))
                .armed(),
        );
        for _ in 0..20 {
            std::thread::sleep(Duration::from_millis(10));
            wd.feed(monotonic_ns());
        }
        assert!(rx.try_recv().is_err());
        wd.stop();
        assert!(rx.recv().is_err()); // the thread (and its action) is gone
    }

    #[test]
    fn watchdog_sees_a_child_exit_without_reaping_it() {
        let mut child = std::process::Command::new("sh")
            .args(["-c", "exit 7"])
            .spawn()
            .unwrap();
        let pid = child.id();
        let (wd, rx) = fired(Watchdog::builder("test").child(pid));
        assert_eq!(
            rx.recv_timeout(Duration::from_secs(10)).unwrap(),
            Expiry::ChildExited { pid }
        );
        wd.stop();
        assert_eq!(child.wait().unwrap().code(), Some(7));
    }
}
