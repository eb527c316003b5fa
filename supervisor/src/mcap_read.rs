//! Reading `run.mcap` back: `info` (topics, schemas, counts, duration, metadata), `recover` (a
//! valid file from a truncated one, every complete chunk kept) and the run record rebuilt from
//! the file alone, for `review`.

use crate::mcap_log::JOINT_NAMES;
use crate::record::{RunMeta, RunRecord, TickRecord};
use mcap::read::Options;
use mcap::records::{Metadata, Record};
use mcap::Writer;
use puma_model::N_JOINTS;
use puma_runtime::messages::{ControllerKind, State, Tick, TickMode, Voltage, TICK_FLAG_CARTESIAN};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Why a recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not an MCAP file, or broken before its first message.
    #[error("{}: not a readable MCAP file: {detail}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// Why.
        detail: String,
    },
    /// An MCAP file, but not one of a puma-rt run.
    #[error("{}: {detail}", path.display())]
    NotARun {
        /// The file.
        path: PathBuf,
        /// What is missing.
        detail: String,
    },
}

fn read_file(path: &Path) -> Result<Vec<u8>, ReadError> {
    std::fs::read(path).map_err(|source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// A message read from a file.
#[derive(Debug, Clone)]
pub struct Msg {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// log_time, ns.
    pub log_time: u64,
    /// The JSON payload.
    pub data: Vec<u8>,
}

/// Every message of a file, in file order, stopping at the first unreadable record (a killed
/// writer's open chunk). Returns the messages and, if the stream ended early, why.
pub fn stream_messages(bytes: &[u8]) -> (Vec<Msg>, Option<String>) {
    let mut out = Vec::new();
    let stream = match mcap::MessageStream::new_with_options(
        bytes,
        enumset::enum_set!(Options::IgnoreEndMagic),
    ) {
        Ok(s) => s,
        Err(e) => return (out, Some(e.to_string())),
    };
    for m in stream {
        match m {
            Ok(m) => out.push(Msg {
                topic: m.channel.topic.clone(),
                schema: m
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                log_time: m.log_time,
                data: m.data.into_owned(),
            }),
            Err(e) => return (out, Some(e.to_string())),
        }
    }
    (out, None)
}

/// Every metadata record readable from the start of the file.
pub fn stream_metadata(bytes: &[u8]) -> Vec<Metadata> {
    let mut out = Vec::new();
    let Ok(reader) = mcap::read::LinearReader::new_with_options(
        bytes,
        enumset::enum_set!(Options::IgnoreEndMagic),
    ) else {
        return out;
    };
    for r in reader {
        match r {
            Ok(Record::Metadata(m)) => out.push(m),
            Ok(_) => {}
            Err(_) => break,
        }
    }
    out
}

/// One topic of a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Schema encoding.
    pub schema_encoding: String,
    /// Message encoding.
    pub message_encoding: String,
    /// Messages.
    pub count: u64,
}

/// What `info` reports.
#[derive(Debug, Clone)]
pub struct FileInfo {
    /// Topics.
    pub topics: Vec<TopicInfo>,
    /// Messages.
    pub messages: u64,
    /// First and last log_time, ns.
    pub time_range_ns: Option<(u64, u64)>,
    /// Metadata records.
    pub metadata: Vec<Metadata>,
    /// No summary section: the writer did not finish (read by streaming instead).
    pub truncated: bool,
    /// Why the stream ended early, if it did.
    pub stream_error: Option<String>,
    /// Chunks (from the summary).
    pub chunks: Option<u32>,
}

/// Read what a file holds.
pub fn info(path: &Path) -> Result<FileInfo, ReadError> {
    let bytes = read_file(path)?;
    if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
        return Err(ReadError::Format {
            path: path.to_path_buf(),
            detail: "no MCAP magic at the start".into(),
        });
    }
    let summary = mcap::Summary::read(&bytes).ok().flatten();
    let metadata = stream_metadata(&bytes);
    match summary {
        Some(s) if s.stats.is_some() => {
            let stats = s.stats.as_ref().expect("checked");
            let mut topics: Vec<TopicInfo> = s
                .channels
                .values()
                .map(|c| TopicInfo {
                    topic: c.topic.clone(),
                    schema: c
                        .schema
                        .as_ref()
                        .map(|x| x.name.clone())
                        .unwrap_or_default(),
                    schema_encoding: c
                        .schema
                        .as_ref()
                        .map(|x| x.encoding.clone())
                        .unwrap_or_default(),
                    message_encoding: c.message_encoding.clone(),
                    count: stats
                        .channel_message_counts
                        .get(&c.id)
                        .copied()
                        .unwrap_or(0),
                })
                .collect();
            topics.sort_by(|a, b| a.topic.cmp(&b.topic));
            Ok(FileInfo {
                topics,
                messages: stats.message_count,
                time_range_ns: (stats.message_count > 0)
                    .then_some((stats.message_start_time, stats.message_end_time)),
                metadata,
                truncated: false,
                stream_error: None,
                chunks: Some(stats.chunk_count),
            })
        }
        _ => {
            let (msgs, err) = stream_messages(&bytes);
            let mut by: BTreeMap<String, TopicInfo> = BTreeMap::new();
            for m in &msgs {
                by.entry(m.topic.clone())
                    .or_insert_with(|| TopicInfo {
                        topic: m.topic.clone(),
                        schema: m.schema.clone(),
                        schema_encoding: "jsonschema".into(),
                        message_encoding: "json".into(),
                        count: 0,
                    })
                    .count += 1;
            }
            let range = msgs
                .iter()
                .map(|m| m.log_time)
                .fold(None, |r: Option<(u64, u64)>, t| {
                    Some(r.map_or((t, t), |(a, b)| (a.min(t), b.max(t))))
                });
            Ok(FileInfo {
                topics: by.into_values().collect(),
                messages: msgs.len() as u64,
                time_range_ns: range,
                metadata,
                truncated: true,
                stream_error: err,
                chunks: None,
            })
        }
    }
}

