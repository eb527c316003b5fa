//! `results.csv`: its header, the rows written so that they read back bit for bit, and the
//! reading back.

use super::row::{num, worst};
use super::{Metrics, Row, Status};
use puma_model::N_JOINTS;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

/// The header of `results.csv`.
pub fn header(c: &[String]) -> Vec<String> {
    let mut h: Vec<String> = ["index", "controller"].map(String::from).to_vec();
    h.extend(c.iter().cloned());
    h.extend(
        [
            "status",
            "worst_rms_rad",
            "worst_max_rad",
            "cartesian_rms_mm",
            "peak_abs_v",
            "energy_v2s",
            "total_variation_v_per_s",
            "saturated_fraction",
            "ticks",
        ]
        .map(String::from),
    );
    for name in ["rms_rad", "max_rad", "peak_abs_v", "saturated_fraction"] {
        for j in 1..=N_JOINTS {
            h.push(format!("{name}_{j}"));
        }
    }
    h
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The header line of `results.csv` with the varied `columns` (and its `\n`).
pub fn header_line(columns: &[String]) -> String {
    let mut out = header(columns)
        .iter()
        .map(|h| csv_field(h))
        .collect::<Vec<_>>()
        .join(",");
    out.push('\n');
    out
}

/// The line of row `r` in `results.csv` (and its `\n`).
pub fn row_line(r: &Row) -> String {
    let mut f: Vec<String> = vec![r.index.to_string(), r.controller.clone()];
    f.extend(r.values.iter().map(|v| csv_field(v)));
    f.push(r.status.name().to_string());
    match &r.summary {
        Some(m) => {
            f.push(num(m.worst_rms()));
            f.push(num(m.worst_max()));
            f.push(m.cartesian_rms_mm.map(num).unwrap_or_default());
            f.push(num(worst(&m.peak_abs_v)));
            f.push(num(m.energy_v2s));
            f.push(num(m.total_variation_v_per_s));
            f.push(num(worst(&m.saturated_fraction)));
            f.push(m.ticks.to_string());
            for a in [&m.rms_rad, &m.max_rad, &m.peak_abs_v, &m.saturated_fraction] {
                f.extend(a.iter().map(|x| num(*x)));
            }
        }
        None => f.extend(std::iter::repeat_n(String::new(), 8 + 4 * N_JOINTS)),
    }
    let mut line = f.join(",");
    line.push('\n');
    line
}

/// `results.csv` of `rows` (sorted by index) with the varied `columns`, in memory (what
/// [`CsvWriter`] writes row by row).
pub fn csv(columns: &[String], rows: &[Row]) -> String {
    let mut out = header_line(columns);
    for r in rows {
        out.push_str(&row_line(r));
    }
    out
}

/// `results.csv` written row by row: into `results.csv.tmp` beside it, renamed over
/// `results.csv` by [`CsvWriter::finish`] (synced first); dropped unfinished (an error), the
/// temporary file is removed. Memory: one row.
pub struct CsvWriter {
    path: PathBuf,
    tmp: PathBuf,
    out: Option<BufWriter<File>>,
}

impl CsvWriter {
    /// Start `path` with the header of the varied `columns`.
    pub fn create(path: &Path, columns: &[String]) -> std::io::Result<Self> {
        let tmp = path.with_extension(format!(
            "{}.tmp",
            path.extension().and_then(|e| e.to_str()).unwrap_or("")
        ));
        let mut w = CsvWriter {
            path: path.to_path_buf(),
            tmp: tmp.clone(),
            out: Some(BufWriter::new(File::create(&tmp)?)),
        };
        w.write_text(&header_line(columns))?;
        Ok(w)
    }

    fn write_text(&mut self, text: &str) -> std::io::Result<()> {
        match &mut self.out {
            Some(o) => o.write_all(text.as_bytes()),
            None => Err(std::io::Error::other("results.csv already finished")),
        }
    }

    /// Append row `r` (rows come in index order).
    pub fn write(&mut self, r: &Row) -> std::io::Result<()> {
        self.write_text(&row_line(r))
    }

    /// Flush, sync and rename the file into place.
    pub fn finish(mut self) -> std::io::Result<()> {
        let Some(o) = self.out.take() else {
            return Ok(());
        };
        let f = o.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&self.tmp, &self.path)
    }
}

