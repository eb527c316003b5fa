//! Campaigns (issue 15) on the real binary: a row of `results.csv` is the `run` of the same
//! parameters, number for number; `--jobs` and `--shard` + `sweep-merge` never change a byte;
//! statuses, recorded failures and bad input. Never timings (throughput is `puma-bench sweep`).

use serde_json::Value;
use std::path::{Path, PathBuf};

mod common;
use common::{serial, summary, supervisor};

fn tmp(name: &str) -> PathBuf {
    common::tmp("sweep", name)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A small campaign in `dir`: 2 controllers, a range, a grid axis, a drawn fault value.
fn campaign(dir: &Path, extra: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join("small.toml");
    std::fs::write(
        &p,
        format!(
            r#"base = "joint-uncertain"
controllers = ["ansmc", "smc"]
seed = 11
samples = 3
{extra}
[vary]
"plant.delta_m" = {{ uniform = [-0.3, 0.5] }}
"plant.disturbance_scale" = [0.0, 2.0]
"duration_s" = 0.4
[[fault]]
kind = "payload"
mass = {{ uniform = [0.0, 2.0] }}
at = 0.1
"#
        ),
    )
    .unwrap();
    p
}

fn sweep(args: &[&str]) -> (i32, String, String) {
    let mut a = vec!["sweep"];
    a.extend_from_slice(args);
    supervisor(&a)
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The rows of a results.csv as (header, rows of fields).
fn rows(p: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = read(p);
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    (
        head,
        lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect(),
    )
}

#[test]
fn a_row_is_the_run_of_the_same_parameters_number_for_number() {
    let _g = serial();
    let dir = tmp("row");
    let c = campaign(&dir, "");
    let out = dir.join("out");
    let (code, o, e) = sweep(&[s(&c), "--out", s(&out), "--no-plots", "--quiet"]);
    assert_eq!(code, 0, "{o}\n{e}");
    let (head, rows) = rows(&out.join("results.csv"));
    assert_eq!(
        rows.len(),
        2 * 2 * 3,
        "2 grid values x 3 samples x 2 controllers"
    );
    let col = |name: &str| head.iter().position(|h| h == name).unwrap();
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[0], i.to_string(), "sorted by index");
    }
    // Both controllers of a draw share its values.
    assert_eq!(rows[0][2..6], rows[1][2..6]);
    assert_eq!(rows[0][col("controller")], "ansmc");
    assert_eq!(rows[1][col("controller")], "smc");
    for idx in [3usize, 8] {
        let scen = dir.join(format!("row{idx}.toml"));
        let (code, text, e) = sweep(&[s(&c), "--print-scenario", &idx.to_string()]);
        assert_eq!(code, 0, "{e}");
        std::fs::write(&scen, text).unwrap();
        let run = dir.join(format!("run{idx}"));
        let (code, o, e) = supervisor(&[
            "run",
            s(&scen),
            "--mode",
            "inprocess",
            "--no-plots",
            "--out",
            s(&run),
        ]);
        assert_eq!(code, 0, "{o}\n{e}");
        let sum = summary(&run);
        let r = &rows[idx];
        assert_eq!(sum["controller"], r[col("controller")].as_str());
        let num = |v: &Value| format!("{:?}", v.as_f64().unwrap());
        for j in 0..6 {
            assert_eq!(
                num(&sum["tracking"]["rms_rad"][j]),
                r[col(&format!("rms_rad_{}", j + 1))],
                "row {idx} joint {j}"
            );
            assert_eq!(
                num(&sum["tracking"]["max_rad"][j]),
                r[col(&format!("max_rad_{}", j + 1))]
            );
            assert_eq!(
                num(&sum["control"]["peak_abs_v"][j]),
                r[col(&format!("peak_abs_v_{}", j + 1))]
            );
        }
        let energy: f64 = sum["control"]["energy_v2s"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .sum();
        assert_eq!(format!("{energy:?}"), r[col("energy_v2s")]);
        assert_eq!(sum["ticks"].as_u64().unwrap().to_string(), r[col("ticks")]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn jobs_and_shards_never_change_a_byte() {
    let _g = serial();
    let dir = tmp("shards");
    let c = campaign(&dir, "");
    let one = dir.join("one");
    let two = dir.join("two");
    for (out, jobs) in [(&one, "1"), (&two, "2")] {
        let (code, o, e) = sweep(&[s(&c), "--jobs", jobs, "--out", s(out), "--quiet"]);
        assert_eq!(code, 0, "{o}\n{e}");
    }
    let whole = read(&one.join("results.csv"));
    assert_eq!(whole, read(&two.join("results.csv")));
    assert!(two.join("success_map.png").is_file());
    let json: Value = serde_json::from_str(&read(&one.join("sweep.json"))).unwrap();
    assert_eq!(json["campaign_runs"], 12);
    assert_eq!(json["counts"]["all"]["runs"], 12);
    assert_eq!(json["jobs"], 1);
    // Two shards, merged, are the whole campaign.
    let (a, b) = (dir.join("s0"), dir.join("s1"));
    for (out, sh) in [(&a, "0/2"), (&b, "1/2")] {
        let (code, o, e) = sweep(&[
            s(&c),
            "--shard",
            sh,
            "--out",
            s(out),
            "--quiet",
            "--no-plots",
        ]);
        assert_eq!(code, 0, "{o}\n{e}");
    }
    assert_eq!(rows(&a.join("results.csv")).1.len(), 6);
    let merged = dir.join("merged");
    let (code, o, e) = supervisor(&["sweep-merge", s(&b), s(&a), "--out", s(&merged)]);
    assert_eq!(code, 0, "{o}\n{e}");
    assert_eq!(whole, read(&merged.join("results.csv")));
    let m: Value = serde_json::from_str(&read(&merged.join("sweep.json"))).unwrap();
    assert_eq!(m["counts"], json["counts"]);
    assert_eq!(m["merged_shards"].as_array().unwrap().len(), 2);
    // Incomplete, repeated or foreign shards are refused.
    let (code, _, e) = supervisor(&["sweep-merge", s(&a), "--out", s(&dir.join("m2"))]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("1/2") && e.contains("missing"), "{e}");
    let (code, _, e) = supervisor(&["sweep-merge", s(&a), s(&a), "--out", s(&dir.join("m3"))]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("twice"), "{e}");
    let other = campaign(&dir.join("other"), "tracking_rms_rad = 1e-3");
    let o1 = dir.join("o1");
    let (code, _, e) = sweep(&[
        s(&other),
        "--shard",
        "1/2",
        "--out",
        s(&o1),
        "--quiet",
        "--no-plots",
    ]);
    assert_eq!(code, 0, "{e}");
    let (code, _, e) = supervisor(&["sweep-merge", s(&a), s(&o1), "--out", s(&dir.join("m4"))]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("another campaign"), "{e}");
    let (code, _, e) = supervisor(&["sweep-merge", s(&one), "--out", s(&dir.join("m5"))]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("not a shard"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn statuses_and_recorded_failures() {
    let _g = serial();
    let dir = tmp("status");
    std::fs::create_dir_all(&dir).unwrap();
    // A low amplifier limit saturates; an ANSMC learning rate far over its limit is not run.
    let c = dir.join("status.toml");
    std::fs::write(
        &c,
        r#"base = "joint-nominal"
controllers = ["ansmc", "smc"]
samples = 1
[vary]
"duration_s" = 0.3
"plant.v_max" = [3.0, 40.0]
"controller.ansmc.eta" = [20.0, 1000.0]
"#,
    )
    .unwrap();
    let out = dir.join("out");
    let (code, o, e) = sweep(&[
        s(&c),
        "--out",
        s(&out),
        "--record-failures",
        "--quiet",
        "--no-plots",
    ]);
    assert_eq!(code, 0, "{o}\n{e}");
    let (head, rows) = rows(&out.join("results.csv"));
    let st = head.iter().position(|h| h == "status").unwrap();
    let status = |i: usize| rows[i][st].as_str();
    // index = point * 2 + controller; points: (v_max, eta) = (3, 20), (3, 1000), (40, 20), (40, 1000).
    assert_eq!(status(0), "saturated");
    assert_eq!(status(2), "unstable-gain");
    assert_eq!(status(3), "saturated", "the SMC ignores the ANSMC's gain");
    assert_eq!(status(4), "ok");
    assert!(rows[2][st + 1].is_empty(), "an unrun row has no numbers");
    assert!(o.contains("unstable-gain"), "{o}");
    // The saturated runs were recorded, and the recording is the row's run.
    let rec = out.join("failures/0-ansmc/run.mcap");
    assert!(rec.is_file(), "{o}");
    let (code, o, e) = supervisor(&[
        "resim",
        s(&rec),
        "--out",
        s(&dir.join("resim")),
        "--no-plots",
    ]);
    assert_eq!(code, 0, "{o}\n{e}");
    assert!(o.contains("identical: 300 of 300 ticks"), "{o}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_campaigns_exit_2_naming_the_key() {
    let _g = serial();
    let dir = tmp("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let cases = [
        ("base = \"joint-nominal\"\nsample = 3\n", "sample"),
        ("base = \"nope\"\n", "base"),
        ("base = \"joint-nominal\"\ncontrollers = [\"pid\"]\n", "controllers[0]"),
        ("base = \"joint-nominal\"\n[vary]\n\"plant.delta_mm\" = [0.1]\n", "plant.delta_mm"),
        ("base = \"joint-nominal\"\n[vary]\n\"plant.delta_m\" = { uniform = [0.5, -0.3] }\n", "uniform"),
        ("base = \"joint-nominal\"\n[vary]\n\"plant.delta_m\" = { uniform = [-3, 0] }\n", "delta_m"),
        ("base = \"joint-nominal\"\n[[fault]]\nkind = \"payload\"\nmass = { uniform = [-1, 1] }\n", "mass"),
    ];
    for (i, (text, key)) in cases.iter().enumerate() {
        let c = dir.join(format!("bad{i}.toml"));
        std::fs::write(&c, text).unwrap();
        let (code, _, e) = sweep(&[s(&c), "--out", s(&dir.join("o")), "--quiet"]);
        assert_eq!(code, 2, "{text}: {e}");
        assert!(
            e.contains(&format!("bad{i}.toml")) && e.contains(key),
            "{text}: {e}"
        );
    }
    let (code, _, e) = sweep(&[s(&dir.join("none.toml"))]);
    assert_eq!(code, 2, "{e}");
    let c = campaign(&dir, "");
    for bad in [
        ["--shard", "2/2"],
        ["--jobs", "0"],
        ["--print-scenario", "99"],
    ] {
        let (code, _, e) = sweep(&[s(&c), bad[0], bad[1], "--quiet"]);
        assert_eq!(code, 2, "{bad:?}: {e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
