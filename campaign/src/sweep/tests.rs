//! Unit tests of the sweep: `results.csv` reads back bit for bit, a text axis's summary, shards.

use super::*;
use std::path::Path;

#[test]
fn csv_reads_back_bit_for_bit() {
    let m = Metrics {
        rms_rad: [1e-5, 0.1 + 0.2, f64::NAN, 3.0, 1e-300, 0.0],
        max_rad: [2.0; 6],
        cartesian_rms_mm: Some(0.123456789),
        peak_abs_v: [40.0; 6],
        saturated_fraction: [0.0, 0.5, 0.0, 0.0, 0.0, 0.0],
        energy_v2s: 12.5,
        total_variation_v_per_s: 7.0 / 3.0,
        ticks: 5000,
    };
    let rows = vec![
        Row {
            index: 0,
            controller: "ansmc".into(),
            values: vec!["0.30000000000000004".into(), "\"a,b\"".into()],
            status: Status::Saturated,
            summary: Some(m),
        },
        Row {
            index: 1,
            controller: "smc".into(),
            values: vec!["-0.1".into(), "x".into()],
            status: Status::UnstableGain,
            summary: None,
        },
    ];
    let cols = vec!["plant.delta_m".to_string(), "fault[0].kind".to_string()];
    let text = csv(&cols, &rows);
    let (c2, r2) = read_csv(&text, Path::new("r.csv")).unwrap();
    assert_eq!(c2, cols);
    assert_eq!(csv(&c2, &r2), text);
    let back = r2[0].summary.unwrap();
    assert_eq!(back.rms_rad[1].to_bits(), (0.1f64 + 0.2).to_bits());
    assert!(back.rms_rad[2].is_nan());
    assert_eq!(
        back.total_variation_v_per_s.to_bits(),
        (7.0f64 / 3.0).to_bits()
    );
    assert!(read_csv("a,b\n", Path::new("x.csv")).is_err());
}

#[test]
fn a_text_axis_is_summarised_by_its_values() {
    let m = |rms: f64| Metrics {
        rms_rad: [rms; 6],
        max_rad: [rms; 6],
        cartesian_rms_mm: None,
        peak_abs_v: [10.0; 6],
        saturated_fraction: [0.0; 6],
        energy_v2s: 1.0,
        total_variation_v_per_s: 1.0,
        ticks: 100,
    };
    let rows: Vec<Row> = [("none", 5e-4), ("desired", 1e-4), ("desired", 2e-4)]
        .iter()
        .enumerate()
        .map(|(i, (v, rms))| Row {
            index: i as u64,
            controller: "ansmc".into(),
            values: vec![v.to_string()],
            status: Status::Ok,
            summary: Some(m(*rms)),
        })
        .collect();
    let cols = vec!["controller.ansmc.friction_feedforward".to_string()];
    let text = summary_text(&cols, &rows, 3e-4);
    assert!(
        text.contains("tracked, by controller.ansmc.friction_feedforward:"),
        "{text}"
    );
    let row = |v: &str| {
        text.lines()
            .find(|l| l.split_whitespace().next() == Some(v))
            .map(|l| l.split_whitespace().collect::<Vec<_>>().join(" "))
    };
    assert_eq!(
        row("desired").as_deref(),
        Some("desired 100% of 2"),
        "{text}"
    );
    assert_eq!(row("none").as_deref(), Some("none 0% of 1"), "{text}");
}

#[test]
fn shards_parse() {
    assert_eq!(Shard::parse("1/4"), Ok(Shard { i: 1, n: 4 }));
    for bad in ["4/4", "1", "a/b", "0/0", "-1/3"] {
        assert!(Shard::parse(bad).is_err(), "{bad}");
    }
}

/// `n` rows of every kind the summary and the figures tell apart: three controllers; an axis
/// of many numbers, one of a few (with -0.0 and 0.0, `inf` and `nan`), a text axis (with empty
/// values); every status; tracked and untracked runs.
fn varied_rows(n: u64) -> Vec<Row> {
    let m = |rms: f64, sat: f64| Metrics {
        rms_rad: [rms, rms / 2.0, 0.0, 0.0, 0.0, 0.0],
        max_rad: [4.0 * rms; 6],
        cartesian_rms_mm: None,
        peak_abs_v: [10.0; 6],
        saturated_fraction: [sat, 0.0, 0.0, 0.0, 0.0, 0.0],
        energy_v2s: 1.0,
        total_variation_v_per_s: 2.0,
        ticks: 100,
    };
    let grid = ["-0.0", "0.0", "0.5", "1.5", "inf", "nan", "2.5"];
    let text = ["none", "desired", "", "measured"];
    (0..n)
        .map(|i| {
            let h = (i.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11) as f64 / (1u64 << 53) as f64;
            let status = match i % 17 {
                3 => Status::Diverged,
                5 | 6 => Status::Saturated,
                9 => Status::UnstableGain,
                _ => Status::Ok,
            };
            Row {
                index: i,
                controller: ["ansmc", "smc", "pd"][(i % 3) as usize].into(),
                values: vec![
                    format!("{:?}", -0.3 + 0.8 * h),
                    grid[(i % 7) as usize].into(),
                    text[(i / 3 % 4) as usize].into(),
                ],
                status,
                summary: (status != Status::UnstableGain)
                    .then(|| m(1e-4 + 4e-4 * h, f64::from(status == Status::Saturated))),
            }
        })
        .collect()
}

/// Whether two lists of figure points are the same, NaN included.
fn same_points(a: &[(String, f64, f64, String)], b: &[(String, f64, f64, &str)]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(p, q)| {
            p.0 == q.0
                && p.1.to_bits() == q.1.to_bits()
                && p.2.to_bits() == q.2.to_bits()
                && p.3 == q.3
        })
}

