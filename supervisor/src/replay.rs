//! Reproducing a run from its recording alone (`docs/architecture.md`, "Replay and
//! re-simulation").
//!
//! - [`replay`] (open loop): the recorded ticks and plant states, in order, into a fresh
//!   [`ControllerNode`] (the `on_state` the controller process runs), on exactly the states the
//!   recorded controller ran its law on (`/voltage`), and its commands compared with the
//!   recorded ones, bit for bit.
//! - [`resim`] (closed loop): a fresh [`puma_plant::Plant`] and controller, in lock-step in this process
//!   (the code the processes run), with the recorded timing pattern imposed: the plant answers
//!   the ticks the recorded plant answered (skipped and merged ones are integrated over, as it
//!   did), applies a voltage exactly where the recorded plant applied one and holds the last
//!   one where it held, and the law runs on the states the recorded law ran on. The joint states
//!   are compared with the recorded ones, bit for bit. `ignore_timing` drops the pattern: every
//!   tick, every voltage on time (an in-process run over the same ticks).
//!
//! Everything comes from the file: the effective configuration, the `--inject` faults, the
//! controller, the build that recorded it (`run` metadata), per tick the mode, the state and
//! the plant's decision (`/control`: `tick_mode`, `applied_voltage_seq`), and every sample
//! the controller published (`/voltage`). Only the ticks before the first gap of the recording
//! (records lost on the way) can be reproduced; a truncated file up to its last complete tick.

use puma_controller::{ControllerNode, Decision};
use puma_messages::{TickMode, Voltage, NO_SEQ};
use puma_model::{Puma560, N_JOINTS};
use puma_record::record::{RunMeta, RunRecord, TickRecord};
use puma_record::schedule::Schedule;
use puma_recording::mcap_read::{LoadedRun, ReadError};
use puma_scenario::{ControllerChoice, Scenario, ScenarioError};
use puma_stack::inprocess::{self, InprocessError};
use puma_stack::tick::make_tick;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file could not be read as a run's recording.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// A recording without what a re-run needs.
    #[error("{}: {detail}", path.display())]
    NotReplayable {
        /// The file.
        path: PathBuf,
        /// What is missing, and what to do.
        detail: String,
    },
    /// The recorded configuration, or an override of it, is not a valid scenario.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The re-run could not be set up or stopped (a fault command, the reference, the plant).
    #[error("re-running {}: {source}", path.display())]
    Run {
        /// The file.
        path: PathBuf,
        /// Why.
        source: InprocessError,
    },
}

/// A recording ready to be re-run: the run as recorded, and what re-creates its processes.
pub struct Source {
    /// The file.
    pub path: PathBuf,
    /// The run as recorded.
    pub run: LoadedRun,
    /// The recorded effective configuration, with the overrides.
    pub scenario: Scenario,
    /// Its faults (the configuration's and the recorded `--inject` ones).
    pub schedule: Schedule,
    /// The `--inject` texts of the recorded run.
    pub inject: Vec<String>,
    /// The control law to re-run.
    pub controller: ControllerChoice,
    /// The control law that ran.
    pub recorded_controller: ControllerChoice,
    /// The build that recorded it (GNU build id, `unknown` if it had none).
    pub recorded_build: String,
    /// This build.
    pub this_build: String,
    /// The last tick that can be reproduced (inclusive).
    pub last_tick: u64,
    /// What the user should know about the file (gaps, truncation, another build).
    pub notes: Vec<String>,
}

impl Source {
    /// Whether the recording was made by this very build (the same machine code).
    pub fn same_build(&self) -> bool {
        self.recorded_build == self.this_build && self.this_build != "unknown"
    }

    /// The recorded ticks that can be reproduced.
    pub fn ticks(&self) -> impl Iterator<Item = &TickRecord> {
        let last = self.last_tick;
        self.run
            .record
            .ticks
            .iter()
            .take_while(move |t| t.tick.seq <= last)
    }

