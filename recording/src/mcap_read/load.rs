//! `load_run`: the run record rebuilt from the file alone ([`LoadedRun`], for `review`,
//! `replay` and `resim`): the metadata read ([`RunMetadata`]), each topic's message parsed
//! into its tick's parts ([`Parsed`]), the complete ticks assembled into the record, and what
//! the recording covers.

use super::coverage::coverage;
use super::messages::{
    controller_kind, parse, ControlIn, DisturbanceIn, JointStatesIn, LogIn, TrackingIn, VoltageIn,
};
use super::stream::{read_file, stream_messages, stream_metadata};
use super::{Msg, ReadError};
use mcap::records::Metadata;
use puma_messages::{State, Tick, TickMode, Voltage};
use puma_record::coverage::Coverage;
use puma_record::record::{RunMeta, RunRecord, TickRecord};
use puma_record::timing::TimingRow;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// A run rebuilt from its recording.
#[derive(Debug, Clone)]
pub struct LoadedRun {
    /// Every tick's samples.
    pub record: RunRecord,
    /// The `run` metadata.
    pub metadata: BTreeMap<String, String>,
    /// Every `/timing` row, with its tick, in tick order (process runs): the ticks of `record`
    /// and the released ticks whose state never came.
    pub timing: Vec<(u64, TimingRow)>,
    /// `/log` lines.
    pub log: Vec<(u64, u8, String)>,
    /// The file had no summary (a killed writer); the record stops at the last closed chunk.
    pub truncated: bool,
    /// What the recording covers of the run's ticks.
    pub coverage: Coverage,
    /// The run's own (deadline misses, skipped ticks), from its `run_result` metadata (process
    /// runs that finished their file).
    pub run_counts: Option<(u64, u64)>,
    /// Every `/voltage` sample, in the order the supervisor received them (empty in recordings
    /// made before `replay_format` 1).
    pub voltages: Vec<Voltage>,
}

/// Rebuild the run record of a recording from the file alone.
pub fn load_run(path: &Path) -> Result<LoadedRun, ReadError> {
    let bytes = read_file(path)?;
    let complete = mcap::Summary::read(&bytes).ok().flatten().is_some();
    let run = RunMetadata::read(path, stream_metadata(&bytes))?;
    let (msgs, _err) = stream_messages(&bytes);
    let parsed = Parsed::read(path, &msgs, run.dt_ns)?;
    let dt_s = run.meta.dt_s;
    let record = assemble(run.meta, parsed.by, run.dt_ns, &parsed.voltages);
    let recorded: Vec<u64> = record.ticks.iter().map(|t| t.tick.seq).collect();
    let last = run
        .metadata
        .get("ticks_scheduled")
        .and_then(|n| n.parse::<u64>().ok())
        .filter(|&n| complete && run.completed && n > 0)
        .map(|n| n - 1);
    // Records were dropped (the writer's count) but no line says of which ticks.
    let lossy = run.log_dropped > 0;
    let coverage = coverage(&recorded, &parsed.timing, &parsed.log, last, lossy, dt_s);
    Ok(LoadedRun {
        timing: parsed.timing.into_iter().collect(),
        record,
        metadata: run.metadata,
        log: parsed.log,
        truncated: !complete,
        coverage,
        run_counts: run.run_counts,
        voltages: parsed.voltages,
    })
}

/// What the metadata records of a recording say of its run.
struct RunMetadata {
    /// The `run` metadata.
    metadata: BTreeMap<String, String>,
    /// The record's identification, from it.
    meta: RunMeta,
    /// The step, ns.
    dt_ns: u64,
    /// The run completed (its `run_result` says so).
    completed: bool,
    /// The run's own (deadline misses, skipped ticks), from its `run_result`.
    run_counts: Option<(u64, u64)>,
    /// Records the writer dropped (`log_dropped` of the `log` metadata).
    log_dropped: u64,
}

impl RunMetadata {
    /// From every metadata record of the file; without a `run` record (or one that lacks a
    /// key) the file is not a run's.
    fn read(path: &Path, all_metadata: Vec<Metadata>) -> Result<Self, ReadError> {
        // A completed run had every scheduled tick (released or skipped): its last ticks
        // missing from the recording are a gap too.
        let result = |key: &str| {
            all_metadata
                .iter()
                .find(|m| m.name == "run_result")
                .and_then(|m| m.metadata.get(key))
                .and_then(|o| serde_json::from_str::<serde_json::Value>(o).ok())
        };
        let completed = result("outcome").is_some_and(|o| o["status"] == "completed");
        let run_counts = result("timing")
            .and_then(|t| Some((t["deadline_misses"].as_u64()?, t["skipped_ticks"].as_u64()?)));
        let log_dropped = all_metadata
            .iter()
            .find(|m| m.name == "log")
            .and_then(|m| m.metadata.get("log_dropped"))
            .and_then(|n| n.parse::<u64>().ok())
            .unwrap_or(0);
        let metadata = all_metadata
            .into_iter()
            .find(|m| m.name == "run")
            .map(|m| m.metadata)
            .ok_or_else(|| ReadError::NotARun {
                path: path.to_path_buf(),
                detail: "no `run` metadata record: not a puma-rt recording".into(),
            })?;
        let meta = run_meta(path, &metadata)?;
        Ok(RunMetadata {
            dt_ns: (meta.dt_s * 1e9).round() as u64,
            metadata,
            meta,
            completed,
            run_counts,
            log_dropped,
        })
    }
}

