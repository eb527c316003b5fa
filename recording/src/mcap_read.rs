//! Reading `run.mcap` back: `info` (topics, schemas, counts, duration, metadata), `recover` (a
//! valid file from a truncated one, every complete chunk kept) and the run record rebuilt from
//! the file alone, for `review`.

use crate::mcap_log::JOINT_NAMES;
use mcap::read::Options;
use mcap::records::{Metadata, Record};
use mcap::Writer;
use puma_messages::{ControllerKind, State, Tick, TickMode, Voltage, TICK_FLAG_CARTESIAN};
use puma_model::N_JOINTS;
use puma_record::coverage::{Coverage, TickSpan};
use puma_record::log::INCOMPLETE_LINE;
use puma_record::record::{RunMeta, RunRecord, TickRecord};
use puma_record::timing::TimingRow;
use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet};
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
    /// Recordings with replay data (`replay_format` 1 and later).
    #[serde(default)]
    tick_mode: Option<String>,
    #[serde(default)]
    applied_voltage_seq: Option<u64>,
    #[serde(default)]
    state_flags: Option<u32>,
}

/// A `/voltage` message.
#[derive(Deserialize)]
struct VoltageIn {
    seq: u64,
    controller: String,
    withheld: bool,
    v: [Option<f64>; N_JOINTS],
    sigma: [Option<f64>; N_JOINTS],
    u_eq: [Option<f64>; N_JOINTS],
    corrective: [Option<f64>; N_JOINTS],
    weight_norm: f64,
    compute_us: f64,
}

/// The kind a recording names (recordings older than the names' list were ANSMC or SMC).
fn controller_kind(name: &str) -> ControllerKind {
    ControllerKind::from_name(name).unwrap_or(ControllerKind::Ansmc)
}

impl VoltageIn {
    fn voltage(&self) -> Voltage {
        let nan = |a: &[Option<f64>; N_JOINTS]| a.map(|x| x.unwrap_or(f64::NAN));
        let mut v = Voltage::zeroed(self.seq, controller_kind(&self.controller));
        if self.withheld {
            v.flags = puma_messages::VOLTAGE_FLAG_WITHHELD;
        }
        v.v = nan(&self.v);
        v.sigma = nan(&self.sigma);
        v.u_eq = nan(&self.u_eq);
        v.corrective = nan(&self.corrective);
        v.weight_norm = self.weight_norm;
        v.compute_ns = (self.compute_us * 1000.0).round() as u64;
        v
    }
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

/// The `/log` line the writer adds for every supervisor skip (`LogRecord::Skipped`).
const SKIP_LINE: &str = "release more than a period late: ";
/// The `/log` line the writer adds for every deadline miss (`LogRecord::Miss`).
const MISS_LINE: &str = "deadline miss: voltage ";
/// The `/log` line a re-simulation adds for the ticks the recorded plant never answered (the
/// pattern it imposed): missing from its recording, not a loss of it.
pub const NOT_ANSWERED_LINE: &str = "not answered, as in the recorded run: ";

/// A run rebuilt from its recording.
#[derive(Debug, Clone)]
pub struct LoadedRun {
    /// Every tick's samples.
    pub record: RunRecord,
    /// The `run` metadata.
    pub metadata: BTreeMap<String, String>,
    /// Every `/timing` row, with its tick, in tick order (process runs): the ticks of `record`
    /// and the released ticks whose state never came.
    pub timing: Vec<(u64, TimingRow)>,
    /// `/log` lines.
    pub log: Vec<(u64, u8, String)>,
    /// The file had no summary (a killed writer); the record stops at the last closed chunk.
    pub truncated: bool,
    /// What the recording covers of the run's ticks.
    pub coverage: Coverage,
    /// The run's own (deadline misses, skipped ticks), from its `run_result` metadata (process
    /// runs that finished their file).
    pub run_counts: Option<(u64, u64)>,
    /// Every `/voltage` sample, in the order the supervisor received them (empty in recordings
    /// made before `replay_format` 1).
    pub voltages: Vec<Voltage>,
}

/// Disjoint, sorted half-open tick ranges.
#[derive(Debug, Default)]
struct Ranges(BTreeMap<u64, u64>);

impl Ranges {
    fn add(&mut self, first: u64, end: u64) {
        if end <= first {
            return;
        }
        let (mut a, mut b) = (first, end);
        // Absorb every range that overlaps or touches [a, b).
        let touching: Vec<(u64, u64)> = self
            .0
            .range(..=b)
            .rev()
            .take_while(|(_, &e)| e >= a)
            .map(|(&s, &e)| (s, e))
            .collect();
        for (s, e) in touching {
            self.0.remove(&s);
            a = a.min(s);
            b = b.max(e);
        }
        self.0.insert(a, b);
    }

