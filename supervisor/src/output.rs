//! The run folder: naming, creation, and files written so that none is ever half-written.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// Bad input from the command line or a file: the process exits with status 2.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// `YYYYMMDDTHHMMSSZ` of the current UTC time.
pub fn utc_stamp() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!(
        "{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}

/// Days since 1970-01-01 to (year, month, day) (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (if m <= 2 { y + 1 } else { y }, m, d)
}

/// The folder of a run: `--out DIR` if given, else `runs/<UTC time>-<scenario>-<label>/`.
/// Created here; an unwritable folder is bad input naming the flag.
pub fn run_dir(out: Option<&Path>, scenario: &str, label: &str) -> Result<PathBuf, BadInput> {
    let (dir, origin) = match out {
        Some(p) => (p.to_path_buf(), "--out"),
        None => (
            PathBuf::from("runs").join(format!("{}-{scenario}-{label}", utc_stamp())),
            "the default output folder",
        ),
    };
    ensure_writable(&dir, origin)?;
    Ok(dir)
}

/// Create `dir` and check that a file can be written in it.
pub fn ensure_writable(dir: &Path, origin: &str) -> Result<(), BadInput> {
    let fail = |e: std::io::Error| {
        BadInput(format!(
            "{origin}: the output folder {} cannot be written: {e}; accepted: a folder that exists or can be created, writable by this user",
            dir.display()
        ))
    };
    std::fs::create_dir_all(dir).map_err(fail)?;
    let probe = dir.join(format!(".puma-write-test-{}", std::process::id()));
    std::fs::File::create(&probe)
        .and_then(|mut f| f.write_all(b"ok"))
        .map_err(fail)?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Write `bytes` to `path` atomically: a temporary file in the same folder, then a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(20_800), (2026, 12, 13));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
    }

    #[test]
    fn unwritable_folder_is_bad_input() {
        let e = run_dir(Some(Path::new("/proc/puma-no-such/run")), "s", "c").unwrap_err();
        assert!(e.0.contains("--out"), "{}", e.0);
    }
}
