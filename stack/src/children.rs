//! Starting, watching and reaping the plant and controller processes.
//!
//! The supervisor starts each child from its own binary, `puma-plant` and `puma-controller`,
//! found beside the supervisor's executable ([`bin_dir`]): small real-time programs that link
//! no plotting, recording, WebSocket or thread-pool code. Each sends the build id of its build
//! in its hello ([`puma_messages::BUILD_ID`]), and the supervisor refuses a child of another
//! build with a message naming the binary.
//!
//! Each child is held in a guard whose `Drop` kills and reaps it, so no error path or panic
//! leaves one behind; `PR_SET_PDEATHSIG` kills it if the supervisor dies, and the child checks
//! its parent at start-up (closing the race before the signal is armed).

use puma_messages::Role;
use puma_runtime::child::ChildArgs;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A running child process; killed and reaped when dropped.
#[derive(Debug)]
pub struct ChildProcess {
    role: Role,
    child: Child,
    status: Option<ExitStatus>,
    /// An external command's text (`--controller-cmd`), `None` for the project's own binaries.
    command: Option<String>,
    /// What an external command wrote last on stderr (passed through to the supervisor's).
    stderr_tail: Option<StderrTail>,
}

/// The last non-empty line a child wrote on stderr, kept by a thread that copies its stderr
/// to the supervisor's (so a Python traceback reaches the terminal and its last line the stop
/// reason).
#[derive(Debug, Clone)]
struct StderrTail {
    last: Arc<Mutex<String>>,
    done: Arc<std::sync::atomic::AtomicBool>,
}

impl StderrTail {
    fn start(pipe: std::process::ChildStderr) -> Self {
        let tail = StderrTail {
            last: Arc::new(Mutex::new(String::new())),
            done: Arc::new(std::sync::atomic::AtomicBool::new(false)),
        };
        let t = tail.clone();
        // An ordinary thread, born before the supervisor takes its real-time knobs.
        let spawned = std::thread::Builder::new()
            .name("child-stderr".into())
            .spawn(move || {
                use std::io::{BufRead, Write};
                let mut reader = std::io::BufReader::new(pipe);
                let mut line = Vec::new();
                loop {
                    line.clear();
                    match reader.read_until(b'\n', &mut line) {
                        Ok(0) | Err(_) => break,
                        Ok(_) => {
                            let _ = std::io::stderr().write_all(&line);
                            let text = String::from_utf8_lossy(&line);
                            let text = text.trim();
                            if !text.is_empty() {
                                if let Ok(mut l) = t.last.lock() {
                                    l.clear();
                                    l.push_str(text);
                                }
                            }
                        }
                    }
                }
                t.done.store(true, std::sync::atomic::Ordering::Release);
            });
        if spawned.is_err() {
            tail.done.store(true, std::sync::atomic::Ordering::Release);
        }
        tail
    }

