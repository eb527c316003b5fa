//! `tools/dask_sweep.py` against the real binary: a small campaign swept once unsharded with
//! `puma-supervisor sweep`, and once as 3 shards on a 2-worker Dask `LocalCluster` merged with
//! `sweep-merge`, give byte-identical `results.csv`. Needs Python's `dask.distributed`
//! (`pip install -r tools/requirements.txt`): without it the test is ignored (`ignored,
//! SKIPPED: …`, `common::optional`), unless `PUMA_REQUIRE_DASK` is set. No timing assertions (a
//! generous guard only stops a hung driver).

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{tmp, EXE};

/// The campaign: 2 controllers, one uniform key, one 2-value grid key, short runs.
const CAMPAIGN: &str = r#"base = "joint-nominal"
controllers = ["ansmc", "smc"]
seed = 11
samples = 10

[vary]
"duration_s" = [0.8]
"plant.delta_m" = { uniform = [-0.2, 0.3] }
"controller.ansmc.eta" = [10.0, 20.0]
"#;

const SHARDS: usize = 3;

/// Only stops a driver that hung (so CI is not held for its whole budget); never a measure.
const HANG_GUARD: Duration = Duration::from_secs(20 * 60);

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the supervisor crate sits in the repository root")
        .to_path_buf()
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

/// The first line where the two files differ, for the failure message.
fn first_difference(a: &str, b: &str) -> String {
    let (la, lb): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
    for i in 0..la.len().max(lb.len()) {
        let (x, y) = (la.get(i), lb.get(i));
        if x != y {
            return format!(
                "line {}: unsharded {:?} vs dask {:?} ({} vs {} lines)",
                i + 1,
                x,
                y,
                la.len(),
                lb.len()
            );
        }
    }
    "same lines, different bytes (line endings or a final newline)".to_string()
}

/// `puma-supervisor sweep CAMPAIGN --out OUT`, unsharded.
fn sweep_unsharded(campaign: &Path, out_dir: &Path) {
    let out = Command::new(EXE)
        .arg("sweep")
        .arg(campaign)
        .arg("--out")
        .arg(out_dir)
        .arg("--quiet")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "`puma-supervisor sweep` exited {:?}:\n{}{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `tools/dask_sweep.py`: the campaign as [`SHARDS`] shards on a local 2-worker Dask cluster,
/// merged into `out_dir`; its output logged under `work`.
fn sweep_on_dask(campaign: &Path, out_dir: &Path, work: &Path) {
    let root = repo_root();
    let log_out = work.join("driver.stdout");
    let log_err = work.join("driver.stderr");
    let mut child = Command::new("python3")
        .arg(root.join("tools/dask_sweep.py"))
        .arg(campaign)
        .args(["--scheduler", "local", "--workers", "2"])
        .args(["--shards", &SHARDS.to_string()])
        .arg("--out")
        .arg(out_dir)
        .arg("--exe")
        .arg(EXE)
        .current_dir(&root)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .stdin(Stdio::null())
        .stdout(File::create(&log_out).unwrap())
        .stderr(File::create(&log_err).unwrap())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if started.elapsed() > HANG_GUARD {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "tools/dask_sweep.py still running after {HANG_GUARD:?} (hung?):\n{}{}",
                read(&log_out),
                read(&log_err)
            );
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(
        status.success(),
        "tools/dask_sweep.py exited {:?}:\n{}{}",
        status.code(),
        read(&log_out),
        read(&log_err)
    );
}

/// Non-trivial results: a header whose first column is `index`, then rows sorted by index,
/// with rows from every shard (index % 3 takes every value).
fn check_rows(results: &str) {
    let mut lines = results.lines();
    let header = lines.next().expect("results.csv is empty");
    assert_eq!(
        header.split(',').next(),
        Some("index"),
        "first column of {header:?}"
    );
    let indices: Vec<usize> = lines
        .map(|l| {
            l.split(',')
                .next()
                .and_then(|x| x.trim().parse().ok())
                .unwrap_or_else(|| panic!("row without an integer index: {l:?}"))
        })
        .collect();
    assert!(
        indices.len() >= SHARDS,
        "only {} row(s) in results.csv",
        indices.len()
    );
    assert!(
        indices.windows(2).all(|w| w[0] < w[1]),
        "rows not sorted by index: {indices:?}"
    );
    for r in 0..SHARDS {
        assert!(
            indices.iter().any(|i| i % SHARDS == r),
            "no row of shard {r}/{SHARDS}: {indices:?}"
        );
    }
}

#[test]
#[cfg_attr(
    no_dask,
    ignore = "SKIPPED: needs python3 with dask.distributed: python3 -m pip install -r tools/requirements.txt; PUMA_REQUIRE_DASK=1 makes it fail instead"
)]
fn dask_shards_merge_to_the_unsharded_results() {
    common::optional::DASK.require();
    let work = tmp("dask-sweep", "work");
    std::fs::create_dir_all(&work).unwrap();
    let campaign = work.join("campaign.toml");
    std::fs::write(&campaign, CAMPAIGN).unwrap();
    let whole = work.join("whole");
    let dask = work.join("dask");
    sweep_unsharded(&campaign, &whole);
    sweep_on_dask(&campaign, &dask, &work);

    for i in 0..SHARDS {
        let shard = dask.join("shards").join(i.to_string()).join("results.csv");
        assert!(shard.is_file(), "no {}", shard.display());
    }
    assert!(
        dask.join("sweep.json").is_file(),
        "the merge wrote no sweep.json"
    );
    let a = read(&whole.join("results.csv"));
    let b = read(&dask.join("results.csv"));
    assert!(
        a == b,
        "the merged results.csv differs from the unsharded one: {}",
        first_difference(&a, &b)
    );
    check_rows(&a);
    let _ = std::fs::remove_dir_all(&work);
}
