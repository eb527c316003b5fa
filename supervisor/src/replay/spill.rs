//! The per-tick series of a re-run's figure, spilled to a temporary file as the recording is
//! read ([`Spill`]) and read back twice when the figure is drawn, so that memory stays flat
//! whatever the length of the recording.

use puma_model::N_JOINTS;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

/// One sample: the time (s), the recorded and the re-run values per joint.
pub type Pair = (f64, [f64; N_JOINTS], [f64; N_JOINTS]);

/// Bytes of one sample in the file.
const SAMPLE_BYTES: usize = 8 * (1 + 2 * N_JOINTS);

/// A series being written to, then read from, a temporary file (removed when dropped).
pub struct Spill {
    path: PathBuf,
    out: Option<BufWriter<File>>,
    len: u64,
}

impl Spill {
    /// A new, empty series in the system's temporary folder.
    pub fn new() -> std::io::Result<Self> {
        static N: AtomicU64 = AtomicU64::new(0);
        let path = std::env::temp_dir().join(format!(
            "puma-rerun-{}-{}.series",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let file = File::create_new(&path)?;
        Ok(Spill {
            path,
            out: Some(BufWriter::with_capacity(1 << 16, file)),
            len: 0,
        })
    }

    /// Samples written.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// No sample.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Add a sample (after the last one).
    pub fn push(&mut self, (t, a, b): Pair) -> std::io::Result<()> {
        let Some(out) = self.out.as_mut() else {
            return Err(std::io::Error::other("the series was already read"));
        };
        let mut buf = [0u8; SAMPLE_BYTES];
        for (i, x) in std::iter::once(t).chain(a).chain(b).enumerate() {
            buf[8 * i..8 * i + 8].copy_from_slice(&x.to_le_bytes());
        }
        out.write_all(&buf)?;
        self.len += 1;
        Ok(())
    }

    /// Done writing: the file flushed.
    pub fn finish(&mut self) -> std::io::Result<()> {
        if let Some(mut out) = self.out.take() {
            out.flush()?;
        }
        Ok(())
    }

    /// The samples, from the first (after [`Spill::finish`]).
    pub fn read(&self) -> std::io::Result<impl Iterator<Item = std::io::Result<Pair>>> {
        let mut input = BufReader::with_capacity(1 << 16, File::open(&self.path)?);
        let mut left = self.len;
        Ok(std::iter::from_fn(move || {
            if left == 0 {
                return None;
            }
            left -= 1;
            let mut buf = [0u8; SAMPLE_BYTES];
            if let Err(e) = input.read_exact(&mut buf) {
                left = 0;
                return Some(Err(e));
            }
            let x = |i: usize| {
                let mut b = [0u8; 8];
                b.copy_from_slice(&buf[8 * i..8 * i + 8]);
                f64::from_le_bytes(b)
            };
            let a = std::array::from_fn(|j| x(1 + j));
            let b = std::array::from_fn(|j| x(1 + N_JOINTS + j));
            Some(Ok((x(0), a, b)))
        }))
    }
}

impl Drop for Spill {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}
