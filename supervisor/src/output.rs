//! The run folder: naming, creation, and files written so that none is ever half-written.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

pub use puma_scenario::BadInput;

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
    // What a killed run left beside this one: its summary's reservation.
    if let Some(parent) = dir.parent() {
        remove_stale_reserves(parent);
    }
    Ok(dir)
}

/// The name of the reservation of `summary.json` beside it.
const RESERVE_NAME: &str = ".summary.json.reserve";

/// Remove the reservations that killed runs left in the run folders of `parent` (its
/// folders, one level down): a `.summary.json.reserve` whose owner (the pid it begins with)
/// is no longer running. Returns how many. A run that ends normally removes its own; a
/// SIGKILL leaves it for the next run to remove.
pub fn remove_stale_reserves(parent: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(parent) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let reserve = e.path().join(RESERVE_NAME);
        let Ok(mut f) = std::fs::File::open(&reserve) else {
            continue;
        };
        let mut head = [0u8; 24];
        let n = std::io::Read::read(&mut f, &mut head).unwrap_or(0);
        let owner = String::from_utf8_lossy(&head[..n])
            .split_whitespace()
            .next()
            .and_then(|p| p.parse::<u32>().ok());
        let alive = owner.is_some_and(|pid| Path::new(&format!("/proc/{pid}")).exists());
        if !alive && std::fs::remove_file(&reserve).is_ok() {
            removed += 1;
        }
    }
    removed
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

/// Write `bytes` to `path` atomically: a temporary file in the same folder, then a rename. On
/// failure the temporary file is removed (a full disk gets its space back).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    let r = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

/// Calls [`ReservedJson::release`] when dropped: no reservation is left behind by an error.
pub struct ReleaseOnDrop<'a>(pub &'a ReservedJson);

impl Drop for ReleaseOnDrop<'_> {
    fn drop(&mut self) {
        self.0.release();
    }
}

/// A JSON file (`summary.json`) whose space is reserved when the run starts, so that it can be
/// written at the end even when the disk filled up meanwhile.
///
/// The reservation is a file of [`ReservedJson::RESERVE_BYTES`] spaces next to it
/// (`.summary.json.reserve`). Every write is atomic (temporary file, rename) while there is
/// room; when that fails, the reservation becomes the file (a rename needs no space) and is
/// overwritten in place, padded with spaces to its size while the run goes (JSON allows
/// trailing whitespace) and cut to the JSON's length at the end. From then on every write is in
/// place, so the reserved space stays with the file.
#[derive(Debug, Clone)]
pub struct ReservedJson {
    path: PathBuf,
    reserve: PathBuf,
    reserved: bool,
}

impl ReservedJson {
    /// Bytes set aside.
    pub const RESERVE_BYTES: usize = 64 * 1024;