    /// The states the recorded law ran on, with what it published for each (the first sample
    /// per tick: a repeated start-up answer is the same command), in tick order.
    pub fn law_runs(&self) -> BTreeMap<u64, Voltage> {
        let mut m = BTreeMap::new();
        for v in &self.run.voltages {
            if v.seq <= self.last_tick {
                m.entry(v.seq).or_insert(*v);
            }
        }
        m
    }
}

/// Read a recording for a re-run: the configuration it ran with (plus `overrides`, the
/// `--set` of the user) and the span of ticks that can be reproduced.
pub fn load(
    path: &Path,
    controller: Option<ControllerChoice>,
    overrides: &[(String, toml::Value)],
) -> Result<Source, ReplayError> {
    let run = puma_recording::mcap_read::load_run(path)?;
    let refuse = |detail: String| ReplayError::NotReplayable {
        path: path.to_path_buf(),
        detail,
    };
    let meta = &run.metadata;
    if !meta.contains_key("replay_format") {
        return Err(refuse(
            "recorded by a build that did not record what a re-run needs (no `replay_format` in its `run` metadata: no /voltage topic, no plant decisions); record the run again with this build".into(),
        ));
    }
    let get = |k: &str| {
        meta.get(k)
            .ok_or_else(|| refuse(format!("the `run` metadata has no `{k}`")))
    };
    let file = PathBuf::from(get("scenario_file")?);
    let recorded = Scenario::from_toml(get("effective_config")?, &file).map_err(|e| {
        refuse(format!(
            "its recorded configuration does not load with this build ({e}); replay it with the build that recorded it (git revision {})",
            meta.get("git_revision").map_or("unknown", |s| s.as_str())
        ))
    })?;
    let scenario = if overrides.is_empty() {
        recorded
    } else {
        recorded.with_overrides(overrides, "--set")?
    };
    let inject: Vec<String> = serde_json::from_str(get("inject")?)
        .map_err(|e| refuse(format!("its `inject` metadata is not a list of texts: {e}")))?;
    let mut injected = Vec::new();
    for text in &inject {
        let f = puma_scenario::faults::parse_inject(text, scenario.seed).map_err(|e| {
            refuse(format!(
                "its recorded --inject {text:?} does not parse with this build: {e}"
            ))
        })?;
        injected.push(f);
    }
    let schedule = Schedule::build(&scenario, &injected);
    let recorded_controller = match get("controller")?.as_str() {
        "external" => {
            return Err(refuse(
                "its controller ran outside puma-rt (--controller-cmd): there is no built-in \
                 law to re-simulate it with"
                    .to_string(),
            ))
        }
        other => ControllerChoice::from_name(other).ok_or_else(|| {
            refuse(format!(
                "its controller {other:?} is none this build knows; accepted: {}",
                ControllerChoice::NAMES
            ))
        })?,
    };
    let recorded_build = meta
        .get("build_id")
        .cloned()
        .unwrap_or_else(|| "unknown".into());
    let this_build = puma_runtime::system::build_id().unwrap_or_else(|| "unknown".into());
    let mut notes = Vec::new();
    if recorded_build != this_build || this_build == "unknown" {
        notes.push(format!(
            "recorded by build {recorded_build} (git {}), this is build {this_build} (git {}): re-run with this build; bit-for-bit identity is expected only from the build that recorded it",
            meta.get("git_revision").map_or("unknown", |s| s.as_str()),
            puma_messages::GIT_REVISION
        ));
    }
    let Some(last_recorded) = run.record.ticks.last().map(|t| t.tick.seq) else {
        return Err(refuse("it holds no complete tick".into()));
    };
    let mut last_tick = last_recorded;
    if let Some(g) = run.coverage.gaps.first() {
        // The plant's decisions and the law's inputs inside a gap are unknown.
        last_tick = last_tick.min(g.first_tick.saturating_sub(1));
        notes.push(format!(
            "the recording lost the records of {} tick(s) from tick {} (t = {:.3} s): ticks 0 to {last_tick} can be reproduced, not what follows",
            g.ticks, g.first_tick, g.t_s
        ));
    }
    if run.truncated {
        notes.push(format!(
            "the file is truncated (a killed run, or the disk filled): ticks 0 to {last_tick} (t = {:.3} s) are complete and reproduced; `puma-supervisor recover` makes it a finished file",
            last_tick as f64 * scenario.dt_s
        ));
    }
    if run.voltages.is_empty() {
        return Err(refuse(
            "it holds no /voltage sample: nothing the controller published".into(),
        ));
    }
    if run.record.ticks[0].tick.seq != 0 {
        return Err(refuse(format!(
            "its first complete tick is {}, not 0: a re-run starts from the initial state",
            run.record.ticks[0].tick.seq
        )));
    }
    Ok(Source {
        path: path.to_path_buf(),
        run,
        scenario,
        schedule,
        inject,
        controller: controller.unwrap_or(recorded_controller),
        recorded_controller,
        recorded_build,
        this_build,
        last_tick,
        notes,
    })
}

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

