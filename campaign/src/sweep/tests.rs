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