    fn contains(&self, t: u64) -> bool {
        self.0.range(..=t).next_back().is_some_and(|(_, &e)| t < e)
    }

    /// Ticks of [first, end) in these ranges.
    fn count_in(&self, first: u64, end: u64) -> u64 {
        self.0
            .range(..end)
            .rev()
            .take_while(|(_, &e)| e > first)
            .map(|(&s, &e)| e.min(end).saturating_sub(s.max(first)))
            .sum()
    }

    /// The parts of [first, end) outside these ranges.
    fn outside(&self, first: u64, end: u64, out: &mut Vec<(u64, u64)>) {
        let mut at = first;
        // From the range that holds `first`, if one does.
        let from = self
            .0
            .range(..=first)
            .next_back()
            .map_or(first, |(&s, _)| s);
        for (&s, &e) in self.0.range(from..end.max(from)) {
            if e <= at {
                continue;
            }
            if s > at {
                out.push((at, s));
            }
            at = at.max(e);
        }
        if at < end {
            out.push((at, end));
        }
    }

    /// The parts of [first, end) in these ranges.
    fn inside(&self, first: u64, end: u64, out: &mut Vec<(u64, u64)>) {
        let mut outside = Vec::new();
        self.outside(first, end, &mut outside);
        let mut at = first;
        for (a, b) in outside.into_iter().chain(std::iter::once((end, end))) {
            if a > at {
                out.push((at, a));
            }
            at = b;
        }
    }

