//! `puma-bench sweep`: campaign throughput, runs per second on one thread and on every core,
//! measured in the same invocation over the same rows (alternating, median of the repeats), and
//! the ratio: how well `puma-supervisor sweep` uses the machine; and its memory: the peak RSS
//! of `puma-supervisor sweep` over a small and a large campaign of a very short scenario (flat
//! in the number of runs: the goal is the large within 20 % of the small).

use puma_campaign::campaign::Campaign;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The result.
#[derive(Debug, Clone, Serialize)]
pub struct SweepReport {
    /// The campaign.
    pub campaign: String,
    /// Rows run per measurement (the first ones of the campaign).
    pub runs: u64,
    /// Repeats of each measurement.
    pub repeats: usize,
    /// Threads of the parallel measurement.
    pub jobs: usize,
    /// Median runs/s on one thread.
    pub runs_per_s_1: f64,
    /// Median runs/s on `jobs` threads.
    pub runs_per_s_all: f64,
    /// `runs_per_s_all / runs_per_s_1`.
    pub speedup: f64,
    /// Median wall time of one run on one thread, ms.
    pub ms_per_run_1: f64,
    /// Peak RSS of a small and a large campaign (`None`: not measured, `--memory-runs 0`).
    pub memory: Option<SweepMemory>,
}

/// The peak RSS of `puma-supervisor sweep` (its figures included) over a small and a large
/// campaign of a very short scenario, on every core.
#[derive(Debug, Clone, Serialize)]
pub struct SweepMemory {
    /// The scenario of each run (the campaign's base, and its length, s).
    pub scenario: String,
    /// Its length, s.
    pub duration_s: f64,
    /// The small campaign: runs, peak RSS (MB), wall time (s).
    pub small: SweepRss,
    /// The large campaign.
    pub large: SweepRss,
    /// `large.peak_rss_mb / small.peak_rss_mb`.
    pub ratio: f64,
    /// Whether the ratio is within the goal (at most 1.2).
    pub within_goal: bool,
}

/// One campaign of [`SweepMemory`].
#[derive(Debug, Clone, Serialize)]
pub struct SweepRss {
    /// Runs.
    pub runs: u64,
    /// Peak RSS of the `puma-supervisor sweep` process, MB.
    pub peak_rss_mb: f64,
    /// Its wall time, s.
    pub wall_s: f64,
    /// Its runs per second.
    pub runs_per_s: f64,
}

/// The goal of [`SweepMemory::ratio`].
pub const RSS_GOAL_RATIO: f64 = 1.2;

/// Base scenario and length of the campaigns of [`memory`].
const MEMORY_BASE: &str = "joint-nominal";
const MEMORY_DURATION_S: f64 = 0.005;

/// The peak RSS of `puma-supervisor sweep` (binary `exe`) over a campaign of `small` runs and
/// one of `large` runs of a very short scenario, written to a temporary folder (deleted after).
pub fn memory(exe: &Path, small: u64, large: u64) -> Result<SweepMemory, String> {
    let dir = std::env::temp_dir().join(format!("puma-bench-sweep-rss-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let r = (|| {
        let small = measure(exe, &dir, small.max(2))?;
        let large = measure(exe, &dir, large.max(2))?;
        let ratio = large.peak_rss_mb / small.peak_rss_mb.max(1e-9);
        Ok(SweepMemory {
            scenario: MEMORY_BASE.into(),
            duration_s: MEMORY_DURATION_S,
            small,
            large,
            ratio,
            within_goal: ratio <= RSS_GOAL_RATIO,
        })
    })();
    let _ = std::fs::remove_dir_all(&dir);
    r
}

/// Run `exe sweep` over a campaign of `runs` runs (two controllers, one drawn key) in `dir`.
fn measure(exe: &Path, dir: &Path, runs: u64) -> Result<SweepRss, String> {
    let campaign = dir.join(format!("rss-{runs}.toml"));
    let text = format!(
        "base = \"{MEMORY_BASE}\"\ncontrollers = [\"ansmc\", \"smc\"]\nsamples = {}\n[vary]\n\
         \"plant.delta_m\" = {{ uniform = [-0.3, 0.5] }}\n\"duration_s\" = {MEMORY_DURATION_S}\n",
        runs.div_ceil(2)
    );
    std::fs::write(&campaign, text).map_err(|e| format!("{}: {e}", campaign.display()))?;
    let out: PathBuf = dir.join(format!("out-{runs}"));
    let args = [
        "sweep".as_ref(),
        campaign.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ];
    let start = std::time::Instant::now();
    let (code, stderr, rss_kib) = run_measured(exe, &args)?;
    let wall_s = start.elapsed().as_secs_f64();
    if code != 0 {
        return Err(format!(
            "{} sweep {} exited {code}: {stderr}",
            exe.display(),
            campaign.display()
        ));
    }
    let runs = 2 * runs.div_ceil(2);
    Ok(SweepRss {
        runs,
        peak_rss_mb: rss_kib as f64 / 1024.0,
        wall_s,
        runs_per_s: runs as f64 / wall_s.max(1e-9),
    })
}

