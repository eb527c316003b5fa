//! A controller written in Python (`python/`, the `puma_rt` package on iceoryx2's Python
//! bindings) in the real stack: its message mirrors match the Rust types field by field, its
//! PD equals the built-in `pd` bit for bit in lock-step, it runs on the realtime tick, and its
//! failures (an exception, never joining) end the run with a message naming the command.
//!
//! The package is imported from the repository (`python/` first on `PYTHONPATH`); it needs
//! Python >= 3.11 with `iceoryx2==0.10.0` (`.ci/run` installs `./python`). Without them the
//! Python tests are ignored (`ignored, SKIPPED: …`, `common::optional`), unless
//! `PUMA_REQUIRE_PYTHON_CONTROLLER` is set (CI sets it). No timing assertions.

use puma_messages::{ControllerFault, State, Tick, Voltage};
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::optional::{python_path, NUMPY, PYTHON_CONTROLLER};
use common::{run_metadata, serial, summary, tmp, EXE};

/// The package's folder in the repository.
fn python_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../python")
}

/// Run the supervisor with the package on `PYTHONPATH`: exit status, stdout, stderr.
fn supervisor_py(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(EXE)
        .args(args)
        .env("PYTHONPATH", python_path())
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `python3 <repo>/python/examples/<name>`.
fn example(name: &str) -> String {
    format!(
        "python3 {}",
        python_dir().join("examples").join(name).display()
    )
}

/// (field name, offset) of a `#[repr(C)]` struct, in declaration order.
macro_rules! fields {
    ($t:ty, $($f:ident),+ $(,)?) => {
        vec![$((stringify!($f), std::mem::offset_of!($t, $f))),+]
    };
}

#[test]
#[cfg_attr(
    no_python_controller,
    ignore = "SKIPPED: needs python3 with iceoryx2 and puma_rt: python3 -m pip install ./python; PUMA_REQUIRE_PYTHON_CONTROLLER=1 makes it fail instead"
)]
fn the_python_mirrors_match_the_rust_messages_field_by_field() {
    PYTHON_CONTROLLER.require();
    let out = Command::new("python3")
        .args(["-m", "puma_rt.layout"])
        .env("PYTHONPATH", python_path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let layout: Value = serde_json::from_slice(&out.stdout).unwrap();
    let rust = rust_layouts();
    assert_eq!(
        layout.as_object().unwrap().len(),
        rust.len(),
        "the types mirrored: {layout}"
    );
    for (name, size, align, fields) in rust {
        let py = &layout[name];
        assert_eq!(py["size"].as_u64(), Some(size as u64), "{name}: {py}");
        assert_eq!(py["align"].as_u64(), Some(align as u64), "{name}: {py}");
        let py_fields: Vec<(String, u64)> = py["fields"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), v.as_u64().unwrap()))
            .collect();
        let mut py_sorted = py_fields.clone();
        py_sorted.sort_by_key(|(_, o)| *o);
        let want: Vec<(String, u64)> = fields
            .iter()
            .map(|(f, o)| (f.to_string(), *o as u64))
            .collect();
        assert_eq!(py_sorted, want, "{name}: the fields and their offsets");
    }
}

/// (type name, size, alignment, fields) of a message type.
type Layout = (&'static str, usize, usize, Vec<(&'static str, usize)>);

