//! Records the git revision the crate was built from (for summaries, benchmarks and the MCAP
//! metadata). Outside a git checkout it is "unknown".

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let rev = git(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
        .map(|s| !s.is_empty())
        .unwrap_or(false);
    let rev = if dirty { format!("{rev}-dirty") } else { rev };
    println!("cargo:rustc-env=PUMA_GIT_REVISION={rev}");
    if let Some(top) = git(&["rev-parse", "--show-toplevel"]) {
        for f in ["HEAD", "index"] {
            println!("cargo:rerun-if-changed={top}/.git/{f}");
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}
