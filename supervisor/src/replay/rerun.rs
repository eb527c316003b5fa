//! The re-simulation streamed ([`stream_resim`]): one pass over the recording, the re-run's
//! plant and controller stepped as its ticks come, the re-run's recording written as it goes
//! (`puma-supervisor run`'s sink, [`RecordWriter`]) and the series of its figure spilled to
//! disk: memory is that of the physics and the reader's window, whatever the length.
//!
//! The re-run's recording states in its `run` metadata, written first, the ticks it will have
//! (`ticks_scheduled`, the last tick that can be reproduced plus one): known only once the
//! whole recording is read (its gaps, its last complete tick). A finished recording says how
//! many ticks it scheduled: the pass runs on that, and checks it at the end. When the
//! recording holds fewer (a gap, ticks never answered at its end) or says nothing of it (a
//! truncated file), a second pass re-runs it on the count the first one found.

use super::lockstep::Lockstep;
use super::open_loop::without_ticks;
use super::source::{setup, Extent, Setup};
use super::spill::{Sample, Series};
use super::{rerun_metadata, ReplayError, ResimFile, Source};
use puma_messages::Voltage;
use puma_model::N_JOINTS;
use puma_record::log::{Level, LogRecord};
use puma_record::record::TickRecord;
use puma_recording::mcap_log::{self, LogError, LogInfo, RecordWriter};
use puma_recording::mcap_read::{RunStart, RunVisitor, NOT_ANSWERED_LINE};
use puma_scenario::{ControllerChoice, Scenario};
use puma_stack::inprocess::InprocessError;
use std::collections::BTreeSet;
use std::path::Path;

/// What a re-simulation is asked for, besides the recording.
pub struct ResimOptions<'a> {
    /// The law to re-run (default: the one that ran).
    pub controller: Option<ControllerChoice>,
    /// The `--set` overrides, parsed.
    pub overrides: &'a [(String, toml::Value)],
    /// The `--set` texts (for `resim.json`).
    pub sets: &'a [String],
    /// Drop the recorded timing pattern.
    pub ignore_timing: bool,
    /// Keep the series of the figure.
    pub plots: bool,
    /// The re-run's recording, written as it goes (removed if the re-simulation fails).
    pub mcap: &'a Path,
    /// What must hold before the re-run starts, once its configuration is known (e.g. the
    /// output folder made): its error is the re-simulation's, after those of the recording.
    pub prepare: &'a dyn Fn(&Setup) -> anyhow::Result<()>,
}

/// The series of the figure: the tracking error of the recorded ticks, and of the re-run over
/// them.
pub struct Figure {
    /// As recorded.
    pub recorded: Series,
    /// As re-run.
    pub resim: Series,
}

/// What [`stream_resim`] found: the comparison, the re-run's recording (to be finished) and
/// the series of its figure.
pub struct Resimulated {
    /// The comparison (`resim_mcap` still empty).
    pub file: ResimFile,
    /// The re-run's recording, every tick written, not yet finished (or why it could not be
    /// created).
    pub writer: Result<RecordWriter<'static>, LogError>,
    /// Ticks re-run (the recorded ones with the pattern imposed, every tick without).
    pub ticks_run: u64,
    /// The series of the figure (`None`: no plots; an error: they could not be kept).
    pub figure: Option<Result<Figure, std::io::Error>>,
}

impl Figure {
    /// No sample yet, in two temporary files.
    fn new() -> std::io::Result<Self> {
        Ok(Figure {
            recorded: Series::new()?,
            resim: Series::new()?,
        })
    }
}

/// The tracking error e = q_d - q of a tick, mrad.
fn error_mrad(t: &TickRecord) -> [f64; N_JOINTS] {
    core::array::from_fn(|j| (t.tick.q_d[j] - t.state.q[j]) * 1e3)
}

/// The `/log` line of a run of `count` ticks from `first` the recorded plant never answered
/// (so that reading the re-run's file back tells them from a loss).
fn not_answered_line(first: u64, count: u64) -> LogRecord {
    LogRecord::Message {
        tick: first,
        level: Level::Info,
        text: format!("{NOT_ANSWERED_LINE}{count} tick(s) from tick {first}"),
        flush: false,
    }
}

