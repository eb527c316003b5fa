//! The writer thread of a process run, fed through a bounded queue by the stack's loop.

use super::error::{Durable, LogError, RecorderFailure, RecordingStatus};
use super::sink::{LogInfo, McapSink};
use puma_record::log::{Level, LogRecord, LogSink};
use puma_record::record::{RunCounters, TickRecord, TickSink};
use puma_record::timing::TickTiming;
use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TryRecvError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The sending side of the writer thread's queue; never allocates for `Copy` records. Lossless
/// (lock-step: no deadline) it waits for queue space, so nothing is ever dropped; lossy
/// (realtime: the loop never waits) a full queue drops the record and counts it, with the
/// first and last tick it concerned. Once a write failed, every record is discarded at once
/// and counted (the writer no longer writes: nothing to wait for).
#[derive(Clone)]
pub struct LogSender {
    tx: Option<SyncSender<LogRecord>>,
    shared: Arc<Shared>,
    lossless: bool,
}

/// What the loop's senders and the writer thread share (atomics: the loop never locks).
#[derive(Debug)]
struct Shared {
    /// Records dropped because the queue was full (or the writer was gone).
    dropped: AtomicU64,
    /// Tick of the first and of the last dropped record (`u64::MAX` / 0: none).
    dropped_span: (AtomicU64, AtomicU64),
    /// A write failed: discard everything.
    failed: AtomicBool,
    /// Records discarded because a write had failed.
    discarded: AtomicU64,
    /// What the file holds safely (for a writer that panicked): tick (`u64::MAX`: none), time,
    /// messages.
    durable: (AtomicU64, AtomicU64, AtomicU64),
    /// The failure, once it happened (set off the loop, read off the loop).
    failure: std::sync::Mutex<Option<RecorderFailure>>,
}

impl Default for Shared {
    fn default() -> Self {
        Shared {
            dropped: AtomicU64::new(0),
            dropped_span: (AtomicU64::new(u64::MAX), AtomicU64::new(0)),
            failed: AtomicBool::new(false),
            discarded: AtomicU64::new(0),
            durable: (
                AtomicU64::new(u64::MAX),
                AtomicU64::new(0),
                AtomicU64::new(0),
            ),
            failure: std::sync::Mutex::new(None),
        }
    }
}

impl Shared {
    fn note_durable(&self, d: &Durable) {
        if let Some((t, ns)) = d.last {
            self.durable.0.store(t, Ordering::Relaxed);
            self.durable.1.store(ns, Ordering::Relaxed);
        }
        self.durable.2.store(d.messages, Ordering::Relaxed);
    }

    fn durable(&self) -> Durable {
        let t = self.durable.0.load(Ordering::Relaxed);
        Durable {
            last: (t != u64::MAX).then(|| (t, self.durable.1.load(Ordering::Relaxed))),
            messages: self.durable.2.load(Ordering::Relaxed),
        }
    }

    fn set_failure(&self, f: &RecorderFailure) {
        if let Ok(mut g) = self.failure.lock() {
            *g = Some(f.clone());
        }
    }
}

impl LogSender {
    /// A sender that discards everything (no log).
    pub fn disabled() -> Self {
        LogSender {
            tx: None,
            shared: Arc::new(Shared::default()),
            lossless: false,
        }
    }

    /// The writer failed: count the record instead of sending it.
    #[inline]
    fn discard_if_failed(&self) -> bool {
        let failed = self.shared.failed.load(Ordering::Relaxed);
        if failed {
            self.shared.discarded.fetch_add(1, Ordering::Relaxed);
        }
        failed
    }

    /// Hand a record to the writer thread.
    #[inline]
    pub fn send(&self, r: LogRecord) {
        if let Some(tx) = &self.tx {
            if self.discard_if_failed() {
                return;
            }
            let tick = r.tick();
            // Lossless: the writer drains its queue even after a failure, so this wait ends.
            let lost = if self.lossless {
                tx.send(r).is_err()
            } else {
                tx.try_send(r).is_err()
            };
            if lost {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                if let Some(t) = tick {
                    self.shared.dropped_span.0.fetch_min(t, Ordering::Relaxed);
                    self.shared.dropped_span.1.fetch_max(t, Ordering::Relaxed);
                }
            }
        }
    }

