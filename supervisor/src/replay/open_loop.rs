//! The open-loop replay ([`replay`]): the recorded states into a fresh controller, its
//! commands compared with the recorded ones, bit for bit (`replay.json`).

use super::source::{setup, Extent, Setup};
use super::spill::Spill;
use super::{ReplayError, RerunOf, Source};
use puma_controller::{ControllerNode, Decision};
use puma_messages::Voltage;
use puma_model::N_JOINTS;
use puma_record::record::{RunRecord, TickRecord};
use puma_recording::mcap_read::{LoadedRun, RunStart, RunVisitor, StreamedRun};
use puma_scenario::ControllerChoice;
use puma_stack::inprocess::InprocessError;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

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
    /// not finite); `None` without plots.
    pub series: Option<Spill>,
}

/// The comparison so far.
struct Compared {
    ticks: u64,
    same: u64,
    first: Option<u64>,
    max: [f64; N_JOINTS],
    notes: Vec<String>,
    series: Option<Spill>,
    /// The replay ended (a state it needs is missing).
    ended: bool,
    /// The highest tick the replay considered (a law run run, or missed).
    reached: Option<u64>,
}

/// A replay under way, tick by tick as the recording is read.
struct Running {
    setup: Setup,
    node: ControllerNode,
    /// The law runs not yet replayed (the first sample of each tick).
    pending: BTreeMap<u64, Voltage>,
    /// The law runs replayed.
    replayed: Runs,
    /// The last tick passed.
    passed: Option<u64>,
    /// A law run that came after its tick had passed (the file is out of order).
    late: Option<u64>,
    c: Compared,
}

/// The visitor of the pass over the recording: the replay, once its setup is read.
struct ReplayPass<'a> {
    path: &'a Path,
    controller: Option<ControllerChoice>,
    overrides: &'a [(String, toml::Value)],
    /// Replay no tick after this one (the second pass over a file with a gap).
    limit: u64,
    plots: bool,
    run: Option<Result<Running, ReplayError>>,
    first_tick: Option<u64>,
}

/// The replayed commands for `recorded` and its state `rec` compared with it.
fn compare(
    node: &mut ControllerNode,
    c: &mut Compared,
    recorded: &Voltage,
    rec: &TickRecord,
    dt: f64,
) -> std::io::Result<()> {
    let seq = rec.tick.seq;
    let replayed = match node.on_state(&rec.tick, &rec.state, 0, || 0) {
        Decision::Command(v) | Decision::Repeat(v) | Decision::Dropped(v) => v,
        other => {
            // The recorded law answered this state: a fresh one that does not is a divergence.
            let mut v = Voltage::zeroed(seq, node.kind());
            v.v = [f64::NAN; N_JOINTS];
            if c.first.is_none() {
                c.notes.push(format!(
                    "at tick {seq} the replayed controller sent nothing ({other:?})"
                ));
            }
            v
        }
    };
    c.ticks += 1;
    if same_command(recorded, &replayed) {
        c.same += 1;
    } else if c.first.is_none() {
        c.first = Some(seq);
    }
    for j in 0..N_JOINTS {
        let d = (replayed.v[j] - recorded.v[j]).abs();
        if d.is_finite() {
            c.max[j] = c.max[j].max(d);
        }
    }
    if let Some(s) = c.series.as_mut() {
        s.push((
            seq as f64 * dt,
            nan_if_withheld(recorded),
            nan_if_withheld(&replayed),
        ))?;
    }
    Ok(())
}

/// A command's voltages, NaN where it carries none (withheld).
fn nan_if_withheld(v: &Voltage) -> [f64; N_JOINTS] {
    if v.carries_voltage() {
        v.v
    } else {
        [f64::NAN; N_JOINTS]
    }
}

