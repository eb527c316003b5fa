//! `recover`: a valid file from a truncated one, every complete chunk kept ([`recover`]).

use super::stream::{check_magic, read_file, stream_metadata};
use super::ReadError;
use mcap::Writer;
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

/// Copy every readable message and metadata record of `input` into a new, valid `output`.
pub fn recover(input: &Path, output: &Path) -> Result<Recovered, ReadError> {
    let bytes = read_file(input)?;
    check_magic(input, &bytes)?;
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
