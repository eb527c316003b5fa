//! A full disk never stops control (issue 13, point 3), on real processes and a real full file
//! system: a small tmpfs fills up under `--out` while the run goes. The run goes on to its end,
//! prints its tables, writes `summary.json` (whole numbers, `recording.complete: false`, where
//! the recording stopped and why), exits with status 3, and the MCAP up to there is recovered
//! by `recover`. The tests that mount a tmpfs need root (`common::optional::TMPFS`): without it
//! they are ignored (`ignored, SKIPPED: …`), unless `PUMA_REQUIRE_TMPFS` is set (CI sets it).

use serde_json::Value;
use std::ffi::CString;
use std::path::{Path, PathBuf};

mod common;
use common::optional::TMPFS;
use common::{serial, supervisor};

/// Simulated seconds of each run: the recording (about 0.9 MB per simulated second) fills the
/// 512 KiB file system within the first second.
const DURATION: &str = "5";
const TICKS: u64 = 5000;

/// A tmpfs mounted on a fresh folder, unmounted (and the folder removed) when dropped.
struct Tmpfs {
    dir: PathBuf,
}

impl Tmpfs {
    /// Mount a tmpfs with `options` (e.g. `size=512k`); panics if it cannot (the tests that
    /// call it check [`TMPFS`] first).
    fn mount(name: &str, options: &str) -> Tmpfs {
        let dir = common::tmp("full-disk", name);
        std::fs::create_dir_all(&dir).unwrap();
        let c = |s: &str| CString::new(s).unwrap();
        let (src, target, fstype, data) =
            (c("tmpfs"), c(dir.to_str().unwrap()), c("tmpfs"), c(options));
        // SAFETY: valid NUL-terminated strings; mounting a tmpfs on our own fresh folder.
        let r = unsafe {
            libc::mount(
                src.as_ptr(),
                target.as_ptr(),
                fstype.as_ptr(),
                0,
                data.as_ptr().cast(),
            )
        };
        if r != 0 {
            let e = std::io::Error::last_os_error();
            let _ = std::fs::remove_dir(&dir);
            panic!(
                "mount -t tmpfs -o {options} tmpfs {} failed: {e} (this test needs {})",
                dir.display(),
                TMPFS.needs
            );
        }
        Tmpfs { dir }
    }

    /// Free inodes left.
    fn free_inodes(&self) -> u64 {
        let path = CString::new(self.dir.to_str().unwrap()).unwrap();
        // SAFETY: a zeroed statvfs is a valid out-parameter.
        let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
        // SAFETY: valid path, valid out-parameter.
        assert_eq!(unsafe { libc::statvfs(path.as_ptr(), &mut st) }, 0);
        st.f_ffree
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let target = CString::new(self.dir.to_str().unwrap()).unwrap();
        // SAFETY: valid path; a lazy unmount of the tmpfs this guard mounted.
        unsafe { libc::umount2(target.as_ptr(), libc::MNT_DETACH) };
        let _ = std::fs::remove_dir(&self.dir);
    }
}

/// `summary.json` of the run, or the JSON the supervisor printed on stderr instead.
fn summary_of(run: &Path, stderr: &str) -> Value {
    match std::fs::read_to_string(run.join("summary.json")) {
        Ok(text) => serde_json::from_str(&text).unwrap(),
        Err(_) => {
            let start = stderr
                .find("its content follows on stderr:\n")
                .expect("neither summary.json nor its text on stderr")
                + "its content follows on stderr:\n".len();
            let mut it = serde_json::Deserializer::from_str(&stderr[start..]).into_iter::<Value>();
            it.next().unwrap().unwrap()
        }
    }
}

/// (topic, log_time ns) of every message of a complete MCAP file.
fn messages(path: &Path) -> Vec<(String, u64)> {
    let bytes = std::fs::read(path).unwrap();
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "{} is a finished file",
        path.display()
    );
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time)
        })
        .collect()
}