/// The Rust messages' layouts, as `puma_rt.layout` names them.
fn rust_layouts() -> Vec<Layout> {
    vec![
        (
            "puma::Tick",
            size_of::<Tick>(),
            align_of::<Tick>(),
            fields!(
                Tick,
                seq,
                mode,
                flags,
                t_release_ns,
                t_sent_ns,
                sim_time_ns,
                q_d,
                qd_d,
                qdd_d,
                x_d
            ),
        ),
        (
            "puma::State",
            size_of::<State>(),
            align_of::<State>(),
            fields!(
                State,
                seq,
                applied_voltage_seq,
                t_voltage_received_ns,
                t_tick_received_ns,
                t_sent_ns,
                compute_ns,
                late_voltage_seq,
                t_late_voltage_received_ns,
                rejected_voltages,
                stale_voltages,
                poll_ns,
                build_id,
                flags,
                saturated_mask,
                rt_granted,
                commands_applied,
                q,
                qd,
                v_applied,
                tau_motor,
                disturbance
            ),
        ),
        (
            "puma::Voltage",
            size_of::<Voltage>(),
            align_of::<Voltage>(),
            fields!(
                Voltage,
                seq,
                t_state_received_ns,
                t_sent_ns,
                compute_ns,
                poll_ns,
                build_id,
                controller,
                rt_granted,
                faults_applied,
                flags,
                v,
                sigma,
                u_eq,
                corrective,
                weight_norm
            ),
        ),
        (
            "puma::ControllerFault",
            size_of::<ControllerFault>(),
            align_of::<ControllerFault>(),
            fields!(
                ControllerFault,
                seq,
                kind,
                reserved,
                start_tick,
                end_tick,
                value,
                seed
            ),
        ),
    ]
}

#[test]
#[cfg_attr(
    no_python_controller,
    ignore = "SKIPPED: needs python3 with iceoryx2 and puma_rt: python3 -m pip install ./python; PUMA_REQUIRE_PYTHON_CONTROLLER=1 makes it fail instead"
)]
fn the_python_package_unit_tests_pass() {
    PYTHON_CONTROLLER.require();
    let _g = serial();
    let out = Command::new("python3")
        .args(["-m", "unittest", "discover", "-v", "-s"])
        .arg(python_dir().join("tests"))
        .env("PYTHONPATH", python_path())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "python/tests: {text}");
    assert!(text.contains("OK"), "{text}");
    // Their one allowed skip is NumPy's, and then `the_numpy_example_runs_the_same_law` is
    // ignored with its SKIPPED line too.
    assert!(
        cfg!(no_numpy) || !text.contains("skipped"),
        "python/tests skipped a test: {text}"
    );
}

/// The tracking and control sections of a summary (what the PD twins must agree on).
fn tracking_and_control(s: &Value) -> (Value, Value) {
    (s["tracking"].clone(), s["control"].clone())
}

