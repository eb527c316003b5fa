//! The echo process seen from the initiator: spawning it ([`spawn_echo`]), the runtime's
//! [`Watchdog`] over it and the [`Control`] it aborts, its exit, and the error of a failed entry.

use super::echo_args::EchoArgs;
use super::error::{io_err, IpcError};
use super::protocol::{EXIT_TIMEOUT, STALL_TIMEOUT};
use puma_runtime::child::{Expiry, Watchdog};
use std::os::fd::RawFd;
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Set by the watchdog: the initiator stops waiting.
#[derive(Default)]
pub(super) struct Control {
    abort: AtomicBool,
    /// Why the watchdog aborted.
    reason: Mutex<Option<String>>,
}

/// The watchdog's reason when the echo exited by itself (its status follows once reaped).
const EXITED_EARLY: &str = "exited early";

impl Control {
    fn set_abort(&self, reason: String) {
        if let Ok(mut r) = self.reason.lock() {
            *r = Some(reason);
        }
        self.abort.store(true, Ordering::SeqCst);
    }

    pub(super) fn reason(&self) -> Option<String> {
        self.abort.load(Ordering::Relaxed).then(|| {
            self.reason
                .lock()
                .ok()
                .and_then(|r| r.clone())
                .unwrap_or_else(|| "aborted".into())
        })
    }

    pub(super) fn aborted(&self) -> Option<IpcError> {
        self.reason().map(IpcError::Echo)
    }
}

/// What the watchdog calls to wake the initiator ([`Waker::wake`]).
///
/// [`Waker::wake`]: super::iox::Waker::wake
pub(super) type WakeFn = Box<dyn Fn() + Send>;

/// How the echo ended.
pub(super) struct EchoExit {
    pub(super) status: Option<ExitStatus>,
    /// [`Echo::finish`] killed it (the status is then its doing).
    pub(super) killed: bool,
}

/// The echo process of one entry, watched by the runtime's [`Watchdog`] (fed with each round
/// trip): the watchdog aborts the entry when the echo exits early, and kills it when no round
/// trip completed for [`STALL_TIMEOUT`]; then it wakes the initiator (event transport; a
/// socket or pipe read sees EOF). Dropping it kills and reaps the echo.
pub(super) struct Echo {
    child: Child,
    watchdog: Option<Watchdog>,
}

impl Echo {
    pub(super) fn start(
        args: &EchoArgs,
        inherit: &[RawFd],
        ctl: &Arc<Control>,
        waker: Option<WakeFn>,
    ) -> Result<Self, IpcError> {
        let mut echo = Echo {
            child: spawn_echo(args, inherit)?,
            watchdog: None,
        };
        let pid = echo.child.id();
        let ctl = ctl.clone();
        echo.watchdog = Some(
            Watchdog::builder("puma-bench ipc")
                .child(pid)
                .timeout(STALL_TIMEOUT)
                .armed()
                // Never compete with the measured threads at their priority.
                .normal_scheduling()
                .on_expiry(move |e| {
                    let reason = match e {
                        Expiry::Idle { .. } => {
                            // Kill first: a blocked socket/pipe read then sees EOF.
                            // SAFETY: a plain kill(2); the pid is still our unreaped child (the
                            // watchdog is stopped before the echo is reaped).
                            unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
                            format!(
                                "no round trip completed for {} s; killed it",
                                STALL_TIMEOUT.as_secs()
                            )
                        }
                        _ => EXITED_EARLY.to_string(),
                    };
                    ctl.set_abort(reason);
                    if let Some(w) = &waker {
                        w();
                    }
                })
                .spawn()
                .map_err(io_err("spawning the watchdog thread"))?,
        );
        Ok(echo)
    }

    /// A round trip completed.
    #[inline]
    pub(super) fn feed(&self, now_ns: u64) {
        if let Some(w) = &self.watchdog {
            w.feed(now_ns);
        }
    }

    /// Stop watching (the echo's exit is expected from now on).
    pub(super) fn stop_watching(&mut self) {
        if let Some(w) = self.watchdog.take() {
            w.stop();
        }
    }

    /// Stop watching, then wait for the echo to exit: at most [`EXIT_TIMEOUT`], or with
    /// `kill_now` not at all, before killing it.
    pub(super) fn finish(&mut self, kill_now: bool) -> EchoExit {
        self.stop_watching();
        let deadline = Instant::now()
            + if kill_now {
                Duration::ZERO
            } else {
                EXIT_TIMEOUT
            };
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) => {
                    return EchoExit {
                        status: Some(status),
                        killed: false,
                    }
                }
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(1));
                }
                _ => {
                    let _ = self.child.kill();
                    return EchoExit {
                        status: self.child.wait().ok(),
                        killed: true,
                    };
                }
            }
        }
    }
}

impl Drop for Echo {
    fn drop(&mut self) {
        // A no-op once reaped (the child keeps its status).
        self.finish(true);
    }
}

/// The error of an entry that failed with `e`, told with what the watchdog saw and how the echo
/// ended.
pub(super) fn failure(e: IpcError, ctl: &Control, exit: &EchoExit) -> IpcError {
    let status = exit.status.filter(|_| !exit.killed);
    let reason = ctl.reason().map(|r| match status {
        Some(s) if r == EXITED_EARLY => format!("{r} ({s})"),
        _ => r,
    });
    match (reason, status) {
        (Some(r), _) if matches!(e, IpcError::Echo(_)) => IpcError::Echo(r),
        (Some(r), _) => IpcError::Echo(format!("{r}; then: {e}")),
        (None, Some(s)) if !s.success() => IpcError::Echo(format!("exited ({s}); then: {e}")),
        (None, _) => e,
    }
}

fn spawn_echo(args: &EchoArgs, inherit: &[RawFd]) -> Result<Child, IpcError> {
    let exe = std::env::current_exe().map_err(io_err("locating the benchmark binary"))?;
    let mut cmd = Command::new(exe);
    cmd.args(args.to_args())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit());
    let fds: Vec<RawFd> = inherit.to_vec();
    // SAFETY: runs in the forked child before exec; only async-signal-safe calls (fcntl, prctl)
    // on descriptors and flags of the child itself, no allocation.
    unsafe {
        cmd.pre_exec(move || {
            for &fd in &fds {
                if libc::fcntl(fd, libc::F_SETFD, 0) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
            }
            // The echo dies with the initiator's thread.
            libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGKILL as libc::c_ulong,
                0,
                0,
                0,
            );
            Ok(())
        });
    }
    cmd.spawn().map_err(io_err("spawning the echo process"))
}
