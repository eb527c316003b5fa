//! `run.mcap`: every channel of a run, Foxglove-ready, written so that a crash loses at most the
//! last second.
//!
//! - Messages are JSON with `jsonschema` schemas; Foxglove's well-known schemas are registered
//!   under their exact names (`foxglove.JointStates`, `foxglove.FrameTransforms`,
//!   `foxglove.Log`), ours are `puma.Control`, `puma.Tracking`, `puma.Disturbance`,
//!   `puma.Timing` (`recording/schemas/`).
//! - `log_time` is the simulated time of the tick (`seq * dt`, ns); every message of a tick shares
//!   it. `publish_time` is the wall clock (CLOCK_REALTIME ns) at which the sample was published.
//! - In a process run the writer is a thread of its own (SCHED_OTHER), fed by the supervisor's
//!   loop through a bounded queue of records ([`LogSender::send`] never blocks and never
//!   allocates; what does not fit is counted as `log_dropped`). zstd compresses on the writer
//!   thread itself (no worker pool); a chunk is closed at least once a second and right after a
//!   fault or a safe stop, so a SIGKILL loses at most about a second; the normal end,
//!   SIGINT/SIGTERM and a panic that unwinds all finish the file.
//! - A write that fails (a full disk, an I/O error) stops the recording, never the run: the
//!   writer cuts the file back to its last complete chunk (readable; `recover` makes it a
//!   finished file), remembers the error and the last tick in the file ([`RecorderFailure`]),
//!   and from then on every record is discarded and counted: the loop's sends return at once
//!   (lock-step included), the queue keeps being drained. `summary.json` reports it
//!   ([`RecordingStatus`]).

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};
use puma_messages::{ControllerKind, State, Tick, TickMode, Voltage, TICK_FLAG_CARTESIAN};
use puma_model::kinematics::{urdf_chain, wrist_centre, TF_FRAMES};
use puma_model::{Puma560, Vec6, N_JOINTS};
use puma_record::log::{Level, LogRecord, LogSink};
use puma_record::record::{RunRecord, TickRecord};
use serde::Serialize;
use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TryRecvError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Per-tick topics: one message per tick each.
pub const PER_TICK_TOPICS: [&str; 5] = [
    "/joint_states",
    "/joint_states/desired",
    "/control",
    "/tracking",
    "/plant/disturbance",
];
/// Per-tick topic of process runs only.
pub const TIMING_TOPIC: &str = "/timing";
/// Every sample the controller published, in order of arrival (what `replay` feeds back).
pub const VOLTAGE_TOPIC: &str = "/voltage";
/// The version of what a recording holds for `replay` and `resim` (`run` metadata
/// `replay_format`): `/voltage`, and `tick_mode`, `applied_voltage_seq` and `state_flags` in
/// `/control`.
pub const REPLAY_FORMAT: &str = "1";
/// Every `TF_DECIMATION`-th tick gets a `/tf` message (100 Hz at 1 ms).
pub const TF_DECIMATION: u64 = 10;

/// The schemas, by name: (name, JSON text).
pub const SCHEMAS: [(&str, &str); 8] = [
    (
        "foxglove.JointStates",
        include_str!("../schemas/foxglove/JointStates.json"),
    ),
    (
        "foxglove.FrameTransforms",
        include_str!("../schemas/foxglove/FrameTransforms.json"),
    ),
    ("foxglove.Log", include_str!("../schemas/foxglove/Log.json")),
    ("puma.Control", include_str!("../schemas/puma.Control.json")),
    (
        "puma.Tracking",
        include_str!("../schemas/puma.Tracking.json"),
    ),
    (
        "puma.Disturbance",
        include_str!("../schemas/puma.Disturbance.json"),
    ),
    ("puma.Timing", include_str!("../schemas/puma.Timing.json")),
    ("puma.Voltage", include_str!("../schemas/puma.Voltage.json")),
];

/// Topic -> schema name.
pub const TOPIC_SCHEMAS: [(&str, &str); 9] = [
    ("/joint_states", "foxglove.JointStates"),
    ("/joint_states/desired", "foxglove.JointStates"),
    ("/control", "puma.Control"),
    ("/tracking", "puma.Tracking"),
    ("/plant/disturbance", "puma.Disturbance"),
    ("/timing", "puma.Timing"),
    ("/voltage", "puma.Voltage"),
    ("/tf", "foxglove.FrameTransforms"),
    ("/log", "foxglove.Log"),
];

/// Joint names (as in the URDF).
pub const JOINT_NAMES: [&str; N_JOINTS] =
    ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"];

/// Why the log could not be written.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be created or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("{}: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Why.
        source: mcap::McapError,
    },
    /// A message could not be encoded.
    #[error("encoding a message: {0}")]
    Json(#[from] serde_json::Error),
    /// An earlier write failed: the recording stopped there.
    #[error("{}: the recording stopped at an earlier write error", path.display())]
    Stopped {
        /// The file.
        path: PathBuf,
    },
}

impl LogError {
    /// What went wrong, in the words of the operating system when it was an I/O error (e.g.
    /// "No space left on device (os error 28)").
    pub fn cause(&self) -> String {
        let io = match self {
            LogError::Io { source, .. } => Some(source),
            LogError::Mcap {
                source: mcap::McapError::Io(source),
                ..
            } => Some(source),
            _ => None,
        };
        match io {
            Some(e) => e.to_string(),
            None => self.to_string(),
        }
    }
}

/// How the recording stopped when a write failed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecorderFailure {
    /// Why (the operating system's words for an I/O error).
    pub error: String,
    /// The highest tick of a message in the file (0 if none).
    pub stopped_at_tick: u64,
    /// Its simulated time, s.
    pub stopped_at_s: f64,
    /// Records handed to the recorder after that point that are not in the file: the samples
    /// (tick, state, voltage) and log lines of the chunk that failed, those still waiting to be
    /// joined, and every record sent or queued afterwards.
    pub records_lost: u64,
}

impl RecorderFailure {
    fn new(e: &LogError, durable: &Durable, records_lost: u64) -> Self {
        let (tick, ns) = durable.last.unwrap_or((0, 0));
        RecorderFailure {
            error: e.cause(),
            stopped_at_tick: tick,
            stopped_at_s: ns as f64 * 1e-9,
            records_lost,
        }
    }

    /// The warning printed when it happens.
    fn announce(&self, path: &Path) {
        eprintln!(
            "warning: cannot write {} at t = {:.3} s: {}; the recorder stops there, control goes on",
            path.display(),
            self.stopped_at_s,
            self.error
        );
    }
}

