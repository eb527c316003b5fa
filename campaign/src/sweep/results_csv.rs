//! `results.csv`: its header, the rows written so that they read back bit for bit, and the
//! reading back.

use super::row::{num, worst};
use super::{Metrics, Row, Status};
use puma_model::N_JOINTS;
use std::path::Path;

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

/// `results.csv` of `rows` (sorted by index) with the varied `columns`.
pub fn csv(columns: &[String], rows: &[Row]) -> String {
    let mut out = header(columns)
        .iter()
        .map(|h| csv_field(h))
        .collect::<Vec<_>>()
        .join(",");
    out.push('\n');
    for r in rows {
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
        out.push_str(&f.join(","));
        out.push('\n');
    }
    out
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

/// Read `results.csv` back: the varied columns and the rows.
pub fn read_csv(text: &str, file: &Path) -> Result<(Vec<String>, Vec<Row>), String> {
    let bad = |line: usize, what: String| format!("{}: line {line}: {what}", file.display());
    let mut lines = text.lines();
    let head = split_csv(lines.next().ok_or_else(|| bad(1, "empty".into()))?);
    let status_at = head.iter().position(|h| h == "status").ok_or_else(|| {
        bad(
            1,
            "no `status` column: not a results.csv of puma-supervisor sweep".into(),
        )
    })?;
    let columns: Vec<String> = head[2..status_at].to_vec();
    if head != header(&columns) {
        return Err(bad(
            1,
            "the header is not that of puma-supervisor sweep".into(),
        ));
    }
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate() {
        let f = split_csv(line);
        if f.len() != head.len() {
            return Err(bad(
                n + 2,
                format!("{} fields, {} expected", f.len(), head.len()),
            ));
        }
        let index = f[0]
            .parse()
            .map_err(|_| bad(n + 2, format!("index {:?} is not an integer", f[0])))?;
        let status = Status::parse(&f[status_at])
            .ok_or_else(|| bad(n + 2, format!("status {:?} unknown", f[status_at])))?;
        let m = &f[status_at + 1..];
        let x = |s: &str| -> Result<f64, String> {
            s.parse::<f64>()
                .map_err(|_| bad(n + 2, format!("{s:?} is not a number")))
        };
        let joints = |k: usize| -> Result<[f64; N_JOINTS], String> {
            let mut a = [0.0; N_JOINTS];
            for (j, v) in a.iter_mut().enumerate() {
                *v = x(&m[8 + k * N_JOINTS + j])?;
            }
            Ok(a)
        };
        let summary = if m[0].is_empty() {
            None
        } else {
            Some(Metrics {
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
                ticks: m[7]
                    .parse()
                    .map_err(|_| bad(n + 2, format!("ticks {:?}", m[7])))?,
            })
        };
        rows.push(Row {
            index,
            controller: f[1].clone(),
            values: f[2..status_at].to_vec(),
            status,
            summary,
        });
    }
    Ok((columns, rows))
}
