//! The per-tick series of a re-run's figure, spilled to a temporary file as the recording is
//! read ([`Spill`]: the recorded and the re-run values of each sample; [`Series`]: one series)
//! and read back twice when the figure is drawn, so that memory stays flat whatever the length
//! of the recording.

use puma_model::N_JOINTS;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

/// One sample: the time (s), the recorded and the re-run values per joint.
pub type Pair = (f64, [f64; N_JOINTS], [f64; N_JOINTS]);

/// One sample of one series: the time (s) and the values per joint.
pub type Sample = (f64, [f64; N_JOINTS]);

/// Rows of `W` numbers written to, then read from, a temporary file (removed when dropped).
struct Rows<const W: usize> {
    path: PathBuf,
    out: Option<BufWriter<File>>,
    len: u64,
}

impl<const W: usize> Rows<W> {
    /// No row yet, in a new file of the system's temporary folder.
    fn new() -> std::io::Result<Self> {
        static N: AtomicU64 = AtomicU64::new(0);
        let path = std::env::temp_dir().join(format!(
            "puma-rerun-{}-{}.series",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let file = File::create_new(&path)?;
        Ok(Rows {
            path,
            out: Some(BufWriter::with_capacity(1 << 16, file)),
            len: 0,
        })
    }

    /// Add a row (after the last one).
    fn push(&mut self, row: [f64; W]) -> std::io::Result<()> {
        let Some(out) = self.out.as_mut() else {
            return Err(std::io::Error::other("the series was already read"));
        };
        for x in row {
            out.write_all(&x.to_le_bytes())?;
        }
        self.len += 1;
        Ok(())
    }

    /// Done writing: the file flushed.
    fn finish(&mut self) -> std::io::Result<()> {
        if let Some(mut out) = self.out.take() {
            out.flush()?;
        }
        Ok(())
    }

    /// The rows, from the first (after [`Rows::finish`]).
    fn read(&self) -> std::io::Result<impl Iterator<Item = std::io::Result<[f64; W]>>> {
        let mut input = BufReader::with_capacity(1 << 16, File::open(&self.path)?);
        let mut left = self.len;
        Ok(std::iter::from_fn(move || {
            if left == 0 {
                return None;
            }
            left -= 1;
            let mut row = [0.0f64; W];
            for x in &mut row {
                let mut b = [0u8; 8];
                if let Err(e) = input.read_exact(&mut b) {
                    left = 0;
                    return Some(Err(e));
                }
                *x = f64::from_le_bytes(b);
            }
            Some(Ok(row))
        }))
    }
}

impl<const W: usize> Drop for Rows<W> {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Numbers of a [`Pair`] row.
const PAIR_W: usize = 1 + 2 * N_JOINTS;
/// Numbers of a [`Sample`] row.
const SAMPLE_W: usize = 1 + N_JOINTS;

/// A series of [`Pair`]s being written to, then read from, a temporary file (removed when
/// dropped).
pub struct Spill(Rows<PAIR_W>);

impl Spill {
    /// A new, empty series in the system's temporary folder.
    pub fn new() -> std::io::Result<Self> {
        Rows::new().map(Spill)
    }

    /// Samples written.
    pub fn len(&self) -> u64 {
        self.0.len
    }

    /// No sample.
    pub fn is_empty(&self) -> bool {
        self.0.len == 0
    }

    /// Add a sample (after the last one).
    pub fn push(&mut self, (t, a, b): Pair) -> std::io::Result<()> {
        let mut row = [0.0; PAIR_W];
        for (r, x) in row.iter_mut().zip(std::iter::once(t).chain(a).chain(b)) {
            *r = x;
        }
        self.0.push(row)
    }

    /// Done writing: the file flushed.
    pub fn finish(&mut self) -> std::io::Result<()> {
        self.0.finish()
    }

    /// The samples, from the first (after [`Spill::finish`]).
    pub fn read(&self) -> std::io::Result<impl Iterator<Item = std::io::Result<Pair>>> {
        Ok(self.0.read()?.map(|r| {
            r.map(|row| {
                (
                    row[0],
                    std::array::from_fn(|j| row[1 + j]),
                    std::array::from_fn(|j| row[1 + N_JOINTS + j]),
                )
            })
        }))
    }
}

/// A series of [`Sample`]s being written to, then read from, a temporary file (removed when
/// dropped).
pub struct Series(Rows<SAMPLE_W>);

impl Series {
    /// A new, empty series in the system's temporary folder.
    pub fn new() -> std::io::Result<Self> {
        Rows::new().map(Series)
    }

    /// Samples written.
    pub fn len(&self) -> u64 {
        self.0.len
    }

    /// No sample.
    pub fn is_empty(&self) -> bool {
        self.0.len == 0
    }

    /// Add a sample (after the last one).
    pub fn push(&mut self, (t, v): Sample) -> std::io::Result<()> {
        let mut row = [t; SAMPLE_W];
        row[1..].copy_from_slice(&v);
        self.0.push(row)
    }

    /// Done writing: the file flushed.
    pub fn finish(&mut self) -> std::io::Result<()> {
        self.0.finish()
    }

    /// The samples, from the first (after [`Series::finish`]).
    pub fn read(&self) -> std::io::Result<impl Iterator<Item = std::io::Result<Sample>>> {
        Ok(self
            .0
            .read()?
            .map(|r| r.map(|row| (row[0], std::array::from_fn(|j| row[1 + j])))))
    }
}
