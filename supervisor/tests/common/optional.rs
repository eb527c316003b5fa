//! The tests' optional dependencies, in one place: what each needs, how to get it, the variable
//! that makes it required, and its probe. Two users, one implementation:
//!
//! - the build script (`supervisor/build.rs` includes this file) runs the probes once and, for
//!   each dependency missing and not required, sets the cfg [`Optional::cfg`]; the tests that
//!   need it carry `#[cfg_attr(<cfg>, ignore = "<its reason>")]`, so plain `cargo test` prints
//!   `test … ignored, SKIPPED: needs …` and counts it in its summary line;
//! - a test that runs calls [`Optional::require`] first: a missing dependency fails it, loudly,
//!   with what to install. With the `PUMA_REQUIRE_…` variable set (CI sets them all) the build
//!   script ignores nothing, so nothing is skipped.
//!
//! An `ignore` reason must be a string literal (a macro there loses it): `tests/optional_deps.rs`
//! checks that each one is [`Optional::reason`] of its cfg, and that the build-time probes still
//! hold when the tests run.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// How a dependency is probed.
#[derive(Clone, Copy, Debug)]
pub enum Probe {
    /// `python3` finds these modules, with `python/` first on `PYTHONPATH` ([`python_path`]).
    Python(&'static [&'static str]),
    /// `node --version` runs, and the live client's packages are installed or `npm` is there to
    /// install them (the test runs `npm ci`).
    Node,
    /// Mounting a tmpfs: effective uid 0 with `CAP_SYS_ADMIN`.
    Mount,
    /// Becoming uid 65534: effective uid 0, and `setpriv` (util-linux) on `PATH`.
    SecondUser,
    /// Two hosts on one machine: root with `CAP_SYS_ADMIN`, `ip` (iproute2) and `unshare`
    /// (util-linux) on `PATH`, and a network namespace can be created (and is removed again).
    Netns,
    /// Every one of these.
    All(&'static [&'static Optional]),
}

/// One optional dependency of some tests.
#[derive(Debug)]
pub struct Optional {
    /// The cfg the build script sets when it is missing and not required.
    pub cfg: &'static str,
    /// The environment variable that makes it required (set to anything).
    pub require: &'static str,
    /// What the tests need.
    pub needs: &'static str,
    /// How to get it.
    pub install: &'static str,
    pub probe: Probe,
}

pub const PYTHON_CONTROLLER: Optional = Optional {
    cfg: "no_python_controller",
    require: "PUMA_REQUIRE_PYTHON_CONTROLLER",
    needs: "python3 with iceoryx2 and puma_rt",
    install: "python3 -m pip install ./python",
    probe: Probe::Python(&["iceoryx2", "puma_rt"]),
};

pub const NUMPY: Optional = Optional {
    cfg: "no_numpy",
    require: "PUMA_REQUIRE_PYTHON_CONTROLLER",
    needs: "python3 with iceoryx2, puma_rt and NumPy",
    install: "python3 -m pip install ./python -r tools/requirements.txt",
    probe: Probe::Python(&["iceoryx2", "puma_rt", "numpy"]),
};

pub const DASK: Optional = Optional {
    cfg: "no_dask",
    require: "PUMA_REQUIRE_DASK",
    needs: "python3 with dask.distributed",
    install: "python3 -m pip install -r tools/requirements.txt",
    probe: Probe::Python(&["dask", "distributed"]),
};

pub const PYTHON_MCAP: Optional = Optional {
    cfg: "no_python_mcap",
    require: "PUMA_REQUIRE_PYTHON_MCAP",
    needs: "python3 with the mcap package",
    install: "python3 -m pip install -r tools/requirements.txt",
    probe: Probe::Python(&["mcap"]),
};

pub const PYTHON_RECORDING: Optional = Optional {
    cfg: "no_python_recording",
    require: "PUMA_REQUIRE_PYTHON_MCAP",
    needs: "python3 with mcap and NumPy (for puma_rt.recording)",
    install: "python3 -m pip install -r tools/requirements.txt",
    probe: Probe::Python(&["mcap", "numpy"]),
};

pub const MATPLOTLIB: Optional = Optional {
    cfg: "no_matplotlib",
    require: "PUMA_REQUIRE_PYTHON_MCAP",
    needs: "python3 with matplotlib, mcap and NumPy",
    install: "python3 -m pip install -r tools/requirements.txt",
    probe: Probe::Python(&["matplotlib", "mcap", "numpy"]),
};

