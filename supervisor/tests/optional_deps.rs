//! The tests' optional dependencies (`common::optional`) say the same thing everywhere: every
//! ignore reason in `tests/*.rs` is the reason of its dependency, every dependency has tests,
//! and what the build script probed still holds when the tests run (else a `SKIPPED` line
//! would lie, or a test would run without what it needs).
//!
//! And one test per dependency, ignored like the tests that need it: `cargo test --test
//! optional_deps` lists in one place what a plain `cargo test` skips and why (`ignored,
//! SKIPPED: …`); when it is there the test checks it again, and with its `PUMA_REQUIRE_…`
//! variable set a missing one fails.

use std::path::Path;

mod common;
use common::optional::{
    probe_all, ALL, DASK, MATPLOTLIB, NETNS, NODE, NUMPY, PYTHON_CONTROLLER, PYTHON_MCAP,
    PYTHON_RECORDING, PYTHON_REMOTE, SCIPY, SECOND_USER, TMPFS,
};

/// `(file, cfg, reason)` of every cfg-gated ignore in `tests/*.rs`, and the files with an ignore
/// that is not one. (The patterns are split so that this file does not find itself.)
fn ignores() -> (Vec<(String, String, String)>, Vec<String>) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests");
    let (mut found, mut bare) = (Vec::new(), Vec::new());
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if !name.ends_with(".rs") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        if text.contains(concat!("#[", "ignore")) {
            bare.push(name.clone());
        }
        let (key, attr) = (concat!("ignore", " = \""), concat!("#[", "cfg_attr("));
        for (at, _) in text.match_indices(key) {
            let before = &text[..at];
            let open = before.rfind(attr).map(|i| i + attr.len());
            let cfg = open.map(|i| before[i..].trim().trim_end_matches(',').trim());
            let rest = &text[at + key.len()..];
            let reason = &rest[..rest.find('"').unwrap()];
            match cfg {
                Some(cfg) if !cfg.contains(['(', ')', '\n']) => {
                    found.push((name.clone(), cfg.to_string(), reason.to_string()))
                }
                _ => bare.push(name.clone()),
            }
        }
    }
    (found, bare)
}

#[test]
fn every_skip_reason_is_its_dependency_s() {
    let (found, bare) = ignores();
    assert!(
        bare.is_empty(),
        "ignored tests not tied to an optional dependency (common/optional.rs): {bare:?}"
    );
    for (file, cfg, reason) in &found {
        let o = ALL
            .iter()
            .find(|o| o.cfg == cfg)
            .unwrap_or_else(|| panic!("{file}: cfg {cfg} is no dependency of common/optional.rs"));
        assert_eq!(*reason, o.reason(), "{file}: the reason of {cfg}");
    }
    for o in ALL {
        for here in [true, false] {
            assert!(
                found
                    .iter()
                    .any(|(file, cfg, _)| cfg == o.cfg && (file == "optional_deps.rs") == here),
                "no test {} is ignored on {}: {o:?}",
                if here { "here" } else { "elsewhere" },
                o.cfg
            );
        }
    }
}

#[test]
fn the_build_time_probes_still_hold() {
    let skipped: Vec<&str> = env!("PUMA_TESTS_SKIPPED")
        .split(',')
        .filter(|s| !s.is_empty())
        .collect();
    let mut stale = Vec::new();
    for (o, missing) in probe_all() {
        let now = missing.is_some() && !o.required();
        if now != skipped.contains(&o.cfg) {
            stale.push(match missing {
                Some(why) => format!("{}: found at build time, now {why}", o.needs),
                None => format!("{}: missing at build time, found now", o.needs),
            });
        }
    }
    assert!(
        stale.is_empty(),
        "the build script's probes are stale ({}): `touch supervisor/build.rs` probes again",
        stale.join("; ")
    );
}

// One per dependency: the same cfg and reason as the tests that need it.

#[test]
#[cfg_attr(
    no_python_controller,
    ignore = "SKIPPED: needs python3 with iceoryx2 and puma_rt: python3 -m pip install ./python; PUMA_REQUIRE_PYTHON_CONTROLLER=1 makes it fail instead"
)]
fn python_controller_for_the_python_controller_tests() {
    PYTHON_CONTROLLER.require();
}

