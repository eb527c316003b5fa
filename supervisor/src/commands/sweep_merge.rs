//! `puma-supervisor sweep-merge`: the shards of a campaign (`sweep --shard I/N` folders) merged
//! into the files one unsharded `sweep` writes, streamed: the shards' `results.csv` are read
//! row by row in index order (row `k` is the next of shard `k % N`), so the merge's memory is
//! flat in the number of runs.
//!
//! It refuses (bad input, exit status 2) shards missing or given twice, shards of another
//! campaign, another base scenario or another build, and rows out of place. A shard whose
//! `sweep.json` predates a checked key is merged, and what could not be checked is said (on
//! stderr and in `sweep.json`'s `unchecked`).

use super::sweep::{write_sweep, Results};
use crate::output::{ensure_writable, BadInput};
use anyhow::Result;
use puma_campaign::sweep::{runs_per_s, RowReader, Shard, ShardRun, SweepFile};
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// A shard folder: its `sweep.json` and its shard.
struct ShardDir {
    dir: PathBuf,
    file: SweepFile,
    shard: Shard,
}

/// `puma-supervisor sweep-merge`.
pub fn sweep_merge(a: &crate::cli::SweepMergeArgs) -> Result<ExitCode> {
    let mut shards: Vec<ShardDir> = Vec::new();
    for d in &a.dirs {
        let s = read_shard_file(d, shards.first())?;
        if shards.iter().any(|o| o.shard == s.shard) {
            return Err(BadInput(format!(
                "{}: shard {}/{} is given twice",
                d.display(),
                s.shard.i,
                s.shard.n
            ))
            .into());
        }
        shards.push(s);
    }
    if shards.is_empty() {
        return Err(BadInput("sweep-merge: no folder given".into()).into());
    }
    let unchecked = check_same_origin(&shards)?;
    let n = shards[0].shard.n;
    check_complete(&shards, n)?;
    shards.sort_by_key(|s| s.shard.i);
    let mut readers = shards
        .iter()
        .map(|s| open_rows(s, &shards[0]))
        .collect::<Result<Vec<_>>>()?;
    ensure_writable(&a.out, "--out")?;
    for u in &unchecked {
        eprintln!("warning: sweep-merge: {u}");
    }
    let f0 = &shards[0].file;
    let mut results = Results::create(&a.out, &f0.columns, f0.tracking_rms_rad)?;
    let counts = merge_rows(&mut readers, f0.campaign_runs, &mut results)?;
    let (csv, agg) = results.finish()?;
    let runs: Vec<ShardRun> = shards
        .iter()
        .zip(&counts)
        .map(|(s, rows)| shard_run(s, *rows))
        .collect();
    let file = merged_file(&shards, runs, agg.counts().clone(), unchecked);
    let wrote = write_sweep(&a.out, &csv, &file, &agg, a.no_plots)?;
    let span = if file.started_unix_s.is_some() {
        "from the first shard's start to the last one's end"
    } else {
        "the shards' wall times summed (a start or end not recorded)"
    };
    println!(
        "merged {n} shards: {} runs in {:.1} s {span} ({:.1} runs/s)",
        agg.rows(),
        file.wall_s,
        file.runs_per_s
    );
    println!("wrote {}", wrote.join(", "));
    Ok(ExitCode::SUCCESS)
}

/// The merged `sweep.json` of `shards` (sorted by index; their rows `runs`): the first shard's
/// campaign, all the rows' `counts`, the span from the earliest start to the latest end (or,
/// if a shard did not record them, the sum of the shards' wall times, a lower bound of the
/// rate), and the build id and base scenario if every shard recorded the same.
fn merged_file(
    shards: &[ShardDir],
    runs: Vec<ShardRun>,
    counts: std::collections::BTreeMap<String, puma_campaign::sweep::Counts>,
    unchecked: Vec<String>,
) -> SweepFile {
    let rows: u64 = runs.iter().map(|r| r.rows).sum();
    let span = puma_campaign::sweep::span(&runs);
    let wall = span.map_or_else(
        || runs.iter().map(|r| r.wall_s).sum(),
        |(start, end)| (end - start).max(0.0),
    );
    let all_same = |v: &dyn Fn(&SweepFile) -> Option<String>| -> Option<String> {
        let first = v(&shards[0].file)?;
        shards
            .iter()
            .all(|s| v(&s.file).as_deref() == Some(first.as_str()))
            .then_some(first)
    };
    SweepFile {
        shard: None,
        merged_shards: shards.iter().map(|s| s.shard).collect(),
        counts,
        wall_s: wall,
        runs_per_s: runs_per_s(rows, wall),
        build_id: all_same(&|f| f.build_id.clone()),
        git_revision: all_same(&|f| f.git_revision.clone()),
        base_scenario_fingerprint: all_same(&|f| f.base_scenario_fingerprint.clone()),
        started_unix_s: span.map(|s| s.0),
        ended_unix_s: span.map(|s| s.1),
        shards: runs,
        unchecked,
        ..shards[0].file.clone()
    }
}