#[test]
fn streamed_aggregates_equal_those_of_the_full_csv() {
    let cols: Vec<String> = ["plant.delta_m", "controller.ansmc.eta", "friction"]
        .map(String::from)
        .to_vec();
    let rows = varied_rows(3000);
    let dir = std::env::temp_dir().join(format!("puma-campaign-stream-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("results.csv");
    // Written and counted row by row, as `sweep` does.
    let mut w = CsvWriter::create(&path, &cols).unwrap();
    let mut streamed = Aggregates::new(&cols, 3e-4);
    for r in &rows {
        w.write(r).unwrap();
        streamed.push(r);
    }
    w.finish().unwrap();
    assert!(
        streamed.needs_second_pass(),
        "an axis of more than 8 values"
    );
    let mut reader = RowReader::open(&path).unwrap();
    assert_eq!(reader.columns(), cols);
    while let Some(r) = reader.next_row() {
        streamed.push_second(&r.unwrap());
    }
    // The full CSV, in memory, through the code of before.
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(
        text,
        csv(&cols, &rows),
        "written row by row: the same bytes"
    );
    let (_, all) = read_csv(&text, &path).unwrap();
    assert_eq!(all, rows);
    assert_eq!(streamed.counts(), &counts(&all, 3e-4));
    let want = super::reference::summary_text(&cols, &all, 3e-4);
    assert_eq!(streamed.summary_text(), want);
    for part in [
        "tracked, by plant.delta_m:",
        "-0.0",
        "tracked, by friction:",
        "measured",
    ] {
        assert!(want.contains(part), "{part}: {want}");
    }
    let sample = streamed.figure_sample();
    for i in 0..cols.len() {
        let want = super::reference::axis_points(&all, i, 3e-4);
        assert_eq!(
            want.is_some(),
            streamed.axes[i].plotted.len() >= 2,
            "axis {i}"
        );
        if let Some(want) = want {
            assert!(same_points(&sample.tuples(i, None), &want), "axis {i}");
        }
    }
    let map = super::reference::map_points(&all, 3e-4);
    assert!(same_points(&sample.tuples(0, Some(1)), &map));
    let failed: Vec<&Row> = all
        .iter()
        .filter(|r| matches!(r.status, Status::Diverged | Status::Saturated))
        .collect();
    let (first, n) = streamed.failures();
    assert_eq!(n, failed.len() as u64);
    assert_eq!(
        first.iter().collect::<Vec<_>>(),
        failed[..FAILURES_KEPT].to_vec()
    );
    // And those of the rows in memory (NaN included: compared as printed).
    let in_memory = Aggregates::of_rows(&cols, &all, 3e-4);
    assert!(
        format!("{streamed:?}") == format!("{in_memory:?}"),
        "streamed and in memory differ"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_figures_sample_is_bounded_and_keeps_the_failures() {
    let cols: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
    let mut a = Aggregates::new(&cols, 3e-4);
    let rows = varied_rows(200_000);
    let failed = rows.iter().filter(|r| r.status != Status::Ok).count();
    rows.iter().for_each(|r| a.push(r));
    let (drawn, seen) = a.figure_sample().drawn_of();
    assert_eq!(seen, 200_000);
    assert!(drawn <= FIGURE_OK_ROWS + FIGURE_FAILED_ROWS, "{drawn}");
    assert!(
        drawn >= (FIGURE_OK_ROWS + FIGURE_FAILED_ROWS) / 2,
        "{drawn}"
    );
    assert!(failed > FIGURE_FAILED_ROWS);
    let pts = a.figure_sample().tuples(0, None);
    let shown_failed = pts.iter().filter(|p| p.3 != "ok").count();
    assert!(shown_failed > FIGURE_FAILED_ROWS / 2, "{shown_failed}");
    // The same rows, whichever rows were seen before them: a sample of the first half is the
    // first half of a sample.
    let mut half = Aggregates::new(&cols, 3e-4);
    rows[..1000].iter().for_each(|r| half.push(r));
    assert_eq!(half.figure_sample().drawn_of(), (1000, 1000));
    assert!(a
        .figure_sample()
        .title_note()
        .contains("of 200000 runs drawn"));
    assert_eq!(half.figure_sample().title_note(), "");
}

#[test]
fn rows_reach_the_sink_in_index_order_whatever_the_threads() {
    let text = r#"base = "joint-nominal"
controllers = ["ansmc", "smc"]
samples = 40
[vary]
"plant.delta_m" = { uniform = [-0.3, 0.5] }
"duration_s" = 0.005
"#;
    let c = crate::campaign::Campaign::from_toml(text, Path::new("c.toml")).unwrap();
    let seen = |jobs: usize, shard: Option<Shard>| {
        let mut got = Vec::new();
        let s = sweep(&c, jobs, shard, &|_, _| {}, &mut |r: Row| {
            got.push(row_line(&r));
            Ok(())
        })
        .unwrap();
        assert_eq!(s.runs, got.len() as u64);
        got
    };
    let one = seen(1, None);
    assert_eq!(one.len(), 80);
    assert_eq!(seen(3, None), one);
    let shard: Vec<String> = one.iter().skip(1).step_by(3).cloned().collect();
    assert_eq!(seen(2, Some(Shard { i: 1, n: 3 })), shard);
    // A sink's error stops the sweep and is its error.
    let e = sweep(&c, 2, None, &|_, _| {}, &mut |r: Row| {
        if r.index == 7 {
            Err("full".to_string())
        } else {
            Ok(())
        }
    });
    assert_eq!(e, Err("full".to_string()));
}
