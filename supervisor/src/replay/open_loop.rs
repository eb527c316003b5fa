//! The open-loop replay ([`replay`]): the recorded states into a fresh controller, its
//! commands compared with the recorded ones, bit for bit (`replay.json`).

use super::{ReplayError, RerunOf, Source};
use puma_controller::{ControllerNode, Decision};
use puma_messages::Voltage;
use puma_model::N_JOINTS;
use puma_record::record::TickRecord;
use puma_stack::inprocess::InprocessError;
use serde::Serialize;
use std::collections::BTreeMap;

/// Whether two commands are the same bits (non-finite values, written as null, compare equal
/// to one another).
fn same_command(a: &Voltage, b: &Voltage) -> bool {
    a.carries_voltage() == b.carries_voltage()
        && (!a.carries_voltage()
            || a.v
                .iter()
                .zip(&b.v)
                .all(|(x, y)| x.to_bits() == y.to_bits() || (!x.is_finite() && !y.is_finite())))
}

/// `replay.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayFile {
    /// Every replayed command equals the recorded one, bit for bit.
    pub identical: bool,
    /// Ticks compared: the states the recorded law ran on, within the reproducible span.
    pub ticks: u64,
    /// Of them, those whose command is identical.
    pub ticks_identical: u64,
    /// The first tick whose command differs (null: none).
    pub first_divergent_tick: Option<u64>,
    /// Largest |replayed - recorded| command per joint, V (finite values).
    pub max_abs_dv_v: [f64; N_JOINTS],
    /// What was re-run, from which recording, by which build.
    #[serde(flatten)]
    pub source: RerunOf,
}

/// What [`replay`] found, with the series for the figure.
pub struct Replayed {
    /// The comparison.
    pub file: ReplayFile,
    /// Per compared tick: time (s), recorded command, replayed command (V; NaN: withheld or
    /// not finite).
    pub series: Vec<(f64, [f64; N_JOINTS], [f64; N_JOINTS])>,
}

/// Replay the recorded states into a fresh controller (open loop) and compare its commands.
pub fn replay(src: &Source, overrides: &[String]) -> Result<Replayed, ReplayError> {
    let mut node = ControllerNode::from_scenario(&src.scenario, Some(src.controller));
    for f in &src.schedule.controller_faults {
        if !node.add_fault(f) {
            return Err(ReplayError::Run {
                path: src.path.clone(),
                source: InprocessError::Fault(format!("controller fault {} rejected", f.seq)),
            });
        }
    }
    let by_seq: BTreeMap<u64, &TickRecord> = src.ticks().map(|t| (t.tick.seq, t)).collect();
    let dt = src.scenario.dt_s;
    let mut notes = src.notes.clone();
    let (mut ticks, mut same) = (0u64, 0u64);
    let mut first = None;
    let mut max = [0.0f64; N_JOINTS];
    let mut series = Vec::new();
    let nan_if_withheld = |v: &Voltage| {
        if v.carries_voltage() {
            v.v
        } else {
            [f64::NAN; N_JOINTS]
        }
    };
    for (seq, recorded) in src.law_runs() {
        let Some(rec) = by_seq.get(&seq) else {
            notes.push(format!(
                "the state of tick {seq}, which the recorded law ran on, is not in the recording: the replay ends before it"
            ));
            break;
        };
        let replayed = match node.on_state(&rec.tick, &rec.state, 0, || 0) {
            Decision::Command(v) | Decision::Repeat(v) | Decision::Dropped(v) => v,
            other => {
                // The recorded law answered this state: a fresh one that does not is a divergence.
                let mut v = Voltage::zeroed(seq, node.kind());
                v.v = [f64::NAN; N_JOINTS];
                if first.is_none() {
                    notes.push(format!(
                        "at tick {seq} the replayed controller sent nothing ({other:?})"
                    ));
                }
                v
            }
        };
        ticks += 1;
        if same_command(&recorded, &replayed) {
            same += 1;
        } else if first.is_none() {
            first = Some(seq);
        }
        for j in 0..N_JOINTS {
            let d = (replayed.v[j] - recorded.v[j]).abs();
            if d.is_finite() {
                max[j] = max[j].max(d);
            }
        }
        series.push((
            seq as f64 * dt,
            nan_if_withheld(&recorded),
            nan_if_withheld(&replayed),
        ));
    }
    Ok(Replayed {
        file: ReplayFile {
            identical: first.is_none() && ticks > 0,
            ticks,
            ticks_identical: same,
            first_divergent_tick: first,
            max_abs_dv_v: max,
            source: src.rerun_of(overrides, notes),
        },
        series,
    })
}