/// `recording` in `summary.json`: whether the recording holds the whole run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordingStatus {
    /// Every record reached a finished file: no write failed and nothing was dropped
    /// (`log_dropped` is 0).
    pub complete: bool,
    /// Where the recording stopped after a write failed: the simulated time (s) of the last
    /// message in the file (`null` if no write failed).
    pub stopped_at_s: Option<f64>,
    /// Its tick.
    pub stopped_at_tick: Option<u64>,
    /// The write error.
    pub error: Option<String>,
    /// Records not written after `stopped_at` (0 if no write failed; drops of a writer that
    /// fell behind are `log_dropped`).
    pub records_lost: u64,
}

impl RecordingStatus {
    /// The status of a recording that failed (or not) and lost `log_dropped` records on the way.
    pub fn of(failure: Option<&RecorderFailure>, log_dropped: u64) -> Self {
        RecordingStatus {
            complete: failure.is_none() && log_dropped == 0,
            stopped_at_s: failure.map(|f| f.stopped_at_s),
            stopped_at_tick: failure.map(|f| f.stopped_at_tick),
            error: failure.map(|f| f.error.clone()),
            records_lost: failure.map_or(0, |f| f.records_lost),
        }
    }
}

/// What of a recording is safely in its file: everything up to the last chunk closed and
/// handed to the kernel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Durable {
    /// The highest tick and simulated time (ns) of a message in it.
    pub last: Option<(u64, u64)>,
    /// Messages in it.
    pub messages: u64,
}

/// Identification written into the file.
#[derive(Debug, Clone)]
pub struct LogInfo {
    /// `run` metadata (scenario text, configuration, versions, host, ...).
    pub metadata: BTreeMap<String, String>,
    /// Step, s.
    pub dt_s: f64,
    /// Control law.
    pub controller: ControllerKind,
    /// `CLOCK_MONOTONIC` -> wall clock offset: wall = mono + offset (ns).
    pub wall_offset_ns: i128,
}

/// The offset that turns CLOCK_MONOTONIC ns into wall-clock ns.
pub fn wall_offset_ns() -> i128 {
    let mono = puma_runtime::clock::monotonic_ns() as i128;
    let wall = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as i128)
        .unwrap_or(0);
    wall - mono
}

fn wall_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

#[derive(Serialize, Clone, Copy)]
struct Time {
    sec: u64,
    nsec: u32,
}

impl Time {
    fn of_ns(ns: u64) -> Self {
        Time {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

#[derive(Serialize)]
struct JointMsg {
    name: &'static str,
    position: f64,
    velocity: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    acceleration: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    effort: Option<f64>,
}

#[derive(Serialize)]
struct JointStatesMsg {
    timestamp: Time,
    joints: [JointMsg; N_JOINTS],
}

/// A non-finite number is written as `null` (JSON has no NaN); the schema allows it for v_cmd.
fn finite_or_null(v: &[f64; N_JOINTS]) -> [Option<f64>; N_JOINTS] {
    v.map(|x| x.is_finite().then_some(x))
}

#[derive(Serialize)]
struct ControlMsg<'a> {
    timestamp: Time,
    seq: u64,
    controller: &'a str,
    voltage_received: bool,
    v_cmd: [Option<f64>; N_JOINTS],
    v_applied: [f64; N_JOINTS],
    saturated: [bool; N_JOINTS],
    sigma: [f64; N_JOINTS],
    u_eq: [f64; N_JOINTS],
    corrective: [f64; N_JOINTS],
    weight_norm: f64,
    tick_mode: &'static str,
    applied_voltage_seq: Option<u64>,
    state_flags: u32,
}

/// The name of a tick mode in `/control`.
pub fn tick_mode_name(mode: u32) -> &'static str {
    match TickMode::from_wire(mode) {
        Some(TickMode::Hello) => "hello",
        Some(TickMode::Run) => "run",
        Some(TickMode::SafeStop) => "safe-stop",
        Some(TickMode::Shutdown) => "shutdown",
        None => "unknown",
    }
}

#[derive(Serialize)]
struct VoltageMsg<'a> {
    timestamp: Time,
    seq: u64,
    controller: &'a str,
    withheld: bool,
    v: [Option<f64>; N_JOINTS],
    sigma: [Option<f64>; N_JOINTS],
    u_eq: [Option<f64>; N_JOINTS],
    corrective: [Option<f64>; N_JOINTS],
    weight_norm: f64,
    compute_us: f64,
}

#[derive(Serialize)]
struct TrackingMsg {
    timestamp: Time,
    seq: u64,
    e: [f64; N_JOINTS],
    ed: [f64; N_JOINTS],
    #[serde(skip_serializing_if = "Option::is_none")]
    x_d: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    x: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    distance_mm: Option<f64>,
}

#[derive(Serialize)]
struct DisturbanceMsg {
    timestamp: Time,
    seq: u64,
    d: [f64; N_JOINTS],
}

/// One tick's timing (process runs): `/timing`, written and read back.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct TimingRow {
    /// Overshoot of the supervisor's timer sleep (return minus requested wake time), µs.
    pub wake_latency_us: Option<f64>,
    /// Actual minus scheduled release, µs.
    #[serde(default)]
    pub release_error_us: Option<f64>,
    /// Release -> state published, µs.
    pub state_latency_us: Option<f64>,
    /// Release -> voltage received at the plant, µs.
    pub loop_latency_us: Option<f64>,
    /// Plant step, µs.
    pub plant_compute_us: Option<f64>,
    /// Control law, µs.
    pub controller_compute_us: Option<f64>,
    /// The voltage missed its deadline (false when `miss_undecided`).
    pub miss: bool,
    /// Ticks the supervisor skipped right before this one (its `Skipped` records: their release
    /// came more than a period late).
    pub skipped_ticks: u64,
    /// Ticks missing from the recording right before this one that the supervisor did not skip
    /// and the plant answered, as far as the writer knows: their records were lost on the way
    /// (queue full).
    #[serde(default)]
    pub recording_gap_ticks: u64,
    /// Ticks released right before this one whose state never came although no record had
    /// been lost yet: the plant never answered them (their voltages missed). Missing from the
    /// recording, but not a loss of it.
    #[serde(default)]
    pub unanswered_ticks: u64,
    /// Whether voltage k made its deadline is not known from the recording: the state that
    /// decides it (the one right after tick k, past any skipped ticks) is not in it, records
    /// were lost, and no deadline-miss record came either; `miss` is then false.
    #[serde(default)]
    pub miss_undecided: bool,
}