/// The record's identification from the `run` metadata.
fn run_meta(path: &Path, metadata: &BTreeMap<String, String>) -> Result<RunMeta, ReadError> {
    let get = |k: &str| {
        metadata.get(k).cloned().ok_or_else(|| ReadError::NotARun {
            path: path.to_path_buf(),
            detail: format!("the `run` metadata has no `{k}`"),
        })
    };
    let dt_s: f64 = get("dt_s")?.parse().map_err(|_| ReadError::NotARun {
        path: path.to_path_buf(),
        detail: "bad dt_s in the `run` metadata".into(),
    })?;
    let controller = controller_kind(&get("controller")?);
    Ok(RunMeta {
        scenario: get("scenario")?,
        controller,
        mode: get("mode")?,
        dt_s,
        seed: get("seed")?.parse().unwrap_or(0),
        cartesian: get("cartesian")? == "true",
    })
}

/// The parts of one tick, as its messages are read.
#[derive(Default)]
struct Parts {
    tick: Option<Tick>,
    state: Option<State>,
    voltage: Option<Voltage>,
    /// Which of the five per-tick topics it had (the `HAVE_*` bits).
    have: u8,
}

const HAVE_JOINT_STATES: u8 = 1;
const HAVE_DESIRED: u8 = 2;
const HAVE_CONTROL: u8 = 4;
const HAVE_TRACKING: u8 = 8;
const HAVE_DISTURBANCE: u8 = 16;
/// All five per-tick topics: the tick is complete.
const HAVE_ALL: u8 = 31;

/// Every message of the file, parsed, by what it feeds.
#[derive(Default)]
struct Parsed {
    /// The parts of each tick (by tick).
    by: BTreeMap<u64, Parts>,
    /// `/timing` rows by tick.
    timing: BTreeMap<u64, TimingRow>,
    /// `/log` lines.
    log: Vec<(u64, u8, String)>,
    /// `/voltage` samples, in file order.
    voltages: Vec<Voltage>,
}

impl Parsed {
    /// Each message, in file order, into its tick (the tick of its log time).
    fn read(path: &Path, msgs: &[Msg], dt_ns: u64) -> Result<Self, ReadError> {
        let reference = puma_model::trajectory::ReferenceSample {
            q: puma_model::Vec6::zeros(),
            qd: puma_model::Vec6::zeros(),
            qdd: puma_model::Vec6::zeros(),
            cartesian: None,
        };
        let mut out = Parsed::default();
        for m in msgs {
            let seq = m.log_time.checked_div(dt_ns).unwrap_or(0);
            let p = out.by.entry(seq).or_default();
            let state = p.state.get_or_insert_with(|| State::zeroed(seq));
            let tick = p
                .tick
                .get_or_insert_with(|| Tick::new(seq, TickMode::Run, m.log_time, &reference));
            match m.topic.as_str() {
                "/joint_states" => {
                    parse::<JointStatesIn>(path, m)?.measured_into(state);
                    p.have |= HAVE_JOINT_STATES;
                }
                "/joint_states/desired" => {
                    parse::<JointStatesIn>(path, m)?.desired_into(tick);
                    p.have |= HAVE_DESIRED;
                }
                "/control" => {
                    if let Some(v) = parse::<ControlIn>(path, m)?.apply(seq, state, tick) {
                        p.voltage = Some(v);
                    }
                    p.have |= HAVE_CONTROL;
                }
                "/voltage" => {
                    out.voltages.push(parse::<VoltageIn>(path, m)?.voltage());
                }
                "/tracking" => {
                    parse::<TrackingIn>(path, m)?.apply(tick);
                    p.have |= HAVE_TRACKING;
                }
                "/plant/disturbance" => {
                    state.disturbance = parse::<DisturbanceIn>(path, m)?.d;
                    p.have |= HAVE_DISTURBANCE;
                }
                "/timing" => {
                    out.timing.insert(seq, parse::<TimingRow>(path, m)?);
                }
                "/log" => {
                    let l: LogIn = parse(path, m)?;
                    out.log.push((seq, l.level, l.message));
                }
                _ => {}
            }
        }
        Ok(out)
    }
}

/// The record: the complete ticks, in tick order, each marked withheld if a fault withheld
/// its command (a `/voltage` sample that carries none).
fn assemble(
    meta: RunMeta,
    by: BTreeMap<u64, Parts>,
    dt_ns: u64,
    voltages: &[Voltage],
) -> RunRecord {
    let mut record = RunRecord::with_capacity(meta, by.len());
    for (seq, p) in by {
        // A tick counts when all five per-tick topics are there (the last one of a killed run
        // may be cut off).
        if p.have != HAVE_ALL {
            continue;
        }
        let (Some(mut tick), Some(state)) = (p.tick, p.state) else {
            continue;
        };
        tick.seq = seq;
        tick.sim_time_ns = seq * dt_ns;
        record.ticks.push(TickRecord {
            tick,
            state,
            voltage: p.voltage,
            withheld: false,
        });
    }
    // The ticks whose command a fault withheld (the law ran all the same).
    let withheld: BTreeSet<u64> = voltages
        .iter()
        .filter(|v| !v.carries_voltage())
        .map(|v| v.seq)
        .collect();
    for t in record.ticks.iter_mut() {
        t.withheld = t.voltage.is_none() && withheld.contains(&t.tick.seq);
    }
    record
}