impl Running {
    /// The law runs before tick `upto` (exclusive) whose state is not in the recording: the
    /// replay ends at the first.
    fn missing_before(&mut self, upto: u64, limit: u64) {
        if let Some((&seq, _)) = self.pending.first_key_value() {
            if seq < upto && seq <= limit && !self.c.ended {
                self.c.notes.push(format!(
                    "the state of tick {seq}, which the recorded law ran on, is not in the recording: the replay ends before it"
                ));
                self.c.ended = true;
                self.c.reached = Some(seq);
            }
        }
        while self
            .pending
            .first_key_value()
            .is_some_and(|(&k, _)| k < upto)
        {
            self.pending.pop_first();
        }
    }

    /// Tick `t` passes: the law runs before it that have no state end the replay, its own is
    /// replayed.
    fn tick(&mut self, t: &TickRecord, limit: u64) -> std::io::Result<()> {
        let seq = t.tick.seq;
        self.passed = Some(seq);
        self.missing_before(seq, limit);
        let Some(recorded) = self.pending.remove(&seq) else {
            return Ok(());
        };
        if self.c.ended || seq > limit {
            return Ok(());
        }
        self.replayed.add(seq);
        self.c.reached = Some(seq);
        compare(
            &mut self.node,
            &mut self.c,
            &recorded,
            t,
            self.setup.scenario.dt_s,
        )
    }

    /// A `/voltage` sample: the first of its tick is a law run to replay.
    fn voltage(&mut self, v: &Voltage) {
        if self.passed.is_some_and(|p| v.seq <= p) {
            if !self.replayed.contains(v.seq) && self.late.is_none() {
                self.late = Some(v.seq);
            }
            return;
        }
        self.pending.entry(v.seq).or_insert(*v);
    }
}

impl RunVisitor for ReplayPass<'_> {
    fn start(&mut self, run: &RunStart) {
        let started =
            setup(self.path, &run.metadata, self.controller, self.overrides).and_then(|setup| {
                let mut node =
                    ControllerNode::from_scenario(&setup.scenario, Some(setup.controller));
                for f in &setup.schedule.controller_faults {
                    if !node.add_fault(f) {
                        return Err(ReplayError::Run {
                            path: self.path.to_path_buf(),
                            source: InprocessError::Fault(format!(
                                "controller fault {} rejected",
                                f.seq
                            )),
                        });
                    }
                }
                let series = if self.plots {
                    Some(Spill::new().map_err(|e| spill_error(self.path, e))?)
                } else {
                    None
                };
                Ok(Running {
                    setup,
                    node,
                    pending: BTreeMap::new(),
                    replayed: Runs::default(),
                    passed: None,
                    late: None,
                    c: Compared {
                        ticks: 0,
                        same: 0,
                        first: None,
                        max: [0.0; N_JOINTS],
                        notes: Vec::new(),
                        series,
                        ended: false,
                        reached: None,
                    },
                })
            });
        self.run = Some(started);
    }
    fn tick(&mut self, t: &TickRecord) {
        self.first_tick.get_or_insert(t.tick.seq);
        if self.first_tick != Some(0) {
            return;
        }
        if let Some(Ok(r)) = self.run.as_mut() {
            if let Err(e) = r.tick(t, self.limit) {
                self.run = Some(Err(spill_error(self.path, e)));
            }
        }
    }
    fn voltage(&mut self, v: &Voltage) {
        if let Some(Ok(r)) = self.run.as_mut() {
            r.voltage(v);
        }
    }
    fn wants_more(&self) -> bool {
        matches!(self.run, Some(Ok(_))) && self.first_tick.is_none_or(|f| f == 0)
    }
}

/// The figure's series could not be written or read.
fn spill_error(path: &Path, e: std::io::Error) -> ReplayError {
    ReplayError::Run {
        path: path.to_path_buf(),
        source: InprocessError::Fault(format!("the series of the figure: {e}")),
    }
}