/// A re-run under way in a pass, up to tick `limit`.
struct Running {
    limit: u64,
    ignore_timing: bool,
    lockstep: Lockstep,
    writer: Result<RecordWriter<'static>, LogError>,
    figure: Option<Result<Figure, std::io::Error>>,
    /// The ticks ahead whose state the recorded law ran on.
    law: BTreeSet<u64>,
    /// The recorded ticks run without a law run (a `/voltage` sample of one coming later: the
    /// file is out of order).
    no_law: BTreeSet<u64>,
    late: Option<u64>,
    /// The next tick to run.
    next: u64,
    /// The re-run's plant stopped.
    stopped: bool,
    ticks_run: u64,
    /// The steps of the recorded and of the re-run's ticks, s.
    dt: (f64, f64),
}

/// The re-run of a pass: under way, or failed (then its recording was removed).
enum Rerun {
    Running(Box<Running>),
    Failed { limit: u64, error: InprocessError },
}

impl Running {
    /// The re-run of `setup` (recorded as `run`) up to tick `limit`, its recording created.
    fn start(
        path: &Path,
        o: &ResimOptions<'_>,
        setup: &Setup,
        run: &RunStart,
        limit: u64,
    ) -> Result<Self, InprocessError> {
        let lockstep = Lockstep::start(setup, &run.meta, o.ignore_timing)?;
        let sc = &setup.scenario;
        let info = LogInfo {
            metadata: rerun_metadata(
                &run.metadata,
                path,
                sc,
                setup.controller,
                limit,
                o.ignore_timing,
            ),
            dt_s: sc.dt_s,
            controller: setup.controller.kind(),
            wall_offset_ns: mcap_log::wall_offset_ns(),
        };
        let writer = RecordWriter::create(o.mcap, &info, &lockstep.meta, &[]).map(|mut w| {
            // Said where the recording is finished, after what the re-run prints.
            w.announce_failures(false);
            let mut lines = setup.schedule.log.clone();
            lines.sort_by_key(|(t, _)| *t);
            for (t, line) in lines {
                w.add_line(t, line);
            }
            w
        });
        let figure = o.plots.then(Figure::new);
        Ok(Running {
            limit,
            ignore_timing: o.ignore_timing,
            lockstep,
            writer,
            figure,
            law: BTreeSet::new(),
            no_law: BTreeSet::new(),
            late: None,
            next: 0,
            stopped: false,
            ticks_run: 0,
            dt: (run.meta.dt_s, sc.dt_s),
        })
    }

    /// A sample of the figure: the recorded (`recorded`) or the re-run's tick `t`.
    fn sample(&mut self, recorded: bool, t: &TickRecord) {
        let Some(Ok(f)) = self.figure.as_mut() else {
            return;
        };
        let (dt, series) = if recorded {
            (self.dt.0, &mut f.recorded)
        } else {
            (self.dt.1, &mut f.resim)
        };
        let s: Sample = (t.tick.seq as f64 * dt, error_mrad(t));
        if let Err(e) = series.push(s) {
            self.figure = Some(Err(e));
        }
    }

    /// The recorded tick `t` of configuration `sc`: run (with the ticks before it, without the
    /// pattern).
    fn tick(&mut self, sc: &Scenario, t: &TickRecord) -> Result<(), InprocessError> {
        let k = t.tick.seq;
        if k > self.limit {
            return Ok(());
        }
        self.sample(true, t);
        if self.ignore_timing {
            while self.next < k && !self.stopped {
                self.step(sc, self.next, None)?;
            }
        }
        if !self.stopped {
            self.step(sc, k, Some(t))?;
        }
        Ok(())
    }