#[derive(Serialize)]
struct TimingMsg {
    timestamp: Time,
    seq: u64,
    #[serde(flatten)]
    row: TimingRow,
}

#[derive(Serialize)]
struct Vec3Msg {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct QuatMsg {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize)]
struct TransformMsg {
    timestamp: Time,
    parent_frame_id: &'static str,
    child_frame_id: &'static str,
    translation: Vec3Msg,
    rotation: QuatMsg,
}

#[derive(Serialize)]
struct TransformsMsg {
    transforms: Vec<TransformMsg>,
}

#[derive(Serialize)]
struct LogMsg<'a> {
    timestamp: Time,
    level: u8,
    message: &'a str,
    name: &'a str,
    file: &'a str,
    line: u32,
}

/// One tick ready to be written.
#[derive(Debug, Clone, Copy)]
pub struct Bundle {
    /// Tick `k`.
    pub tick: Tick,
    /// State `k`.
    pub state: State,
    /// Voltage `k`, if it came.
    pub voltage: Option<Voltage>,
    /// The controller's first sample for tick `k` (a voltage, or a withheld one's marker), on
    /// `/voltage` right before the tick's other messages; `None`: none came in time for the
    /// bundle (a late one is written when it comes).
    pub sample: Option<Voltage>,
    /// Timing (process runs).
    pub timing: Option<TimingRow>,
}

/// Uncompressed bytes of a chunk: the sink closes it before the next message would take it
/// past this (so the mcap writer never closes one on its own, and the sink knows what every
/// closed chunk holds). Measured: 4 MiB chunks make the writer's heap grow (fragmentation),
/// 256 KiB keep a 600 s lock-step run's memory flat; the chunk index the file keeps until its
/// end grows with the number of chunks.
pub const CHUNK_BYTES: u64 = 256 * 1024;

/// Bytes of a message record besides its data: opcode, length, channel, sequence, two times.
const MESSAGE_OVERHEAD: u64 = 1 + 8 + 2 + 4 + 8 + 8;

/// The MCAP writer with the run's channels.
///
/// It keeps track of what is safely in the file ([`Durable`]: the chunks closed and handed to
/// the kernel); after a write error, [`McapSink::abandon`] cuts the file back to that point.
pub struct McapSink<W: Write + Seek> {
    /// `None` once finished or abandoned.
    w: Option<Writer<W>>,
    path: PathBuf,
    /// A second handle on the file (to cut it back to its last complete chunk).
    file: Option<File>,
    /// Length of the file after the last successful flush.
    durable_len: u64,
    durable: Durable,
    /// Uncompressed bytes of the open chunk.
    chunk_bytes: u64,
    /// The highest tick and log time of the open chunk's messages.
    open_last: Option<(u64, u64)>,
    /// Records the caller accounted to the open chunk ([`McapSink::account`]).
    open_records: u64,
    channels: BTreeMap<&'static str, u16>,
    buf: Vec<u8>,
    dt_ns: u64,
    controller: ControllerKind,
    wall_offset_ns: i128,
    model: Puma560,
    last_cmd: Voltage,
    last_flush: Instant,
    /// Messages written.
    pub messages: u64,
    /// Non-finite values that reached the logger (written as null).
    pub non_finite: u64,
    /// The `run` metadata until it is written.
    run_metadata: Option<BTreeMap<String, String>>,
    /// `--live`: every message written also goes to the live server ([`crate::live`]).
    live: Option<crate::live::LiveTap>,
}

impl McapSink<BufWriter<File>> {
    /// Create `path` and register the schemas and channels.
    pub fn create(path: &Path, info: &LogInfo) -> Result<Self, LogError> {
        let io = |source| LogError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::create(path).map_err(io)?;
        let second = file.try_clone().map_err(io)?;
        let mut sink = Self::new(BufWriter::new(file), path, info)?;
        sink.file = Some(second);
        // The header, schemas and channels in the file from the start: a recording that fails
        // at once is still a readable (empty) one.
        sink.flush()?;
        Ok(sink)
    }
}

impl<W: Write + Seek> McapSink<W> {
    /// A sink on `w` (named `path` in errors).
    pub fn new(w: W, path: &Path, info: &LogInfo) -> Result<Self, LogError> {
        let mcap_err = |source| LogError::Mcap {
            path: path.to_path_buf(),
            source,
        };
        let mut writer = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_threads(0)
            // The sink closes its chunks itself (`put`): this is only a backstop.
            .chunk_size(Some(CHUNK_BYTES + 64 * 1024))
            .library(concat!("puma-rt ", env!("CARGO_PKG_VERSION")))
            .create(w)
            .map_err(mcap_err)?;
        let mut schema_ids = BTreeMap::new();
        for (name, text) in SCHEMAS {
            let id = writer
                .add_schema(name, "jsonschema", text.as_bytes())
                .map_err(mcap_err)?;
            schema_ids.insert(name, id);
        }
        let mut channels = BTreeMap::new();
        for (topic, schema) in TOPIC_SCHEMAS {
            let id = writer
                .add_channel(schema_ids[schema], topic, "json", &BTreeMap::new())
                .map_err(mcap_err)?;
            channels.insert(topic, id);
        }
        Ok(McapSink {
            w: Some(writer),
            path: path.to_path_buf(),
            file: None,
            durable_len: 0,
            durable: Durable::default(),
            chunk_bytes: 0,
            open_last: None,
            open_records: 0,
            channels,
            buf: Vec::with_capacity(4096),
            dt_ns: (info.dt_s * 1e9).round() as u64,
            controller: info.controller,
            wall_offset_ns: info.wall_offset_ns,
            model: Puma560::plant(),
            last_cmd: Voltage::zeroed(0, info.controller),
            last_flush: Instant::now(),
            messages: 0,
            non_finite: 0,
            run_metadata: Some(info.metadata.clone()),
            live: None,
        })
    }

    /// Serve every message written from now on live too (`--live`).
    pub fn set_live(&mut self, tap: crate::live::LiveTap) {
        self.live = Some(tap);
    }

    /// Write the live server's `/log` lines (at tick `k`).
    fn live_notes(&mut self, k: u64) -> Result<(), LogError> {
        if let Some(l) = &mut self.live {
            for (level, text) in l.take_notes() {
                self.write_log(k, level, &text)?;
            }
        }
        Ok(())
    }