pub const SCIPY: Optional = Optional {
    cfg: "no_scipy",
    require: "PUMA_REQUIRE_SCIPY",
    needs: "python3 with scipy, NumPy and mcap",
    install: "python3 -m pip install -r tools/requirements.txt",
    probe: Probe::Python(&["scipy", "numpy", "mcap"]),
};

pub const NODE: Optional = Optional {
    cfg: "no_node",
    require: "PUMA_REQUIRE_NODE",
    needs: "Node.js 20 and npm",
    install: "install them (the test runs npm ci in supervisor/tests/live_client)",
    probe: Probe::Node,
};

pub const TMPFS: Optional = Optional {
    cfg: "no_tmpfs",
    require: "PUMA_REQUIRE_TMPFS",
    needs: "root with CAP_SYS_ADMIN to mount a tmpfs",
    install: "run the tests as root",
    probe: Probe::Mount,
};

pub const SECOND_USER: Optional = Optional {
    cfg: "no_second_user",
    require: "PUMA_REQUIRE_SECOND_USER",
    needs: "root and setpriv to run as uid 65534",
    install: "run the tests as root, with util-linux installed",
    probe: Probe::SecondUser,
};

pub const NETNS: Optional = Optional {
    cfg: "no_netns",
    require: "PUMA_REQUIRE_NETNS",
    needs: "root able to create network namespaces (ip netns, veth) and unshare -m",
    install: "run the tests as root, with iproute2 and util-linux installed",
    probe: Probe::Netns,
};

pub const PYTHON_REMOTE: Optional = Optional {
    cfg: "no_python_remote",
    require: "PUMA_REQUIRE_NETNS",
    needs: "root able to create network namespaces and python3 with puma_rt and zenoh",
    install: "run the tests as root, with iproute2 and util-linux installed, and python3 -m pip install ./python -r tools/requirements.txt",
    probe: Probe::All(&[&NETNS, &PYTHON_ZENOH]),
};

/// Part of [`PYTHON_REMOTE`] (no test of its own).
const PYTHON_ZENOH: Optional = Optional {
    cfg: "no_python_zenoh",
    require: "PUMA_REQUIRE_NETNS",
    needs: "python3 with puma_rt and zenoh",
    install: "python3 -m pip install ./python -r tools/requirements.txt",
    probe: Probe::Python(&["puma_rt", "zenoh"]),
};

/// Every optional dependency.
pub const ALL: [&Optional; 12] = [
    &PYTHON_CONTROLLER,
    &NUMPY,
    &DASK,
    &PYTHON_MCAP,
    &PYTHON_RECORDING,
    &MATPLOTLIB,
    &SCIPY,
    &NODE,
    &TMPFS,
    &SECOND_USER,
    &NETNS,
    &PYTHON_REMOTE,
];

impl Optional {
    /// The `ignore` reason of the tests that need it (`cargo test` prints it after `ignored, `).
    pub fn reason(&self) -> String {
        format!(
            "SKIPPED: needs {}: {}; {}=1 makes it fail instead",
            self.needs, self.install, self.require
        )
    }

    /// Whether its variable is set.
    pub fn required(&self) -> bool {
        std::env::var_os(self.require).is_some()
    }

    /// `None` if it is there; otherwise why not.
    pub fn missing(&self) -> Option<String> {
        match self.probe {
            Probe::Python(modules) => python_lacks(modules, &python_missing(modules)),
            Probe::Node => node_missing(),
            Probe::Mount => root_missing(true),
            Probe::SecondUser => root_missing(false).or_else(|| {
                on_path("setpriv")
                    .is_none()
                    .then(|| "no setpriv on PATH".to_string())
            }),
            Probe::Netns => root_missing(true).or_else(netns_missing),
            Probe::All(all) => all.iter().find_map(|o| o.missing()),
        }
    }

    /// The first call of a test that needs it: panics, with what to install, if it is missing.
    /// A test gets here only if the build script found it, or it is required (its variable is
    /// set), or the test was run with `--include-ignored`.
    pub fn require(&self) {
        let Some(why) = self.missing() else {
            return;
        };
        if self.required() {
            panic!(
                "{} is set, but {why}: this test needs {}; {}",
                self.require, self.needs, self.install
            );
        }
        panic!(
            "{why}: this test needs {}; {}. It was not marked ignored: either it was run with \
             --include-ignored, or the build-time probe is stale (`touch supervisor/build.rs` \
             probes again)",
            self.needs, self.install
        );
    }
}

