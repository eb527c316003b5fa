//! `puma-supervisor sweep` and `sweep-merge`: a campaign of in-process runs, and the merge of
//! its shards.

use super::run::log_info;
use crate::cli::{CommonArgs, Mode};
use crate::output::{ensure_writable, write_atomic, BadInput};
use anyhow::{Context, Result};
use puma_campaign::campaign::Campaign;
use puma_campaign::sweep::{
    runs_per_s, Aggregates, CsvWriter, Row, RowReader, Shard, SweepFile, Swept, FAILURES_KEPT,
};
use puma_record::record::RunMeta;
use puma_record::schedule::Schedule;
use puma_recording::mcap_log::{self};
use puma_stack::inprocess;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

/// A progress line on stderr: in place on a terminal, every tenth otherwise.
fn sweep_progress(quiet: bool) -> impl Fn(u64, u64) + Sync {
    use std::io::IsTerminal;
    let tty = std::io::stderr().is_terminal();
    let start = std::time::Instant::now();
    let last = std::sync::Mutex::new((std::time::Instant::now(), 0u64));
    move |done: u64, total: u64| {
        if quiet {
            return;
        }
        let Ok(mut l) = last.lock() else { return };
        let tenth = (total / 10).max(1);
        let due = if tty {
            l.0.elapsed() >= Duration::from_millis(250) || done == total
        } else {
            done / tenth > l.1 / tenth || done == total
        };
        if !due {
            return;
        }
        *l = (std::time::Instant::now(), done);
        let el = start.elapsed().as_secs_f64();
        let rate = done as f64 / el.max(1e-9);
        let eta = (total - done) as f64 / rate.max(1e-9);
        let line = format!(
            "sweep: {done}/{total} runs ({:.0}%), {rate:.1} runs/s, ETA {eta:.0} s",
            100.0 * done as f64 / total.max(1) as f64
        );
        if tty {
            eprint!("\r{line}   ");
            if done == total {
                eprintln!();
            }
        } else {
            eprintln!("{line}");
        }
    }
}

/// `results.csv` of `dir` written row by row into `agg` too: the sink of a sweep (and of a
/// merge), each row a line of the file and counted in the aggregates.
pub(super) struct Results {
    pub(super) path: PathBuf,
    writer: CsvWriter,
    pub(super) agg: Aggregates,
}

impl Results {
    /// Start `results.csv` in `dir` (in `results.csv.tmp` until [`Results::finish`]).
    pub(super) fn create(dir: &Path, columns: &[String], tracking_rms_rad: f64) -> Result<Self> {
        let path = dir.join("results.csv");
        let writer = CsvWriter::create(&path, columns)
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(Results {
            path,
            writer,
            agg: Aggregates::new(columns, tracking_rms_rad),
        })
    }

    /// Row `r`, the next by index.
    pub(super) fn push(&mut self, r: &Row) -> Result<(), String> {
        self.writer
            .write(r)
            .map_err(|e| format!("writing {}: {e}", self.path.display()))?;
        self.agg.push(r);
        Ok(())
    }

    /// Put `results.csv` in place and, if the summary needs it, stream it once more (an axis
    /// of more than 8 values, summarised over five parts of its range): the aggregates.
    pub(super) fn finish(self) -> Result<(PathBuf, Aggregates)> {
        let Results {
            path,
            writer,
            mut agg,
        } = self;
        writer
            .finish()
            .with_context(|| format!("writing {}", path.display()))?;
        if agg.needs_second_pass() {
            let mut r = RowReader::open(&path).map_err(anyhow::Error::msg)?;
            while let Some(row) = r.next_row() {
                agg.push_second(&row.map_err(anyhow::Error::msg)?);
            }
        }
        Ok((path, agg))
    }
}

