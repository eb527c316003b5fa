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

/// `sweep.json` of a sweep folder.
fn sweep_json(dir: &Path) -> Value {
    serde_json::from_str(&read(&dir.join("sweep.json"))).unwrap()
}

/// Run shard `sh` of campaign `c` into `out` (no figures), which must succeed.
fn shard(c: &Path, sh: &str, out: &Path) {
    let (code, o, e) = sweep(&[
        s(c),
        "--shard",
        sh,
        "--out",
        s(out),
        "--quiet",
        "--no-plots",
    ]);
    assert_eq!(code, 0, "{o}\n{e}");
}

/// Whether `a` and `b` agree to 1e-9 of their size (a JSON number read back).
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

#[test]
fn merge_rate_is_rows_over_the_span_and_each_shard_is_kept() {
    let _g = serial();
    let dir = tmp("span");
    let c = campaign(&dir, "");
    let (a, b) = (dir.join("s0"), dir.join("s1"));
    // One after the other, as on one worker: the span is both shards' time, not the longest.
    shard(&c, "0/2", &a);
    shard(&c, "1/2", &b);
    let (ja, jb) = (sweep_json(&a), sweep_json(&b));
    let f = |j: &Value, k: &str| j[k].as_f64().unwrap_or_else(|| panic!("{k} in {j}"));
    for j in [&ja, &jb] {
        assert!(f(j, "ended_unix_s") > f(j, "started_unix_s"), "{j}");
        assert!(j["build_id"].as_str().is_some_and(|b| b.len() >= 8), "{j}");
        assert!(j["base_scenario_fingerprint"].as_str().is_some(), "{j}");
        let span = f(j, "ended_unix_s") - f(j, "started_unix_s");
        assert!(
            (span - f(j, "wall_s")).abs() < 0.05,
            "wall_s is the shard's span: {j}"
        );
    }
    assert!(
        f(&jb, "started_unix_s") >= f(&ja, "ended_unix_s"),
        "run one after the other"
    );
    let merged = dir.join("merged");
    let (code, o, e) = supervisor(&["sweep-merge", s(&b), s(&a), "--out", s(&merged)]);
    assert_eq!(code, 0, "{o}\n{e}");
    let m = sweep_json(&merged);
    let span = f(&jb, "ended_unix_s") - f(&ja, "started_unix_s");
    assert!(close(f(&m, "wall_s"), span), "{m}");
    assert!(
        close(f(&m, "started_unix_s"), f(&ja, "started_unix_s")),
        "{m}"
    );
    assert!(close(f(&m, "ended_unix_s"), f(&jb, "ended_unix_s")), "{m}");
    assert!(close(f(&m, "runs_per_s"), 12.0 / span), "{m}");
    // Not all rows over the longest shard's time (that rule would give more).
    let longest = f(&ja, "wall_s").max(f(&jb, "wall_s"));
    assert!(f(&m, "runs_per_s") < 0.95 * 12.0 / longest, "{m}");
    assert_eq!(m["build_id"], ja["build_id"]);
    assert_eq!(
        m["base_scenario_fingerprint"],
        ja["base_scenario_fingerprint"]
    );
    // Each shard's own figures, by shard index.
    let shards = m["shards"].as_array().unwrap();
    assert_eq!(shards.len(), 2, "{m}");
    for (k, (j, d)) in [(&ja, &a), (&jb, &b)].into_iter().enumerate() {
        let sh = &shards[k];
        assert_eq!(sh["shard"]["i"], k, "{m}");
        assert_eq!(sh["shard"]["n"], 2, "{m}");
        assert_eq!(sh["dir"], s(d), "{m}");
        assert_eq!(sh["rows"], 6, "{m}");
        assert_eq!(sh["build_id"], j["build_id"], "{m}");
        assert_eq!(sh["jobs"], j["jobs"], "{m}");
        for key in ["wall_s", "runs_per_s", "started_unix_s", "ended_unix_s"] {
            assert!(close(f(sh, key), f(j, key)), "{key}: {m}");
        }
    }
    assert!(o.contains("runs/s"), "{o}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_shard_of_another_build_is_refused_and_an_older_one_merged_saying_what_is_unchecked() {
    let _g = serial();
    let dir = tmp("build");
    let c = campaign(&dir, "");
    let (a, b) = (dir.join("s0"), dir.join("s1"));
    shard(&c, "0/2", &a);
    shard(&c, "1/2", &b);
    let ours = sweep_json(&a)["build_id"].as_str().unwrap().to_string();
    let original = read(&b.join("sweep.json"));
    let edit = |f: &dyn Fn(&mut serde_json::Map<String, Value>)| {
        let mut j: Value = serde_json::from_str(&original).unwrap();
        f(j.as_object_mut().unwrap());
        std::fs::write(
            b.join("sweep.json"),
            serde_json::to_string_pretty(&j).unwrap(),
        )
        .unwrap();
    };
    edit(&|j| {
        j.insert("build_id".into(), "0123abcd0123abcd".into());
    });
    let out = dir.join("m");
    let (code, _, e) = supervisor(&["sweep-merge", s(&a), s(&b), "--out", s(&out)]);
    assert_eq!(code, 2, "{e}");
    assert!(
        e.contains(s(&b))
            && e.contains(s(&a))
            && e.contains("0123abcd0123abcd")
            && e.contains(&ours),
        "names the shard, the first one and both build ids: {e}"
    );
    assert!(!out.join("results.csv").exists(), "nothing merged");
    // An older sweep.json (no build id, base scenario, start or end): read, merged, and what
    // could not be checked said, on stderr and in sweep.json.
    edit(&|j| {
        for k in [
            "build_id",
            "git_revision",
            "base_scenario_fingerprint",
            "started_unix_s",
            "ended_unix_s",
        ] {
            j.remove(k);
        }
    });
    let (code, o, e) = supervisor(&["sweep-merge", s(&a), s(&b), "--out", s(&out)]);
    assert_eq!(code, 0, "{o}\n{e}");
    let bj = s(&b.join("sweep.json")).to_string();
    for key in ["build_id", "base_scenario_fingerprint", "started_unix_s"] {
        assert!(
            e.lines()
                .any(|l| l.starts_with("warning") && l.contains(&bj) && l.contains(key)),
            "{key}: {e}"
        );
    }
    assert!(e.contains("not checked"), "{e}");
    assert!(
        !e.contains(s(&a.join("sweep.json"))),
        "the complete shard is checked: {e}"
    );
    let m = sweep_json(&out);
    let unchecked = m["unchecked"].as_array().unwrap();
    assert_eq!(unchecked.len(), 3, "{m}");
    assert!(
        unchecked.iter().all(|u| u.as_str().unwrap().contains(&bj)),
        "{m}"
    );
    assert!(
        m["build_id"].is_null() && m["started_unix_s"].is_null(),
        "not all known: {m}"
    );
    let (ja, jb) = (sweep_json(&a), sweep_json(&b));
    let walls = ja["wall_s"].as_f64().unwrap() + jb["wall_s"].as_f64().unwrap();
    assert!(
        close(m["wall_s"].as_f64().unwrap(), walls),
        "the walls summed: {m}"
    );
    assert_eq!(m["shards"][0]["build_id"], ours.as_str());
    assert!(m["shards"][1]["build_id"].is_null(), "{m}");
    assert!(o.contains("summed"), "{o}");
    // A build without a build id (`unknown`) cannot be checked either.
    edit(&|j| {
        j.insert("build_id".into(), "unknown".into());
    });
    let (code, o, e) = supervisor(&["sweep-merge", s(&a), s(&b), "--out", s(&out)]);
    assert_eq!(code, 0, "{o}\n{e}");
    assert!(e.contains("build_id") && e.contains(&bj), "{e}");
    // Restored, the same shards merge with everything checked.
    std::fs::write(b.join("sweep.json"), &original).unwrap();
    let (code, o, e) = supervisor(&["sweep-merge", s(&a), s(&b), "--out", s(&out)]);
    assert_eq!(code, 0, "{o}\n{e}");
    assert!(!e.contains("warning"), "{e}");
    let m = sweep_json(&out);
    assert_eq!(m["unchecked"], serde_json::json!([]));
    assert_eq!(m["build_id"], ours.as_str());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_shard_of_another_base_scenario_is_refused_naming_it() {
    let _g = serial();
    let dir = tmp("base");
    // One campaign text, `base = "base.toml"`, in two folders whose base.toml differ.
    let text = r#"base = "base.toml"
controllers = ["ansmc", "smc"]
samples = 2
[vary]
"plant.delta_m" = { uniform = [-0.3, 0.5] }
"duration_s" = 0.2
"#;
    let scenario = read(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/joint-nominal.toml"
    )));
    assert!(scenario.contains("v_max = 40.0"), "{scenario}");
    let (one, two) = (dir.join("one"), dir.join("two"));
    for (d, base) in [
        (&one, scenario.clone()),
        (&two, scenario.replace("v_max = 40.0", "v_max = 39.0")),
    ] {
        std::fs::create_dir_all(d).unwrap();
        std::fs::write(d.join("base.toml"), base).unwrap();
        std::fs::write(d.join("c.toml"), text).unwrap();
    }
    let (a, b) = (dir.join("s0"), dir.join("s1"));
    shard(&one.join("c.toml"), "0/2", &a);
    shard(&two.join("c.toml"), "1/2", &b);
    let (ja, jb) = (sweep_json(&a), sweep_json(&b));
    assert_eq!(ja["campaign_fingerprint"], jb["campaign_fingerprint"]);
    let out = dir.join("m");
    let (code, _, e) = supervisor(&["sweep-merge", s(&a), s(&b), "--out", s(&out)]);
    assert_eq!(code, 2, "{e}");
    let (ha, hb) = (
        ja["base_scenario_fingerprint"].as_str().unwrap(),
        jb["base_scenario_fingerprint"].as_str().unwrap(),
    );
    assert_ne!(ha, hb);
    assert!(
        e.contains(s(&b))
            && e.contains("base_scenario_fingerprint")
            && e.contains(ha)
            && e.contains(hb),
        "names the shard and both fingerprints: {e}"
    );
    assert!(!out.join("results.csv").exists(), "nothing merged");
    // The same base file: the shards merge.
    let c = dir.join("s1b");
    shard(&one.join("c.toml"), "1/2", &c);
    let (code, o, e) = supervisor(&["sweep-merge", s(&a), s(&c), "--out", s(&out)]);
    assert_eq!(code, 0, "{o}\n{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_merge_prints_the_summary_of_one_sweep_and_refuses_rows_out_of_place() {
    let _g = serial();
    let dir = tmp("stream");
    let c = campaign(&dir, "");
    let whole = dir.join("whole");
    let (code, o_whole, e) = sweep(&[s(&c), "--out", s(&whole), "--no-plots", "--quiet"]);
    assert_eq!(code, 0, "{o_whole}\n{e}");
    let (a, b) = (dir.join("s0"), dir.join("s1"));
    shard(&c, "0/2", &a);
    shard(&c, "1/2", &b);
    let out = dir.join("m");
    let (code, o, e) = supervisor(&["sweep-merge", s(&a), s(&b), "--out", s(&out), "--no-plots"]);
    assert_eq!(code, 0, "{o}\n{e}");
    // The summary (every line before the runs/s and wrote lines) is that of one sweep.
    let summary = |t: &str| -> String {
        t.lines()
            .take_while(|l| !l.contains("runs in ") && !l.starts_with("merged "))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert!(summary(&o).contains("tracked, by plant.delta_m:"), "{o}");
    assert_eq!(summary(&o), summary(&o_whole));
    assert_eq!(
        read(&out.join("results.csv")),
        read(&whole.join("results.csv"))
    );
    // A shard's row missing, or a row of another shard: refused, naming the file, nothing
    // written.
    let csv = b.join("results.csv");
    let original = read(&csv);
    let mut lines: Vec<&str> = original.lines().collect();
    lines.remove(2);
    std::fs::write(&csv, lines.join("\n") + "\n").unwrap();
    let out2 = dir.join("m2");
    let (code, _, e) = supervisor(&["sweep-merge", s(&a), s(&b), "--out", s(&out2)]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains(s(&csv)) && e.contains("expected"), "{e}");
    assert!(!out2.join("results.csv").exists() && !out2.join("results.csv.tmp").exists());
    let first_of_a = read(&a.join("results.csv"))
        .lines()
        .nth(1)
        .unwrap()
        .to_string();
    let mut lines: Vec<&str> = original.lines().collect();
    lines[1] = &first_of_a;
    std::fs::write(&csv, lines.join("\n") + "\n").unwrap();
    let (code, _, e) = supervisor(&["sweep-merge", s(&a), s(&b), "--out", s(&out2)]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains(s(&csv)) && e.contains("not of the shard"), "{e}");
    std::fs::write(
        &csv,
        original.clone() + &first_of_a.replacen("0,", "12,", 1) + "\n",
    )
    .unwrap();
    let (code, _, e) = supervisor(&["sweep-merge", s(&a), s(&b), "--out", s(&out2)]);
    assert_eq!(code, 2, "{e}");
    assert!(
        e.contains(s(&csv)) && e.contains("beyond the campaign's 12 runs"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
