//! Probes the tests' optional dependencies (`tests/common/optional.rs`: Python packages, Node.js,
//! root) and sets `no_<dependency>` for each one missing and not required, so the tests that need
//! it are compiled ignored with the reason (`cargo test` prints `ignored, SKIPPED: needs …`).
//! Never fails the build: a tool that is missing is only a dependency that is missing.
//!
//! It probes again when `PATH`, a `PUMA_REQUIRE_…` variable, the Python environment variables or
//! the live client's packages (`npm ci`'s marker) change. A package installed
//! without any of those changing is not seen until `touch supervisor/build.rs` (or `cargo clean
//! -p puma-supervisor`); the test `optional_deps` fails until then, saying so.

#[allow(dead_code)]
#[path = "tests/common/optional.rs"]
mod optional;

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-changed=tests/common/optional.rs");
    // `npm ci`'s marker when the client's packages are there, else the folder they would go in
    // (a path that does not exist would make cargo run this script on every build).
    let marker = "tests/live_client/node_modules/.package-lock.json";
    if std::path::Path::new(marker).exists() {
        println!("cargo::rerun-if-changed={marker}");
    } else {
        println!("cargo::rerun-if-changed=tests/live_client");
    }
    for var in [
        "PATH",
        "PYTHONPATH",
        "PYTHONHOME",
        "VIRTUAL_ENV",
        "CONDA_PREFIX",
        "PYENV_VERSION",
    ] {
        println!("cargo::rerun-if-env-changed={var}");
    }
    let mut skipped = Vec::new();
    for (o, missing) in optional::probe_all() {
        println!("cargo::rustc-check-cfg=cfg({})", o.cfg);
        println!("cargo::rerun-if-env-changed={}", o.require);
        if missing.is_some() && !o.required() {
            println!("cargo::rustc-cfg={}", o.cfg);
            skipped.push(o.cfg);
        }
    }
    // What the tests see of it (`optional_deps` checks it against the probes at run time).
    println!("cargo::rustc-env=PUMA_TESTS_SKIPPED={}", skipped.join(","));
}