#[test]
#[cfg_attr(
    no_python_controller,
    ignore = "SKIPPED: needs python3 with iceoryx2 and puma_rt: python3 -m pip install ./python; PUMA_REQUIRE_PYTHON_CONTROLLER=1 makes it fail instead"
)]
fn the_python_pd_equals_the_rust_pd_bit_for_bit_in_lockstep() {
    PYTHON_CONTROLLER.require();
    let _g = serial();
    let rust = tmp("python", "pd-rust");
    let py = tmp("python", "pd-python");
    let (code, so, se) = supervisor_py(&[
        "run",
        "joint-uncertain",
        "--mode",
        "lockstep",
        "--controller",
        "pd",
        "--duration",
        "3",
        "--no-plots",
        "--out",
        rust.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{so}\n{se}");
    let cmd = example("pd.py");
    let (code, so, se) = supervisor_py(&[
        "run",
        "joint-uncertain",
        "--mode",
        "lockstep",
        "--controller-cmd",
        &cmd,
        "--duration",
        "3",
        "--no-plots",
        "--out",
        py.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{so}\n{se}");
    let (a, b) = (summary(&rust), summary(&py));
    assert_eq!(a["controller"], "pd");
    assert_eq!(b["controller"], "external");
    assert_eq!(b["controller_command"], cmd.as_str());
    assert_eq!(b["status"], "completed", "{b}");
    assert_eq!(a["ticks"], b["ticks"]);
    assert!(a["tracking"].is_object() && a["control"].is_object(), "{a}");
    // serde_json writes the shortest text that reads back as the same f64: equal text, equal
    // bits.
    assert_eq!(tracking_and_control(&a), tracking_and_control(&b));
    // Every voltage on time, as with the built-in law.
    assert_eq!(b["timing"]["deadline_misses"], 0, "{}", b["timing"]);
    for d in [rust, py] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
#[cfg_attr(
    no_numpy,
    ignore = "SKIPPED: needs python3 with iceoryx2, puma_rt and NumPy: python3 -m pip install ./python -r tools/requirements.txt; PUMA_REQUIRE_PYTHON_CONTROLLER=1 makes it fail instead"
)]
fn the_numpy_example_runs_the_same_law() {
    NUMPY.require();
    let _g = serial();
    let rust = tmp("python", "numpy-rust");
    let py = tmp("python", "numpy-python");
    for (dir, law) in [(&rust, None), (&py, Some(example("numpy_pd.py")))] {
        let mut args = vec![
            "run",
            "joint-nominal",
            "--mode",
            "lockstep",
            "--duration",
            "1",
        ];
        match &law {
            Some(cmd) => args.extend(["--controller-cmd", cmd.as_str()]),
            None => args.extend(["--controller", "pd"]),
        }
        args.extend(["--no-plots", "--out", dir.to_str().unwrap()]);
        let (code, so, se) = supervisor_py(&args);
        assert_eq!(code, 0, "{so}\n{se}");
    }
    let (a, b) = (summary(&rust), summary(&py));
    assert_eq!(b["status"], "completed", "{b}");
    // Element-wise IEEE products and sums: the same numbers as the scalar law.
    assert_eq!(tracking_and_control(&a), tracking_and_control(&b));
    for d in [rust, py] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
#[cfg_attr(
    no_python_controller,
    ignore = "SKIPPED: needs python3 with iceoryx2 and puma_rt: python3 -m pip install ./python; PUMA_REQUIRE_PYTHON_CONTROLLER=1 makes it fail instead"
)]
fn the_python_pd_runs_on_the_realtime_tick_and_is_accounted_like_the_built_in_one() {
    PYTHON_CONTROLLER.require();
    let _g = serial();
    let dir = tmp("python", "realtime");
    let cmd = example("pd.py");
    let (code, so, se) = supervisor_py(&[
        "run",
        "joint-uncertain",
        "--controller-cmd",
        &cmd,
        "--handoff",
        "timed-poll",
        "--duration",
        "3",
        "--no-plots",
        // A host stall (or a Python GC pause) must not end the run: it is about the accounting.
        "--set",
        "realtime.max_consecutive_misses=100000",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{so}\n{se}");
    assert!(
        se.contains("this run uses the hand-off event instead of timed-poll"),
        "the configured hand-off is replaced, and said: {se}"
    );
    let s = summary(&dir);
    assert_eq!(s["controller"], "external");
    assert_eq!(s["controller_command"], cmd.as_str());
    let t = &s["timing"];
    assert_eq!(t["handoff"], "event", "{t}");
    let released = t["ticks_released"].as_u64().unwrap();
    assert!(released > 0, "{t}");
    // Every released tick is a voltage or a miss, by the recording's count of its verdicts.
    common::assert_accounted_by_the_recording(&dir);
    // The law's own time, measured by the Python side, and the loop, measured as always.
    assert!(
        t["controller_compute_us"]["count"].as_u64().unwrap() > 0,
        "{t}"
    );
    assert!(t["loop_latency_us"]["count"].as_u64().unwrap() > 0, "{t}");
    assert_eq!(s["status"], "completed", "{s}");
    // The recording says which controller ran.
    let meta = run_metadata(&dir.join("run.mcap"));
    assert_eq!(meta.get("controller").map(String::as_str), Some("external"));
    assert_eq!(
        meta.get("controller_command").map(String::as_str),
        Some(cmd.as_str())
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
#[cfg_attr(
    no_python_controller,
    ignore = "SKIPPED: needs python3 with iceoryx2 and puma_rt: python3 -m pip install ./python; PUMA_REQUIRE_PYTHON_CONTROLLER=1 makes it fail instead"
)]
fn a_python_exception_ends_in_a_safe_stop_with_the_traceback_line() {
    PYTHON_CONTROLLER.require();
    let _g = serial();
    let dir = tmp("python", "raises");
    let cmd = example("raises.py");
    let (code, so, se) = supervisor_py(&[
        "run",
        "joint-uncertain",
        "--mode",
        "lockstep",
        "--controller-cmd",
        &cmd,
        "--duration",
        "3",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{so}\n{se}");
    let s = summary(&dir);
    assert_eq!(s["status"], "safe-stop", "{s}");
    let reason = s["stop_reason"].as_str().unwrap();
    assert!(
        reason.contains(&format!("`{cmd}`")),
        "names the command: {reason}"
    );
    assert!(
        reason.contains("RuntimeError: law diverged at tick 500"),
        "the traceback's last line: {reason}"
    );
    // The traceback itself reached the terminal.
    assert!(se.contains("Traceback (most recent call last)"), "{se}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
#[cfg_attr(
    no_python_controller,
    ignore = "SKIPPED: needs python3 with iceoryx2 and puma_rt: python3 -m pip install ./python; PUMA_REQUIRE_PYTHON_CONTROLLER=1 makes it fail instead"
)]
fn nan_voltages_of_a_python_controller_are_rejected_by_the_plant_as_any_controller_s() {
    PYTHON_CONTROLLER.require();
    let _g = serial();
    let dir = tmp("python", "nan");
    std::fs::create_dir_all(&dir).unwrap();
    // The PD of the examples, with NaN commands on ticks 100 to 104.
    let law = dir.join("nan_law.py");
    std::fs::write(
        &law,
        "import math\n\
         from puma_rt import Controller\n\
         from puma_rt.pd_defaults import pd_gains\n\
         class NanPD(Controller):\n\
         \x20   def setup(self, scenario):\n\
         \x20       self.kp, self.kd = pd_gains(scenario)\n\
         \x20   def on_state(self, state, reference):\n\
         \x20       if 100 <= state.seq < 105:\n\
         \x20           return [math.nan] * 6\n\
         \x20       return [self.kp[i] * (reference.q[i] - state.q[i])\n\
         \x20               + self.kd[i] * (reference.qd[i] - state.qd[i]) for i in range(6)]\n\
         NanPD().run()\n",
    )
    .unwrap();
    let cmd = format!("python3 {}", law.display());
    let out = dir.join("run");
    let (code, so, se) = supervisor_py(&[
        "run",
        "joint-uncertain",
        "--mode",
        "lockstep",
        "--controller-cmd",
        &cmd,
        "--duration",
        "1",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{so}\n{se}");
    let s = summary(&out);
    assert_eq!(s["status"], "completed", "{s}");
    // Held, counted, and the plant stays finite.
    assert_eq!(s["voltages_rejected"], 5, "{s}");
    for j in s["tracking"]["max_rad"].as_array().unwrap() {
        assert!(j.as_f64().is_some_and(f64::is_finite), "{s}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_controller_command_that_never_joins_is_named_at_the_start_up_timeout() {
    let _g = serial();
    let dir = tmp("python", "never-joins");
    let (code, so, se) = common::supervisor(&[
        "run",
        "joint-nominal",
        "--mode",
        "lockstep",
        "--controller-cmd",
        "sleep 30",
        "--connect-timeout",
        "1",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_ne!(code, 0, "{so}\n{se}");
    assert!(
        se.contains("the controller `sleep 30` never answered the first state within 1.0 s"),
        "{se}"
    );
    // One that exits at once: its status and its last line on stderr.
    let (code, so, se) = common::supervisor(&[
        "run",
        "joint-nominal",
        "--mode",
        "lockstep",
        "--controller-cmd",
        "sh -c 'echo no such law >&2; exit 7'",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_ne!(code, 0, "{so}\n{se}");
    assert!(
        se.contains(
            "exited with status 7 before it connected; its last line on stderr: no such law"
        ),
        "{se}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_controller_commands_are_bad_input() {
    let dir = tmp("python", "bad");
    let out = dir.to_str().unwrap();
    for (args, want) in [
        (vec!["--controller-cmd", "  "], "--controller-cmd: empty"),
        (
            vec!["--controller-cmd", "x", "--controller", "pd"],
            "give one",
        ),
        (
            vec!["--controller-cmd", "x", "--mode", "inprocess"],
            "--mode realtime or --mode lockstep",
        ),
        (
            vec![
                "--controller-cmd",
                "x",
                "--inject",
                "voltage-drop:share=0.5,start=0.5,end=0.6",
            ],
            "acts inside the built-in controller",
        ),
    ] {
        let mut a = vec!["run", "joint-nominal", "--no-plots", "--out", out];
        a.extend(args.iter().copied());
        let (code, so, se) = common::supervisor(&a);
        assert_eq!(code, 2, "{a:?}: {so}\n{se}");
        assert!(se.contains(want), "{a:?}: {se}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// From the recording's `/timing` rows: the ticks missed (counted and late), and those whose
/// release was more than 250 us late (the supervisor stalled: the next voltage may be in time).
fn missed_ticks(dir: &Path) -> (BTreeSet<u64>, BTreeSet<u64>) {
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let (mut missed, mut late_release) = (BTreeSet::new(), BTreeSet::new());
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/timing" {
            let row: Value = serde_json::from_slice(&m.data).unwrap();
            let seq = row["seq"].as_u64().unwrap();
            if row["counted"] == true && row["miss"] == true {
                missed.insert(seq);
            }
            if row["release_error_us"].as_f64().is_some_and(|e| e > 250.0) {
                late_release.insert(seq);
            }
        }
    }
    (missed, late_release)
}

#[test]
#[cfg_attr(
    no_python_controller,
    ignore = "SKIPPED: needs python3 with iceoryx2 and puma_rt: python3 -m pip install ./python; PUMA_REQUIRE_PYTHON_CONTROLLER=1 makes it fail instead"
)]
fn a_controller_stamping_its_late_voltages_zero_is_missed_all_the_same() {
    PYTHON_CONTROLLER.require();
    let _g = serial();
    // `late_liar.py` holds the voltage of every 50th tick until after the next release, so the
    // plant finds it waiting when it takes that release; with `--lie` those voltages carry the
    // send stamp 0. A plant that trusted the stamp would apply them as on time.
    let run = |lie: bool| {
        let name = if lie { "liar" } else { "honest" };
        let dir = tmp("python", name);
        let cmd = format!(
            "{}{}",
            example("late_liar.py"),
            if lie { " --lie" } else { "" }
        );
        let (code, so, se) = supervisor_py(&[
            "run",
            "joint-nominal",
            "--controller-cmd",
            &cmd,
            "--duration",
            "2",
            "--no-plots",
            "--set",
            "realtime.max_consecutive_misses=100000",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{name}: {so}\n{se}");
        common::assert_accounted_by_the_recording(&dir);
        let (missed, late_release) = missed_ticks(&dir);
        let released = summary(&dir)["timing"]["ticks_released"].as_u64().unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        // The held-back ticks whose next release came on time.
        let late: Vec<u64> = (50..released.saturating_sub(1))
            .step_by(50)
            .filter(|k| !late_release.contains(&(k + 1)))
            .collect();
        assert!(late.len() >= 20, "{name}: {late:?} of {released} ticks");
        let verdicts: Vec<(u64, bool)> = late.iter().map(|k| (*k, missed.contains(k))).collect();
        let on_time: Vec<u64> = late
            .iter()
            .copied()
            .filter(|k| !missed.contains(k))
            .collect();
        assert!(
            on_time.is_empty(),
            "{name}: late voltages counted on time: {on_time:?} (missed: {missed:?})"
        );
        verdicts
    };
    let honest = run(false);
    let liar = run(true);
    // Tick for tick the same verdicts, whatever the stamp said.
    let common: Vec<_> = liar
        .iter()
        .filter(|v| honest.iter().any(|h| h.0 == v.0))
        .collect();
    assert!(common.iter().all(|(_, missed)| *missed), "{liar:?}");
}