    /// Reserve the space for `path`. If even that fails (a disk already full), the writes are
    /// plain atomic ones.
    pub fn reserve(path: &Path) -> Self {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let reserve = path.with_file_name(format!(".{name}.reserve"));
        let made = (|| {
            let mut f = std::fs::File::create(&reserve)?;
            // Spaces, after the owner's pid: a run that finds it with its owner gone (a SIGKILL)
            // removes it (`remove_stale_reserves`).
            let mut bytes = vec![b' '; Self::RESERVE_BYTES];
            let owner = format!("{}\n", std::process::id());
            bytes[..owner.len()].copy_from_slice(owner.as_bytes());
            f.write_all(&bytes)?;
            f.sync_all()
        })();
        if made.is_err() {
            let _ = std::fs::remove_file(&reserve);
        }
        ReservedJson {
            path: path.to_path_buf(),
            reserve,
            reserved: made.is_ok(),
        }
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Give the reserved space back unless it became the file (a run that ended without its
    /// final summary: an error before it).
    pub fn release(&self) {
        let _ = std::fs::remove_file(&self.reserve);
    }

    /// The reservation has become the file.
    fn in_use(&self) -> bool {
        self.reserved && !self.reserve.exists()
    }

    /// A version while the run goes (the reserved space stays reserved).
    pub fn write_running(&self, json: &[u8]) -> std::io::Result<()> {
        if !self.in_use() && write_atomic(&self.path, json).is_ok() {
            return Ok(());
        }
        self.overwrite(json, false)
    }

    /// The final version (the reservation is given back). Fails only if neither an atomic write
    /// nor one in place worked: the caller then has to put the text somewhere else.
    pub fn write_final(&self, json: &[u8]) -> std::io::Result<()> {
        if !self.in_use() && write_atomic(&self.path, json).is_ok() {
            let _ = std::fs::remove_file(&self.reserve);
            return Ok(());
        }
        self.overwrite(json, true)
    }

    /// Write `json` over the file in place (the reservation first becomes the file): padded
    /// with spaces to the file's length, or (`last`) cut to its own length.
    fn overwrite(&self, json: &[u8], last: bool) -> std::io::Result<()> {
        use std::io::{Seek, SeekFrom};
        if self.reserve.exists() {
            std::fs::rename(&self.reserve, &self.path)?;
        }
        let mut f = std::fs::OpenOptions::new().write(true).open(&self.path)?;
        let len = f.metadata()?.len();
        f.seek(SeekFrom::Start(0))?;
        f.write_all(json)?;
        let end = json.len() as u64;
        if last {
            f.set_len(end)?;
        } else if end < len {
            let pad = [b' '; 4096];
            let mut left = len - end;
            while left > 0 {
                let n = left.min(pad.len() as u64) as usize;
                f.write_all(&pad[..n])?;
                left -= n as u64;
            }
        }
        f.sync_data()
    }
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
    fn a_reserved_json_is_written_in_place_once_atomic_writes_fail() {
        let dir = std::env::temp_dir().join(format!("puma-reserved-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("summary.json");
        let r = ReservedJson::reserve(&path);
        let reserve = dir.join(".summary.json.reserve");
        assert_eq!(
            std::fs::metadata(&reserve).unwrap().len(),
            ReservedJson::RESERVE_BYTES as u64
        );
        // Room: atomic, the reservation stays.
        r.write_running(br#"{"status": "running"}"#).unwrap();
        assert!(reserve.exists());
        // No room (simulated: the temporary file's name is taken by a folder): in place.
        let tmp = dir.join("summary.json.tmp");
        std::fs::create_dir(&tmp).unwrap();
        r.write_running(br#"{"status": "running", "ticks": 2}"#)
            .unwrap();
        assert!(!reserve.exists(), "the reservation became the file");
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(
            text.len(),
            ReservedJson::RESERVE_BYTES,
            "padded to its size"
        );
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["ticks"], 2);
        // In place from then on, even with room again; cut to length at the end.
        std::fs::remove_dir(&tmp).unwrap();
        r.write_final(br#"{"status": "completed"}"#).unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            r#"{"status": "completed"}"#
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn unwritable_folder_is_bad_input() {
        let e = run_dir(Some(Path::new("/proc/puma-no-such/run")), "s", "c").unwrap_err();
        assert!(e.0.contains("--out"), "{}", e.0);
    }

    #[test]
    fn a_reservation_whose_owner_is_gone_is_removed_by_the_next_run() {
        let runs = std::env::temp_dir().join(format!("puma-stale-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&runs);
        for (name, owner) in [("killed", u32::MAX - 1), ("going", std::process::id())] {
            let dir = runs.join(name);
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(dir.join(RESERVE_NAME), format!("{owner}\n    ")).unwrap();
        }
        // A file of our own, made by `reserve`, names its owner (this process: alive).
        let ours = ReservedJson::reserve(&runs.join("going").join("summary.json"));
        let next = run_dir(Some(&runs.join("next")), "s", "c").unwrap();
        assert!(
            !runs.join("killed").join(RESERVE_NAME).exists(),
            "a killed run's is gone"
        );
        assert!(
            runs.join("going").join(RESERVE_NAME).exists(),
            "a living run's stays"
        );
        assert!(next.exists());
        ours.release();
        let _ = std::fs::remove_dir_all(&runs);
    }
}
