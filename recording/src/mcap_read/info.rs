//! `info`: what a file holds ([`FileInfo`]: topics, schemas, counts, duration, metadata), from
//! its summary section or, for a truncated file, by streaming it.

use super::stream::{check_magic, open, read_summary, summary_metadata, Item, Records};
use super::ReadError;
use mcap::records::Metadata;
use std::collections::BTreeMap;
use std::path::Path;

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

/// Read what a file holds: from its summary section and the metadata records it indexes
/// (seeking, without touching the chunks), or, for a file without one (truncated), by
/// streaming it once.
pub fn info(path: &Path) -> Result<FileInfo, ReadError> {
    let mut file = open(path)?;
    check_magic(path, &mut file)?;
    let summary = read_summary(&mut file);
    if let Some((s, stats)) = summary.as_ref().and_then(|s| Some((s, s.stats.as_ref()?))) {
        let metadata = match summary_metadata(&mut file, s) {
            Some(m) => m,
            None => by_streaming(path, file)?.metadata,
        };
        return Ok(from_summary(s, stats, metadata));
    }
    by_streaming(path, file)
}

/// What a finished file holds, from its summary section.
fn from_summary(
    s: &mcap::Summary,
    stats: &mcap::records::Statistics,
    metadata: Vec<Metadata>,
) -> FileInfo {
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
    FileInfo {
        topics,
        messages: stats.message_count,
        time_range_ns: (stats.message_count > 0)
            .then_some((stats.message_start_time, stats.message_end_time)),
        metadata,
        truncated: false,
        stream_error: None,
        chunks: Some(stats.chunk_count),
    }
}

/// What a file without a summary section (truncated) holds, read by streaming it once: the
/// messages counted by topic, the metadata records kept.
fn by_streaming(path: &Path, file: std::fs::File) -> Result<FileInfo, ReadError> {
    let mut by: BTreeMap<String, TopicInfo> = BTreeMap::new();
    let mut metadata = Vec::new();
    let mut messages = 0u64;
    let mut range: Option<(u64, u64)> = None;
    let mut records = Records::of_file(path, file)?;
    records.for_each(|item| {
        match item {
            Item::Metadata(m) => metadata.push(m),
            Item::Message {
                channel, log_time, ..
            } => {
                messages += 1;
                range = Some(range.map_or((log_time, log_time), |(a, b)| {
                    (a.min(log_time), b.max(log_time))
                }));
                if let Some(t) = by.get_mut(&channel.topic) {
                    t.count += 1;
                } else {
                    by.insert(
                        channel.topic.clone(),
                        TopicInfo {
                            topic: channel.topic.clone(),
                            schema: channel
                                .schema
                                .as_ref()
                                .map(|s| s.name.clone())
                                .unwrap_or_default(),
                            schema_encoding: "jsonschema".into(),
                            message_encoding: "json".into(),
                            count: 1,
                        },
                    );
                }
            }
        }
        Ok::<(), ReadError>(())
    })?;
    Ok(FileInfo {
        topics: by.into_values().collect(),
        messages,
        time_range_ns: range,
        metadata,
        truncated: true,
        stream_error: records.end_error().map(str::to_string),
        chunks: None,
    })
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
