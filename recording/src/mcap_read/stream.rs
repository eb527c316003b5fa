//! The file read as a stream, from its start, in one forward pass over a buffered reader
//! ([`Records`]: every message and metadata record up to the first unreadable record, which is
//! how a truncated file, a killed writer's, is read too), and the summary section read by
//! seeking to the footer ([`read_summary`], [`summary_metadata`]), without touching the chunks.
//!
//! Memory is bounded by the largest chunk (the reader decompresses one chunk at a time), never
//! by the file.

use super::ReadError;
use mcap::records::{Metadata, MetadataIndex, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use mcap::{Channel, McapError};
use std::borrow::Cow;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;
use std::sync::Arc;

/// The buffer of the forward pass over a file.
const READ_BUFFER: usize = 256 * 1024;

/// The file, opened (an I/O error names it).
pub(super) fn open(path: &Path) -> Result<File, ReadError> {
    File::open(path).map_err(|source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// An error unless the file starts with the MCAP magic (read from its start; the file is left
/// positioned anywhere).
pub(super) fn check_magic(path: &Path, file: &mut File) -> Result<(), ReadError> {
    let mut head = [0u8; 8];
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    file.seek(SeekFrom::Start(0)).map_err(io)?;
    let mut got = 0;
    while got < head.len() {
        match file.read(&mut head[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(io(e)),
        }
    }
    if got < 8 || head != *mcap::MAGIC {
        return Err(ReadError::Format {
            path: path.to_path_buf(),
            detail: "no MCAP magic at the start".into(),
        });
    }
    Ok(())
}

/// The summary section of the file, read by seeking to its footer (`None`: the file has none,
/// or no readable footer — a truncated file). What [`mcap::Summary::read`] gives for the whole
/// file in memory, with only the footer and the summary section read.
pub(super) fn read_summary(file: &mut File) -> Option<mcap::Summary> {
    let size = file.metadata().ok()?.len();
    let mut reader =
        SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(size));
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            SummaryReadEvent::ReadRequest(n) => {
                let read = read_retrying(file, reader.insert(n)).ok()?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).ok()?;
                reader.notify_seeked(pos);
            }
        }
    }
    reader.finish()
}

/// The metadata records the summary indexes, in file order, each read by seeking to it (`None`
/// if the summary indexes none, or one cannot be read: the caller streams the file instead).
pub(super) fn summary_metadata(file: &mut File, summary: &mcap::Summary) -> Option<Vec<Metadata>> {
    if summary.metadata_indexes.is_empty() {
        return None;
    }
    let mut indexes = summary.metadata_indexes.clone();
    indexes.sort_by_key(|i| i.offset);
    let mut out = Vec::with_capacity(indexes.len());
    for index in &indexes {
        let len = usize::try_from(index.length).ok()?;
        let mut buf = vec![0u8; len];
        file.seek(SeekFrom::Start(index.offset)).ok()?;
        file.read_exact(&mut buf).ok()?;
        let at_start = MetadataIndex {
            offset: 0,
            length: index.length,
            name: index.name.clone(),
        };
        out.push(mcap::read::metadata(&buf, &at_start).ok()?);
    }
    Some(out)
}

/// `read` retried on `Interrupted`.
fn read_retrying(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    loop {
        match r.read(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            other => return other,
        }
    }
}

/// One record of the forward pass: a message (its channel, log time and JSON payload, borrowed
/// from the reader's buffer) or a metadata record.
pub(super) enum Item<'a> {
    /// A message.
    Message {
        /// Its channel (topic, schema).
        channel: &'a Arc<Channel<'static>>,
        /// log_time, ns.
        log_time: u64,
        /// publish_time, ns.
        publish_time: u64,
        /// The message's sequence number.
        sequence: u32,
        /// The payload.
        data: &'a [u8],
    },
    /// A metadata record.
    Metadata(Metadata),
}

/// The forward pass over a file: the records of [`mcap::MessageStream`] (messages, linked to
/// their channels and schemas, with its checks) and the metadata records, in file order, read
/// through a bounded buffer; it stops at the data end record or at the first unreadable record.
pub(super) struct Records<R> {
    source: R,
    reader: LinearReader,
    channels: mcap::read::ChannelAccumulator<'static>,
    /// Why the stream ended early, once it did.
    end_error: Option<String>,
    done: bool,
}

