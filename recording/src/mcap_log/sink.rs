//! The MCAP writer of one recording ([`McapSink`]): its channels, its chunks, what is safely
//! in the file, the messages of each tick.

use super::error::{Durable, LogError};
use crate::schemas::*;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};
use puma_messages::{ControllerKind, Voltage, TICK_FLAG_CARTESIAN};
use puma_model::kinematics::{urdf_chain, wrist_centre, TF_FRAMES};
use puma_model::{Puma560, Vec6};
use puma_record::log::Level;
use puma_record::record::TickRecord;
use puma_record::timing::{TickTiming, TimingRow};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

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

pub(crate) fn wall_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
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
    pub(crate) path: PathBuf,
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
    pub(crate) controller: ControllerKind,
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

    /// Write every per-tick message of one complete tick (and `/tf` every tenth).
    pub fn write_record(&mut self, b: &TickRecord) -> Result<(), LogError> {
        if let Some(l) = &mut self.live {
            l.begin_tick(b.tick.seq);
        }
        self.live_notes(b.tick.seq)?;
        let (t, s) = (&b.tick, &b.state);
        let k = t.seq;
        let log_time = t.sim_time_ns.max(k * self.dt_ns);
        let state_wall = self.wall(s.t_sent_ns);
        self.write_joint_states(b, log_time, state_wall)?;
        self.write_control(b, log_time, state_wall)?;
        self.write_tracking(b, log_time, state_wall)?;
        self.write_disturbance(b, log_time, state_wall)?;
        if k % TF_DECIMATION == 0 {
            self.write_tf(k, log_time, state_wall, &s.q)?;
        }
        Ok(())
    }

    /// `/joint_states` (the plant's, published when its state was sent: `state_wall`) and
    /// `/joint_states/desired` (the reference, when the tick was sent) of a tick.
    fn write_joint_states(
        &mut self,
        b: &TickRecord,
        log_time: u64,
        state_wall: u64,
    ) -> Result<(), LogError> {
        let (t, s) = (&b.tick, &b.state);
        let k = t.seq;
        let ts = Time::of_ns(log_time);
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
        )
    }

    /// `/control` of a tick: the command in force (the last one received, held) and what the
    /// plant applied.
    fn write_control(
        &mut self,
        b: &TickRecord,
        log_time: u64,
        state_wall: u64,
    ) -> Result<(), LogError> {
        let (t, s) = (&b.tick, &b.state);
        let k = t.seq;
        let received = b.voltage.is_some();
        if let Some(v) = b.voltage {
            self.last_cmd = v;
        }
        let cmd = self.last_cmd;
        if !cmd.v.iter().all(|x| x.is_finite()) {
            self.non_finite += 1;
        }
        let control = ControlMsg {
            timestamp: Time::of_ns(log_time),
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
        self.put("/control", k, log_time, control_wall, &control)
    }

    /// `/tracking` of a tick: the joint errors and, in a Cartesian run, the wrist centre's.
    fn write_tracking(
        &mut self,
        b: &TickRecord,
        log_time: u64,
        state_wall: u64,
    ) -> Result<(), LogError> {
        let (t, s) = (&b.tick, &b.state);
        let k = t.seq;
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
                timestamp: Time::of_ns(log_time),
                seq: k,
                e,
                ed,
                x_d,
                x,
                distance_mm,
            },
        )
    }

    /// `/plant/disturbance` of a tick.
    fn write_disturbance(
        &mut self,
        b: &TickRecord,
        log_time: u64,
        state_wall: u64,
    ) -> Result<(), LogError> {
        let k = b.tick.seq;
        self.put(
            "/plant/disturbance",
            k,
            log_time,
            state_wall,
            &DisturbanceMsg {
                timestamp: Time::of_ns(log_time),
                seq: k,
                d: b.state.disturbance,
            },
        )
    }

    /// A settled tick's timing verdict, on `/timing` at the simulated time of its tick.
    pub fn write_timing(&mut self, t: &TickTiming) -> Result<(), LogError> {
        let log_time = t.seq * self.dt_ns;
        let msg = TimingMsg {
            timestamp: Time::of_ns(log_time),
            seq: t.seq,
            row: TimingRow::from(t),
        };
        self.put(TIMING_TOPIC, t.seq, log_time, wall_now_ns(), &msg)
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

/// The six joints of a `foxglove.JointStates` message.
fn joints(
    pos: &[f64; 6],
    vel: &[f64; 6],
    acc: Option<&[f64; 6]>,
    eff: Option<&[f64; 6]>,
) -> [JointMsg; 6] {
    core::array::from_fn(|i| JointMsg {
        name: JOINT_NAMES[i],
        position: pos[i],
        velocity: vel[i],
        acceleration: acc.map(|a| a[i]),
        effort: eff.map(|e| e[i]),
    })
}
