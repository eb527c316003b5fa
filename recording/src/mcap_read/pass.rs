//! One forward pass over a recording ([`stream_run`]): its `run` metadata first
//! ([`RunStart`]), then every complete tick in tick order, every `/voltage` sample and every
//! `/timing` row handed to a [`RunVisitor`] as the file is read, holding a bounded window of
//! ticks ([`super::window`]); at the end what the recording covers ([`StreamedRun`]). `review`,
//! `replay` and `resim` build their figures on it as the run built its own, in flat memory.

use super::coverage::{coverage, CoverageInput};
use super::load::RunMetadata;
use super::messages::{parse, LogIn, Message};
use super::stream::{open, read_summary, summary_metadata, Item, Records};
use super::window::{Out, Window};
use super::ReadError;
use mcap::records::Metadata;
use puma_messages::Voltage;
use puma_record::coverage::Coverage;
use puma_record::record::{RunMeta, TickRecord};
use puma_record::timing::TimingRow;
use std::collections::BTreeMap;
use std::path::Path;

/// What a pass knows of the run before its first tick: its `run` metadata.
#[derive(Debug, Clone)]
pub struct RunStart {
    /// The `run` metadata.
    pub metadata: BTreeMap<String, String>,
    /// The record's identification, from it.
    pub meta: RunMeta,
    /// The file has a summary section (its writer finished it).
    pub complete: bool,
}

/// What a pass hands on, as the file is read. Every method has a default that ignores it.
pub trait RunVisitor {
    /// The run's metadata, before anything else.
    fn start(&mut self, _run: &RunStart) {}
    /// The next complete tick, in tick order.
    fn tick(&mut self, _t: &TickRecord) {}
    /// A `/voltage` sample, in file order (the supervisor's order of receipt).
    fn voltage(&mut self, _v: &Voltage) {}
    /// The `/timing` row of tick `k`, in tick order (the last one of a tick).
    fn timing(&mut self, _k: u64, _r: &TimingRow) {}
    /// Whether the pass should go on (`false`: the visitor needs nothing more, e.g. it found
    /// the file cannot serve it; the pass ends there, its coverage of what was read).
    fn wants_more(&self) -> bool {
        true
    }
}

/// Why the records of a pass stopped being read before the end of the file.
enum Stop {
    /// The file is not a readable run's.
    Read(ReadError),
    /// The visitor wants no more.
    Visitor,
}

impl From<ReadError> for Stop {
    fn from(e: ReadError) -> Self {
        Stop::Read(e)
    }
}

/// What a pass found, besides what it handed on.
#[derive(Debug, Clone)]
pub struct StreamedRun {
    /// The `run` metadata and the identification.
    pub start: RunStart,
    /// `/log` lines (tick, level, text).
    pub log: Vec<(u64, u8, String)>,
    /// The file had no summary (a killed writer); the ticks stop at the last closed chunk.
    pub truncated: bool,
    /// What the recording covers of the run's ticks.
    pub coverage: Coverage,
    /// The run's own (deadline misses, skipped ticks), from its `run_result` metadata.
    pub run_counts: Option<(u64, u64)>,
    /// Complete ticks handed on.
    pub ticks: u64,
    /// The last complete tick.
    pub last_tick: Option<u64>,
    /// `/voltage` samples handed on.
    pub voltages: u64,
    /// Why the file's stream ended before its data end, if it did (a truncated file).
    pub stream_error: Option<String>,
}

/// The state of a pass.
struct Pass<'a, V> {
    path: &'a Path,
    visitor: &'a mut V,
    /// Every metadata record (from the summary, or as the stream meets them).
    metadata: Vec<Metadata>,
    metadata_from_summary: bool,
    complete: bool,
    /// Once the `run` metadata is known: it, and the window.
    started: Option<(RunStart, Window<'a>)>,
    /// Messages met before the `run` metadata (topic, log time, payload).
    early: Vec<(String, u64, Vec<u8>)>,
    log: Vec<(u64, u8, String)>,
    input: CoverageInput,
    ticks: u64,
    voltages: u64,
}

/// Read `path` in one forward pass, handing its ticks, voltages and timing rows to `visitor`.
pub fn stream_run<V: RunVisitor>(path: &Path, visitor: &mut V) -> Result<StreamedRun, ReadError> {
    let mut file = open(path)?;
    let summary = read_summary(&mut file);
    let indexed = summary
        .as_ref()
        .and_then(|s| summary_metadata(&mut file, s));
    let mut pass = Pass {
        path,
        visitor,
        metadata_from_summary: indexed.is_some(),
        metadata: indexed.unwrap_or_default(),
        complete: summary.is_some(),
        started: None,
        early: Vec::new(),
        log: Vec::new(),
        input: CoverageInput::default(),
        ticks: 0,
        voltages: 0,
    };
    if pass.metadata_from_summary {
        pass.try_start()?;
        if pass.started.is_none() {
            // The error of a file without a `run` record.
            RunMetadata::read(path, &pass.metadata)?;
        }
    }
    let mut records = Records::of_file(path, file)?;
    match records.for_each_piped(|item| pass.item(item)) {
        Ok(()) | Err(Stop::Visitor) => {}
        Err(Stop::Read(e)) => return Err(e),
    }
    let stream_error = records.end_error().map(str::to_string);
    pass.finish(stream_error)
}