    /// Hand a record to the writer thread, waiting for queue space (off the tick path only).
    pub fn send_blocking(&self, r: LogRecord) {
        if let Some(tx) = &self.tx {
            if self.discard_if_failed() {
                return;
            }
            if tx.send(r).is_err() {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Records dropped so far because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// The first and last tick of the dropped records, if any.
    pub fn dropped_span(&self) -> Option<(u64, u64)> {
        let (a, b) = (
            self.shared.dropped_span.0.load(Ordering::Relaxed),
            self.shared.dropped_span.1.load(Ordering::Relaxed),
        );
        (a != u64::MAX).then_some((a, b))
    }

    /// Whether a write failed (the recording stopped; every record is discarded since).
    pub fn recording_failed(&self) -> bool {
        self.shared.failed.load(Ordering::Relaxed)
    }

    /// How the recording stopped, so far (`None`: no write failed); `records_lost` counts the
    /// records discarded up to now.
    pub fn failure(&self) -> Option<RecorderFailure> {
        if !self.recording_failed() {
            return None;
        }
        let mut f = self.shared.failure.lock().ok()?.clone()?;
        f.records_lost += self.shared.discarded.load(Ordering::Relaxed);
        Some(f)
    }
}

impl LogSink for LogSender {
    fn send(&self, r: LogRecord) {
        LogSender::send(self, r)
    }
    fn send_blocking(&self, r: LogRecord) {
        LogSender::send_blocking(self, r)
    }
}

/// What the writer thread reports at the end.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LogStats {
    /// Messages written (in the file: up to its last complete chunk after a failure).
    pub messages: u64,
    /// Records lost on the way (queue full) or ticks whose samples never arrived.
    pub log_dropped: u64,
    /// How the recording stopped if a write failed.
    pub failure: Option<RecorderFailure>,
}

impl LogStats {
    /// `recording` in `summary.json`.
    pub fn status(&self) -> RecordingStatus {
        RecordingStatus::of(self.failure.as_ref(), self.log_dropped)
    }
}

/// The writer thread of a process run; finishes the file when dropped (normal end, error paths,
/// and a panic that unwinds).
pub struct Logger {
    sender: LogSender,
    path: PathBuf,
    thread: Option<JoinHandle<LogStats>>,
    sched: Arc<puma_runtime::placement::SchedCell>,
}

/// Queue capacity, records (about two seconds of a 1 ms run).
pub const QUEUE_CAPACITY: usize = 8192;

impl Logger {
    /// Create the file and start the writer thread (call before raising the calling thread's
    /// scheduling policy, and after placing it on the run's side cores: threads inherit both).
    pub fn spawn(path: &Path, info: LogInfo, lockstep: bool) -> Result<Self, LogError> {
        Self::start(McapSink::create(path, &info)?, lockstep)
    }

    /// [`Logger::spawn`], and every message written also served live (`--live`).
    pub fn spawn_live(
        path: &Path,
        info: LogInfo,
        lockstep: bool,
        live: Option<crate::live::LiveTap>,
    ) -> Result<Self, LogError> {
        let mut sink = McapSink::create(path, &info)?;
        if let Some(tap) = live {
            sink.set_live(tap);
        }
        Self::start(sink, lockstep)
    }

    /// Start the writer thread on `sink`.
    fn start<W: Write + Seek + Send + 'static>(
        sink: McapSink<W>,
        lockstep: bool,
    ) -> Result<Self, LogError> {
        let path = sink.path.clone();
        let (tx, rx) = sync_channel(QUEUE_CAPACITY);
        let shared = Arc::new(Shared::default());
        let sh = shared.clone();
        let sched = Arc::new(puma_runtime::placement::SchedCell::default());
        let sc = sched.clone();
        let thread = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                sc.record();
                writer_thread(sink, rx, sh)
            })
            .map_err(|source| LogError::Io {
                path: path.clone(),
                source,
            })?;
        Ok(Logger {
            sender: LogSender {
                tx: Some(tx),
                shared,
                // No deadline in lock-step: the loop may wait for the writer.
                lossless: lockstep,
            },
            path,
            thread: Some(thread),
            sched,
        })
    }

    /// How the writer thread runs (once it has started).
    pub fn thread_sched(&self) -> Option<puma_runtime::rt::ThreadSched> {
        self.sched.get()
    }

    /// A sender for the supervisor's loop.
    pub fn sender(&self) -> LogSender {
        self.sender.clone()
    }

    /// Stop the thread after it wrote everything queued, and finish the file. A failed write is
    /// not an error: it is in [`LogStats::failure`].
    pub fn finish(mut self) -> Result<LogStats, LogError> {
        Ok(self.join())
    }

    fn join(&mut self) -> LogStats {
        self.sender.tx = None;
        let shared = self.sender.shared.clone();
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(stats)) => stats,
            Some(Err(_)) => {
                // The writer panicked: what it had made safe is in the file.
                shared.failed.store(true, Ordering::Relaxed);
                let durable = shared.durable();
                let e = LogError::Stopped {
                    path: self.path.clone(),
                };
                let mut f =
                    RecorderFailure::new(&e, &durable, shared.discarded.load(Ordering::Relaxed));
                f.error = "the recorder thread panicked".into();
                LogStats {
                    messages: durable.messages,
                    log_dropped: shared.dropped.load(Ordering::Relaxed),
                    failure: Some(f),
                }
            }
            None => LogStats::default(),
        }
    }
}

