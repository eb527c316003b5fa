//! The recording of an in-process run, written tick by tick as it goes.

use super::error::{LogError, RecorderFailure};
use super::sink::{LogInfo, McapSink};
use super::thread::LogStats;
use puma_messages::Voltage;
use puma_record::log::{Level, LogRecord};
use puma_record::record::{RunMeta, RunRecord, TickRecord};
use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// The recording of an in-process run, written tick by tick as the run goes (memory does not
/// grow with the run), with the scenario's fault log lines at their ticks.
///
/// A write that fails stops the recording, not the run: [`RecordWriter::push`] never fails; the
/// file is cut back to its last complete chunk and what comes after is counted
/// ([`RecordWriter::finish`] reports it).
///
/// More `/log` lines can be added as the run goes ([`RecordWriter::add_line`]), e.g. by a
/// re-run that learns them tick by tick.
pub struct RecordWriter<'a> {
    sink: McapSink<BufWriter<File>>,
    lines: std::iter::Peekable<std::slice::Iter<'a, (u64, LogRecord)>>,
    /// The lines added since, in tick order.
    added: VecDeque<(u64, LogRecord)>,
    rejected: u64,
    last: u64,
    failure: Option<RecorderFailure>,
    /// A write failure is announced on stderr when it happens.
    announce: bool,
}

/// The records of one tick: its tick, its state and its voltage (or withheld marker) if any.
fn tick_records(rec: &TickRecord) -> u64 {
    2 + u64::from(rec.voltage.is_some() || rec.withheld)
}

impl<'a> RecordWriter<'a> {
    /// Create the file and write the start of the run.
    pub fn create(
        path: &Path,
        info: &LogInfo,
        meta: &RunMeta,
        log: &'a [(u64, LogRecord)],
    ) -> Result<Self, LogError> {
        let mut sink = McapSink::create(path, info)?;
        sink.write_run_metadata("\"none: in-process run, no real-time knobs\"".into())?;
        sink.write_log(
            0,
            Level::Info,
            &format!(
                "run start: {} with {} ({})",
                meta.scenario,
                meta.controller.name(),
                meta.mode
            ),
        )?;
        Ok(RecordWriter {
            sink,
            lines: log.iter().peekable(),
            added: VecDeque::new(),
            rejected: 0,
            last: 0,
            failure: None,
            announce: true,
        })
    }

    /// Add a `/log` line at `tick`, written before the first tick pushed from then on that is
    /// not before it: after the lines given or added before at the same tick or earlier (as if
    /// it had been in the lines given to [`RecordWriter::create`], sorted by tick).
    pub fn add_line(&mut self, tick: u64, line: LogRecord) {
        let at = self.added.partition_point(|(t, _)| *t <= tick);
        self.added.insert(at, (tick, line));
    }

    /// Whether a write failure is announced on stderr when it happens (the default), or only
    /// kept for the caller to print when it chooses ([`RecordWriter::failure_warning`]).
    pub fn announce_failures(&mut self, on: bool) {
        self.announce = on;
    }

    /// The warning of the write failure, if one happened (what is announced).
    pub fn failure_warning(&self) -> Option<String> {
        self.failure.as_ref().map(|f| f.warning(&self.sink.path))
    }

    /// The next line at or before tick `seq`, given or added (a given one first at equal ticks).
    fn next_line(&mut self, seq: u64) -> Option<(u64, LogRecord)> {
        let given = self.lines.peek().map(|(t, _)| *t).filter(|&t| t <= seq);
        let added = self.added.front().map(|(t, _)| *t).filter(|&t| t <= seq);
        match (given, added) {
            (Some(g), Some(a)) if a < g => self.added.pop_front(),
            (Some(_), _) => self.lines.next().cloned(),
            (None, Some(_)) => self.added.pop_front(),
            (None, None) => None,
        }
    }

    /// One tick. A write error stops the recording (see [`RecordWriter`]); the run goes on.
    pub fn push(&mut self, rec: &TickRecord) {
        if self.failure.is_some() {
            let mut lost = tick_records(rec);
            while self.next_line(rec.tick.seq).is_some() {
                lost += 1;
            }
            if let Some(f) = &mut self.failure {
                f.records_lost += lost;
            }
            return;
        }
        if let Err(e) = self.try_push(rec) {
            // The tick that failed, and whatever the open chunk held.
            let lost = self.sink.open_records() + tick_records(rec);
            self.fail(&e, lost);
        }
    }

    fn fail(&mut self, e: &LogError, lost: u64) {
        let durable = self.sink.abandon();
        let f = RecorderFailure::new(e, &durable, lost);
        if self.announce {
            f.announce(&self.sink.path);
        }
        self.failure = Some(f);
    }

