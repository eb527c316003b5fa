//! The forward pass over a file on two threads ([`Records::for_each_piped`]): a second thread
//! reads the file, decompresses its chunks and splits them into records, and hands them over
//! in batches through a bounded channel to the caller's thread, which decodes them. Memory stays
//! flat: at most [`DEPTH`] batches wait, each about [`BATCH_BYTES`], and the caller's thread
//! hands the emptied ones back to be filled again.
//!
//! The caller sees exactly what [`Records::for_each`] shows it, in the same order, and the same
//! end: an error of the file counts only once the caller has taken every record before it (a
//! caller that stops earlier never meets it, as on one thread).

use super::stream::{Item, Records};
use mcap::records::Metadata;
use mcap::Channel;
use std::io::Read;
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::Arc;

/// Payload bytes of one batch, past which it is handed over.
const BATCH_BYTES: usize = 256 * 1024;
/// Records of one batch, past which it is handed over.
const BATCH_RECORDS: usize = 2048;
/// Full batches waiting for the caller's thread, at most.
const DEPTH: usize = 2;

/// One record in a batch.
enum Entry {
    /// A channel, before the first message of it in the batches.
    Channel(u16, Arc<Channel<'static>>),
    /// A message: its channel, times, sequence and payload (`start..end` of the batch's bytes).
    Message {
        channel: u16,
        log_time: u64,
        publish_time: u64,
        sequence: u32,
        start: usize,
        end: usize,
    },
    /// A metadata record.
    Metadata(Metadata),
    /// The end of the stream, and why it ended early, if it did.
    End(Option<String>),
}

/// Records handed over together.
#[derive(Default)]
struct Batch {
    entries: Vec<Entry>,
    bytes: Vec<u8>,
}

impl Batch {
    fn full(&self) -> bool {
        self.bytes.len() >= BATCH_BYTES || self.entries.len() >= BATCH_RECORDS
    }
}

impl<R: Read + Send> Records<R> {
    /// What [`Records::for_each`] does, with the file read and decompressed on a second thread
    /// while `f` runs on this one.
    pub(super) fn for_each_piped<E>(
        &mut self,
        mut f: impl FnMut(Item<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        let (full_tx, full_rx) = mpsc::sync_channel::<Batch>(DEPTH);
        let (empty_tx, empty_rx) = mpsc::channel::<Batch>();
        let mut end = None;
        let this = &mut *self;
        let result = std::thread::scope(|scope| {
            let feeder = std::thread::Builder::new()
                .name("mcap-read".into())
                .spawn_scoped(scope, move || this.feed(full_tx, empty_rx));
            let result = match feeder {
                Ok(_) => take(&full_rx, &empty_tx, &mut end, &mut f),
                Err(_) => return None,
            };
            // The feeder stops at its next hand-over once nothing takes its batches.
            drop(full_rx);
            Some(result)
        });
        match result {
            Some(result) => {
                self.end(end.flatten());
                result
            }
            // No second thread to be had: the pass on this one.
            None => self.for_each(f),
        }
    }

    /// The feeder: every record into batches, handed over as they fill, then the end.
    fn feed(&mut self, full: SyncSender<Batch>, empty: Receiver<Batch>) {
        let mut batch = Batch::default();
        let mut announced: Vec<bool> = Vec::new();
        let handed: Result<(), ()> = self.for_each(|item| {
            match item {
                Item::Message {
                    channel,
                    log_time,
                    publish_time,
                    sequence,
                    data,
                } => {
                    let id = channel.id;
                    if !announced.get(usize::from(id)).copied().unwrap_or(false) {
                        if announced.len() <= usize::from(id) {
                            announced.resize(usize::from(id) + 1, false);
                        }
                        announced[usize::from(id)] = true;
                        batch.entries.push(Entry::Channel(id, Arc::clone(channel)));
                    }
                    let start = batch.bytes.len();
                    batch.bytes.extend_from_slice(data);
                    batch.entries.push(Entry::Message {
                        channel: id,
                        log_time,
                        publish_time,
                        sequence,
                        start,
                        end: batch.bytes.len(),
                    });
                }
                Item::Metadata(m) => batch.entries.push(Entry::Metadata(m)),
            }
            if batch.full() {
                let next = empty.try_recv().unwrap_or_default();
                full.send(std::mem::replace(&mut batch, next))
                    .map_err(|_| ())?;
            }
            Ok(())
        });
        if handed.is_ok() {
            batch
                .entries
                .push(Entry::End(self.end_error().map(str::to_string)));
            let _ = full.send(batch);
        }
    }
}

/// The caller's side: every batch's records to `f`, in order, until the end (`end`: why the
/// stream ended early, if it did), or `f`'s first error.
fn take<E>(
    full: &Receiver<Batch>,
    empty: &mpsc::Sender<Batch>,
    end: &mut Option<Option<String>>,
    f: &mut impl FnMut(Item<'_>) -> Result<(), E>,
) -> Result<(), E> {
    let mut channels: Vec<Option<Arc<Channel<'static>>>> = Vec::new();
    while let Ok(mut batch) = full.recv() {
        for entry in batch.entries.drain(..) {
            match entry {
                Entry::Channel(id, c) => {
                    if channels.len() <= usize::from(id) {
                        channels.resize(usize::from(id) + 1, None);
                    }
                    channels[usize::from(id)] = Some(c);
                }
                Entry::Message {
                    channel,
                    log_time,
                    publish_time,
                    sequence,
                    start,
                    end,
                } => {
                    // Announced before its first message.
                    let Some(Some(channel)) = channels.get(usize::from(channel)) else {
                        continue;
                    };
                    f(Item::Message {
                        channel,
                        log_time,
                        publish_time,
                        sequence,
                        data: &batch.bytes[start..end],
                    })?;
                }
                Entry::Metadata(m) => f(Item::Metadata(m))?,
                Entry::End(e) => {
                    *end = Some(e);
                    return Ok(());
                }
            }
        }
        batch.bytes.clear();
        let _ = empty.send(batch);
    }
    Ok(())
}