/// Write `sweep.json` and the figures of a sweep (or a merge) into `dir` beside its
/// `results.csv` (`csv`), and print the summary: the files written.
pub(super) fn write_sweep(
    dir: &Path,
    csv: &Path,
    file: &SweepFile,
    agg: &Aggregates,
    no_plots: bool,
) -> Result<Vec<String>> {
    let json = dir.join("sweep.json");
    write_atomic(&json, &serde_json::to_vec_pretty(file)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let mut wrote = vec![csv.display().to_string(), json.display().to_string()];
    if !no_plots && agg.rows() > 0 {
        let stem = Path::new(&file.campaign)
            .file_stem()
            .map_or("campaign".into(), |s| s.to_string_lossy().into_owned());
        let (files, failed) = agg.figures(&stem, dir);
        for e in failed {
            eprintln!("warning: {e}; the sweep goes on without it");
        }
        wrote.extend(files.iter().map(|p| p.display().to_string()));
    }
    print!("{}", agg.summary_text());
    Ok(wrote)
}

/// `puma-supervisor sweep`.
pub fn sweep(a: &crate::cli::SweepArgs) -> Result<ExitCode> {
    let c = Campaign::load(&a.campaign).map_err(|e| BadInput(e.to_string()))?;
    if let Some(i) = a.print_scenario {
        return print_scenario(&c, i, &a.campaign);
    }
    let shard = a
        .shard
        .as_deref()
        .map(Shard::parse)
        .transpose()
        .map_err(BadInput)?;
    let jobs = match a.jobs {
        Some(0) => return Err(BadInput("--jobs 0: accepted an integer >= 1".into()).into()),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let dir = sweep_dir(a)?;
    if !a.quiet {
        announce(a, &c, shard, jobs);
    }
    let progress = sweep_progress(a.quiet);
    let columns: Vec<String> = c.columns.iter().map(|k| k.name.clone()).collect();
    let mut results = Results::create(&dir, &columns, c.tracking_rms_rad)?;
    let swept =
        puma_campaign::sweep::sweep(&c, jobs, shard, &progress, &mut |r: Row| results.push(&r))
            .map_err(anyhow::Error::msg)?;
    let (csv, agg) = results.finish()?;
    let file = sweep_file(a, &c, shard, &swept, &agg);
    let mut wrote = write_sweep(&dir, &csv, &file, &agg, a.no_plots)?;
    if a.record_failures {
        wrote.extend(record_failures(&c, &agg, &dir)?);
    }
    println!(
        "{} runs in {:.1} s ({:.1} runs/s on {} thread(s))",
        swept.runs, swept.wall_s, file.runs_per_s, jobs
    );
    println!("wrote {}", wrote.join(", "));
    Ok(ExitCode::SUCCESS)
}

/// `--print-scenario i`: the effective scenario of run `i` of campaign `c` (file `campaign`).
fn print_scenario(c: &Campaign, i: u64, campaign: &Path) -> Result<ExitCode> {
    if i >= c.runs() {
        return Err(BadInput(format!(
            "--print-scenario {i}: the campaign has runs 0 to {}",
            c.runs() - 1
        ))
        .into());
    }
    let spec = c.run_spec(i);
    // The run's controller as the scenario's own: `run` of this file is the row.
    let s = c.scenario(&spec)?.with_overrides(
        &[(
            "controller.kind".into(),
            toml::Value::String(spec.controller.kind().name().into()),
        )],
        "--print-scenario",
    )?;
    let text = s.effective_toml();
    println!(
        "# run {i} of {}: puma-supervisor run THIS_FILE --mode inprocess gives its row\n{text}",
        campaign.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The output folder of a sweep: `--out`, or `sweeps/<UTC time>-<campaign stem>`.
fn sweep_dir(a: &crate::cli::SweepArgs) -> Result<PathBuf> {
    let stem = a
        .campaign
        .file_stem()
        .map_or("campaign".into(), |s| s.to_string_lossy().into_owned());
    Ok(match &a.out {
        Some(d) => {
            ensure_writable(d, "--out")?;
            d.clone()
        }
        None => {
            let d = Path::new("sweeps").join(format!("{}-{stem}", crate::output::utc_stamp()));
            ensure_writable(&d, "the default output folder")?;
            d
        }
    })
}

/// The line on stderr that says what a sweep runs.
fn announce(a: &crate::cli::SweepArgs, c: &Campaign, shard: Option<Shard>, jobs: usize) {
    let n = match shard {
        Some(s) => (c.runs() + s.n - 1 - s.i) / s.n,
        None => c.runs(),
    };
    eprintln!(
        "sweep {}: {} runs{} ({} grid point(s) x {} sample(s) x {} controller(s)) on {jobs} thread(s)",
        a.campaign.display(),
        n,
        shard.map_or(String::new(), |s| format!(" of {} (shard {}/{})", c.runs(), s.i, s.n)),
        c.points(),
        c.samples,
        c.controllers.len()
    );
}

/// `sweep.json` of a sweep of campaign `c`.
fn sweep_file(
    a: &crate::cli::SweepArgs,
    c: &Campaign,
    shard: Option<Shard>,
    swept: &Swept,
    agg: &Aggregates,
) -> SweepFile {
    SweepFile {
        campaign: a.campaign.display().to_string(),
        campaign_fingerprint: c.fingerprint(),
        campaign_text: c.text.clone(),
        campaign_runs: c.runs(),
        shard,
        merged_shards: Vec::new(),
        columns: agg.columns().to_vec(),
        tracking_rms_rad: c.tracking_rms_rad,
        counts: agg.counts().clone(),
        wall_s: swept.wall_s,
        runs_per_s: runs_per_s(swept.runs, swept.wall_s),
        jobs: swept.jobs,
        build_id: Some(this_build_id()),
        git_revision: Some(puma_messages::GIT_REVISION.to_string()),
        base_scenario_fingerprint: Some(c.base_fingerprint()),
        started_unix_s: Some(swept.started_unix_s),
        ended_unix_s: Some(swept.ended_unix_s),
        shards: Vec::new(),
        unchecked: Vec::new(),
    }
}

/// The build id of this executable, as `summary.json` gives it (`unknown`: none).
pub(super) fn this_build_id() -> String {
    puma_runtime::system::build_id().unwrap_or_else(|| "unknown".into())
}

/// Re-run the rows that diverged or saturated with a recording (deterministic: the same run):
/// the first [`FAILURES_KEPT`] by index.
fn record_failures(c: &Campaign, agg: &Aggregates, dir: &Path) -> Result<Vec<String>> {
    let (failed, n) = agg.failures();
    if n > failed.len() as u64 {
        eprintln!(
            "warning: {n} runs diverged or saturated; recording the first {FAILURES_KEPT} (by index)"
        );
    }
    let mut wrote = Vec::new();
    for r in failed {
        let spec = c.run_spec(r.index);
        let scenario = c.scenario(&spec)?;
        let d = dir
            .join("failures")
            .join(format!("{}-{}", r.index, r.controller));
        ensure_writable(&d, "the failures folder")?;
        write_atomic(
            &d.join("scenario.toml"),
            scenario.effective_toml().as_bytes(),
        )?;
        let schedule = Schedule::build(&scenario, &[]);
        let common = CommonArgs {
            mode: Mode::Inprocess,
            out: Some(d.clone()),
            duration: None,
            no_plots: true,
            inject: Vec::new(),
            set: Vec::new(),
            rt: Default::default(),
            attach: None,
            connect_timeout: None,
            verbose: false,
            controller_remote: None,
        };
        let info = log_info(&scenario, spec.controller.kind(), None, &common, "sweep");
        let meta = RunMeta::of(&scenario, spec.controller.kind(), "inprocess");
        let path = d.join("run.mcap");
        let mut w = mcap_log::RecordWriter::create(&path, &info, &meta, &schedule.log)
            .with_context(|| format!("creating {}", path.display()))?;
        let _ = inprocess::run_each(&scenario, spec.controller, &schedule, &mut |rec| {
            w.push(rec);
            Ok::<bool, std::convert::Infallible>(true)
        });
        w.finish(
            &format!("run stop: {} (sweep row {})", r.status.name(), r.index),
            std::collections::BTreeMap::new(),
        );
        wrote.push(path.display().to_string());
    }
    Ok(wrote)
}
