//! The identity of this build, shared by every binary built from it: the git revision (with
//! `-dirty` and a hash of the uncommitted changes) and the version, hashed into `BUILD_ID`.
//! Plant and controller send it in their hello, and the supervisor refuses binaries of another
//! build. Outside a git checkout the revision is "unknown".

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// FNV-1a, 64 bits.
fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn main() {
    let rev = git(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
        .map(|s| !s.is_empty())
        .unwrap_or(false);
    let (rev, changes) = if dirty {
        let diff = git(&["diff", "HEAD"]).unwrap_or_default();
        (format!("{rev}-dirty"), diff)
    } else {
        (rev, String::new())
    };
    let version = std::env::var("CARGO_PKG_VERSION").unwrap_or_default();
    let id = fnv(format!("{version}|{rev}|{:016x}", fnv(changes.as_bytes())).as_bytes());
    println!("cargo:rustc-env=PUMA_GIT_REVISION={rev}");
    println!("cargo:rustc-env=PUMA_BUILD_ID={id:016x}");
    if let Some(top) = git(&["rev-parse", "--show-toplevel"]) {
        for f in ["HEAD", "index"] {
            println!("cargo:rerun-if-changed={top}/.git/{f}");
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}
