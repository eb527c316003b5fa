//! The file read as a stream, from its start: every message ([`stream_messages`]) and every
//! metadata record ([`stream_metadata`]) up to the first unreadable record, which is how a
//! truncated file (a killed writer's) is read too.

use super::ReadError;
use mcap::read::Options;
use mcap::records::{Metadata, Record};
use std::path::Path;

/// The whole file (an I/O error names it).
pub(super) fn read_file(path: &Path) -> Result<Vec<u8>, ReadError> {
    std::fs::read(path).map_err(|source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// An error unless `bytes` start with the MCAP magic.
pub(super) fn check_magic(path: &Path, bytes: &[u8]) -> Result<(), ReadError> {
    if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
        return Err(ReadError::Format {
            path: path.to_path_buf(),
            detail: "no MCAP magic at the start".into(),
        });
    }
    Ok(())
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