    /// Run tick `k` (recorded as `rec`): the re-run's tick into its recording and the figure.
    fn step(
        &mut self,
        sc: &Scenario,
        k: u64,
        rec: Option<&TickRecord>,
    ) -> Result<(), InprocessError> {
        let law = self.law.contains(&k);
        if rec.is_some() && !law && !self.ignore_timing {
            self.no_law.insert(k);
        }
        self.next = k + 1;
        while self.law.first().is_some_and(|&s| s <= k) {
            self.law.pop_first();
        }
        let Some(out) = self.lockstep.step(sc, k, rec, law)? else {
            self.stopped = true;
            return Ok(());
        };
        let lines = self.lockstep.take_not_answered();
        if let Ok(w) = self.writer.as_mut() {
            for (first, count) in lines {
                w.add_line(first, not_answered_line(first, count));
            }
            w.push(&out);
        }
        self.ticks_run += 1;
        if rec.is_some() {
            self.sample(false, &out);
        }
        Ok(())
    }

    /// A `/voltage` sample: the recorded law ran on the state of its tick.
    fn voltage(&mut self, v: &Voltage) {
        if self.ignore_timing || v.seq > self.limit {
            return;
        }
        if v.seq < self.next {
            if self.no_law.contains(&v.seq) && self.late.is_none() {
                self.late = Some(v.seq);
            }
            return;
        }
        self.law.insert(v.seq);
    }

    /// The end of the recording (`src`): the ticks after the last recorded one run (without
    /// the pattern), what the re-run found.
    fn finish(mut self, src: &Source, sets: &[String]) -> Result<Resimulated, InprocessError> {
        if self.ignore_timing {
            while self.next <= self.limit && !self.stopped {
                self.step(&src.scenario, self.next, None)?;
            }
        }
        if let Some(Ok(f)) = self.figure.as_mut() {
            if let Err(e) = f.recorded.finish().and_then(|()| f.resim.finish()) {
                self.figure = Some(Err(e));
            }
        }
        Ok(Resimulated {
            file: self.lockstep.finish(src, sets),
            writer: self.writer,
            ticks_run: self.ticks_run,
            figure: self.figure,
        })
    }
}

/// The visitor of a pass over the recording: the re-run, once its setup is read, if the
/// number of ticks it will have is known.
struct ResimPass<'a> {
    path: &'a Path,
    o: &'a ResimOptions<'a>,
    /// The last tick that can be reproduced, found by an earlier pass.
    known: Option<u64>,
    setup: Option<Result<Setup, ReplayError>>,
    /// Why the re-run could not start (`ResimOptions::prepare`).
    prepared: Option<anyhow::Error>,
    rerun: Option<Rerun>,
    /// The re-run's recording was created by this pass.
    created: bool,
    first_tick: Option<u64>,
}

/// The last tick a finished recording scheduled (its `ticks_scheduled`).
fn scheduled_last_tick(run: &RunStart) -> Option<u64> {
    if !run.complete {
        return None;
    }
    let n: u64 = run.metadata.get("ticks_scheduled")?.parse().ok()?;
    n.checked_sub(1)
}

impl ResimPass<'_> {
    /// The re-run failed with `error`: its recording dropped and removed.
    fn fail(&mut self, limit: u64, error: InprocessError) {
        self.rerun = Some(Rerun::Failed { limit, error });
        self.remove_file();
    }

    /// The re-run under way, if any, and its recording dropped and removed.
    fn remove_recording(&mut self) {
        if matches!(self.rerun, Some(Rerun::Running(_))) {
            self.rerun = None;
        }
        self.remove_file();
    }

    /// The re-run's recording removed, if this pass created it.
    fn remove_file(&mut self) {
        if std::mem::take(&mut self.created) {
            let _ = std::fs::remove_file(self.o.mcap);
        }
    }
}