impl FileInfo {
    /// A readable description.
    pub fn text(&self, path: &Path) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let _ = writeln!(s, "{}", path.display());
        if self.truncated {
            let _ = writeln!(
                s,
                "  the file has no summary section: it looks truncated (its writer was killed); read by streaming{}.\n  `puma-supervisor recover {} <out.mcap>` makes a valid file of it.",
                self.stream_error.as_ref().map(|e| format!(" up to: {e}")).unwrap_or_default(),
                path.display()
            );
        }
        let (a, b) = self.time_range_ns.unwrap_or((0, 0));
        let _ = writeln!(
            s,
            "  messages: {}{}, log time {:.3} s .. {:.3} s (duration {:.3} s)",
            self.messages,
            self.chunks
                .map(|c| format!(" in {c} chunks"))
                .unwrap_or_default(),
            a as f64 * 1e-9,
            b as f64 * 1e-9,
            (b - a) as f64 * 1e-9
        );
        let _ = writeln!(
            s,
            "  {:<26}{:<28}{:<22}{:>10}",
            "topic", "schema", "encoding", "messages"
        );
        for t in &self.topics {
            let _ = writeln!(
                s,
                "  {:<26}{:<28}{:<22}{:>10}",
                t.topic,
                t.schema,
                format!("{}/{}", t.message_encoding, t.schema_encoding),
                t.count
            );
        }
        for m in &self.metadata {
            let _ = writeln!(s, "  metadata {:?}:", m.name);
            for (k, v) in &m.metadata {
                let one_line = v.replace('\n', " ");
                let shown = if one_line.chars().count() > 100 {
                    format!(
                        "{}... ({} bytes)",
                        one_line.chars().take(100).collect::<String>(),
                        v.len()
                    )
                } else {
                    one_line
                };
                let _ = writeln!(s, "    {k}: {shown}");
            }
        }
        s
    }
}

/// What `recover` did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Recovered {
    /// Messages copied.
    pub messages: u64,
    /// Metadata records copied.
    pub metadata: u64,
    /// Whether the input was already complete.
    pub input_was_complete: bool,
}