/// Read `path` once for a replay (open loop): its setup from the `run` metadata (the law
/// `controller`, the `--set` `overrides`), every recorded state the law ran on into a fresh
/// controller as the file is read, the commands compared. A file with a gap is read a second
/// time, up to the tick before it, once the gap is known. `sets`: the `--set` texts (for
/// `replay.json`); `plots`: keep the series for the figure.
pub fn stream_replay(
    path: &Path,
    controller: Option<ControllerChoice>,
    overrides: &[(String, toml::Value)],
    sets: &[String],
    plots: bool,
) -> Result<(Source, Replayed), ReplayError> {
    let mut limit = u64::MAX;
    loop {
        let mut pass = ReplayPass {
            path,
            controller,
            overrides,
            limit,
            plots,
            run: None,
            first_tick: None,
        };
        let streamed = puma_recording::mcap_read::stream_run(path, &mut pass)?;
        // A pass that returned has read the `run` metadata, which starts the replay.
        let Some(run) = pass.run else {
            return Err(ReplayError::NotReplayable {
                path: path.to_path_buf(),
                detail: "no `run` metadata record: not a puma-rt recording".into(),
            });
        };
        let Running {
            setup,
            pending,
            late,
            mut c,
            ..
        } = run?;
        let extent = Extent {
            first_tick: pass.first_tick,
            last_recorded: streamed.last_tick,
            voltages: streamed.voltages,
            coverage: &streamed.coverage,
            truncated: streamed.truncated,
        };
        let loaded = without_ticks(&streamed);
        let src = setup.source(path, loaded, &extent, streamed.ticks)?;
        if c.reached.is_some_and(|r| r > src.last_tick) && limit == u64::MAX {
            // A gap: what follows it cannot be replayed; read again up to the tick before it.
            limit = src.last_tick;
            continue;
        }
        if let Some(seq) = late {
            return Err(ReplayError::NotReplayable {
                path: path.to_path_buf(),
                detail: format!("its /voltage sample of tick {seq} comes after the records of later ticks, beyond the reader's window: the file is out of order"),
            });
        }
        // The law runs after the last recorded state have none.
        if let Some(&seq) = pending.keys().next().filter(|&&k| k <= src.last_tick) {
            if !c.ended {
                c.notes.push(format!(
                    "the state of tick {seq}, which the recorded law ran on, is not in the recording: the replay ends before it"
                ));
            }
        }
        if let Some(s) = c.series.as_mut() {
            s.finish().map_err(|e| spill_error(path, e))?;
        }
        let mut notes = src.notes.clone();
        notes.append(&mut c.notes);
        let file = ReplayFile {
            identical: c.first.is_none() && c.ticks > 0,
            ticks: c.ticks,
            ticks_identical: c.same,
            first_divergent_tick: c.first,
            max_abs_dv_v: c.max,
            source: src.rerun_of(sets, notes),
        };
        return Ok((
            src,
            Replayed {
                file,
                series: c.series,
            },
        ));
    }
}

/// A set of ticks added in increasing order, as runs of consecutive ticks.
#[derive(Default)]
struct Runs(Vec<(u64, u64)>);

impl Runs {
    /// Add `k` (above every tick added so far).
    fn add(&mut self, k: u64) {
        match self.0.last_mut() {
            Some((_, end)) if *end == k => *end = k + 1,
            _ => self.0.push((k, k + 1)),
        }
    }

    /// Whether `k` was added.
    fn contains(&self, k: u64) -> bool {
        let i = self.0.partition_point(|&(first, _)| first <= k);
        i > 0 && k < self.0[i - 1].1
    }
}

/// What a pass found of a run, without its ticks (the replay used them as they came).
pub(super) fn without_ticks(run: &StreamedRun) -> LoadedRun {
    LoadedRun {
        record: RunRecord::with_capacity(run.start.meta.clone(), 0),
        metadata: run.start.metadata.clone(),
        timing: Vec::new(),
        log: run.log.clone(),
        truncated: run.truncated,
        coverage: run.coverage.clone(),
        run_counts: run.run_counts,
        voltages: Vec::new(),
    }
}