impl RunVisitor for ResimPass<'_> {
    fn start(&mut self, run: &RunStart) {
        let setup = setup(
            self.path,
            &run.metadata,
            self.o.controller,
            self.o.overrides,
        );
        if let Ok(s) = &setup {
            if let Err(e) = (self.o.prepare)(s) {
                self.prepared = Some(e);
            } else if let Some(limit) = self.known.or_else(|| scheduled_last_tick(run)) {
                match Running::start(self.path, self.o, s, run, limit) {
                    Ok(r) => {
                        self.created = r.writer.is_ok();
                        self.rerun = Some(Rerun::Running(Box::new(r)));
                    }
                    Err(error) => self.rerun = Some(Rerun::Failed { limit, error }),
                }
            }
        }
        self.setup = Some(setup);
    }
    fn tick(&mut self, t: &TickRecord) {
        self.first_tick.get_or_insert(t.tick.seq);
        if self.first_tick != Some(0) {
            // A re-run starts from the initial state: the file is refused at the end.
            return;
        }
        let (Some(Rerun::Running(r)), Some(Ok(s))) = (self.rerun.as_mut(), self.setup.as_ref())
        else {
            return;
        };
        if let Err(e) = r.tick(&s.scenario, t) {
            let limit = r.limit;
            self.fail(limit, e);
        }
    }
    fn voltage(&mut self, v: &Voltage) {
        if let Some(Rerun::Running(r)) = self.rerun.as_mut() {
            r.voltage(v);
        }
    }
}

/// What a pass found of the recording: the [`Source`] of the re-run, every check of it done.
fn checked_source(pass: &mut ResimPass<'_>) -> Result<Source, ReplayError> {
    let path = pass.path;
    let streamed = puma_recording::mcap_read::stream_run(path, pass)?;
    let Some(setup) = pass.setup.take() else {
        return Err(ReplayError::NotReplayable {
            path: path.to_path_buf(),
            detail: "no `run` metadata record: not a puma-rt recording".into(),
        });
    };
    let extent = Extent {
        first_tick: pass.first_tick,
        last_recorded: streamed.last_tick,
        voltages: streamed.voltages,
        coverage: &streamed.coverage,
        truncated: streamed.truncated,
    };
    let src = setup?.source(path, without_ticks(&streamed), &extent, streamed.ticks)?;
    if let Some(Rerun::Running(r)) = &pass.rerun {
        if let Some(seq) = r.late.filter(|_| r.limit == src.last_tick) {
            return Err(ReplayError::NotReplayable {
                path: path.to_path_buf(),
                detail: format!("its /voltage sample of tick {seq} comes after the records of later ticks, beyond the reader's window: the file is out of order"),
            });
        }
    }
    Ok(src)
}

/// Re-simulate the recording `path` as it is read, with `o`: a fresh plant and controller
/// from the recorded configuration, in lock-step, with the recorded timing pattern imposed (or
/// not), the joint states compared, the re-run's recording written to `o.mcap` as it goes.
/// The recording's own errors come first; then `o.prepare`'s or the re-run's own failure (its
/// recording removed), or what it found.
pub fn stream_resim(
    path: &Path,
    o: &ResimOptions<'_>,
) -> Result<(Source, Result<Resimulated, ReplayError>), ReplayError> {
    let mut known = None;
    loop {
        let mut pass = ResimPass {
            path,
            o,
            known,
            setup: None,
            prepared: None,
            rerun: None,
            created: false,
            first_tick: None,
        };
        let src = match checked_source(&mut pass) {
            Ok(src) => src,
            Err(e) => {
                pass.remove_recording();
                return Err(e);
            }
        };
        if let Some(e) = pass.prepared.take() {
            // Said after the recording's notes, as the re-run's own failure.
            return Ok((src, Err(ReplayError::Prepare(e))));
        }
        let run_error = |source| ReplayError::Run {
            path: path.to_path_buf(),
            source,
        };
        match pass.rerun.take() {
            Some(Rerun::Running(r)) if r.limit == src.last_tick => {
                return match r.finish(&src, o.sets) {
                    Ok(done) => Ok((src, Ok(done))),
                    Err(e) => {
                        pass.remove_recording();
                        Ok((src, Err(run_error(e))))
                    }
                };
            }
            Some(Rerun::Failed { limit, error }) if limit == src.last_tick => {
                return Ok((src, Err(run_error(error))));
            }
            other => {
                // Run on another number of ticks than the recording has (or none): again, on
                // the number found.
                drop(other);
                pass.remove_recording();
                if let Some(was) = known {
                    return Err(ReplayError::NotReplayable {
                        path: path.to_path_buf(),
                        detail: format!("it changed while it was read (ticks 0 to {was} could be reproduced, then 0 to {}): re-simulate a finished recording", src.last_tick),
                    });
                }
                known = Some(src.last_tick);
            }
        }
    }
}