impl Drop for CsvWriter {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Split a CSV line (the fields `csv_field` writes).
fn split_csv(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(ch) = chars.next() {
        match ch {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(ch),
        }
    }
    out.push(cur);
    out
}

/// `results.csv` read back row by row, from any reader (a file: [`RowReader::open`]); memory:
/// one line.
pub struct RowReader<R> {
    lines: std::io::Lines<R>,
    file: PathBuf,
    head: Vec<String>,
    status_at: usize,
    /// The line last read (1: the header).
    line: usize,
}

impl RowReader<BufReader<File>> {
    /// Open `results.csv` at `path` and read its header.
    pub fn open(path: &Path) -> Result<Self, String> {
        let f = File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
        RowReader::new(BufReader::new(f), path)
    }
}

impl<R: BufRead> RowReader<R> {
    /// Read the header of `results.csv` from `r` (`file` names it in errors).
    pub fn new(r: R, file: &Path) -> Result<Self, String> {
        let mut lines = r.lines();
        let bad = |what: String| format!("{}: line 1: {what}", file.display());
        let first = lines
            .next()
            .ok_or_else(|| bad("empty".into()))?
            .map_err(|e| bad(e.to_string()))?;
        let head = split_csv(&first);
        let status_at = head.iter().position(|h| h == "status").ok_or_else(|| {
            bad("no `status` column: not a results.csv of puma-supervisor sweep".into())
        })?;
        let me = RowReader {
            lines,
            file: file.to_path_buf(),
            status_at,
            line: 1,
            head,
        };
        if me.head != header(&me.columns()) {
            return Err(bad("the header is not that of puma-supervisor sweep".into()));
        }
        Ok(me)
    }

    /// The varied columns.
    pub fn columns(&self) -> Vec<String> {
        self.head[2..self.status_at].to_vec()
    }

    /// The file, as named in errors.
    pub fn file(&self) -> &Path {
        &self.file
    }

    /// The line last read (1: the header).
    pub fn line(&self) -> usize {
        self.line
    }

    /// The next row; `None` at the end.
    pub fn next_row(&mut self) -> Option<Result<Row, String>> {
        let line = self.lines.next()?;
        self.line += 1;
        Some(
            line.map_err(|e| format!("{}: line {}: {e}", self.file.display(), self.line))
                .and_then(|l| self.parse(&l)),
        )
    }

    /// Row `line` of the file.
    fn parse(&self, line: &str) -> Result<Row, String> {
        let n = self.line;
        let bad = |what: String| format!("{}: line {n}: {what}", self.file.display());
        let f = split_csv(line);
        if f.len() != self.head.len() {
            return Err(bad(format!(
                "{} fields, {} expected",
                f.len(),
                self.head.len()
            )));
        }
        let index = f[0]
            .parse()
            .map_err(|_| bad(format!("index {:?} is not an integer", f[0])))?;
        let status_at = self.status_at;
        let status = Status::parse(&f[status_at])
            .ok_or_else(|| bad(format!("status {:?} unknown", f[status_at])))?;
        let summary = metrics(&f[status_at + 1..]).map_err(bad)?;
        Ok(Row {
            index,
            controller: f[1].clone(),
            values: f[2..status_at].to_vec(),
            status,
            summary,
        })
    }
}

/// The metrics of a row: its fields after the status (`None`: empty, a run not run).
fn metrics(m: &[String]) -> Result<Option<Metrics>, String> {
    let x = |s: &str| -> Result<f64, String> {
        s.parse::<f64>()
            .map_err(|_| format!("{s:?} is not a number"))
    };
    let joints = |k: usize| -> Result<[f64; N_JOINTS], String> {
        let mut a = [0.0; N_JOINTS];
        for (j, v) in a.iter_mut().enumerate() {
            *v = x(&m[8 + k * N_JOINTS + j])?;
        }
        Ok(a)
    };
    if m[0].is_empty() {
        return Ok(None);
    }
    Ok(Some(Metrics {
        rms_rad: joints(0)?,
        max_rad: joints(1)?,
        cartesian_rms_mm: if m[2].is_empty() {
            None
        } else {
            Some(x(&m[2])?)
        },
        peak_abs_v: joints(2)?,
        saturated_fraction: joints(3)?,
        energy_v2s: x(&m[4])?,
        total_variation_v_per_s: x(&m[5])?,
        ticks: m[7].parse().map_err(|_| format!("ticks {:?}", m[7]))?,
    }))
}

/// Read `results.csv` back from its text (in memory): the varied columns and the rows.
pub fn read_csv(text: &str, file: &Path) -> Result<(Vec<String>, Vec<Row>), String> {
    let mut r = RowReader::new(text.as_bytes(), file)?;
    let mut rows = Vec::new();
    while let Some(row) = r.next_row() {
        rows.push(row?);
    }
    Ok((r.columns(), rows))
}