/// The figures of shard `s` in the merged `sweep.json`, of `rows` rows.
fn shard_run(s: &ShardDir, rows: u64) -> ShardRun {
    let f = &s.file;
    ShardRun {
        dir: s.dir.display().to_string(),
        shard: s.shard,
        rows,
        wall_s: f.wall_s,
        runs_per_s: f.runs_per_s,
        jobs: f.jobs,
        started_unix_s: f.started_unix_s,
        ended_unix_s: f.ended_unix_s,
        build_id: f.build_id.clone(),
        base_scenario_fingerprint: f.base_scenario_fingerprint.clone(),
    }
}

/// `sweep.json` of shard folder `d`: a shard (`sweep --shard`), of the campaign and shard
/// count of the first folder (`first`, once read).
fn read_shard_file(d: &Path, first: Option<&ShardDir>) -> Result<ShardDir> {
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
    if let Some(s0) = first {
        let f0 = &s0.file;
        if f0.campaign_fingerprint != f.campaign_fingerprint {
            return Err(BadInput(format!(
                "{}: a shard of another campaign ({}, campaign_fingerprint {}) than {} ({}, \
                 campaign_fingerprint {}); accepted: shards of one campaign text",
                d.display(),
                f.campaign,
                f.campaign_fingerprint,
                s0.dir.display(),
                f0.campaign,
                f0.campaign_fingerprint
            ))
            .into());
        }
        if shard.n != s0.shard.n {
            return Err(BadInput(format!(
                "{}: shard {}/{}, but {} is of {} shards",
                d.display(),
                shard.i,
                shard.n,
                s0.dir.display(),
                s0.shard.n
            ))
            .into());
        }
    }
    Ok(ShardDir {
        dir: d.to_path_buf(),
        file: f,
        shard,
    })
}

/// The shards ran one build on one base scenario: every `build_id` and
/// `base_scenario_fingerprint` recorded is that of the first shard recording one (else bad
/// input naming both shards and both values). What cannot be checked (a shard that did not
/// record a key, or whose build id is `unknown`) is returned, one sentence each.
fn check_same_origin(shards: &[ShardDir]) -> Result<Vec<String>> {
    let mut unchecked = Vec::new();
    for key in [Origin::Build, Origin::Base] {
        let mut reference: Option<(&ShardDir, &str)> = None;
        for s in shards {
            match (key.of(&s.file), reference) {
                (None, _) => unchecked.push(format!(
                    "{}: no {} (a sweep.json of an older puma-supervisor{}): that its rows are of                      the {} of the others is not checked",
                    s.dir.join("sweep.json").display(),
                    key.name(),
                    if key == Origin::Build {
                        ", or an executable without a GNU build id"
                    } else {
                        ""
                    },
                    key.what()
                )),
                (Some(v), None) => reference = Some((s, v)),
                (Some(v), Some((r, rv))) if v != rv => {
                    return Err(BadInput(format!(
                        "{}: {k} {v}{}, but {} has {k} {rv}{}: {}",
                        s.dir.display(),
                        key.detail(&s.file),
                        r.dir.display(),
                        key.detail(&r.file),
                        key.refusal(),
                        k = key.name(),
                    ))
                    .into());
                }
                (Some(_), Some(_)) => {}
            }
        }
    }
    for s in shards {
        if s.file.started_unix_s.is_none() || s.file.ended_unix_s.is_none() {
            unchecked.push(format!(
                "{}: no started_unix_s or ended_unix_s (a sweep.json of an older \
                 puma-supervisor): the merged runs_per_s is over the shards' wall times summed, \
                 not over their span",
                s.dir.join("sweep.json").display()
            ));
        }
    }
    Ok(unchecked)
}

/// What a merge checks the shards share: the build, and the base scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Origin {
    Build,
    Base,
}