/// The keys `replay.json` and `resim.json` share: what was re-run, and how.
#[derive(Debug, Clone, Serialize)]
pub struct RerunOf {
    /// The recording.
    pub mcap: String,
    /// The law that ran.
    pub recorded_controller: String,
    /// The law re-run.
    pub controller: String,
    /// The `--set` overrides, as given.
    pub overrides: Vec<String>,
    /// The reproducible span: ticks 0 to this one.
    pub last_tick: u64,
    /// The recording was made by this build.
    pub same_build: bool,
    /// The build that recorded it (GNU build id).
    pub recorded_build: String,
    /// This build.
    pub this_build: String,
    /// What the user should know about the recording and the re-run.
    pub notes: Vec<String>,
}

impl Source {
    /// The [`RerunOf`] keys of a re-run with `overrides` and `notes`.
    fn rerun_of(&self, overrides: &[String], notes: Vec<String>) -> RerunOf {
        RerunOf {
            mcap: self.path.display().to_string(),
            recorded_controller: self.recorded_controller.kind().name().to_string(),
            controller: self.controller.kind().name().to_string(),
            overrides: overrides.to_vec(),
            last_tick: self.last_tick,
            same_build: self.same_build(),
            recorded_build: self.recorded_build.clone(),
            this_build: self.this_build.clone(),
            notes,
        }
    }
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

/// The recorded timing pattern a re-simulation imposes.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Imposed {
    /// States whose step held the last voltage (a deadline miss, a rejected voltage, or none
    /// yet): the recorded plant applied no new one.
    pub held_voltages: u64,
    /// Ticks up to the last one that have no state (skipped by the supervisor, or merged into
    /// the next step by the plant): integrated over.
    pub ticks_not_answered: u64,
    /// Answered states the recorded law never ran on (the controller was busy or stalled).
    pub states_without_law: u64,
    /// Commands a fault withheld.
    pub withheld: u64,
}

/// Tracking of the recorded run and of its re-run, over the same ticks.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TrackingPair {
    /// As recorded.
    pub recorded: puma_analysis::metrics::Tracking,
    /// As re-simulated.
    pub resim: puma_analysis::metrics::Tracking,
}

/// `resim.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ResimFile {
    /// Every re-simulated joint state (q and qd) equals the recorded one, bit for bit.
    pub identical: bool,
    /// Recorded states compared.
    pub ticks: u64,
    /// The first tick whose state differs (null: none).
    pub first_divergent_tick: Option<u64>,
    /// Largest |re-simulated - recorded| position per joint, rad.
    pub max_abs_dq_rad: [f64; N_JOINTS],
    /// Largest |re-simulated - recorded| velocity per joint, rad/s.
    pub max_abs_dqd_rad_s: [f64; N_JOINTS],
    /// The recorded timing pattern was dropped (`--ignore-timing`).
    pub ignore_timing: bool,
    /// The timing pattern imposed (zeros with `--ignore-timing`).
    pub imposed: Imposed,
    /// Tracking error of both, over the compared ticks.
    pub tracking: TrackingPair,
    /// The recording of the re-run (null: not written).
    pub resim_mcap: Option<String>,
    /// What was re-run, from which recording, by which build.
    #[serde(flatten)]
    pub source: RerunOf,
}