/// Each dependency with why it is missing (`None`: there), probing Python once for all.
pub fn probe_all() -> Vec<(&'static Optional, Option<String>)> {
    let mut modules: Vec<&str> = Vec::new();
    for o in ALL {
        if let Probe::Python(m) = o.probe {
            for x in m {
                if !modules.contains(x) {
                    modules.push(x);
                }
            }
        }
    }
    let python = python_missing(&modules);
    ALL.iter()
        .map(|o| {
            let why = match o.probe {
                Probe::Python(m) => python_lacks(m, &python),
                _ => o.missing(),
            };
            (*o, why)
        })
        .collect()
}

/// The repository's `python/` (where `puma_rt` is), then the inherited `PYTHONPATH`: what the
/// Python-controller tests give their `python3`, and what the probe looks with.
pub fn python_path() -> OsString {
    let mut p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../python")
        .into_os_string();
    if let Some(old) = std::env::var_os("PYTHONPATH").filter(|o| !o.is_empty()) {
        p.push(":");
        p.push(old);
    }
    p
}

/// The modules among `modules` that `python3` does not find (`Err`: python3 did not answer).
fn python_missing(modules: &[&str]) -> Result<Vec<String>, String> {
    // find_spec finds a module without importing it: one python3 start-up for all of them.
    let script = "import sys, importlib.util as u\n\
                  for m in sys.argv[1:]:\n    \
                  if u.find_spec(m) is None: print(m)";
    let out = Command::new("python3")
        .arg("-c")
        .arg(script)
        .args(modules)
        .env("PYTHONPATH", python_path())
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("python3 cannot be run ({e})"))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(format!("python3 failed ({})", err.trim()));
    }
    Ok(String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .map(str::to_string)
        .collect())
}

/// Why `modules` are not all there, from the answer of [`python_missing`] (maybe for more).
fn python_lacks(modules: &[&str], answer: &Result<Vec<String>, String>) -> Option<String> {
    match answer {
        Err(e) => Some(e.clone()),
        Ok(missing) => {
            let lack: Vec<&str> = modules
                .iter()
                .copied()
                .filter(|m| missing.iter().any(|x| x == m))
                .collect();
            (!lack.is_empty()).then(|| format!("python3 finds no module {}", lack.join(", ")))
        }
    }
}

fn node_missing() -> Option<String> {
    let ok = Command::new("node")
        .arg("--version")
        .stdin(Stdio::null())
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        return Some("`node --version` fails".to_string());
    }
    let installed = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/live_client/node_modules/@foxglove/ws-protocol")
        .exists();
    (!installed && on_path("npm").is_none())
        .then(|| "no npm on PATH to install the live client's packages".to_string())
}

/// `None` if the effective uid is 0 (and, with `mount`, `CAP_SYS_ADMIN` is effective).
fn root_missing(mount: bool) -> Option<String> {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .map(|v| v.split_whitespace().map(str::to_string).collect::<Vec<_>>())
            .unwrap_or_default()
    };
    let euid = field("Uid:").get(1).cloned().unwrap_or_default();
    if euid != "0" {
        return Some(format!("the effective uid is {euid}, not 0"));
    }
    const CAP_SYS_ADMIN: u32 = 21;
    let caps = field("CapEff:")
        .first()
        .and_then(|c| u64::from_str_radix(c, 16).ok())
        .unwrap_or(0);
    (mount && caps & (1 << CAP_SYS_ADMIN) == 0)
        .then(|| "root without CAP_SYS_ADMIN (mount is not allowed)".to_string())
}

/// Why no network namespace can be made here, if not: `ip` or `unshare` missing, or `ip netns
/// add` refused (a container without the right).
fn netns_missing() -> Option<String> {
    for tool in ["ip", "unshare"] {
        if on_path(tool).is_none() {
            return Some(format!("no {tool} on PATH"));
        }
    }
    // One name per probe: the tests of one binary probe in parallel.
    static PROBES: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = PROBES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let name = format!("puma-probe-{}-{n}", std::process::id());
    let out = Command::new("ip")
        .args(["netns", "add", &name])
        .stdin(Stdio::null())
        .output();
    let _ = Command::new("ip").args(["netns", "delete", &name]).output();
    match out {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(format!(
            "`ip netns add` failed: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        )),
        Err(e) => Some(format!("`ip netns add` cannot run: {e}")),
    }
}

/// Where `name` is on `PATH`, if anywhere.
fn on_path(name: &str) -> Option<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| {
            std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        })
}
