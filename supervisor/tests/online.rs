//! Constant-memory metrics (issue #12, point 1): on the paper's four scenarios run in-process
//! with both laws, the [`OnlineSummary`] fed tick by tick gives exactly (bit for bit, as JSON)
//! the batch [`RunSummary::of`] of the record, at the end and read in the middle of the run;
//! and the [`PlotEnvelope`] of a run stays the same size while its bounds are exact and its
//! figures are written. No timing assertions.

use puma_analysis::metrics::RunSummary;
use puma_analysis::online::{OnlineSummary, PlotEnvelope, Series, XyPath};
use puma_analysis::plots;
use puma_record::record::RunRecord;
use puma_scenario::ControllerChoice;
use puma_stack::inprocess;
use puma_stack::scenarios::{resolve, BUILTIN};

fn json(s: &RunSummary) -> String {
    serde_json::to_string(s).unwrap()
}

#[test]
fn the_online_summary_is_the_batch_summary_bit_for_bit_on_the_four_scenarios() {
    for (name, _) in BUILTIN {
        let scenario = resolve(Some(name)).unwrap();
        let model = scenario.nominal_model();
        for c in [ControllerChoice::Ansmc, ControllerChoice::Smc] {
            let record = inprocess::run(&scenario, c).unwrap();
            let n = record.ticks.len();
            assert_eq!(n as u64, scenario.ticks());
            let half = n / 2;
            let mut online = OnlineSummary::new(record.meta.clone(), model);
            let mut mid = None;
            for (k, t) in record.ticks.iter().enumerate() {
                if k == half {
                    mid = Some(online.summary());
                }
                online.push(t);
            }
            let ctx = format!("{name} {c:?}");
            // At the end.
            let batch = RunSummary::of(&record, &model);
            assert_eq!(json(&online.summary()), json(&batch), "{ctx}");
            assert_eq!(online.summary(), batch, "{ctx}");
            // Read in the middle of the run: the summary of the first half of the record.
            let first_half = RunRecord {
                meta: record.meta.clone(),
                ticks: record.ticks[..half].to_vec(),
            };
            let mid = mid.unwrap();
            assert_eq!(mid.ticks, half as u64, "{ctx}");
            assert_eq!(
                json(&mid),
                json(&RunSummary::of(&first_half, &model)),
                "{ctx}"
            );
            // The parts agree with the free functions.
            assert_eq!(
                puma_analysis::online::control(&record),
                batch.control,
                "{ctx}"
            );
            assert_eq!(
                puma_analysis::online::hf_rms(&record),
                batch.control.hf_rms_v,
                "{ctx}"
            );
            assert_eq!(
                scenario.reference().is_cartesian(),
                batch.tracking.cartesian_rms_mm.is_some(),
                "{ctx}"
            );
        }
    }
}

#[test]
fn the_plot_envelope_has_a_fixed_size_and_exact_bounds() {
    let scenario = resolve(Some("butterfly-uncertain")).unwrap();
    let record = inprocess::run(&scenario, ControllerChoice::Smc).unwrap();
    let model = puma_model::Puma560::plant();
    let mut env = PlotEnvelope::new(record.meta.clone(), model);
    let heap = env.heap_bytes();
    // Fixed sizes: a couple of MB for the envelope, a few hundred bytes for the summary.
    let summary = OnlineSummary::new(record.meta.clone(), model);
    eprintln!(
        "PlotEnvelope: {} B inline + {heap} B heap; OnlineSummary: {} B inline",
        std::mem::size_of_val(&env),
        std::mem::size_of_val(&summary)
    );
    assert!(heap < 3 << 20, "{heap}");
    assert!(std::mem::size_of_val(&summary) < 4096);
    for t in &record.ticks {
        env.push(t);
    }
    assert_eq!(env.heap_bytes(), heap);
    assert_eq!(env.ticks(), record.ticks.len() as u64);
    // The chattering SMC voltage: the envelope keeps its exact extremes.
    for j in 0..6 {
        let (lo, hi) = record
            .applied_voltages()
            .map(|(_, v, _)| v[j])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        assert_eq!(env.bounds(Series::Voltage(j)), Some((lo, hi)));
        let pts = env.points(Series::Voltage(j));
        assert!(pts.len() <= 4 * puma_analysis::online::ENVELOPE_BUCKETS);
        assert!(pts.iter().any(|p| p.1 == lo) && pts.iter().any(|p| p.1 == hi));
    }
    let last = record.ticks.len() - 1;
    let (d, a) = record.wrist_centres(&model, last).unwrap();
    assert_eq!(
        env.path_points(XyPath::Actual).last(),
        Some(&(a.x * 1e3, a.y * 1e3))
    );
    assert_eq!(
        env.path_points(XyPath::Desired).last(),
        Some(&(d.x * 1e3, d.y * 1e3))
    );
    assert!(env.has_desired_path());
    // A run 64 times longer in the same memory: the envelope of the run repeated.
    let mut long = PlotEnvelope::new(record.meta.clone(), model);
    let n = record.ticks.len() as u64;
    for rep in 0..64u64 {
        for t in &record.ticks {
            let mut t = *t;
            t.tick.seq += rep * n;
            t.state.seq += rep * n;
            long.push(&t);
        }
    }
    assert_eq!(long.heap_bytes(), heap);
    assert_eq!(
        long.bounds(Series::Voltage(0)),
        env.bounds(Series::Voltage(0))
    );
    let dir = std::env::temp_dir().join(format!("puma-online-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let written = plots::plot_envelope(&long, &dir).unwrap();
    assert_eq!(written.len(), 5);
    let written = plots::plot_compare_envelopes(&env, &long, &dir).unwrap();
    assert_eq!(written.len(), 3);
    std::fs::remove_dir_all(&dir).ok();
}