/// What [`resim`] found: the comparison and the re-run's record.
pub struct Resimulated {
    /// The comparison (`resim_mcap` still empty).
    pub file: ResimFile,
    /// The re-run, tick by tick (the same ticks as the recording with the pattern imposed,
    /// every tick without).
    pub record: RunRecord,
    /// The ticks the recorded plant never answered, imposed: (first tick, count).
    pub not_answered: Vec<(u64, u64)>,
}

impl Resimulated {
    /// The `/log` lines of the re-run's recording: the fault lines of `schedule`, and one per
    /// run of ticks the recorded plant never answered (so that reading the file back tells
    /// them from a loss).
    pub fn log_lines(&self, schedule: &Schedule) -> Vec<(u64, puma_record::log::LogRecord)> {
        use puma_record::log::{Level, LogRecord};
        let mut lines = schedule.log.clone();
        for &(first, count) in &self.not_answered {
            lines.push((
                first,
                LogRecord::Message {
                    tick: first,
                    level: Level::Info,
                    text: format!(
                        "{}{count} tick(s) from tick {first}",
                        puma_recording::mcap_read::NOT_ANSWERED_LINE
                    ),
                    flush: false,
                },
            ));
        }
        lines.sort_by_key(|(t, _)| *t);
        lines
    }
}

/// Re-simulate plant and controller from the recorded configuration, in lock-step, with the
/// recorded timing pattern imposed (or not), and compare the joint states.
pub fn resim(
    src: &Source,
    ignore_timing: bool,
    overrides: &[String],
) -> Result<Resimulated, ReplayError> {
    let run_err = |source: InprocessError| ReplayError::Run {
        path: src.path.clone(),
        source,
    };
    let sc = &src.scenario;
    let (mut plant, mut node) =
        inprocess::start(sc, src.controller, &src.schedule).map_err(run_err)?;
    let model = sc.nominal_model();
    let reference = sc.reference();
    let law: BTreeSet<u64> = src.law_runs().into_keys().collect();
    let recorded: BTreeMap<u64, &TickRecord> = src.ticks().map(|t| (t.tick.seq, t)).collect();
    let mode = if ignore_timing { "resim-free" } else { "resim" };
    let meta = RunMeta::of(sc, src.controller.kind(), mode);
    let mut out = RunRecord::with_capacity(meta.clone(), recorded.len());
    let mut rec_cmp = RunRecord::with_capacity(src.run.record.meta.clone(), recorded.len());
    let mut notes = src.notes.clone();
    let mut imposed = Imposed::default();
    let mut outputs: BTreeMap<u64, Voltage> = BTreeMap::new();
    let mut not_answered = Vec::new();
    let (mut ticks, mut first) = (0u64, None);
    let (mut dq, mut dqd) = ([0.0f64; N_JOINTS], [0.0f64; N_JOINTS]);
    let seqs: Vec<u64> = if ignore_timing {
        (0..=src.last_tick).collect()
    } else {
        recorded.keys().copied().collect()
    };
    let mut prev: Option<u64> = None;
    for &k in &seqs {
        let mut tick = make_tick(sc, &model, &reference, k).map_err(|e| run_err(e.into()))?;
        let rec = recorded.get(&k).copied();
        if !ignore_timing {
            let rec = rec.expect("a recorded tick");
            // The recorded mode (a safe stop brakes); the reference is the configuration's own.
            tick.mode = rec.tick.mode;
            if let Some(p) = prev {
                if k > p + 1 {
                    imposed.ticks_not_answered += k - p - 1;
                    not_answered.push((p + 1, k - p - 1));
                }
            }
            let applied = rec.state.applied_voltage_seq;
            if applied != NO_SEQ {
                match outputs.remove(&applied) {
                    Some(v) => {
                        plant.receive_voltage(&v, 0);
                    }
                    None => notes.push(format!(
                        "tick {k}: the recorded plant applied voltage {applied}, which the re-run never computed"
                    )),
                }
            } else if prev.is_some() {
                imposed.held_voltages += 1;
            }
            // Older commands can no longer be applied (the plant takes only the previous one).
            outputs.retain(|&s, _| s >= k);
        }
        let state = plant.on_tick(&tick, 0, || 0);
        if let Some(e) = plant.fault() {
            notes.push(format!("the re-run's plant stopped at tick {k}: {e}"));
            break;
        }
        let run_law = ignore_timing || law.contains(&k);
        let decision = if run_law && matches!(tick.mode(), Some(TickMode::Run | TickMode::Hello)) {
            node.on_state(&tick, &state, 0, || 0)
        } else {
            if rec.is_some() && !run_law && prev.is_some() {
                imposed.states_without_law += 1;
            }
            Decision::NoCommand
        };
        let voltage = decision.voltage().copied();
        let withheld = matches!(decision, Decision::Dropped(_));
        imposed.withheld += u64::from(withheld && !ignore_timing);
        if let Some(v) = voltage {
            if ignore_timing {
                // On time, every tick: the next step applies it.
                plant.receive_voltage(&v, 0);
            } else {
                outputs.insert(k, v);
            }
        }
        out.ticks.push(TickRecord {
            tick,
            state,
            voltage,
            withheld,
        });
        if let Some(r) = rec {
            ticks += 1;
            rec_cmp.ticks.push(*r);
            let mut same = true;
            for j in 0..N_JOINTS {
                let (a, b) = (state.q[j], r.state.q[j]);
                let (c, d) = (state.qd[j], r.state.qd[j]);
                same &= a.to_bits() == b.to_bits() && c.to_bits() == d.to_bits();
                dq[j] = dq[j].max((a - b).abs());
                dqd[j] = dqd[j].max((c - d).abs());
            }
            if !same && first.is_none() {
                first = Some(k);
            }
        }
        prev = Some(k);
    }
    let plant_model = sc.plant_dynamics().model;
    let tracking = TrackingPair {
        recorded: puma_analysis::online::tracking(&rec_cmp, &plant_model),
        resim: puma_analysis::online::tracking(&only(&out, &recorded), &plant_model),
    };
    Ok(Resimulated {
        file: ResimFile {
            identical: first.is_none() && ticks > 0,
            ticks,
            first_divergent_tick: first,
            max_abs_dq_rad: dq,
            max_abs_dqd_rad_s: dqd,
            ignore_timing,
            imposed: if ignore_timing {
                Imposed::default()
            } else {
                imposed
            },
            tracking,
            resim_mcap: None,
            source: src.rerun_of(overrides, notes),
        },
        record: out,
        not_answered,
    })
}

