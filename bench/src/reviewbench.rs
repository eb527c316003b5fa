//! Offline review at any length (`review`): a lock-step recording of each length made by
//! `puma-supervisor run`, then `info`, `review`, `replay` and `resim` of it, each a child
//! process: wall time, throughput (ticks/s and MB/s of the file) and peak RSS (`ru_maxrss` of
//! the child, from `wait4`). The recording is deleted after its lengths' measurements.

use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

/// What to measure.
#[derive(Debug, Clone)]
pub struct ReviewOptions {
    /// The supervisor binary (`puma-supervisor`, beside this one in a release build).
    pub supervisor: PathBuf,
    /// The scenario recorded.
    pub scenario: String,
    /// Lengths of the recordings, simulated seconds.
    pub durations_s: Vec<f64>,
    /// Where the recordings are made (each deleted afterwards).
    pub dir: PathBuf,
    /// The commands measured (of `info`, `review`, `replay`, `resim`).
    pub commands: Vec<String>,
}

/// One child process measured.
#[derive(Debug, Clone, Serialize)]
pub struct Measured {
    /// `record` (the run that writes the file), `info`, `review`, `replay`, `resim`.
    pub command: String,
    /// Wall time, s.
    pub wall_s: f64,
    /// Ticks of the recording per second of wall time.
    pub ticks_per_s: f64,
    /// MB (10^6 bytes) of the file per second of wall time.
    pub mb_per_s: f64,
    /// Peak resident set of the child, MB.
    pub peak_rss_mb: f64,
    /// Its exit status.
    pub exit_code: i32,
}

/// The measurements of one recording.
#[derive(Debug, Clone, Serialize)]
pub struct Recording {
    /// Simulated seconds.
    pub duration_s: f64,
    /// Ticks (at the scenario's step).
    pub ticks: u64,
    /// `run.mcap` bytes.
    pub mcap_bytes: u64,
    /// The writer (the run) and each reader.
    pub measured: Vec<Measured>,
}

/// The report.
#[derive(Debug, Clone, Serialize)]
pub struct ReviewReport {
    /// The scenario recorded.
    pub scenario: String,
    /// One entry per length.
    pub recordings: Vec<Recording>,
}

/// Run `exe args` to its end with its output discarded: its wall time (s), peak RSS (MB) and
/// exit status.
fn measure(exe: &Path, args: &[&str]) -> anyhow::Result<(f64, f64, i32)> {
    let t0 = Instant::now();
    let child = Command::new(exe)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| anyhow::anyhow!("cannot start {}: {e}", exe.display()))?;
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: a zeroed rusage is a valid value for wait4 to fill in.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `pid` is our child, not waited for yet; the pointers are to live locals.
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    let wall = t0.elapsed().as_secs_f64();
    if r != pid {
        anyhow::bail!(
            "wait4 on {}: {}",
            exe.display(),
            std::io::Error::last_os_error()
        );
    }
    let code = if libc::WIFEXITED(status) {
        libc::WEXITSTATUS(status)
    } else {
        -1
    };
    // ru_maxrss is in KiB on Linux.
    Ok((wall, usage.ru_maxrss as f64 * 1024.0 / 1e6, code))
}

/// Record one lock-step run of `duration_s` and measure the readers on it.
fn one(o: &ReviewOptions, duration_s: f64) -> anyhow::Result<Recording> {
    let dir = o
        .dir
        .join(format!("review-bench-{}-{duration_s}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_string_lossy().to_string();
    let dur = duration_s.to_string();
    let (wall, rss, code) = measure(
        &o.supervisor,
        &[
            "run",
            &o.scenario,
            "--mode",
            "lockstep",
            "--duration",
            &dur,
            "--no-plots",
            "--out",
            &d,
        ],
    )?;
    let mcap = dir.join("run.mcap");
    let bytes = std::fs::metadata(&mcap)
        .map_err(|e| anyhow::anyhow!("{}: {e}", mcap.display()))?
        .len();
    let info = puma_recording::mcap_read::info(&mcap)?;
    let ticks = info
        .topics
        .iter()
        .find(|t| t.topic == "/joint_states")
        .map_or(0, |t| t.count);
    let per = |wall: f64| (ticks as f64 / wall, bytes as f64 / 1e6 / wall);
    let row = |command: &str, (wall, rss, code): (f64, f64, i32)| Measured {
        command: command.to_string(),
        wall_s: wall,
        ticks_per_s: per(wall).0,
        mb_per_s: per(wall).1,
        peak_rss_mb: rss,
        exit_code: code,
    };
    let mut measured = vec![row("record", (wall, rss, code))];
    let m = mcap.to_string_lossy().to_string();
    for c in &o.commands {
        let out = dir.join(c).to_string_lossy().to_string();
        let args: Vec<&str> = match c.as_str() {
            "info" => vec!["info", &m],
            "review" => vec!["review", &m, "--out", &out],
            other => vec![other, &m, "--no-plots", "--out", &out],
        };
        measured.push(row(c, measure(&o.supervisor, &args)?));
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(Recording {
        duration_s,
        ticks,
        mcap_bytes: bytes,
        measured,
    })
}

/// Measure every length of `o`; `progress` gets the lengths done, 0..1.
pub fn run(o: &ReviewOptions, progress: &dyn Fn(f64)) -> anyhow::Result<ReviewReport> {
    let mut recordings = Vec::new();
    for (i, &d) in o.durations_s.iter().enumerate() {
        recordings.push(one(o, d)?);
        progress((i + 1) as f64 / o.durations_s.len() as f64);
    }
    Ok(ReviewReport {
        scenario: o.scenario.clone(),
        recordings,
    })
}

/// The readable table.
pub fn table(r: &ReviewReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<10}{:>10}{:>10}{:<10}{:>10}{:>13}{:>10}{:>11}",
        "length", "ticks", "MB", "  command", "wall s", "ticks/s", "MB/s", "peak RSS"
    );
    for rec in &r.recordings {
        for m in &rec.measured {
            let _ = writeln!(
                s,
                "{:<10}{:>10}{:>10.0}  {:<8}{:>10.2}{:>13.0}{:>10.1}{:>8.0} MB{}",
                format!("{} s", rec.duration_s),
                rec.ticks,
                rec.mcap_bytes as f64 / 1e6,
                m.command,
                m.wall_s,
                m.ticks_per_s,
                m.mb_per_s,
                m.peak_rss_mb,
                if m.exit_code == 0 {
                    String::new()
                } else {
                    format!(" (exit {})", m.exit_code)
                }
            );
        }
    }
    s
}