#[test]
#[cfg_attr(
    no_numpy,
    ignore = "SKIPPED: needs python3 with iceoryx2, puma_rt and NumPy: python3 -m pip install ./python -r tools/requirements.txt; PUMA_REQUIRE_PYTHON_CONTROLLER=1 makes it fail instead"
)]
fn numpy_for_the_numpy_example_controller() {
    NUMPY.require();
}

#[test]
#[cfg_attr(
    no_dask,
    ignore = "SKIPPED: needs python3 with dask.distributed: python3 -m pip install -r tools/requirements.txt; PUMA_REQUIRE_DASK=1 makes it fail instead"
)]
fn dask_for_the_dask_sweep() {
    DASK.require();
}

#[test]
#[cfg_attr(
    no_python_mcap,
    ignore = "SKIPPED: needs python3 with the mcap package: python3 -m pip install -r tools/requirements.txt; PUMA_REQUIRE_PYTHON_MCAP=1 makes it fail instead"
)]
fn python_mcap_for_the_mcap_reader_check() {
    PYTHON_MCAP.require();
}

#[test]
#[cfg_attr(
    no_scipy,
    ignore = "SKIPPED: needs python3 with scipy, NumPy and mcap: python3 -m pip install -r tools/requirements.txt; PUMA_REQUIRE_SCIPY=1 makes it fail instead"
)]
fn scipy_for_the_chattering_check() {
    SCIPY.require();
}

#[test]
#[cfg_attr(
    no_node,
    ignore = "SKIPPED: needs Node.js 20 and npm: install them (the test runs npm ci in supervisor/tests/live_client); PUMA_REQUIRE_NODE=1 makes it fail instead"
)]
fn node_for_the_live_tests() {
    NODE.require();
}

#[test]
#[cfg_attr(
    no_tmpfs,
    ignore = "SKIPPED: needs root with CAP_SYS_ADMIN to mount a tmpfs: run the tests as root; PUMA_REQUIRE_TMPFS=1 makes it fail instead"
)]
fn tmpfs_for_the_full_disk_tests() {
    TMPFS.require();
}

#[test]
#[cfg_attr(
    no_second_user,
    ignore = "SKIPPED: needs root and setpriv to run as uid 65534: run the tests as root, with util-linux installed; PUMA_REQUIRE_SECOND_USER=1 makes it fail instead"
)]
fn second_user_for_the_isolation_test() {
    SECOND_USER.require();
}

#[test]
#[cfg_attr(
    no_netns,
    ignore = "SKIPPED: needs root able to create network namespaces (ip netns, veth) and unshare -m: run the tests as root, with iproute2 and util-linux installed; PUMA_REQUIRE_NETNS=1 makes it fail instead"
)]
fn netns_for_the_remote_tests() {
    NETNS.require();
}

#[test]
#[cfg_attr(
    no_python_remote,
    ignore = "SKIPPED: needs root able to create network namespaces and python3 with puma_rt and zenoh: run the tests as root, with iproute2 and util-linux installed, and python3 -m pip install ./python -r tools/requirements.txt; PUMA_REQUIRE_NETNS=1 makes it fail instead"
)]
fn python_remote_for_the_remote_python_controller_test() {
    PYTHON_REMOTE.require();
}

#[test]
#[cfg_attr(
    no_python_recording,
    ignore = "SKIPPED: needs python3 with mcap and NumPy (for puma_rt.recording): python3 -m pip install -r tools/requirements.txt; PUMA_REQUIRE_PYTHON_MCAP=1 makes it fail instead"
)]
fn python_recording_for_the_python_reader() {
    PYTHON_RECORDING.require();
}

#[test]
#[cfg_attr(
    no_matplotlib,
    ignore = "SKIPPED: needs python3 with matplotlib, mcap and NumPy: python3 -m pip install -r tools/requirements.txt; PUMA_REQUIRE_PYTHON_MCAP=1 makes it fail instead"
)]
fn matplotlib_for_the_plot_example() {
    MATPLOTLIB.require();
}