    /// Write the `run` metadata record (once), with `rt_granted` (JSON) added.
    pub fn write_run_metadata(&mut self, rt_granted: String) -> Result<(), LogError> {
        if let Some(mut m) = self.run_metadata.take() {
            m.insert("rt_granted".into(), rt_granted);
            self.write_metadata("run", m)?;
        }
        Ok(())
    }

    fn mcap_err(&self) -> impl Fn(mcap::McapError) -> LogError + '_ {
        |source| LogError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    fn writer(&mut self) -> Result<&mut Writer<W>, LogError> {
        match self.w.as_mut() {
            Some(w) => Ok(w),
            None => Err(LogError::Stopped {
                path: self.path.clone(),
            }),
        }
    }

    /// What is safely in the file so far.
    pub fn durable(&self) -> Durable {
        self.durable
    }

    /// Count `n` records (of the caller's) into the open chunk.
    pub fn account(&mut self, n: u64) {
        self.open_records += n;
    }

    /// Records accounted to the open chunk (lost if it fails).
    pub fn open_records(&self) -> u64 {
        self.open_records
    }

    /// Stop writing after an error: drop the writer without finishing the file and cut the file
    /// back to its last complete chunk (what a reader and `recover` keep anyway), which also
    /// gives back the space of the chunk that failed. Returns what the file holds.
    pub fn abandon(&mut self) -> Durable {
        // Dropping the writer may still try to write (its own end, the buffer's rest): cut
        // after it.
        drop(self.w.take());
        if let Some(f) = self.file.take() {
            let _ = f.set_len(self.durable_len);
        }
        self.durable
    }

    fn wall(&self, mono_ns: u64) -> u64 {
        if mono_ns == 0 {
            wall_now_ns()
        } else {
            (mono_ns as i128 + self.wall_offset_ns).max(0) as u64
        }
    }