/// Copy every readable message and metadata record of `input` into a new, valid `output`.
pub fn recover(input: &Path, output: &Path) -> Result<Recovered, ReadError> {
    let bytes = read_file(input)?;
    if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
        return Err(ReadError::Format {
            path: input.to_path_buf(),
            detail: "no MCAP magic at the start".into(),
        });
    }
    let complete = mcap::Summary::read(&bytes).ok().flatten().is_some();
    let file = std::fs::File::create_new(output).map_err(|source| ReadError::Io {
        path: output.to_path_buf(),
        source,
    })?;
    let werr = |e: mcap::McapError| ReadError::Format {
        path: output.to_path_buf(),
        detail: e.to_string(),
    };
    let mut out = Writer::new(BufWriter::new(file)).map_err(werr)?;
    let mut messages = 0;
    let lenient = mcap::sans_io::LinearReaderOptions::default().with_skip_end_magic(true);
    let reader = std::io::BufReader::new(std::io::Cursor::new(&bytes));
    for m in mcap::io::MessageReader::new_with_options(reader, lenient) {
        match m {
            Ok(msg) => {
                out.write(&msg).map_err(werr)?;
                messages += 1;
            }
            Err(_) => break,
        }
    }
    let metadata = stream_metadata(&bytes);
    for m in &metadata {
        out.write_metadata(m).map_err(werr)?;
    }
    out.finish().map_err(werr)?;
    Ok(Recovered {
        messages,
        metadata: metadata.len() as u64,
        input_was_complete: complete,
    })
}

#[derive(Deserialize)]
struct JointIn {
    position: f64,
    velocity: f64,
    #[serde(default)]
    acceleration: Option<f64>,
    #[serde(default)]
    effort: Option<f64>,
}

#[derive(Deserialize)]
struct JointStatesIn {
    joints: Vec<JointIn>,
}

#[derive(Deserialize)]
struct ControlIn {
    controller: String,
    voltage_received: bool,
    v_cmd: [Option<f64>; N_JOINTS],
    v_applied: [f64; N_JOINTS],
    saturated: [bool; N_JOINTS],
    sigma: [f64; N_JOINTS],
    u_eq: [f64; N_JOINTS],
    corrective: [f64; N_JOINTS],
    weight_norm: f64,
}

#[derive(Deserialize)]
struct TrackingIn {
    #[serde(default)]
    x_d: Option<[f64; 3]>,
}

#[derive(Deserialize)]
struct DisturbanceIn {
    d: [f64; N_JOINTS],
}

/// A `/timing` row (process runs), as the recorder wrote it.
pub type TimingIn = crate::mcap_log::TimingRow;

/// A run rebuilt from its recording.
#[derive(Debug, Clone)]
pub struct LoadedRun {
    /// Every tick's samples.
    pub record: RunRecord,
    /// The `run` metadata.
    pub metadata: BTreeMap<String, String>,
    /// `/timing` rows by tick (process runs).
    pub timing: Vec<TimingIn>,
    /// `/log` lines.
    pub log: Vec<(u64, u8, String)>,
    /// The file had no summary (a killed writer); the record stops at the last closed chunk.
    pub truncated: bool,
}

fn parse<'a, T: Deserialize<'a>>(path: &Path, m: &'a Msg) -> Result<T, ReadError> {
    serde_json::from_slice(&m.data).map_err(|e| ReadError::NotARun {
        path: path.to_path_buf(),
        detail: format!(
            "a {} message at log time {} ns does not have the expected fields: {e}",
            m.topic, m.log_time
        ),
    })
}