    fn try_push(&mut self, rec: &TickRecord) -> Result<(), LogError> {
        let TickRecord {
            tick,
            state,
            voltage,
            withheld,
        } = rec;
        while let Some((
            _,
            LogRecord::Message {
                tick: t,
                level,
                text,
                ..
            },
        )) = self.next_line(tick.seq)
        {
            self.sink.write_log(t, level, &text)?;
            self.sink.account(1);
        }
        if state.rejected_voltages > self.rejected {
            self.sink.write_log(
                tick.seq,
                Level::Warning,
                &format!(
                    "the plant rejected {} non-finite voltage sample(s); it held the last voltage",
                    state.rejected_voltages - self.rejected
                ),
            )?;
            self.rejected = state.rejected_voltages;
            self.sink.account(1);
        }
        let sample = voltage.or_else(|| {
            withheld.then(|| {
                let mut marker = Voltage::zeroed(tick.seq, self.sink.controller);
                marker.flags = puma_messages::VOLTAGE_FLAG_WITHHELD;
                marker
            })
        });
        if let Some(v) = &sample {
            self.sink.write_voltage(v)?;
        }
        self.sink.write_record(rec)?;
        self.sink.account(tick_records(rec));
        self.last = tick.seq;
        Ok(())
    }

    /// Serve the recording live too (`--live`).
    pub fn set_live(&mut self, tap: crate::live::LiveTap) {
        self.sink.set_live(tap);
    }

    /// How the recording stands so far (`None`: healthy).
    pub fn failure(&self) -> Option<&RecorderFailure> {
        self.failure.as_ref()
    }

    /// End the run (`stop`: the last `/log` line, e.g. "run stop: completed") and finish the
    /// file; returns the messages in the file and, if a write failed, how the recording
    /// stopped.
    pub fn finish(mut self, stop: &str, end: BTreeMap<String, String>) -> LogStats {
        if let Some(mut f) = self.failure.take() {
            // The stop line and the run_result.
            f.records_lost += 2;
            return LogStats {
                messages: self.sink.durable().messages,
                log_dropped: 0,
                failure: Some(f),
            };
        }
        let r = (|| {
            self.sink.write_log(self.last, Level::Info, stop)?;
            self.sink.account(1);
            self.sink.write_metadata("run_result", end)?;
            self.sink.finish()
        })();
        match r {
            Ok(messages) => LogStats {
                messages,
                log_dropped: 0,
                failure: None,
            },
            Err(e) => {
                // The stop line (if still open) and the run_result.
                let lost = self.sink.open_records() + 1;
                self.fail(&e, lost);
                LogStats {
                    messages: self.sink.durable().messages,
                    log_dropped: 0,
                    failure: self.failure.take(),
                }
            }
        }
    }
}

/// The recording of a whole in-process record (see [`RecordWriter`]).
pub fn write_record(
    record: &RunRecord,
    path: &Path,
    info: &LogInfo,
    end: BTreeMap<String, String>,
    log: &[(u64, LogRecord)],
) -> Result<LogStats, LogError> {
    let mut w = RecordWriter::create(path, info, &record.meta, log)?;
    for r in &record.ticks {
        w.push(r);
    }
    Ok(w.finish("run stop: completed", end))
}

#[cfg(test)]
mod tests {
    use super::*;
    use puma_messages::{ControllerKind, State, Tick, TickMode};
    use puma_model::trajectory::ReferenceSample;
    use puma_model::Vec6;

    fn line(tick: u64, text: &str) -> (u64, LogRecord) {
        (
            tick,
            LogRecord::Message {
                tick,
                level: Level::Info,
                text: text.into(),
                flush: false,
            },
        )
    }

    fn record(seq: u64) -> TickRecord {
        let reference = ReferenceSample {
            q: Vec6::zeros(),
            qd: Vec6::zeros(),
            qdd: Vec6::zeros(),
            cartesian: None,
        };
        TickRecord {
            tick: Tick::new(seq, TickMode::Run, seq * 1_000_000, &reference),
            state: State::zeroed(seq),
            voltage: None,
            withheld: false,
        }
    }

    #[test]
    fn added_lines_are_written_as_if_given_sorted_by_tick() {
        let dir = std::env::temp_dir().join(format!("puma-add-line-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.mcap");
        let info = LogInfo {
            metadata: BTreeMap::new(),
            dt_s: 0.001,
            controller: ControllerKind::Ansmc,
            wall_offset_ns: 0,
        };
        let meta = RunMeta {
            scenario: "test".into(),
            controller: ControllerKind::Ansmc,
            mode: "resim".into(),
            dt_s: 0.001,
            seed: 0,
            cartesian: false,
        };
        let given = [line(0, "a"), line(5, "b"), line(5, "c"), line(9, "d")];
        let mut w = RecordWriter::create(&path, &info, &meta, &given).unwrap();
        w.add_line(5, line(5, "x").1);
        w.add_line(3, line(3, "y").1);
        for k in 0..4 {
            w.push(&record(k));
        }
        // Added as the run goes: before the first tick pushed from then on.
        w.add_line(7, line(7, "z").1);
        w.add_line(4, line(4, "w").1);
        for k in 4..8 {
            w.push(&record(k));
        }
        assert!(w.failure_warning().is_none());
        assert!(w.finish("run stop", BTreeMap::new()).failure.is_none());
        let (msgs, err) = crate::mcap_read::stream_messages(&std::fs::read(&path).unwrap());
        assert!(err.is_none());
        let texts: Vec<String> = msgs
            .iter()
            .filter(|m| m.topic == "/log")
            .map(|m| {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                v["message"].as_str().unwrap().to_string()
            })
            .collect();
        // "d" (tick 9) comes after the last tick pushed: never written, as a given line.
        assert_eq!(
            texts,
            [
                "run start: test with ansmc (resim)",
                "a",
                "y",
                "w",
                "b",
                "c",
                "x",
                "z",
                "run stop"
            ]
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
