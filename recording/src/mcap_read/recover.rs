//! `recover`: a valid file from a truncated one, every complete chunk kept ([`recover`]), copied
//! in one forward pass.

use super::stream::{check_magic, open, read_summary, Item, Records};
use super::ReadError;
use mcap::Writer;
use std::borrow::Cow;
use std::io::BufWriter;
use std::path::Path;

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

/// Copy every readable message and metadata record of `input` into a new, valid `output`
/// (the messages in file order, then the metadata records).
pub fn recover(input: &Path, output: &Path) -> Result<Recovered, ReadError> {
    let mut file = open(input)?;
    check_magic(input, &mut file)?;
    let complete = read_summary(&mut file).is_some();
    let out_file = std::fs::File::create_new(output).map_err(|source| ReadError::Io {
        path: output.to_path_buf(),
        source,
    })?;
    let werr = |e: mcap::McapError| ReadError::Format {
        path: output.to_path_buf(),
        detail: e.to_string(),
    };
    let mut out = Writer::new(BufWriter::new(out_file)).map_err(werr)?;
    let mut messages = 0;
    let mut metadata = Vec::new();
    Records::of_file(input, file)?.for_each(|item| {
        match item {
            Item::Message {
                channel,
                log_time,
                publish_time,
                sequence,
                data,
            } => {
                out.write(&mcap::Message {
                    channel: channel.clone(),
                    sequence,
                    log_time,
                    publish_time,
                    data: Cow::Borrowed(data),
                })
                .map_err(werr)?;
                messages += 1;
            }
            Item::Metadata(m) => metadata.push(m),
        }
        Ok::<(), ReadError>(())
    })?;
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