/// The ticks of `r` that the recording has (tracking compared over the same ticks).
fn only(r: &RunRecord, keep: &BTreeMap<u64, &TickRecord>) -> RunRecord {
    RunRecord {
        meta: r.meta.clone(),
        ticks: r
            .ticks
            .iter()
            .filter(|t| keep.contains_key(&t.tick.seq))
            .copied()
            .collect(),
    }
}

/// The `run` metadata of a re-run's recording: the recorded run's, with what changed.
pub fn resim_metadata(src: &Source, ignore_timing: bool) -> BTreeMap<String, String> {
    let mut m = src.run.metadata.clone();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_string(), v);
    };
    put(
        "mode",
        if ignore_timing { "resim-free" } else { "resim" }.into(),
    );
    put("resim_of", src.path.display().to_string());
    put("effective_config", src.scenario.effective_toml());
    put("scenario_toml", src.scenario.source.clone());
    put("controller", src.controller.kind().name().to_string());
    put("seed", src.scenario.seed.to_string());
    put(
        "build_id",
        puma_runtime::system::build_id().unwrap_or_else(|| "unknown".into()),
    );
    put("git_revision", puma_messages::GIT_REVISION.to_string());
    put(
        "replay_format",
        puma_recording::mcap_log::REPLAY_FORMAT.to_string(),
    );
    put("started_utc", crate::output::utc_stamp());
    put("ticks_scheduled", (src.last_tick + 1).to_string());
    m.remove("run_id");
    m.remove("rt_requested");
    m
}

/// The plant model of the recorded run's scenario (for the figures).
pub fn plant_model(src: &Source) -> Puma560 {
    src.scenario.plant_dynamics().model
}