    fn spans(&self, dt_s: f64) -> Vec<TickSpan> {
        self.0
            .iter()
            .map(|(&s, &e)| TickSpan {
                first_tick: s,
                ticks: e - s,
                // Divided (correctly rounded): 4.076, not 4.0760000000000005.
                t_s: (s as f64 * (dt_s * 1e9).round()) / 1e9,
            })
            .collect()
    }
}

/// `(first, count)` of a writer's skip line: "release more than a period late: N tick(s)
/// skipped from tick F".
fn skip_line(text: &str) -> Option<(u64, u64)> {
    let rest = text.strip_prefix(SKIP_LINE)?;
    let count = rest.split_whitespace().next()?.parse().ok()?;
    let first = rest.split_whitespace().next_back()?.parse().ok()?;
    Some((first, count))
}

/// The tick of a writer's deadline-miss line: "deadline miss: voltage K did not reach ...".
fn miss_line(text: &str) -> Option<u64> {
    text.strip_prefix(MISS_LINE)?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// The ticks "between ticks A and B" of a run's "recording incomplete" line: the first and the
/// last tick whose records its writer's queue dropped.
fn not_answered_line(text: &str) -> Option<(u64, u64)> {
    let rest = text.strip_prefix(NOT_ANSWERED_LINE)?;
    let (count, rest) = rest.split_once(" tick(s) from tick ")?;
    Some((rest.trim().parse().ok()?, count.parse().ok()?))
}

fn incomplete_line(text: &str) -> Option<(u64, u64)> {
    let rest = text.strip_prefix(INCOMPLETE_LINE)?;
    let span = &rest[rest.find("between ticks ")? + "between ticks ".len()..];
    let mut words = span.split_whitespace();
    let first = words.next()?.parse().ok()?;
    let last = words.nth(1)?.parse().ok()?;
    Some((first, last))
}

/// What the recording covers. `recorded`: the complete ticks, ascending; `rows`: every
/// `/timing` row by tick; `last`: the last tick the run had, if known (else the last recorded
/// one); `lossy`: records were dropped but the recording does not say of which ticks.
fn coverage(
    recorded: &[u64],
    rows: &BTreeMap<u64, TimingRow>,
    log: &[(u64, u8, String)],
    last: Option<u64>,
    lossy: bool,
    dt_s: f64,
) -> Coverage {
    let mut skips = Ranges::default();
    // Ticks whose records may have been dropped.
    let mut dropped = Ranges::default();
    let mut logged_misses = BTreeSet::new();
    let mut unanswered = Ranges::default();
    for (_, _, text) in log {
        if let Some((first, count)) = not_answered_line(text) {
            unanswered.add(first, first.saturating_add(count));
        }
        if let Some((first, count)) = skip_line(text) {
            skips.add(first, first.saturating_add(count));
        }
        if let Some(k) = miss_line(text) {
            logged_misses.insert(k);
        }
        if let Some((first, last)) = incomplete_line(text) {
            dropped.add(first, last.saturating_add(1));
        }
    }
    if lossy && dropped.0.is_empty() {
        dropped.add(0, u64::MAX);
    }
    // A row accounts for the ticks between the tick written before it and itself: skipped
    // (their `/log` lines, or right before it if those were cut out of the file), never
    // answered (all of the others if none was lost on the way) and lost.
    for (&k, r) in rows {
        if r.answered == Some(false) {
            // A released tick whose state never came: its verdict says so.
            unanswered.add(k, k + 1);
        }
        let (Some(gap), Some(unans)) = (r.recording_gap_ticks, r.unanswered_ticks) else {
            // An older recording: `skipped_ticks` was every missing tick, skipped or not.
            continue;
        };
        let from = k.saturating_sub(r.skipped_ticks + gap + unans);
        let shown = skips.count_in(from, k);
        if shown < r.skipped_ticks {
            skips.add(k - (r.skipped_ticks - shown), k);
        }
        if unans > 0 && gap == 0 {
            unanswered.add(from, k);
        }
    }
    // A tick the supervisor logged as missed and whose records were not dropped: its state
    // never existed.
    for &k in &logged_misses {
        if !dropped.contains(k) {
            unanswered.add(k, k + 1);
        }
    }
    let Some(&last_recorded) = recorded.last() else {
        return Coverage {
            skipped: skips.spans(dt_s),
            deadline_misses: logged_misses.len() as u64,
            ..Coverage::default()
        };
    };
    let end = last.unwrap_or(0).max(last_recorded) + 1;
    let mut missing = Vec::new();
    let mut at = 0;
    for &k in recorded.iter().chain(std::iter::once(&end)) {
        if k > at {
            skips.outside(at, k, &mut missing);
        }
        at = k + 1;
    }
    let (mut gap_parts, mut unanswered_parts) = (Vec::new(), Vec::new());
    for &(a, b) in &missing {
        unanswered.outside(a, b, &mut gap_parts);
        unanswered.inside(a, b, &mut unanswered_parts);
    }
    let collect = |parts: Vec<(u64, u64)>| {
        let mut r = Ranges::default();
        for (a, b) in parts {
            r.add(a, b);
        }
        r
    };
    let gaps = collect(gap_parts);
    // The supervisor's own decisions, whether or not their ticks are in the recording.
    let mut misses = logged_misses;
    for (&k, r) in rows {
        let decided = match r.miss_undecided {
            Some(u) => !u,
            // An older recording decided with the next state it had: only trust it when the
            // next tick released is not in a gap.
            None => {
                let mut next = k + 1;
                while skips.contains(next) {
                    next += 1;
                }
                !gaps.contains(next)
            }
        };
        if r.miss && decided {
            misses.insert(k);
        }
    }
    Coverage {
        skipped: skips.spans(dt_s),
        unanswered: collect(unanswered_parts).spans(dt_s),
        gaps: gaps.spans(dt_s),
        deadline_misses: misses.len() as u64,
    }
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
    let all_metadata = stream_metadata(&bytes);
    // A completed run had every scheduled tick (released or skipped): its last ticks missing
    // from the recording are a gap too.
    let result = |key: &str| {
        all_metadata
            .iter()
            .find(|m| m.name == "run_result")
            .and_then(|m| m.metadata.get(key))
            .and_then(|o| serde_json::from_str::<serde_json::Value>(o).ok())
    };
    let completed = result("outcome").is_some_and(|o| o["status"] == "completed");
    let run_counts = result("timing")
        .and_then(|t| Some((t["deadline_misses"].as_u64()?, t["skipped_ticks"].as_u64()?)));
    let all_log_dropped = all_metadata
        .iter()
        .find(|m| m.name == "log")
        .and_then(|m| m.metadata.get("log_dropped"))
        .and_then(|n| n.parse::<u64>().ok())
        .unwrap_or(0);
    let metadata = all_metadata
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
    let controller = controller_kind(&get("controller")?);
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
    let mut voltages = Vec::new();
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
                    let kind = controller_kind(&c.controller);
                    let mut v = Voltage::zeroed(seq, kind);
                    v.v = c.v_cmd.map(|x| x.unwrap_or(f64::NAN));
                    v.sigma = c.sigma;
                    v.u_eq = c.u_eq;
                    v.corrective = c.corrective;
                    v.weight_norm = c.weight_norm;
                    p.voltage = Some(v);
                }
                if let Some(mode) = c.tick_mode.as_deref() {
                    tick.mode = match mode {
                        "hello" => TickMode::Hello,
                        "safe-stop" => TickMode::SafeStop,
                        "shutdown" => TickMode::Shutdown,
                        _ => TickMode::Run,
                    } as u32;
                }
                state.applied_voltage_seq = c.applied_voltage_seq.unwrap_or(puma_messages::NO_SEQ);
                state.flags = c.state_flags.unwrap_or(0);
                p.have |= 4;
            }
            "/voltage" => {
                let v: VoltageIn = parse(path, m)?;
                voltages.push(v.voltage());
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
                timing.insert(seq, parse::<TimingRow>(path, m)?);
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
            withheld: false,
        });
    }
    let _ = JOINT_NAMES;
    // The ticks whose command a fault withheld (the law ran all the same).
    let withheld: BTreeSet<u64> = voltages
        .iter()
        .filter(|v| !v.carries_voltage())
        .map(|v| v.seq)
        .collect();
    for t in record.ticks.iter_mut() {
        t.withheld = t.voltage.is_none() && withheld.contains(&t.tick.seq);
    }
    let recorded: Vec<u64> = record.ticks.iter().map(|t| t.tick.seq).collect();
    let last = metadata
        .get("ticks_scheduled")
        .and_then(|n| n.parse::<u64>().ok())
        .filter(|&n| complete && completed && n > 0)
        .map(|n| n - 1);
    // Records were dropped (the writer's count) but no line says of which ticks.
    let lossy = all_log_dropped > 0;
    let coverage = coverage(&recorded, &timing, &log, last, lossy, dt_s);
    Ok(LoadedRun {
        timing: timing.into_iter().collect(),
        record,
        metadata,
        log,
        truncated: !complete,
        coverage,
        run_counts,
        voltages,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_merge_and_split() {
        let mut r = Ranges::default();
        r.add(10, 20);
        r.add(30, 40);
        r.add(20, 25); // touches the first
        r.add(5, 6);
        assert_eq!(
            r.0.iter().map(|(&a, &b)| (a, b)).collect::<Vec<_>>(),
            [(5, 6), (10, 25), (30, 40)]
        );
        r.add(24, 31); // bridges two
        assert_eq!(
            r.0.iter().map(|(&a, &b)| (a, b)).collect::<Vec<_>>(),
            [(5, 6), (10, 40)]
        );
        assert!(r.contains(10) && r.contains(39) && !r.contains(40) && !r.contains(7));
        assert_eq!(r.count_in(0, 12), 3);
        let (mut out, mut inside) = (Vec::new(), Vec::new());
        r.outside(3, 45, &mut out);
        r.inside(3, 45, &mut inside);
        assert_eq!(out, [(3, 5), (6, 10), (40, 45)]);
        assert_eq!(inside, [(5, 6), (10, 40)]);
        out.clear();
        r.outside(12, 20, &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn the_writers_lines_parse() {
        assert_eq!(
            skip_line("release more than a period late: 13 tick(s) skipped from tick 918"),
            Some((918, 13))
        );
        assert_eq!(miss_line("deadline miss: voltage 1684 did not reach the plant before the next release (1 in a row); the last voltage is held"), Some(1684));
        assert_eq!(incomplete_line("recording incomplete: 7801 record(s) dropped because the writer fell behind, between ticks 4076 and 6029 (t = 4.076 s to 6.029 s)"), Some((4076, 6029)));
        assert_eq!(skip_line("run start: x"), None);
        assert_eq!(
            not_answered_line(&format!("{NOT_ANSWERED_LINE}8 tick(s) from tick 61")),
            Some((61, 8))
        );
    }
}