    fn put<T: Serialize>(
        &mut self,
        topic: &str,
        seq: u64,
        log_time: u64,
        publish_time: u64,
        msg: &T,
    ) -> Result<(), LogError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg)?;
        let channel_id = self.channels[topic];
        let header = MessageHeader {
            channel_id,
            sequence: seq as u32,
            log_time,
            publish_time,
        };
        let bytes = MESSAGE_OVERHEAD + self.buf.len() as u64;
        if self.chunk_bytes > 0 && self.chunk_bytes + bytes > CHUNK_BYTES {
            self.flush()?;
        }
        let r = match self.w.as_mut() {
            Some(w) => w.write_to_known_channel(&header, &self.buf),
            None => {
                return Err(LogError::Stopped {
                    path: self.path.clone(),
                })
            }
        };
        r.map_err(self.mcap_err())?;
        if let Some(l) = &mut self.live {
            l.offer(topic, seq, log_time, &self.buf);
        }
        self.chunk_bytes += bytes;
        let (t, ns) = self.open_last.unwrap_or((seq, log_time));
        self.open_last = Some((t.max(seq), ns.max(log_time)));
        self.messages += 1;
        Ok(())
    }

    /// Write every per-tick message of one tick (and `/tf` every tenth).
    pub fn write_bundle(&mut self, b: &Bundle) -> Result<(), LogError> {
        if let Some(l) = &mut self.live {
            l.begin_tick(b.tick.seq);
        }
        self.live_notes(b.tick.seq)?;
        if let Some(v) = &b.sample {
            self.write_voltage(v)?;
        }
        let (t, s) = (&b.tick, &b.state);
        let k = t.seq;
        let log_time = t.sim_time_ns.max(k * self.dt_ns);
        let ts = Time::of_ns(log_time);
        let state_wall = self.wall(s.t_sent_ns);
        let joints =
            |pos: &[f64; 6], vel: &[f64; 6], acc: Option<&[f64; 6]>, eff: Option<&[f64; 6]>| {
                core::array::from_fn(|i| JointMsg {
                    name: JOINT_NAMES[i],
                    position: pos[i],
                    velocity: vel[i],
                    acceleration: acc.map(|a| a[i]),
                    effort: eff.map(|e| e[i]),
                })
            };
        self.put(
            "/joint_states",
            k,
            log_time,
            state_wall,
            &JointStatesMsg {
                timestamp: ts,
                joints: joints(&s.q, &s.qd, None, Some(&s.tau_motor)),
            },
        )?;
        let tick_wall = self.wall(t.t_sent_ns);
        self.put(
            "/joint_states/desired",
            k,
            log_time,
            tick_wall,
            &JointStatesMsg {
                timestamp: ts,
                joints: joints(&t.q_d, &t.qd_d, Some(&t.qdd_d), None),
            },
        )?;
        let received = b.voltage.is_some();
        if let Some(v) = b.voltage {
            self.last_cmd = v;
        }
        let cmd = self.last_cmd;
        if !cmd.v.iter().all(|x| x.is_finite()) {
            self.non_finite += 1;
        }
        let control = ControlMsg {
            timestamp: ts,
            seq: k,
            controller: self.controller.name(),
            voltage_received: received,
            v_cmd: finite_or_null(&cmd.v),
            v_applied: s.v_applied,
            saturated: core::array::from_fn(|i| s.saturated_mask & (1 << i) != 0),
            sigma: cmd.sigma,
            u_eq: cmd.u_eq,
            corrective: cmd.corrective,
            weight_norm: cmd.weight_norm,
            tick_mode: tick_mode_name(t.mode),
            applied_voltage_seq: (s.applied_voltage_seq != puma_messages::NO_SEQ)
                .then_some(s.applied_voltage_seq),
            state_flags: s.flags,
        };
        let control_wall = b
            .voltage
            .map(|v| self.wall(v.t_sent_ns))
            .unwrap_or(state_wall);
        self.put("/control", k, log_time, control_wall, &control)?;
        let e: [f64; 6] = core::array::from_fn(|i| t.q_d[i] - s.q[i]);
        let ed: [f64; 6] = core::array::from_fn(|i| t.qd_d[i] - s.qd[i]);
        let (x_d, x, distance_mm) = if t.flags & TICK_FLAG_CARTESIAN != 0 {
            let x = wrist_centre(&self.model, &Vec6::from(s.q));
            let xd = puma_model::Vec3::from(t.x_d);
            (
                Some(t.x_d),
                Some([x.x, x.y, x.z]),
                Some((xd - x).norm() * 1e3),
            )
        } else {
            (None, None, None)
        };
        self.put(
            "/tracking",
            k,
            log_time,
            state_wall,
            &TrackingMsg {
                timestamp: ts,
                seq: k,
                e,
                ed,
                x_d,
                x,
                distance_mm,
            },
        )?;
        self.put(
            "/plant/disturbance",
            k,
            log_time,
            state_wall,
            &DisturbanceMsg {
                timestamp: ts,
                seq: k,
                d: s.disturbance,
            },
        )?;
        if let Some(row) = b.timing {
            self.put(
                TIMING_TOPIC,
                k,
                log_time,
                state_wall,
                &TimingMsg {
                    timestamp: ts,
                    seq: k,
                    row,
                },
            )?;
        }
        if k % TF_DECIMATION == 0 {
            self.write_tf(k, log_time, state_wall, &s.q)?;
        }
        Ok(())
    }

    /// A sample the controller published (a voltage, or the marker of a withheld one), on
    /// `/voltage` at the simulated time of the tick it answers.
    pub fn write_voltage(&mut self, v: &Voltage) -> Result<(), LogError> {
        let log_time = v.seq * self.dt_ns;
        let wall = if v.t_sent_ns == 0 {
            wall_now_ns()
        } else {
            self.wall(v.t_sent_ns)
        };
        let finite = |x: f64| x.is_finite().then_some(x);
        let msg = VoltageMsg {
            timestamp: Time::of_ns(log_time),
            seq: v.seq,
            controller: v.controller_kind().name(),
            withheld: !v.carries_voltage(),
            v: finite_or_null(&v.v),
            sigma: finite_or_null(&v.sigma),
            u_eq: finite_or_null(&v.u_eq),
            corrective: finite_or_null(&v.corrective),
            weight_norm: finite(v.weight_norm).unwrap_or(0.0),
            compute_us: v.compute_ns as f64 / 1000.0,
        };
        self.put(VOLTAGE_TOPIC, v.seq, log_time, wall, &msg)
    }

    fn write_tf(&mut self, k: u64, log_time: u64, wall: u64, q: &[f64; 6]) -> Result<(), LogError> {
        let ts = Time::of_ns(log_time);
        let chain = urdf_chain(&self.model, &Vec6::from(*q));
        let mut transforms = Vec::with_capacity(chain.len() + 1);
        transforms.push(TransformMsg {
            timestamp: ts,
            parent_frame_id: TF_FRAMES[0],
            child_frame_id: TF_FRAMES[1],
            translation: Vec3Msg {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            },
            rotation: QuatMsg {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        });
        for (j, f) in chain.iter().enumerate() {
            let r = nalgebra::Rotation3::from_matrix_unchecked(f.rotation);
            let uq = nalgebra::UnitQuaternion::from_rotation_matrix(&r);
            transforms.push(TransformMsg {
                timestamp: ts,
                parent_frame_id: TF_FRAMES[j + 1],
                child_frame_id: TF_FRAMES[j + 2],
                translation: Vec3Msg {
                    x: f.translation.x,
                    y: f.translation.y,
                    z: f.translation.z,
                },
                // nalgebra's quaternion is (w, i, j, k); Foxglove's rotation is {x, y, z, w}.
                rotation: QuatMsg {
                    x: uq.i,
                    y: uq.j,
                    z: uq.k,
                    w: uq.w,
                },
            });
        }
        self.put("/tf", k, log_time, wall, &TransformsMsg { transforms })
    }

    /// Write a `/log` line about `tick`.
    pub fn write_log(&mut self, tick: u64, level: Level, text: &str) -> Result<(), LogError> {
        let log_time = tick * self.dt_ns;
        let msg = LogMsg {
            timestamp: Time::of_ns(log_time),
            level: level as u8,
            message: text,
            name: "puma-supervisor",
            file: "",
            line: 0,
        };
        self.put("/log", tick, log_time, wall_now_ns(), &msg)
    }

    /// A metadata record (closes the current chunk; flushed at once).
    pub fn write_metadata(
        &mut self,
        name: &str,
        metadata: BTreeMap<String, String>,
    ) -> Result<(), LogError> {
        let r = self.writer()?.write_metadata(&Metadata {
            name: name.into(),
            metadata,
        });
        r.map_err(self.mcap_err())?;
        self.flush()
    }

    /// Close the open chunk and hand the bytes to the kernel; what it held is then safely in
    /// the file.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.last_flush = Instant::now();
        let r = self.writer()?.flush();
        r.map_err(self.mcap_err())?;
        if let Some(f) = &self.file {
            self.durable_len = f
                .metadata()
                .map_err(|source| LogError::Io {
                    path: self.path.clone(),
                    source,
                })?
                .len();
        }
        self.chunk_bytes = 0;
        self.open_records = 0;
        if let Some((t, ns)) = self.open_last.take() {
            let (t0, ns0) = self.durable.last.unwrap_or((t, ns));
            self.durable.last = Some((t0.max(t), ns0.max(ns)));
        }
        self.durable.messages = self.messages;
        Ok(())
    }

    /// Flush if a second has passed since the last flush.
    pub fn maybe_flush(&mut self) -> Result<(), LogError> {
        if self.last_flush.elapsed() >= Duration::from_secs(1) {
            self.flush()?;
        }
        Ok(())
    }

    /// Write the summary section and the footer and hand them to the kernel; returns the
    /// messages written. After an error the file still ends at its last complete chunk once
    /// [`McapSink::abandon`] is called.
    pub fn finish(&mut self) -> Result<u64, LogError> {
        if self.live.is_some() {
            let k = self.open_last.or(self.durable.last).map_or(0, |(t, _)| t);
            self.live_notes(k)?;
            if let Some(line) = self.live.as_ref().and_then(|l| l.end_line()) {
                self.write_log(k, Level::Info, &line)?;
            }
            // The stream ends with the recording.
            self.live = None;
        }
        self.flush()?;
        let r = self.writer()?.finish();
        r.map_err(self.mcap_err())?;
        if let Some(w) = self.w.take() {
            let mut inner = w.into_inner();
            inner.flush().map_err(|source| LogError::Io {
                path: self.path.clone(),
                source,
            })?;
        }
        self.file = None;
        Ok(self.messages)
    }
}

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
        meta: &puma_record::record::RunMeta,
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
        self.sink.write_bundle(&Bundle {
            tick: *tick,
            state: *state,
            voltage: *voltage,
            sample,
            timing: None,
        })?;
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
    sched: Arc<std::sync::Mutex<Option<puma_runtime::rt::ThreadSched>>>,
}