/// Rebuild the run record of a recording from the file alone.
pub fn load_run(path: &Path) -> Result<LoadedRun, ReadError> {
    let bytes = read_file(path)?;
    let complete = mcap::Summary::read(&bytes).ok().flatten().is_some();
    let metadata = stream_metadata(&bytes)
        .into_iter()
        .find(|m| m.name == "run")
        .map(|m| m.metadata)
        .ok_or_else(|| ReadError::NotARun {
            path: path.to_path_buf(),
            detail: "no `run` metadata record: not a puma-rt recording".into(),
        })?;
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
    let dt_ns = (dt_s * 1e9).round() as u64;
    let controller = match get("controller")?.as_str() {
        "smc" => ControllerKind::Smc,
        _ => ControllerKind::Ansmc,
    };
    let meta = RunMeta {
        scenario: get("scenario")?,
        controller,
        mode: get("mode")?,
        dt_s,
        seed: get("seed")?.parse().unwrap_or(0),
        cartesian: get("cartesian")? == "true",
    };
    let (msgs, _err) = stream_messages(&bytes);
    #[derive(Default)]
    struct Parts {
        tick: Option<Tick>,
        state: Option<State>,
        voltage: Option<Voltage>,
        have: u8,
    }

    let reference = puma_model::trajectory::ReferenceSample {
        q: puma_model::Vec6::zeros(),
        qd: puma_model::Vec6::zeros(),
        qdd: puma_model::Vec6::zeros(),
        cartesian: None,
    };
    let mut by: BTreeMap<u64, Parts> = BTreeMap::new();
    let mut timing = BTreeMap::new();
    let mut log = Vec::new();
    for m in &msgs {
        let seq = m.log_time.checked_div(dt_ns).unwrap_or(0);
        let p = by.entry(seq).or_default();
        let state = p.state.get_or_insert_with(|| State::zeroed(seq));
        let tick = p
            .tick
            .get_or_insert_with(|| Tick::new(seq, TickMode::Run, m.log_time, &reference));
        match m.topic.as_str() {
            "/joint_states" => {
                let j: JointStatesIn = parse(path, m)?;
                for (i, x) in j.joints.iter().take(N_JOINTS).enumerate() {
                    state.q[i] = x.position;
                    state.qd[i] = x.velocity;
                    state.tau_motor[i] = x.effort.unwrap_or(0.0);
                }
                p.have |= 1;
            }
            "/joint_states/desired" => {
                let j: JointStatesIn = parse(path, m)?;
                for (i, x) in j.joints.iter().take(N_JOINTS).enumerate() {
                    tick.q_d[i] = x.position;
                    tick.qd_d[i] = x.velocity;
                    tick.qdd_d[i] = x.acceleration.unwrap_or(0.0);
                }
                p.have |= 2;
            }
            "/control" => {
                let c: ControlIn = parse(path, m)?;
                state.v_applied = c.v_applied;
                state.saturated_mask =
                    c.saturated
                        .iter()
                        .enumerate()
                        .fold(0, |a, (i, s)| if *s { a | (1 << i) } else { a });
                if c.voltage_received {
                    let kind = if c.controller == "smc" {
                        ControllerKind::Smc
                    } else {
                        ControllerKind::Ansmc
                    };
                    let mut v = Voltage::zeroed(seq, kind);
                    v.v = c.v_cmd.map(|x| x.unwrap_or(f64::NAN));
                    v.sigma = c.sigma;
                    v.u_eq = c.u_eq;
                    v.corrective = c.corrective;
                    v.weight_norm = c.weight_norm;
                    p.voltage = Some(v);
                }
                p.have |= 4;
            }
            "/tracking" => {
                let t: TrackingIn = parse(path, m)?;
                if let Some(x) = t.x_d {
                    tick.x_d = x;
                    tick.flags |= TICK_FLAG_CARTESIAN;
                }
                p.have |= 8;
            }
            "/plant/disturbance" => {
                let d: DisturbanceIn = parse(path, m)?;
                state.disturbance = d.d;
                p.have |= 16;
            }
            "/timing" => {
                timing.insert(seq, parse::<TimingIn>(path, m)?);
            }
            "/log" => {
                #[derive(Deserialize)]
                struct L {
                    level: u8,
                    message: String,
                }
                let l: L = parse(path, m)?;
                log.push((seq, l.level, l.message));
            }
            _ => {}
        }
    }
    let mut record = RunRecord::with_capacity(meta, by.len());
    for (seq, p) in by {
        // A tick counts when all five per-tick topics are there (the last one of a killed run
        // may be cut off).
        if p.have != 31 {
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
        });
    }
    let _ = JOINT_NAMES;
    Ok(LoadedRun {
        timing: record
            .ticks
            .iter()
            .filter_map(|t| timing.get(&t.tick.seq).copied())
            .collect(),
        record,
        metadata,
        log,
        truncated: !complete,
    })
}