/// Run `exe args` to its end: its exit status, its stderr and its peak RSS (KiB, from
/// `wait4`, which reaps it).
// The child is reaped by `wait4` (which also gives its peak RSS), not by `Child::wait`.
#[allow(clippy::zombie_processes)]
fn run_measured(exe: &Path, args: &[&std::ffi::OsStr]) -> Result<(i32, String, i64), String> {
    let child = Command::new(exe)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("starting {}: {e}", exe.display()))?;
    let pid = child.id() as libc::pid_t;
    let stderr = child.stderr;
    let reader = std::thread::spawn(move || {
        stderr.map_or_else(String::new, |s| {
            std::io::read_to_string(s).unwrap_or_default()
        })
    });
    let mut status = 0;
    // SAFETY: a zeroed rusage is a valid out-parameter; pid is our own child, not yet reaped.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    if r != pid {
        return Err(format!(
            "waiting for {}: {}",
            exe.display(),
            std::io::Error::last_os_error()
        ));
    }
    let code = if libc::WIFEXITED(status) {
        libc::WEXITSTATUS(status)
    } else {
        -1
    };
    Ok((code, reader.join().unwrap_or_default(), usage.ru_maxrss))
}

/// Measure the throughput over `runs` rows of `campaign`, `repeats` times, and (unless `memory`
/// is `None`) the peak RSS of `puma-supervisor sweep` (`exe`) over `small` and `large` runs.
pub fn run(
    campaign: &Path,
    runs: u64,
    repeats: usize,
    memory: Option<(&Path, u64, u64)>,
) -> Result<SweepReport, String> {
    let c = Campaign::load(campaign).map_err(|e| e.to_string())?;
    let n = runs.min(c.runs());
    let rows: Vec<u64> = (0..n).collect();
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let (mut one, mut all) = (Vec::new(), Vec::new());
    for _ in 0..repeats.max(1) {
        for (j, out) in [(1, &mut one), (jobs, &mut all)] {
            let s = puma_campaign::sweep::sweep_rows(&c, &rows, j, &|_, _| {}, &mut |_| Ok(()))?;
            out.push(n as f64 / s.wall_s.max(1e-9));
        }
    }
    let (r1, ra) = (crate::rounds::middle(one), crate::rounds::middle(all));
    let memory = memory
        .map(|(exe, small, large)| self::memory(exe, small, large))
        .transpose()?;
    Ok(SweepReport {
        campaign: campaign.display().to_string(),
        runs: n,
        repeats: repeats.max(1),
        jobs,
        runs_per_s_1: r1,
        runs_per_s_all: ra,
        speedup: ra / r1,
        ms_per_run_1: 1e3 / r1,
        memory,
    })
}

/// The table.
pub fn table(r: &SweepReport) -> String {
    let mut t = format!(
        "sweep of {} ({} runs, {}):\n  1 thread      {:>8.1} runs/s ({:.1} ms per run)\n  {} threads     {:>8.1} runs/s\n  speed-up      {:>8.2}x\n",
        r.campaign, r.runs, crate::rounds::middle_words(r.repeats, "repeat"), r.runs_per_s_1, r.ms_per_run_1, r.jobs, r.runs_per_s_all, r.speedup
    );
    if let Some(m) = &r.memory {
        t.push_str(&format!(
            "peak RSS of `puma-supervisor sweep` ({} for {} s per run, figures included):\n",
            m.scenario, m.duration_s
        ));
        for c in [&m.small, &m.large] {
            t.push_str(&format!(
                "  {:>8} runs  {:>8.1} MB  ({:.1} s, {:.0} runs/s)\n",
                c.runs, c.peak_rss_mb, c.wall_s, c.runs_per_s
            ));
        }
        t.push_str(&format!(
            "  ratio         {:>8.2}x  ({} the goal of {RSS_GOAL_RATIO}x)\n",
            m.ratio,
            if m.within_goal {
                "within"
            } else {
                "NOT within"
            }
        ));
    }
    t
}
