//! Starting, watching and reaping the plant and controller processes.
//!
//! The supervisor starts each child from its own executable (`puma-supervisor __plant ...`,
//! shown as `puma-plant` by `ps`): the very code of the `puma-plant` and `puma-controller`
//! binaries, so one `cargo run -p puma-supervisor` is all a user needs, and the three processes
//! can never be of different builds. The binaries run the same code when started by hand.
//!
//! Each child is held in a guard whose `Drop` kills and reaps it, so no error path or panic
//! leaves one behind; `PR_SET_PDEATHSIG` kills it if the supervisor dies, and the child checks
//! its parent at start-up (closing the race before the signal is armed).

use puma_runtime::child::ChildArgs;
use puma_runtime::topology::Role;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The hidden subcommand that runs `role` inside the supervisor's executable.
pub fn subcommand(role: Role) -> &'static str {
    match role {
        Role::Plant => "__plant",
        Role::Controller => "__controller",
        _ => "__none",
    }
}

/// A running child process; killed and reaped when dropped.
#[derive(Debug)]
pub struct ChildProcess {
    role: Role,
    child: Child,
    status: Option<ExitStatus>,
}

/// How a child ended, in words (`exited with status 1`, `killed by signal 9`).
pub fn describe(status: &ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with status {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "ended".to_string(),
    }
}

impl ChildProcess {
    /// Start `role` from `exe` with `args`.
    pub fn spawn(role: Role, exe: &Path, args: &ChildArgs) -> std::io::Result<Self> {
        let mut cmd = Command::new(exe);
        cmd.arg0(role.name())
            .arg(subcommand(role))
            .args(args.to_args())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            // Its own process group: a Ctrl-C at the terminal reaches the supervisor only, which
            // then stops the children in order.
            .process_group(0);
        let parent = std::process::id() as libc::pid_t;
        // SAFETY: only async-signal-safe calls (prctl, getppid) between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(
                    libc::PR_SET_PDEATHSIG,
                    libc::SIGKILL as libc::c_ulong,
                    0,
                    0,
                    0,
                ) != 0
                {
                    return Err(std::io::Error::last_os_error());
                }
                if libc::getppid() != parent {
                    return Err(std::io::Error::other(
                        "the supervisor died during the spawn",
                    ));
                }
                Ok(())
            });
        }
        Ok(ChildProcess {
            role,
            child: cmd.spawn()?,
            status: None,
        })
    }

    /// Which process this is.
    pub fn role(&self) -> Role {
        self.role
    }

    /// Its pid.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Whether it has ended (reaps it if so; cheap enough for every tick).
    pub fn poll(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            if let Ok(Some(s)) = self.child.try_wait() {
                self.status = Some(s);
            }
        }
        self.status
    }

    /// Wait up to `timeout` for it to end by itself; kill it after that. Returns how it ended.
    pub fn finish(&mut self, timeout: Duration) -> ExitStatus {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if let Some(s) = self.poll() {
                return s;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        self.kill()
    }

    /// Send it SIGKILL without waiting (a fault injection; reaped later by `poll`).
    pub fn signal_kill(&mut self) {
        if self.poll().is_none() {
            let _ = self.child.kill();
        }
    }

    /// Kill and reap it.
    pub fn kill(&mut self) -> ExitStatus {
        if let Some(s) = self.poll() {
            return s;
        }
        let _ = self.child.kill();
        let s = self
            .child
            .wait()
            .unwrap_or_else(|_| ExitStatus::from_raw(libc::SIGKILL));
        self.status = Some(s);
        s
    }
}

impl Drop for ChildProcess {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The executable the children are started from: the supervisor's own.
pub fn child_executable() -> std::io::Result<PathBuf> {
    std::env::current_exe()
}

/// The command a user types to start `role` by hand for this run.
pub fn manual_command(role: Role, args: &ChildArgs) -> String {
    let mut a = args.clone();
    a.parent_pid = None;
    let pkg = role.name();
    format!(
        "cargo run --release -p {pkg} -- {}",
        a.to_args()
            .iter()
            .map(|s| if s.contains(' ') {
                format!("'{s}'")
            } else {
                s.clone()
            })
            .collect::<Vec<_>>()
            .join(" ")
    )
}