/// Run `mode` on a full disk and check everything a user relies on afterwards.
fn full_disk_run(mode: &str) {
    TMPFS.require();
    let fs = Tmpfs::mount(mode, "size=512k");
    let run = fs.dir.join("run");
    let (code, out, err) = supervisor(&[
        "run",
        "joint-uncertain",
        "--mode",
        mode,
        "--duration",
        DURATION,
        "--out",
        run.to_str().unwrap(),
    ]);
    let all = format!("{out}\n{err}");
    eprintln!("{mode} on a full disk:\n{all}");
    assert_eq!(code, 3, "completed, recording incomplete: {all}");
    // The tables of the whole run (realtime may skip a late release: every tick scheduled).
    let realtime = mode == "realtime";
    assert!(out.contains("rms error (mrad)"), "{out}");
    if realtime {
        assert!(out.contains(&format!("ticks: {TICKS} scheduled")), "{out}");
    } else {
        assert!(
            out.contains(&format!("{TICKS} ticks of 1 ms")),
            "the whole run: {out}"
        );
    }
    if mode != "inprocess" {
        assert!(out.contains("timing (us)"), "{out}");
    }
    let stopped: Vec<&str> = all
        .lines()
        .filter(|l| l.contains("recording stopped at t = "))
        .collect();
    assert_eq!(stopped.len(), 1, "one recording-stopped line: {all}");
    let line = stopped[0];
    assert!(
        line.contains("No space left on device") && line.contains("recover"),
        "{line}"
    );
    // The numbers: the whole run, and where the recording stopped.
    let s = summary_of(&run, &err);
    let (stopped_at, stopped_tick) = check_summary(&s, realtime);
    assert!(
        !run.join(".summary.json.reserve").exists(),
        "the reserved space is given back"
    );
    // Every PNG is either whole or absent (none is left half-written).
    for png in ["joints.png", "errors.png", "voltages.png"] {
        if let Ok(bytes) = std::fs::read(run.join(png)) {
            assert!(bytes.ends_with(&[0xAE, 0x42, 0x60, 0x82]), "{png} is whole");
        }
    }
    let n = check_recovered(&run, mode, &s, (stopped_at, stopped_tick));
    eprintln!(
        "{mode}: recording stopped at {stopped_at:.3} s (tick {stopped_tick}); {n} messages recovered"
    );
}

/// The summary of a run on a full disk: the whole run, and where the recording stopped
/// (returned: seconds, tick).
fn check_summary(s: &Value, realtime: bool) -> (f64, u64) {
    assert_eq!(s["status"], "completed", "{s}");
    if realtime {
        assert_eq!(s["timing"]["ticks_scheduled"].as_u64(), Some(TICKS), "{s}");
    } else {
        assert_eq!(s["ticks"].as_u64(), Some(TICKS), "{s}");
    }
    assert_eq!(s["tracking"]["rms_rad"].as_array().unwrap().len(), 6);
    let r = &s["recording"];
    assert_eq!(r["complete"], false, "{r}");
    let stopped_at = r["stopped_at_s"].as_f64().expect("stopped_at_s");
    let stopped_tick = r["stopped_at_tick"].as_u64().expect("stopped_at_tick");
    assert!(
        stopped_at.is_finite() && stopped_at < 5.0,
        "stopped at {stopped_at} s"
    );
    assert!(
        r["error"]
            .as_str()
            .unwrap()
            .contains("No space left on device"),
        "{r}"
    );
    assert!(r["records_lost"].as_u64().unwrap() > 0, "{r}");
    assert!(
        s["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .any(|w| w.as_str().unwrap().starts_with("recording stopped at")),
        "{s}"
    );
    (stopped_at, stopped_tick)
}

/// The recording of a run on a full disk up to where it stopped, made a finished file (on a
/// disk with room): every tick up to there. Returns how many messages it holds.
fn check_recovered(
    run: &Path,
    mode: &str,
    s: &Value,
    (stopped_at, stopped_tick): (f64, u64),
) -> usize {
    let realtime = mode == "realtime";
    let fixed = common::tmp("full-disk", &format!("{mode}-recovered.mcap"));
    let _ = std::fs::remove_file(&fixed);
    let (code, rout, rerr) = supervisor(&[
        "recover",
        run.join("run.mcap").to_str().unwrap(),
        fixed.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{rout}\n{rerr}");
    let msgs = messages(&fixed);
    let _ = std::fs::remove_file(&fixed);
    assert!(msgs.len() > 1000, "only {} messages recovered", msgs.len());
    assert_eq!(
        s["mcap_messages"].as_u64(),
        Some(msgs.len() as u64),
        "summary.json counts the messages in the file"
    );
    let last = msgs.iter().map(|(_, t)| *t).max().unwrap();
    assert!(
        last as f64 * 1e-9 <= stopped_at + 1e-9,
        "last message at {} s, recording said stopped at {stopped_at} s",
        last as f64 * 1e-9
    );
    // Every tick up to where it stopped, none missing (realtime: but those it skipped).
    let joints: Vec<u64> = msgs
        .iter()
        .filter(|(t, _)| t == "/joint_states")
        .map(|(_, ns)| ns / 1_000_000)
        .collect();
    assert!(joints.windows(2).all(|w| w[0] < w[1]), "ticks in order");
    let last_tick = *joints.last().unwrap();
    // The controller's sample of a tick is written as it comes, which is before the record of
    // the tick before it is complete (a later state completes it): the file's last message
    // may be that voltage, up to two ticks past the last complete tick.
    assert!(
        last_tick <= stopped_tick && last_tick + 2 >= stopped_tick,
        "last tick recovered {last_tick}, stopped at tick {stopped_tick}"
    );
    if !realtime {
        assert_eq!(
            joints,
            (0..joints.len() as u64).collect::<Vec<_>>(),
            "every tick from 0"
        );
    }
    msgs.len()
}

#[test]
#[cfg_attr(
    no_tmpfs,
    ignore = "SKIPPED: needs root with CAP_SYS_ADMIN to mount a tmpfs: run the tests as root; PUMA_REQUIRE_TMPFS=1 makes it fail instead"
)]
fn a_full_disk_stops_the_recording_not_a_lockstep_run() {
    let _g = serial();
    full_disk_run("lockstep");
}

#[test]
#[cfg_attr(
    no_tmpfs,
    ignore = "SKIPPED: needs root with CAP_SYS_ADMIN to mount a tmpfs: run the tests as root; PUMA_REQUIRE_TMPFS=1 makes it fail instead"
)]
fn a_full_disk_stops_the_recording_not_an_inprocess_run() {
    let _g = serial();
    full_disk_run("inprocess");
}