/// Queue capacity, records (about two seconds of a 1 ms run).
pub const QUEUE_CAPACITY: usize = 8192;

impl Logger {
    /// Create the file and start the writer thread (call before raising the calling thread's
    /// scheduling policy: threads inherit it).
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
        let sched = Arc::new(std::sync::Mutex::new(None));
        let sc = sched.clone();
        let thread = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                if let Ok(mut g) = sc.lock() {
                    *g = Some(puma_runtime::rt::ThreadSched::current());
                }
                writer_thread(sink, rx, sh, lockstep)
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
        self.sched.lock().ok().and_then(|g| g.clone())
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

/// The samples of one tick as they come in.
#[derive(Debug, Clone, Copy, Default)]
struct Partial {
    tick: Option<Tick>,
    state: Option<State>,
    voltage: Option<Voltage>,
    /// The controller's first sample for the tick (a voltage or a marker), for `/voltage`.
    sample: Option<Voltage>,
    /// Overshoot of the timer sleep before this release, ns.
    wake_overshoot_ns: Option<u64>,
    /// When the tick was released, ns.
    released_ns: Option<u64>,
    /// The supervisor decided that voltage k missed its deadline (a `Miss` record).
    missed: bool,
}

/// Joins the samples of each tick and decides when a tick is complete: when its tick and state
/// are in and a later state tells whether its voltage made it (or at the end).
///
/// The loop sends every record of a tick before the state that follows it (states come in
/// order), so once a later state is in, a tick still lacking its tick or state never gets it:
/// it is missing from the recording. The `/timing` row of the next written tick tells the
/// ticks before it the supervisor skipped (`Skipped` records) and those the plant never
/// answered (no record lost so far: the state never existed) apart from those lost on the way.
#[derive(Debug, Default)]
struct Joiner {
    pending: BTreeMap<u64, Partial>,
    last_emitted: Option<u64>,
    /// Ticks below this one are done (written, or given up): a late sample of one of them (a
    /// voltage after its deadline) is dropped instead of holding up the ticks after it.
    floor: u64,
    /// The supervisor's skips not yet accounted to a written tick: first tick -> count.
    skips: BTreeMap<u64, u64>,
    lockstep: bool,
    /// Ticks never completed (a sample was lost).
    lost: u64,
    /// Released ticks the plant never answered (no state, no record lost yet).
    unanswered: u64,
    /// Of those, the ones after the last written tick.
    unanswered_since: u64,
    /// Samples of the controller whose tick will never be written (it was never completed):
    /// `/voltage` all the same (the law ran).
    orphans: Vec<Voltage>,
}

impl Joiner {
    fn entry(&mut self, seq: u64) -> &mut Partial {
        self.pending.entry(seq).or_default()
    }

    /// The supervisor skipped `count` ticks from `first`.
    fn skipped(&mut self, first: u64, count: u64) {
        if count > 0 {
            self.skips.insert(first, count);
        }
    }

    /// The tick whose state decides voltage `k`: the next one the supervisor released.
    fn next_released(&self, k: u64) -> u64 {
        let mut e = k + 1;
        while let Some(&c) = self.skips.get(&e) {
            e += c;
        }
        e
    }