    /// The last line, once the child's stderr is closed (waits up to `wait` for that).
    fn last_line(&self, wait: Duration) -> Option<String> {
        let start = Instant::now();
        while !self.done.load(std::sync::atomic::Ordering::Acquire) && start.elapsed() < wait {
            std::thread::sleep(Duration::from_millis(5));
        }
        let l = self.last.lock().ok()?;
        (!l.is_empty()).then(|| l.clone())
    }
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
    /// Start `role`'s binary `exe` with `args`.
    pub fn spawn(role: Role, exe: &Path, args: &ChildArgs) -> std::io::Result<Self> {
        let mut cmd = Command::new(exe);
        cmd.arg0(role.name())
            .args(args.to_args())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit());
        Self::start(role, cmd, None)
    }

    /// Start the external command `command` (`--controller-cmd`, run by `/bin/sh -c 'exec
    /// COMMAND'`, so its pid is the command's own) as `role`, with `env` (the run it joins:
    /// [`puma_runtime::child::external_env`]). Its stdout goes to the supervisor's stderr (the
    /// supervisor's stdout is the run's report) and its stderr through a thread that keeps the
    /// last line.
    pub fn spawn_external(
        role: Role,
        command: &str,
        env: &[(String, String)],
    ) -> std::io::Result<Self> {
        let mut cmd = Command::new("/bin/sh");
        cmd.arg("-c")
            .arg(format!("exec {command}"))
            .envs(env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
            .stdin(Stdio::null())
            .stdout(Stdio::from(
                std::os::fd::AsFd::as_fd(&std::io::stderr()).try_clone_to_owned()?,
            ))
            .stderr(Stdio::piped());
        Self::start(role, cmd, Some(command.to_string()))
    }

    fn start(role: Role, mut cmd: Command, command: Option<String>) -> std::io::Result<Self> {
        // Its own process group: a Ctrl-C at the terminal reaches the supervisor only, which
        // then stops the children in order.
        cmd.process_group(0);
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
        let mut child = cmd.spawn()?;
        let stderr_tail = child.stderr.take().map(StderrTail::start);
        Ok(ChildProcess {
            role,
            child,
            status: None,
            command,
            stderr_tail,
        })
    }

    /// How messages name it: `puma-controller`, or the external command in backquotes.
    pub fn label(&self) -> String {
        match &self.command {
            Some(c) => format!("`{c}`"),
            None => self.role.name().to_string(),
        }
    }

    /// For an external command that ended, the last line it wrote on stderr (e.g. a Python
    /// traceback's `RuntimeError: ...`) as `"; its last line on stderr: ..."`; else empty.
    pub fn stderr_note(&self) -> String {
        self.stderr_tail
            .as_ref()
            .and_then(|t| t.last_line(Duration::from_millis(500)))
            .map(|line| format!("; its last line on stderr: {line}"))
            .unwrap_or_default()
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

/// The environment variable that names the folder of the `puma-plant` and `puma-controller`
/// binaries (default: the folder of the running executable).
pub const BIN_DIR_ENV: &str = "PUMA_BIN_DIR";

/// The folder of the plant and controller binaries: `$PUMA_BIN_DIR`, else the folder of the
/// running executable (for a test binary of cargo, in `target/<profile>/deps`, the profile's
/// folder, where cargo puts the binaries).
pub fn bin_dir() -> std::io::Result<PathBuf> {
    if let Some(d) = std::env::var_os(BIN_DIR_ENV) {
        return Ok(PathBuf::from(d));
    }
    let exe = std::env::current_exe()?;
    let dir = exe.parent().map(Path::to_path_buf).unwrap_or_default();
    Ok(match dir.file_name() {
        Some(n) if n == "deps" => dir.parent().map(Path::to_path_buf).unwrap_or(dir),
        _ => dir,
    })
}

/// The binary of `role` in `dir` (`puma-plant`, `puma-controller`); a missing one is an error
/// that says where it was looked for and how to build it.
pub fn child_binary(role: Role, dir: &Path) -> std::io::Result<PathBuf> {
    let exe = dir.join(role.name());
    if exe.is_file() {
        return Ok(exe);
    }
    Err(std::io::Error::new(
        std::io::ErrorKind::NotFound,
        format!(
            "{} is not in {} (the supervisor starts it from beside its own executable): build \
             every binary of the workspace together (`cargo build --release --workspace`), or \
             set {BIN_DIR_ENV} to the folder that holds it",
            role.name(),
            dir.display()
        ),
    ))
}

/// The command a user types to start the external command `command` by hand for this run:
/// the environment it needs, then the command.
pub fn manual_external_command(command: &str, env: &[(String, String)]) -> String {
    let mut parts: Vec<String> = env
        .iter()
        .filter(|(k, _)| k != "PUMA_PARENT_PID")
        .map(|(k, v)| {
            if v.contains(' ') {
                format!("{k}='{v}'")
            } else {
                format!("{k}={v}")
            }
        })
        .collect();
    parts.push(command.to_string());
    parts.join(" ")
}

/// The command a user types to start the binary `exe` (of plant or controller) by hand for
/// this run.
pub fn manual_command(exe: &Path, args: &ChildArgs) -> String {
    let mut a = args.clone();
    a.parent_pid = None;
    let quoted = |s: &str| {
        if s.contains(' ') {
            format!("'{s}'")
        } else {
            s.to_string()
        }
    };
    std::iter::once(quoted(&exe.display().to_string()))
        .chain(a.to_args().iter().map(|s| quoted(s)))
        .collect::<Vec<_>>()
        .join(" ")
}
