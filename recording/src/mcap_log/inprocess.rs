//! The recording of an in-process run, written tick by tick as it goes.

use super::error::{LogError, RecorderFailure};
use super::sink::{LogInfo, McapSink};
use super::thread::LogStats;
use puma_messages::Voltage;
use puma_record::log::{Level, LogRecord};
use puma_record::record::{RunMeta, RunRecord, TickRecord};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// The recording of an in-process run, written tick by tick as the run goes (memory does not
/// grow with the run), with the scenario's fault log lines at their ticks.
///
/// A write that fails stops the recording, not the run: [`RecordWriter::push`] never fails; the
/// file is cut back to its last complete chunk and what comes after is counted
/// ([`RecordWriter::finish`] reports it).
pub struct RecordWriter<'a> {
    sink: McapSink<BufWriter<File>>,
    lines: std::iter::Peekable<std::slice::Iter<'a, (u64, LogRecord)>>,
    rejected: u64,
    last: u64,
    failure: Option<RecorderFailure>,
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
            rejected: 0,
            last: 0,
            failure: None,
        })
    }

    /// One tick. A write error stops the recording (see [`RecordWriter`]); the run goes on.
    pub fn push(&mut self, rec: &TickRecord) {
        if let Some(f) = &mut self.failure {
            while self.lines.next_if(|(t, _)| *t <= rec.tick.seq).is_some() {
                f.records_lost += 1;
            }
            f.records_lost += tick_records(rec);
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
        f.announce(&self.sink.path);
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
        )) = self.lines.next_if(|(t, _)| *t <= tick.seq)
        {
            self.sink.write_log(*t, *level, text)?;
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