impl Drop for Logger {
    fn drop(&mut self) {
        let _ = self.join();
    }
}

/// The writer thread's state between two reads of its queue.
#[derive(Debug, Default)]
struct Receiving {
    /// The plant's rejected-voltage count written so far.
    rejected: u64,
    /// The tick of the last record written.
    last: u64,
    /// Released ticks whose state never came (their verdict says so).
    unanswered: u64,
    /// Every sender is gone.
    finished: bool,
    /// When a miss last closed the chunk.
    last_miss_flush: Option<Instant>,
}

fn writer_thread<W: Write + Seek>(
    mut sink: McapSink<W>,
    rx: Receiver<LogRecord>,
    shared: Arc<Shared>,
) -> LogStats {
    let mut st = Receiving::default();
    match write_all(&mut sink, &rx, &shared, &mut st) {
        Ok(messages) => LogStats {
            messages,
            log_dropped: shared.dropped.load(Ordering::Relaxed),
            failure: None,
        },
        Err(e) => {
            // From now on the senders discard and count; what is queued is drained and
            // counted, so a sender waiting for queue space (lock-step) goes on at once.
            shared.failed.store(true, Ordering::Relaxed);
            let lost = sink.open_records();
            let durable = sink.abandon();
            shared.note_durable(&durable);
            let mut f = RecorderFailure::new(&e, &durable, lost);
            shared.set_failure(&f);
            f.announce(&sink.path);
            if !st.finished {
                while rx.recv().is_ok() {
                    f.records_lost += 1;
                }
            }
            // Every sender is gone: the count is final.
            f.records_lost += shared.discarded.load(Ordering::Relaxed);
            LogStats {
                messages: durable.messages,
                log_dropped: shared.dropped.load(Ordering::Relaxed),
                failure: Some(f),
            }
        }
    }
}

/// Write one record; returns whether the chunk should be closed at once (a fault, a safe stop,
/// a burst of misses).
fn write_one<W: Write + Seek>(
    sink: &mut McapSink<W>,
    st: &mut Receiving,
    r: LogRecord,
) -> Result<bool, LogError> {
    let mut important = false;
    match r {
        LogRecord::Record(rec) => {
            let s = &rec.state;
            if s.rejected_voltages > st.rejected {
                sink.write_log(rec.tick.seq, Level::Warning, &format!("the plant rejected {} non-finite voltage sample(s); it held the last voltage", s.rejected_voltages - st.rejected))?;
                st.rejected = s.rejected_voltages;
                important = true;
            }
            sink.write_record(&rec)?;
            st.last = rec.tick.seq;
            // One record (its voltage is a `/voltage` record of its own).
            sink.account(1);
        }
        LogRecord::Timing(t) => {
            st.unanswered += u64::from(t.counted && !t.answered);
            sink.write_timing(&t)?;
            sink.account(1);
        }
        LogRecord::Voltage(v) => {
            sink.write_voltage(&v)?;
            sink.account(1);
        }
        LogRecord::Miss { seq, run } => {
            sink.write_log(seq, Level::Warning, &format!("deadline miss: voltage {seq} did not reach the plant before the next release ({run} in a row); the last voltage is held"))?;
            sink.account(1);
            if st
                .last_miss_flush
                .is_none_or(|t| t.elapsed() >= Duration::from_millis(100))
            {
                important = true;
                st.last_miss_flush = Some(Instant::now());
            }
        }
        LogRecord::Skipped { first, count } => {
            sink.write_log(
                first,
                Level::Warning,
                &format!(
                    "release more than a period late: {count} tick(s) skipped from tick {first}"
                ),
            )?;
            sink.account(1);
        }
        LogRecord::Message {
            tick,
            level,
            text,
            flush,
        } => {
            sink.write_log(tick, level, &text)?;
            sink.account(1);
            important |= flush;
        }
        LogRecord::Granted(rt) => sink.write_run_metadata(rt)?,
        LogRecord::Metadata(name, m) => sink.write_metadata(&name, m)?,
    }
    Ok(important)
}