impl Records<BufReader<File>> {
    /// The pass over `file` from its start.
    pub(super) fn of_file(path: &Path, mut file: File) -> Result<Self, ReadError> {
        file.seek(SeekFrom::Start(0))
            .map_err(|source| ReadError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(Records::new(BufReader::with_capacity(READ_BUFFER, file)))
    }
}

impl<R: Read> Records<R> {
    /// The pass over `source`, which starts with the MCAP magic.
    pub(super) fn new(source: R) -> Self {
        Records {
            source,
            reader: LinearReader::new_with_options(
                LinearReaderOptions::default().with_skip_end_magic(true),
            ),
            channels: Default::default(),
            end_error: None,
            done: false,
        }
    }

    /// Why the stream ended before the data end record, if it did.
    pub(super) fn end_error(&self) -> Option<&str> {
        self.end_error.as_deref()
    }

    /// Hand every record to `f`, in file order, until the end, the first unreadable record
    /// (then [`Records::end_error`] says why) or the first error of `f` (returned).
    pub(super) fn for_each<E>(
        &mut self,
        mut f: impl FnMut(Item<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        while !self.done {
            let Some(event) = self.reader.next_event() else {
                self.done = true;
                break;
            };
            let (opcode, data) = match event {
                Err(e) => {
                    self.stop(e);
                    break;
                }
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    match read_retrying(&mut self.source, self.reader.insert(need)) {
                        Ok(n) => self.reader.notify_read(n),
                        Err(e) => self.stop(e.into()),
                    }
                    continue;
                }
                Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
            };
            let record = match mcap::parse_record(opcode, data) {
                Ok(r) => r,
                Err(e) => {
                    self.stop(e);
                    break;
                }
            };
            let linked = match record {
                Record::Schema { header, data } => self
                    .channels
                    .add_schema(header, Cow::Owned(data.into_owned())),
                Record::Channel(chan) => self.channels.add_channel(chan),
                Record::Message { header, data } => {
                    let Some(channel) = self.channels.get(header.channel_id) else {
                        let e = McapError::UnknownChannel(header.sequence, header.channel_id);
                        self.stop(e);
                        break;
                    };
                    f(Item::Message {
                        channel: &channel,
                        log_time: header.log_time,
                        publish_time: header.publish_time,
                        sequence: header.sequence,
                        data: &data,
                    })?;
                    Ok(())
                }
                Record::Metadata(m) => {
                    f(Item::Metadata(m))?;
                    Ok(())
                }
                Record::DataEnd(_) => {
                    self.done = true;
                    Ok(())
                }
                _ => Ok(()),
            };
            if let Err(e) = linked {
                self.stop(e);
            }
        }
        Ok(())
    }

    /// The stream ended (as [`Records::for_each_piped`] found), early because of `error` if
    /// there is one.
    pub(super) fn end(&mut self, error: Option<String>) {
        self.end_error = error;
        self.done = true;
    }

    fn stop(&mut self, e: McapError) {
        self.end_error = Some(e.to_string());
        self.done = true;
    }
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

/// Every message of a file in memory, in file order, stopping at the first unreadable record (a
/// killed writer's open chunk). Returns the messages and, if the stream ended early, why. (The
/// commands stream the file instead; this is for tests and benchmarks of small files.)
pub fn stream_messages(bytes: &[u8]) -> (Vec<Msg>, Option<String>) {
    let mut out = Vec::new();
    let mut records = Records::new(bytes);
    let _ = records.for_each(|item| {
        if let Item::Message {
            channel,
            log_time,
            data,
            ..
        } = item
        {
            out.push(Msg {
                topic: channel.topic.clone(),
                schema: channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                log_time,
                data: data.to_vec(),
            });
        }
        Ok::<(), ()>(())
    });
    let err = records.end_error().map(str::to_string);
    (out, err)
}

/// Every metadata record readable from the start of a file in memory.
pub fn stream_metadata(bytes: &[u8]) -> Vec<Metadata> {
    let mut out = Vec::new();
    let _ = Records::new(bytes).for_each(|item| {
        if let Item::Metadata(m) = item {
            out.push(m);
        }
        Ok::<(), ()>(())
    });
    out
}