#[test]
#[cfg_attr(
    no_tmpfs,
    ignore = "SKIPPED: needs root with CAP_SYS_ADMIN to mount a tmpfs: run the tests as root; PUMA_REQUIRE_TMPFS=1 makes it fail instead"
)]
fn a_full_disk_stops_the_recording_not_a_realtime_run() {
    let _g = serial();
    full_disk_run("realtime");
}

/// No inode left for a temporary file: `summary.json` can only be its reserved space, written
/// in place.
#[test]
#[cfg_attr(
    no_tmpfs,
    ignore = "SKIPPED: needs root with CAP_SYS_ADMIN to mount a tmpfs: run the tests as root; PUMA_REQUIRE_TMPFS=1 makes it fail instead"
)]
fn with_no_inode_left_summary_json_is_written_into_its_reserved_space() {
    TMPFS.require();
    let _g = serial();
    // The fewest inodes with which the run starts: the root, the run folder, scenario.toml, the
    // reservation and run.mcap (5 today); a run that cannot even start says so and exits 1.
    for inodes in 5..10 {
        let fs = Tmpfs::mount(
            &format!("inodes-{inodes}"),
            &format!("size=512k,nr_inodes={inodes}"),
        );
        let run = fs.dir.join("run");
        let (code, out, err) = supervisor(&[
            "run",
            "joint-nominal",
            "--mode",
            "inprocess",
            "--duration",
            "2",
            "--out",
            run.to_str().unwrap(),
        ]);
        if code == 1 && err.contains("creating") {
            continue;
        }
        assert_eq!(code, 3, "{out}\n{err}");
        assert_eq!(fs.free_inodes(), 0, "the test leaves no inode free");
        let text = std::fs::read_to_string(run.join("summary.json"))
            .unwrap_or_else(|e| panic!("summary.json: {e}\n{err}"));
        let s: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(s["status"], "completed", "{s}");
        assert_eq!(s["recording"]["complete"], false, "{s}");
        assert_eq!(text.trim_end(), text, "cut to its length");
        // The figures had no inode either: named, skipped.
        assert!(err.contains("joints.png"), "{err}");
        return;
    }
    panic!("the run never started with up to 9 inodes");
}

/// A summary that cannot be written at all is printed whole on stderr, with the reason.
#[test]
fn a_summary_that_cannot_be_written_goes_to_stderr() {
    let _g = serial();
    let run = common::tmp("full-disk", "summary-is-a-folder");
    std::fs::create_dir_all(run.join("summary.json")).unwrap();
    let (code, out, err) = supervisor(&[
        "run",
        "joint-nominal",
        "--mode",
        "inprocess",
        "--duration",
        "0.2",
        "--no-plots",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert_eq!(code, 3, "{out}\n{err}");
    assert!(err.contains("summary.json cannot be written"), "{err}");
    let s = summary_of(Path::new("/nonexistent"), &err);
    assert_eq!(s["status"], "completed", "{s}");
    assert_eq!(s["recording"]["complete"], true, "{s}");
    assert!(!out.contains("wrote "), "{out}");
    let _ = std::fs::remove_dir_all(&run);
}

/// A healthy run: a complete recording, `null`s, exit status 0, no reservation left behind.
#[test]
fn a_healthy_run_reports_a_complete_recording() {
    let _g = serial();
    for mode in ["inprocess", "lockstep"] {
        let run = common::tmp("full-disk", &format!("healthy-{mode}"));
        let (code, out, err) = supervisor(&[
            "run",
            "joint-nominal",
            "--mode",
            mode,
            "--duration",
            "0.3",
            "--no-plots",
            "--out",
            run.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{out}\n{err}");
        assert!(!format!("{out}{err}").contains("recording stopped"));
        let s = common::summary(&run);
        let r = &s["recording"];
        assert_eq!(r["complete"], true, "{r}");
        for key in ["stopped_at_s", "stopped_at_tick", "error"] {
            assert!(r[key].is_null(), "{key}: {r}");
        }
        assert_eq!(r["records_lost"], 0, "{r}");
        assert!(!run.join(".summary.json.reserve").exists());
        let _ = std::fs::remove_dir_all(&run);
    }
}