impl<'a, V: RunVisitor> Pass<'a, V> {
    /// Start once the `run` metadata is known: the window opens, the messages met before it go
    /// in.
    fn try_start(&mut self) -> Result<(), ReadError> {
        if self.started.is_some() || !self.metadata.iter().any(|m| m.name == "run") {
            return Ok(());
        }
        let run = RunMetadata::read(self.path, &self.metadata)?;
        let start = RunStart {
            metadata: run.metadata,
            meta: run.meta,
            complete: self.complete,
        };
        self.visitor.start(&start);
        self.started = Some((start, Window::new(self.path, run.dt_ns)));
        for (topic, log_time, data) in std::mem::take(&mut self.early) {
            self.message(Message {
                topic: &topic,
                log_time,
                data: &data,
            })?;
        }
        Ok(())
    }

    /// One record of the file.
    fn item(&mut self, item: Item<'_>) -> Result<(), Stop> {
        if self.started.is_some() && !self.visitor.wants_more() {
            return Err(Stop::Visitor);
        }
        match item {
            Item::Metadata(m) => {
                if !self.metadata_from_summary {
                    self.metadata.push(m);
                    self.try_start()?;
                }
                Ok(())
            }
            Item::Message {
                channel,
                log_time,
                data,
                ..
            } => {
                let m = Message {
                    topic: &channel.topic,
                    log_time,
                    data,
                };
                if self.started.is_some() {
                    Ok(self.message(m)?)
                } else {
                    self.early
                        .push((channel.topic.clone(), log_time, data.to_vec()));
                    Ok(())
                }
            }
        }
    }

    /// One message, once started.
    fn message(&mut self, m: Message<'_>) -> Result<(), ReadError> {
        let Some((_, window)) = self.started.as_mut() else {
            return Ok(());
        };
        let (visitor, input, ticks) = (&mut *self.visitor, &mut self.input, &mut self.ticks);
        let mut emit = |out: Out<'_>| hand_on(out, visitor, input, ticks);
        match m.topic {
            "/joint_states"
            | "/joint_states/desired"
            | "/control"
            | "/tracking"
            | "/plant/disturbance" => window.tick_message(m, &mut emit)?,
            "/voltage" => {
                let v = window.voltage(m)?;
                self.voltages += 1;
                self.visitor.voltage(&v);
            }
            "/timing" => window.row(m, &mut emit)?,
            "/log" => {
                let seq = window.seq(m.log_time);
                let l: LogIn = parse(self.path, m)?;
                self.log.push((seq, l.level, l.message));
            }
            _ => {}
        }
        Ok(())
    }

    /// The end of the file: the window emptied, what the recording covers.
    fn finish(mut self, stream_error: Option<String>) -> Result<StreamedRun, ReadError> {
        let Some((start, mut window)) = self.started.take() else {
            // No `run` record anywhere: the error says so.
            RunMetadata::read(self.path, &self.metadata)?;
            return Err(no_run(self.path));
        };
        let (visitor, input, ticks) = (&mut *self.visitor, &mut self.input, &mut self.ticks);
        window.finish(&mut |out| hand_on(out, visitor, input, ticks));
        let run = RunMetadata::read(self.path, &self.metadata)?;
        let last = start
            .metadata
            .get("ticks_scheduled")
            .and_then(|n| n.parse::<u64>().ok())
            .filter(|&n| self.complete && run.completed && n > 0)
            .map(|n| n - 1);
        // Records were dropped (the writer's count) but no line says of which ticks.
        let lossy = run.log_dropped > 0;
        let coverage = coverage(&self.input, &self.log, last, lossy, start.meta.dt_s);
        Ok(StreamedRun {
            last_tick: self.input.last_recorded(),
            start,
            log: self.log,
            truncated: !self.complete,
            coverage,
            run_counts: run.run_counts,
            ticks: self.ticks,
            voltages: self.voltages,
            stream_error,
        })
    }
}

/// A tick or a row leaving the window: into the coverage, and on to the visitor.
fn hand_on<V: RunVisitor>(
    out: Out<'_>,
    visitor: &mut V,
    input: &mut CoverageInput,
    ticks: &mut u64,
) {
    match out {
        Out::Tick(t) => {
            input.recorded(t.tick.seq);
            *ticks += 1;
            visitor.tick(t);
        }
        Out::Row(k, r) => {
            input.row(k, r);
            visitor.timing(k, r);
        }
    }
}

/// The error of a file without a `run` metadata record.
fn no_run(path: &Path) -> ReadError {
    ReadError::NotARun {
        path: path.to_path_buf(),
        detail: "no `run` metadata record: not a puma-rt recording".into(),
    }
}