impl Origin {
    /// The key of `sweep.json`.
    fn name(self) -> &'static str {
        match self {
            Origin::Build => "build_id",
            Origin::Base => "base_scenario_fingerprint",
        }
    }

    /// What it stands for.
    fn what(self) -> &'static str {
        match self {
            Origin::Build => "build",
            Origin::Base => "base scenario",
        }
    }

    /// Its value in `f` (`None`: not recorded, or a build id `unknown`).
    fn of(self, f: &SweepFile) -> Option<&str> {
        match self {
            Origin::Build => f.build_id.as_deref().filter(|b| *b != "unknown"),
            Origin::Base => f.base_scenario_fingerprint.as_deref(),
        }
    }

    /// What follows the value in a refusal: the git revision of a build.
    fn detail(self, f: &SweepFile) -> String {
        match (self, &f.git_revision) {
            (Origin::Build, Some(g)) => format!(" (git {g})"),
            _ => String::new(),
        }
    }

    /// Why shards of two values are refused, and what is accepted.
    fn refusal(self) -> &'static str {
        match self {
            Origin::Build => {
                "shards of different builds need not give the same rows; accepted: shards run by \
                 one build (re-run this one with the build of the others)"
            }
            Origin::Base => {
                "the campaign's base scenario resolved to different contents (another file, or \
                 the file changed between the shards); accepted: shards of one base scenario"
            }
        }
    }
}

/// Every shard `0..n` is among `shards`.
fn check_complete(shards: &[ShardDir], n: u64) -> Result<()> {
    let missing: Vec<String> = (0..n)
        .filter(|i| !shards.iter().any(|s| s.shard.i == *i))
        .map(|i| format!("{i}/{n}"))
        .collect();
    if !missing.is_empty() {
        return Err(BadInput(format!(
            "sweep-merge: shard(s) {} missing: the merge would not be the whole campaign",
            missing.join(", ")
        ))
        .into());
    }
    Ok(())
}

/// The rows of shard `s`'s `results.csv`, whose columns must be those of the first shard `s0`.
fn open_rows(s: &ShardDir, s0: &ShardDir) -> Result<RowReader<BufReader<File>>> {
    let cf = s.dir.join("results.csv");
    let r = RowReader::open(&cf).map_err(BadInput)?;
    if r.columns() != s0.file.columns {
        return Err(BadInput(format!(
            "{}: columns {:?}, but the campaign's (sweep.json of {}) are {:?}",
            cf.display(),
            r.columns(),
            s0.dir.display(),
            s0.file.columns
        ))
        .into());
    }
    Ok(r)
}

/// Stream rows `0..runs` into `results`: row `k` is the next of shard `k % n` (`readers` by
/// shard index), which must be row `k`; no shard may have rows left. The rows of each shard.
fn merge_rows(
    readers: &mut [RowReader<BufReader<File>>],
    runs: u64,
    results: &mut Results,
) -> Result<Vec<u64>> {
    let n = readers.len() as u64;
    let mut counts = vec![0u64; readers.len()];
    for k in 0..runs {
        let s = (k % n) as usize;
        let r = &mut readers[s];
        let row = match r.next_row() {
            Some(row) => row.map_err(BadInput)?,
            None => {
                return Err(BadInput(format!(
                    "{}: ends after {} rows: row {k} (of shard {s}/{n}) is missing; accepted: \
                     the results.csv of a complete `sweep --shard {s}/{n}`",
                    r.file().display(),
                    counts[s]
                ))
                .into())
            }
        };
        if row.index != k {
            return Err(BadInput(format!(
                "{}: line {}: row {} where row {k} was expected: rows of shard {s}/{n} are \
                 one per run, in index order ({}); accepted: the results.csv of `sweep --shard \
                 {s}/{n}`",
                r.file().display(),
                r.line(),
                row.index,
                if row.index % n == s as u64 {
                    "one is missing or out of order"
                } else {
                    "this row is not of the shard"
                }
            ))
            .into());
        }
        results.push(&row).map_err(anyhow::Error::msg)?;
        counts[s] += 1;
    }
    for r in readers.iter_mut() {
        if let Some(row) = r.next_row() {
            let what = row.map_or_else(|e| e, |row| format!("row {}", row.index));
            return Err(BadInput(format!(
                "{}: line {}: {what} beyond the campaign's {runs} runs",
                r.file().display(),
                r.line()
            ))
            .into());
        }
    }
    Ok(counts)
}