/// Write every record until the senders are gone, then finish the file; returns the messages
/// written. The first error ends it (the caller stops the recording there).
fn write_all<W: Write + Seek>(
    sink: &mut McapSink<W>,
    rx: &Receiver<LogRecord>,
    shared: &Shared,
    st: &mut Receiving,
) -> Result<u64, LogError> {
    while !st.finished {
        let mut important = false;
        // At most a queue's worth at a time, then flush if asked: a sender that never pauses
        // does not delay a write error.
        let mut more = false;
        for _ in 0..QUEUE_CAPACITY {
            more = true;
            match rx.try_recv() {
                Ok(r) => important |= write_one(sink, st, r)?,
                Err(TryRecvError::Empty) => {
                    more = false;
                    break;
                }
                Err(TryRecvError::Disconnected) => {
                    st.finished = true;
                    more = false;
                    break;
                }
            }
        }
        if important {
            sink.flush()?;
        } else {
            sink.maybe_flush()?;
        }
        shared.note_durable(&sink.durable());
        if !st.finished && !more {
            // Poll rather than park: a parked receiver makes every send a futex wake.
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    finish_file(sink, shared, st)
}

/// The end of the file: what the run lost or never had, said in `/log`, and the summary.
fn finish_file<W: Write + Seek>(
    sink: &mut McapSink<W>,
    shared: &Shared,
    st: &Receiving,
) -> Result<u64, LogError> {
    sink.write_run_metadata("\"unknown: the run ended before the children reported\"".into())?;
    let log_dropped = shared.dropped.load(Ordering::Relaxed);
    if log_dropped > 0 {
        sink.write_log(
            st.last,
            Level::Warning,
            &format!("log_dropped: {log_dropped} record(s) never reached the log"),
        )?;
    }
    if st.unanswered > 0 {
        sink.write_log(
            st.last,
            Level::Warning,
            &format!(
                "{} released tick(s) never answered by the plant: no state, so not in the recording (not a loss of it)",
                st.unanswered
            ),
        )?;
    }
    if sink.non_finite > 0 {
        sink.write_log(
            st.last,
            Level::Warning,
            &format!(
                "{} voltage command(s) with non-finite values were logged as null",
                sink.non_finite
            ),
        )?;
    }
    let mut m = BTreeMap::new();
    m.insert("log_dropped".into(), log_dropped.to_string());
    sink.write_metadata("log", m)?;
    let messages = sink.finish()?;
    shared.note_durable(&sink.durable());
    Ok(messages)
}

/// A tick sink that records every complete tick and verdict ([`LogRecord::Record`],
/// [`LogRecord::Timing`]) and hands the ticks on to `S` (the run's tally).
pub struct Recorded<S> {
    /// Where the ticks go on to.
    pub inner: S,
    log: LogSender,
}

impl<S> Recorded<S> {
    /// Record into `log`, pass on to `inner`.
    pub fn new(inner: S, log: LogSender) -> Self {
        Recorded { inner, log }
    }

    /// The inner sink; the sender is dropped (the writer thread ends once every sender is
    /// gone).
    pub fn into_inner(self) -> S {
        self.inner
    }
}

impl<S: TickSink> TickSink for Recorded<S> {
    #[inline]
    fn push(&mut self, rec: &TickRecord) {
        self.inner.push(rec);
        self.log.send(LogRecord::Record(*rec));
    }

    #[inline]
    fn decided(&mut self, seq: u64, applied: bool) {
        self.inner.decided(seq, applied);
    }

    #[inline]
    fn progress(&mut self, counters: &RunCounters) {
        self.inner.progress(counters);
    }

    #[inline]
    fn timing(&mut self, t: &TickTiming) {
        self.inner.timing(t);
        self.log.send(LogRecord::Timing(*t));
    }
}

#[cfg(test)]
mod failure_tests {
    use super::*;
    use puma_messages::{ControllerKind, State, Tick, TickMode, Voltage};
    use puma_model::trajectory::ReferenceSample;
    use puma_model::Vec6;
    use std::io::{Cursor, SeekFrom};

    /// A file system with room for `room` bytes: then "No space left on device".
    struct Small {
        inner: Cursor<Vec<u8>>,
        room: usize,
    }

    impl Write for Small {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            let pos = self.inner.position() as usize;
            let n = buf.len().min(self.room.saturating_sub(pos));
            if n == 0 && !buf.is_empty() {
                return Err(std::io::Error::from_raw_os_error(libc::ENOSPC));
            }
            self.inner.write(&buf[..n])
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Seek for Small {
        fn seek(&mut self, p: SeekFrom) -> std::io::Result<u64> {
            self.inner.seek(p)
        }
    }

    fn tick(seq: u64) -> Tick {
        let reference = ReferenceSample {
            q: Vec6::zeros(),
            qd: Vec6::zeros(),
            qdd: Vec6::zeros(),
            cartesian: None,
        };
        Tick::new(seq, TickMode::Run, seq * 1_000_000, &reference)
    }

    #[test]
    fn a_full_disk_never_blocks_a_lockstep_sender_and_every_record_after_it_is_counted() {
        let info = LogInfo {
            metadata: BTreeMap::new(),
            dt_s: 0.001,
            controller: ControllerKind::Ansmc,
            wall_offset_ns: 0,
        };
        let small = Small {
            inner: Cursor::new(Vec::new()),
            room: 30_000,
        };
        let mut sink = McapSink::new(small, Path::new("small.mcap"), &info).unwrap();
        sink.flush().unwrap();
        // Lock-step: lossless, the sender waits for queue space while the writer writes.
        let logger = Logger::start(sink, true).unwrap();
        let log = logger.sender();
        // Far more than the queue holds and the disk takes: a dead writer that blocked its
        // senders would hang here.
        let n = 4 * QUEUE_CAPACITY as u64;
        for k in 0..n {
            let mut s = State::zeroed(k);
            s.applied_voltage_seq = k.wrapping_sub(1);
            log.send(LogRecord::Voltage(Voltage::zeroed(
                k,
                ControllerKind::Ansmc,
            )));
            log.send(LogRecord::Record(TickRecord {
                tick: tick(k),
                state: s,
                voltage: None,
                withheld: false,
            }));
        }
        assert!(log.recording_failed(), "the disk filled during the run");
        assert_eq!(log.dropped(), 0, "lock-step drops nothing: it discards");
        let so_far = log.failure().expect("the failure is known during the run");
        assert!(
            so_far.error.contains("No space left on device"),
            "{so_far:?}"
        );
        drop(log);
        let stats = logger.finish().unwrap();
        let f = stats.failure.clone().expect("the failure is reported");
        assert_eq!(f.stopped_at_tick, so_far.stopped_at_tick);
        assert!(f.stopped_at_tick > 100 && f.stopped_at_tick < n, "{f:?}");
        assert_eq!(f.stopped_at_s, f.stopped_at_tick as f64 * 1e-3);
        // Two records a tick after the last one in the file (its voltage, and its record of
        // tick and state), give or take the one the chunk boundary split.
        let after = 2 * (n - 1 - f.stopped_at_tick);
        assert!(
            (after - 1..=after + 2).contains(&f.records_lost),
            "{} records lost, {after} expected: {f:?}",
            f.records_lost
        );
        assert!(stats.messages > 0);
        let status = stats.status();
        assert!(!status.complete);
        assert_eq!(status.records_lost, f.records_lost);
    }

    #[test]
    fn a_healthy_recording_is_complete() {
        let s = LogStats::default().status();
        assert!(s.complete && s.error.is_none() && s.stopped_at_s.is_none());
        let dropped = RecordingStatus::of(None, 3);
        assert!(!dropped.complete && dropped.error.is_none());
    }
}