    /// Complete bundles, in order; `all`: the run is over, emit what can be. `dropped`: the
    /// records lost on the way so far (read after the records were taken from the queue, so
    /// it counts every loss before them).
    fn ready(&mut self, all: bool, dropped: u64, out: &mut VecDeque<Bundle>) {
        while let Some((&k, &p)) = self.pending.iter().next() {
            if k < self.floor {
                self.pending.remove(&k);
                continue;
            }
            let next_state = self.pending.range(k + 1..).find_map(|(_, q)| q.state);
            let overflow = self.pending.len() > 4 * QUEUE_CAPACITY;
            match (p.tick, p.state) {
                (Some(tick), Some(state)) if next_state.is_some() || all => {
                    self.pending.remove(&k);
                    self.floor = k + 1;
                    if tick.mode() == Some(TickMode::Shutdown) {
                        self.orphans.extend(p.sample);
                        continue;
                    }
                    // The ticks between the last written one and this one: skipped by the
                    // supervisor, or missing from the recording.
                    let from = self.last_emitted.map_or(0, |l| l + 1);
                    let mut skipped = 0;
                    while let Some(e) = self.skips.first_entry() {
                        if *e.key() >= k {
                            break;
                        }
                        skipped += e.remove();
                    }
                    let unanswered = std::mem::take(&mut self.unanswered_since);
                    let gap = (k - from).saturating_sub(skipped + unanswered);
                    self.last_emitted = Some(k);
                    out.push_back(Bundle {
                        tick,
                        state,
                        voltage: p.voltage,
                        sample: p.sample,
                        timing: Some(timing_row(
                            &tick,
                            &state,
                            &p,
                            next_state.as_ref(),
                            self.next_released(k),
                            [skipped, gap, unanswered],
                            dropped == 0,
                            self.lockstep,
                        )),
                    });
                }
                _ if all || overflow || next_state.is_some() => {
                    // Never completed, and never will be: a sample was lost on the way, or,
                    // if no record was lost so far, the plant never answered the tick.
                    self.pending.remove(&k);
                    self.floor = k + 1;
                    self.orphans.extend(p.sample);
                    if p.tick.is_some_and(|t| t.mode() != Some(TickMode::Shutdown)) {
                        if dropped == 0 && p.state.is_none() {
                            self.unanswered += 1;
                            self.unanswered_since += 1;
                        } else {
                            self.lost += 1;
                        }
                    }
                }
                _ => return,
            }
        }
    }
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

/// The `/timing` row of tick `p.tick`: `next` is the next state in the recording, `due` the
/// tick whose state decides the voltage (the next one released); the ticks right before it
/// that are not in the recording: skipped, lost on the way, never answered. `complete`: no
/// record was lost so far, so `next` is the next state the supervisor got.
#[allow(clippy::too_many_arguments)] // one value per column of the row
fn timing_row(
    tick: &Tick,
    state: &State,
    p: &Partial,
    next: Option<&State>,
    due: u64,
    [skipped, gap, unanswered]: [u64; 3],
    complete: bool,
    lockstep: bool,
) -> TimingRow {
    let r = tick.t_release_ns;
    let clocked = r != 0 && !lockstep;
    let applied = next.is_some_and(|n| n.applied_voltage_seq == tick.seq);
    // The next state the supervisor got decides (as its accountant does): the state right
    // after the tick, or any next one while nothing was lost. Otherwise the deciding state may
    // be missing from the recording (unless the supervisor's own decision, a miss, came).
    let decided = next.is_some_and(|n| n.seq == due || complete);
    TimingRow {
        wake_latency_us: p.wake_overshoot_ns.filter(|_| clocked).map(us),
        release_error_us: p
            .released_ns
            .filter(|_| clocked)
            .map(|w| us(w.saturating_sub(r))),
        state_latency_us: clocked.then(|| us(state.t_sent_ns.saturating_sub(r))),
        loop_latency_us: next
            .filter(|n| clocked && applied && n.t_voltage_received_ns != 0)
            .map(|n| us(n.t_voltage_received_ns.saturating_sub(r))),
        plant_compute_us: Some(us(state.compute_ns)),
        controller_compute_us: p.voltage.map(|v| us(v.compute_ns)),
        miss: p.missed || (decided && !applied),
        skipped_ticks: skipped,
        recording_gap_ticks: gap,
        unanswered_ticks: unanswered,
        miss_undecided: !p.missed && !decided,
    }
}

/// The writer thread's state between two reads of its queue.
struct Receiving {
    joiner: Joiner,
    out: VecDeque<Bundle>,
    last_miss_flush: Instant,
    rejected: u64,
    /// Every sender is gone.
    finished: bool,
}

impl Receiving {
    /// Records still waiting to be written (joined or not): lost if the recording stops now.
    fn pending_records(&self) -> u64 {
        let bundles: u64 = self
            .out
            .iter()
            .map(|b| 2 + u64::from(b.sample.is_some()))
            .sum::<u64>()
            + self.joiner.orphans.len() as u64;
        bundles
            + self
                .joiner
                .pending
                .values()
                .map(|p| {
                    [
                        p.tick.is_some(),
                        p.state.is_some(),
                        p.sample.is_some(),
                        p.released_ns.is_some(),
                        p.missed,
                    ]
                    .into_iter()
                    .map(u64::from)
                    .sum::<u64>()
                })
                .sum::<u64>()
    }
}

fn writer_thread<W: Write + Seek>(
    mut sink: McapSink<W>,
    rx: Receiver<LogRecord>,
    shared: Arc<Shared>,
    lockstep: bool,
) -> LogStats {
    let mut st = Receiving {
        joiner: Joiner {
            lockstep,
            ..Default::default()
        },
        out: VecDeque::new(),
        last_miss_flush: Instant::now(),
        rejected: 0,
        finished: false,
    };
    match write_all(&mut sink, &rx, &shared, &mut st) {
        Ok(messages) => LogStats {
            messages,
            log_dropped: shared.dropped.load(Ordering::Relaxed) + st.joiner.lost,
            failure: None,
        },
        Err(e) => {
            // From now on the senders discard and count; what is queued is drained and
            // counted, so a sender waiting for queue space (lock-step) goes on at once.
            shared.failed.store(true, Ordering::Relaxed);
            let lost = sink.open_records() + st.pending_records();
            let durable = sink.abandon();
            shared.note_durable(&durable);
            let mut f = RecorderFailure::new(&e, &durable, lost);
            shared.set_failure(&f);
            f.announce(&sink.path);
            st.joiner.pending.clear();
            st.out.clear();
            if !st.finished {
                while rx.recv().is_ok() {
                    f.records_lost += 1;
                }
            }
            // Every sender is gone: the count is final.
            f.records_lost += shared.discarded.load(Ordering::Relaxed);
            LogStats {
                messages: durable.messages,
                log_dropped: shared.dropped.load(Ordering::Relaxed) + st.joiner.lost,
                failure: Some(f),
            }
        }
    }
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
        // At most a queue's worth at a time, then write: a sender that never pauses does not
        // pile records up in the joiner (nor delay a write error).
        let mut more = false;
        for _ in 0..QUEUE_CAPACITY {
            more = true;
            match rx.try_recv() {
                Ok(r) => match r {
                    LogRecord::Tick(t) => st.joiner.entry(t.seq).tick = Some(t),
                    LogRecord::State(s) => st.joiner.entry(s.seq).state = Some(s),
                    LogRecord::Voltage(v) => {
                        // Every sample goes to `/voltage` (late ones and markers included), for
                        // replay: the first one of a tick with its bundle, any other at once.
                        // The tick's `/control` shows the first voltage, if it came in time.
                        let first = v.seq >= st.joiner.floor && {
                            let e = st.joiner.entry(v.seq);
                            if v.carries_voltage() && e.voltage.is_none() {
                                e.voltage = Some(v);
                            }
                            e.sample.is_none()
                        };
                        if first {
                            st.joiner.entry(v.seq).sample = Some(v);
                        } else {
                            sink.write_voltage(&v)?;
                            sink.account(1);
                        }
                    }
                    LogRecord::Woke {
                        seq,
                        asked_ns,
                        woke_ns,
                        released_ns,
                    } => {
                        let e = st.joiner.entry(seq);
                        e.wake_overshoot_ns = Some(woke_ns.saturating_sub(asked_ns));
                        e.released_ns = Some(released_ns);
                    }
                    LogRecord::Miss { seq, run } => {
                        st.joiner.entry(seq).missed = true;
                        sink.write_log(seq, Level::Warning, &format!("deadline miss: voltage {seq} did not reach the plant before the next release ({run} in a row); the last voltage is held"))?;
                        if st.last_miss_flush.elapsed() >= Duration::from_millis(100) {
                            important = true;
                            st.last_miss_flush = Instant::now();
                        }
                    }
                    LogRecord::Skipped { first, count } => {
                        st.joiner.skipped(first, count);
                        sink.write_log(first, Level::Warning, &format!("release more than a period late: {count} tick(s) skipped from tick {first}"))?;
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
                },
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
        st.joiner.ready(
            st.finished,
            shared.dropped.load(Ordering::Relaxed),
            &mut st.out,
        );
        for v in std::mem::take(&mut st.joiner.orphans) {
            sink.write_voltage(&v)?;
            sink.account(1);
        }
        while let Some(b) = st.out.front().copied() {
            if b.state.rejected_voltages > st.rejected {
                sink.write_log(b.tick.seq, Level::Warning, &format!("the plant rejected {} non-finite voltage sample(s); it held the last voltage", b.state.rejected_voltages - st.rejected))?;
                st.rejected = b.state.rejected_voltages;
                important = true;
            }
            sink.write_bundle(&b)?;
            st.out.pop_front();
            // Its tick, state and sample (a miss was its log line).
            sink.account(2 + u64::from(b.sample.is_some()));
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
    sink.write_run_metadata("\"unknown: the run ended before the children reported\"".into())?;
    let log_dropped = shared.dropped.load(Ordering::Relaxed) + st.joiner.lost;
    if log_dropped > 0 {
        sink.write_log(
            st.joiner.last_emitted.unwrap_or(0),
            Level::Warning,
            &format!("log_dropped: {log_dropped} record(s) never reached the log"),
        )?;
    }
    if st.joiner.unanswered > 0 {
        sink.write_log(
            st.joiner.last_emitted.unwrap_or(0),
            Level::Warning,
            &format!(
                "{} released tick(s) never answered by the plant: no state, so not in the recording (not a loss of it)",
                st.joiner.unanswered
            ),
        )?;
    }
    if sink.non_finite > 0 {
        sink.write_log(
            st.joiner.last_emitted.unwrap_or(0),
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

#[cfg(test)]
mod joiner_tests {
    use super::*;
    use puma_messages::NO_SEQ;
    use puma_model::trajectory::ReferenceSample;

    fn tick(seq: u64) -> Tick {
        let reference = ReferenceSample {
            q: Vec6::zeros(),
            qd: Vec6::zeros(),
            qdd: Vec6::zeros(),
            cartesian: None,
        };
        Tick::new(seq, TickMode::Run, seq * 1_000_000, &reference)
    }

    /// State `seq`, produced with voltage `applied`.
    fn state(seq: u64, applied: u64) -> State {
        let mut s = State::zeroed(seq);
        s.applied_voltage_seq = applied;
        s
    }

    fn rows(j: &mut Joiner, all: bool, dropped: u64) -> BTreeMap<u64, TimingRow> {
        let mut out = VecDeque::new();
        j.ready(all, dropped, &mut out);
        out.into_iter()
            .map(|b| (b.tick.seq, b.timing.expect("a process run has timing")))
            .collect()
    }

    /// Ticks 0..=12 released except 7 and 8 (skipped); no state of 5; voltage 3 missed; every
    /// other voltage made it. `dropped`: records lost on the way so far.
    fn run(dropped: u64) -> (Joiner, BTreeMap<u64, TimingRow>) {
        let mut j = Joiner::default();
        let released: Vec<u64> = (0..=12).filter(|k| !(7..=8).contains(k)).collect();
        let mut prev = None;
        for &k in &released {
            if k == 9 {
                j.skipped(7, 2);
            }
            j.entry(k).tick = Some(tick(k));
            if k == 4 {
                j.entry(3).missed = true;
            }
            if k != 5 {
                // The plant applied the previous voltage (4 over the step to 6 if it never
                // answered 5).
                let prev = if k == 6 && dropped == 0 {
                    Some(4)
                } else {
                    prev
                };
                let applied = prev.filter(|&p| p != 3).unwrap_or(NO_SEQ);
                j.entry(k).state = Some(state(k, applied));
            }
            j.entry(k).voltage = Some(Voltage::zeroed(k, ControllerKind::Ansmc));
            prev = Some(k);
        }
        let mut got = rows(&mut j, false, dropped);
        // A late voltage of a tick already written does not hold up the ones after it.
        j.entry(2).voltage = Some(Voltage::zeroed(2, ControllerKind::Ansmc));
        let mut shutdown = tick(13);
        shutdown.mode = TickMode::Shutdown as u32;
        j.entry(13).tick = Some(shutdown);
        j.entry(13).state = Some(state(13, 12));
        got.extend(rows(&mut j, false, dropped));
        assert!(got.contains_key(&12), "tick 12 waits for nothing: {got:?}");
        got.extend(rows(&mut j, true, dropped));
        let keys: Vec<u64> = got.keys().copied().collect();
        assert_eq!(keys, [0, 1, 2, 3, 4, 6, 9, 10, 11, 12]);
        let r = |k: u64| got[&k];
        assert!(r(3).miss && !r(3).miss_undecided, "the supervisor's miss");
        assert!(
            !r(6).miss && !r(6).miss_undecided,
            "state 9 decides 6 (7, 8 skipped)"
        );
        assert_eq!(
            (
                r(9).skipped_ticks,
                r(9).recording_gap_ticks,
                r(9).unanswered_ticks
            ),
            (2, 0, 0)
        );
        for k in [0, 1, 2, 9, 10, 11, 12] {
            assert!(!r(k).miss && !r(k).miss_undecided, "tick {k}: {:?}", r(k));
            assert_eq!(r(k).recording_gap_ticks, 0);
        }
        (j, got)
    }

    #[test]
    fn a_state_lost_on_the_way_is_a_gap_and_leaves_the_miss_undecided() {
        let (j, got) = run(1);
        assert_eq!((j.lost, j.unanswered), (1, 0), "tick 5 lost on the way");
        let r = |k: u64| got[&k];
        assert!(
            !r(4).miss && r(4).miss_undecided,
            "state 5 is missing: 4 undecided"
        );
        assert_eq!(
            (
                r(6).skipped_ticks,
                r(6).recording_gap_ticks,
                r(6).unanswered_ticks
            ),
            (0, 1, 0)
        );
    }

    #[test]
    fn a_tick_without_a_state_and_nothing_lost_was_never_answered() {
        let (j, got) = run(0);
        assert_eq!((j.lost, j.unanswered), (0, 1), "the plant never answered 5");
        assert!(
            !got[&4].miss && !got[&4].miss_undecided,
            "state 6 is the next the supervisor got: it decides 4"
        );
        assert_eq!(
            (
                got[&6].skipped_ticks,
                got[&6].recording_gap_ticks,
                got[&6].unanswered_ticks
            ),
            (0, 0, 1)
        );
    }
}

#[cfg(test)]
mod failure_tests {
    use super::*;
    use puma_model::trajectory::ReferenceSample;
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
            log.send(LogRecord::Tick(tick(k)));
            let mut s = State::zeroed(k);
            s.applied_voltage_seq = k.wrapping_sub(1);
            log.send(LogRecord::State(s));
            log.send(LogRecord::Voltage(Voltage::zeroed(
                k,
                ControllerKind::Ansmc,
            )));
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
        // Three records a tick after the last one in the file (its own too if the chunk
        // boundary split it).
        let after = 3 * (n - 1 - f.stopped_at_tick);
        assert!(
            (after..=after + 3).contains(&f.records_lost),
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
