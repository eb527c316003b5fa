//! `puma-supervisor sweep` and `sweep-merge`: a campaign of in-process runs, and the merge of
//! its shards.

use super::run::log_info;
use crate::cli::{CommonArgs, Mode};
use crate::output::{ensure_writable, write_atomic, BadInput};
use anyhow::{Context, Result};
use puma_campaign::campaign::Campaign;
use puma_campaign::sweep::{read_csv, Row, Shard, Status, SweepFile, Swept};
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

/// Write `results.csv`, `sweep.json` and the figures of a sweep (or a merge) into `dir`, and
/// print the summary.
fn write_sweep(dir: &Path, file: &SweepFile, rows: &[Row], no_plots: bool) -> Result<Vec<String>> {
    let csv = dir.join("results.csv");
    write_atomic(
        &csv,
        puma_campaign::sweep::csv(&file.columns, rows).as_bytes(),
    )
    .with_context(|| format!("writing {}", csv.display()))?;
    let json = dir.join("sweep.json");
    write_atomic(&json, &serde_json::to_vec_pretty(file)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let mut wrote = vec![csv.display().to_string(), json.display().to_string()];
    if !no_plots && !rows.is_empty() {
        let stem = Path::new(&file.campaign)
            .file_stem()
            .map_or("campaign".into(), |s| s.to_string_lossy().into_owned());
        let (files, failed) =
            puma_campaign::sweep::figures(&stem, &file.columns, rows, file.tracking_rms_rad, dir);
        for e in failed {
            eprintln!("warning: {e}; the sweep goes on without it");
        }
        wrote.extend(files.iter().map(|p| p.display().to_string()));
    }
    print!(
        "{}",
        puma_campaign::sweep::summary_text(&file.columns, rows, file.tracking_rms_rad)
    );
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
    let swept =
        puma_campaign::sweep::sweep(&c, jobs, shard, &progress).map_err(anyhow::Error::msg)?;
    let file = sweep_file(a, &c, shard, &swept);
    let mut wrote = write_sweep(&dir, &file, &swept.rows, a.no_plots)?;
    if a.record_failures {
        wrote.extend(record_failures(&c, &swept.rows, &dir)?);
    }
    println!(
        "{} runs in {:.1} s ({:.1} runs/s on {} thread(s))",
        swept.rows.len(),
        swept.wall_s,
        file.runs_per_s,
        jobs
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
) -> SweepFile {
    let columns: Vec<String> = c.columns.iter().map(|k| k.name.clone()).collect();
    SweepFile {
        campaign: a.campaign.display().to_string(),
        campaign_fingerprint: c.fingerprint(),
        campaign_text: c.text.clone(),
        campaign_runs: c.runs(),
        shard,
        merged_shards: Vec::new(),
        columns,
        tracking_rms_rad: c.tracking_rms_rad,
        counts: puma_campaign::sweep::counts(&swept.rows, c.tracking_rms_rad),
        wall_s: swept.wall_s,
        runs_per_s: swept.rows.len() as f64 / swept.wall_s.max(1e-9),
        jobs: swept.jobs,
    }
}

/// Re-run the rows that diverged or saturated with a recording (deterministic: the same run).
fn record_failures(c: &Campaign, rows: &[Row], dir: &Path) -> Result<Vec<String>> {
    const MAX: usize = 100;
    let failed: Vec<&Row> = rows
        .iter()
        .filter(|r| matches!(r.status, Status::Diverged | Status::Saturated))
        .collect();
    if failed.len() > MAX {
        eprintln!(
            "warning: {} runs diverged or saturated; recording the first {MAX} (by index)",
            failed.len()
        );
    }
    let mut wrote = Vec::new();
    for r in failed.iter().take(MAX) {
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

/// `puma-supervisor sweep-merge`.
pub fn sweep_merge(a: &crate::cli::SweepMergeArgs) -> Result<ExitCode> {
    let mut first: Option<SweepFile> = None;
    let mut rows = Vec::new();
    let mut shards: Vec<Shard> = Vec::new();
    let mut wall: f64 = 0.0;
    for d in &a.dirs {
        let (f, shard) = read_shard_file(d, &a.dirs[0], first.as_ref(), &shards)?;
        shards.push(shard);
        rows.extend(read_shard_rows(d, shard)?);
        wall = wall.max(f.wall_s);
        first.get_or_insert(f);
    }
    let Some(f0) = first else {
        return Err(BadInput("sweep-merge: no folder given".into()).into());
    };
    let n = f0.shard.map_or(1, |s| s.n);
    check_whole(&f0, n, &shards, &mut rows)?;
    ensure_writable(&a.out, "--out")?;
    shards.sort_by_key(|s| s.i);
    let file = SweepFile {
        shard: None,
        merged_shards: shards,
        counts: puma_campaign::sweep::counts(&rows, f0.tracking_rms_rad),
        wall_s: wall,
        runs_per_s: rows.len() as f64 / wall.max(1e-9),
        ..f0
    };
    let wrote = write_sweep(&a.out, &file, &rows, a.no_plots)?;
    println!("merged {} shards: {} runs", n, rows.len());
    println!("wrote {}", wrote.join(", "));
    Ok(ExitCode::SUCCESS)
}

/// `sweep.json` of shard folder `d`, and its shard: a shard (`sweep --shard`), of the campaign
/// and shard count of the first folder `d0` (`f0`, once read), and none of the `seen` ones.
fn read_shard_file(
    d: &Path,
    d0: &Path,
    f0: Option<&SweepFile>,
    seen: &[Shard],
) -> Result<(SweepFile, Shard)> {
    let jf = d.join("sweep.json");
    let text = std::fs::read_to_string(&jf)
        .map_err(|e| BadInput(format!("{}: {e} (not a sweep output folder)", jf.display())))?;
    let f: SweepFile = serde_json::from_str(&text).map_err(|e| {
        BadInput(format!(
            "{}: not a sweep.json of puma-supervisor sweep: {e}",
            jf.display()
        ))
    })?;
    let Some(shard) = f.shard else {
        return Err(BadInput(format!(
            "{}: not a shard (sweep without --shard); accepted: folders of `sweep --shard I/N`",
            d.display()
        ))
        .into());
    };
    if let Some(f0) = f0 {
        if f0.campaign_fingerprint != f.campaign_fingerprint {
            return Err(BadInput(format!(
                "{}: a shard of another campaign ({}) than {} ({})",
                d.display(),
                f.campaign,
                d0.display(),
                f0.campaign
            ))
            .into());
        }
        if shard.n != f0.shard.map_or(0, |s| s.n) {
            return Err(BadInput(format!(
                "{}: shard {}/{}, but {} is of {} shards",
                d.display(),
                shard.i,
                shard.n,
                d0.display(),
                f0.shard.map_or(0, |s| s.n)
            ))
            .into());
        }
    }
    if seen.contains(&shard) {
        return Err(BadInput(format!(
            "{}: shard {}/{} is given twice",
            d.display(),
            shard.i,
            shard.n
        ))
        .into());
    }
    Ok((f, shard))
}

/// The rows of `results.csv` of shard folder `d`, every one of `shard`.
fn read_shard_rows(d: &Path, shard: Shard) -> Result<Vec<Row>> {
    let cf = d.join("results.csv");
    let ct =
        std::fs::read_to_string(&cf).map_err(|e| BadInput(format!("{}: {e}", cf.display())))?;
    let (_, r) = read_csv(&ct, &cf).map_err(BadInput)?;
    if let Some(bad) = r.iter().find(|r| r.index % shard.n != shard.i) {
        return Err(BadInput(format!(
            "{}: row {} is not of shard {}/{}",
            cf.display(),
            bad.index,
            shard.i,
            shard.n
        ))
        .into());
    }
    Ok(r)
}

/// The merged `shards` (of `n`) are the whole campaign of `f0`: none missing, and `rows`
/// (sorted here by index) one per run.
fn check_whole(f0: &SweepFile, n: u64, shards: &[Shard], rows: &mut [Row]) -> Result<()> {
    let missing: Vec<String> = (0..n)
        .filter(|i| !shards.iter().any(|s| s.i == *i))
        .map(|i| format!("{i}/{n}"))
        .collect();
    if !missing.is_empty() {
        return Err(BadInput(format!(
            "sweep-merge: shard(s) {} missing: the merge would not be the whole campaign",
            missing.join(", ")
        ))
        .into());
    }
    rows.sort_by_key(|r| r.index);
    if rows.len() as u64 != f0.campaign_runs {
        return Err(BadInput(format!(
            "sweep-merge: {} rows, the campaign has {} runs",
            rows.len(),
            f0.campaign_runs
        ))
        .into());
    }
    Ok(())
}
