//! Each user's own iceoryx2 root: the directory under which iceoryx2 keeps a run's node files,
//! static service descriptions and event sockets, readable by its owner only.
//!
//! iceoryx2's default root, `/tmp/iceoryx2/`, belongs to whoever ran first; every other user's
//! run then fails to create its node. puma-rt gives each user a root of their own, set through
//! iceoryx2's configuration ([`crate::topology::config`]):
//!
//! 1. `$PUMA_IPC_ROOT`, if set (an absolute path; created if missing);
//! 2. else `$XDG_RUNTIME_DIR/puma-rt/`, if `$XDG_RUNTIME_DIR` is an absolute directory of the
//!    user's;
//! 3. else `puma-rt-<uid>/` in the temporary directory (`$TMPDIR` or `/tmp`).
//!
//! The directory is created with mode `0700`. An existing one must be a real directory (not a
//! symlink) owned by the user; group and other permission bits are removed. The shared-memory
//! files of a run (in `/dev/shm`) are created by iceoryx2 with mode `0600`, and their names
//! start with a per-user prefix ([`crate::topology::PREFIX`] plus the uid), so two users never
//! meet there either.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The environment variable that chooses the iceoryx2 root explicitly.
pub const ROOT_ENV: &str = "PUMA_IPC_ROOT";

/// Longest root path accepted: iceoryx2 puts Unix sockets under it, and a socket path has at
/// most 107 bytes; the names it appends take up to about 60.
pub const MAX_ROOT_LEN: usize = 44;

/// The user's iceoryx2 root cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("iceoryx2 root {}: {problem}; {fix}", path.display())]
pub struct RootError {
    /// The directory.
    pub path: PathBuf,
    /// What is wrong with it.
    pub problem: String,
    /// What to do.
    pub fix: String,
}

/// The effective user id of this process.
pub fn uid() -> u32 {
    // SAFETY: no arguments, cannot fail.
    unsafe { libc::geteuid() }
}

/// Where this user's root is, before it is checked: from [`ROOT_ENV`], `$XDG_RUNTIME_DIR` or
/// the temporary directory (see the module documentation).
pub fn root_candidate() -> PathBuf {
    candidate_from(
        std::env::var_os(ROOT_ENV).map(PathBuf::from),
        std::env::var_os("XDG_RUNTIME_DIR").map(PathBuf::from),
        std::env::temp_dir(),
        uid(),
    )
}

fn candidate_from(
    explicit: Option<PathBuf>,
    xdg: Option<PathBuf>,
    tmp: PathBuf,
    uid: u32,
) -> PathBuf {
    if let Some(p) = explicit.filter(|p| !p.as_os_str().is_empty()) {
        return p;
    }
    if let Some(x) = xdg.filter(|x| x.is_absolute()) {
        let owned = std::fs::metadata(&x)
            .map(|m| m.is_dir() && m.uid() == uid)
            .unwrap_or(false);
        if owned {
            return x.join("puma-rt");
        }
    }
    tmp.join(format!("puma-rt-{uid}"))
}

/// This user's iceoryx2 root, created and checked once per process (see the module
/// documentation); the path ends with `/`.
pub fn user_root() -> Result<&'static Path, RootError> {
    static ROOT: OnceLock<Result<PathBuf, RootError>> = OnceLock::new();
    match ROOT.get_or_init(|| prepare(&root_candidate(), uid())) {
        Ok(p) => Ok(p.as_path()),
        Err(e) => Err(e.clone()),
    }
}

fn fix_env() -> String {
    format!("or set {ROOT_ENV} to a short absolute path of a directory of yours")
}

/// Create `path` (mode 0700) if missing and check it is a directory of `uid`'s that nobody else
/// can read; the returned path ends with `/`.
pub fn prepare(path: &Path, uid: u32) -> Result<PathBuf, RootError> {
    let fail = |problem: String, fix: String| RootError {
        path: path.to_path_buf(),
        problem,
        fix,
    };
    if !path.is_absolute() {
        return Err(fail("is not an absolute path".into(), fix_env()));
    }
    let text = path.to_string_lossy();
    if text.len() + 1 > MAX_ROOT_LEN {
        return Err(fail(
            format!(
                "is {} bytes long; at most {} fit, since iceoryx2 puts Unix sockets (107 bytes at most) under it",
                text.len() + 1,
                MAX_ROOT_LEN
            ),
            fix_env(),
        ));
    }
    if let Some(parent) = path.parent() {
        if !parent.is_dir() {
            return Err(fail(
                format!("its parent {} is not a directory", parent.display()),
                format!("create it, {}", fix_env()),
            ));
        }
    }
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            use std::os::unix::fs::DirBuilderExt;
            if let Err(e) = std::fs::DirBuilder::new().mode(0o700).create(path) {
                // Another process of the same user may have just created it.
                if e.kind() != std::io::ErrorKind::AlreadyExists {
                    return Err(fail(
                        format!("cannot be created: {e}"),
                        format!("check the permissions of its parent, {}", fix_env()),
                    ));
                }
            }
        }
        Err(e) => {
            return Err(fail(
                format!("cannot be examined: {e}"),
                format!("check the permissions of its parent, {}", fix_env()),
            ))
        }
        Ok(_) => {}
    }
    let meta = std::fs::symlink_metadata(path).map_err(|e| {
        fail(
            format!("cannot be examined: {e}"),
            format!("check the permissions of its parent, {}", fix_env()),
        )
    })?;
    if meta.file_type().is_symlink() {
        return Err(fail(
            "is a symbolic link; a root must be a real directory, so nobody can redirect it".into(),
            format!("remove the link, {}", fix_env()),
        ));
    }
    if !meta.is_dir() {
        return Err(fail(
            "exists and is not a directory".into(),
            format!("remove it, {}", fix_env()),
        ));
    }
    if meta.uid() != uid {
        return Err(fail(
            format!(
                "belongs to uid {}, not to you (uid {uid}): another user created it",
                meta.uid()
            ),
            format!("its owner (or root) should remove it, {}", fix_env()),
        ));
    }
    if meta.mode() & 0o077 != 0 {
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o700)).map_err(|e| {
            fail(
                format!(
                    "is readable by others (mode {:o}) and cannot be restricted: {e}",
                    meta.mode() & 0o777
                ),
                format!("chmod 700 it, {}", fix_env()),
            )
        })?;
    }
    let mut s = path.as_os_str().to_os_string();
    if !text.ends_with('/') {
        s.push("/");
    }
    Ok(PathBuf::from(s))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let p = std::env::temp_dir().join(format!("pr-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        p
    }

    #[test]
    fn candidates_in_order() {
        let tmp = PathBuf::from("/tmp");
        assert_eq!(
            candidate_from(Some("/x/y".into()), None, tmp.clone(), 5),
            PathBuf::from("/x/y")
        );
        assert_eq!(
            candidate_from(Some("".into()), None, tmp.clone(), 5),
            PathBuf::from("/tmp/puma-rt-5")
        );
        // An XDG directory that is not the user's is passed over.
        assert_eq!(
            candidate_from(None, Some("/nonexistent-xdg".into()), tmp.clone(), 5),
            PathBuf::from("/tmp/puma-rt-5")
        );
        let own = scratch("xdg");
        std::fs::create_dir(&own).unwrap();
        assert_eq!(
            candidate_from(None, Some(own.clone()), tmp.clone(), uid()),
            own.join("puma-rt")
        );
        assert_eq!(
            candidate_from(None, Some("relative".into()), tmp, 5),
            PathBuf::from("/tmp/puma-rt-5")
        );
        std::fs::remove_dir_all(&own).unwrap();
    }

    #[test]
    fn creates_an_owner_only_directory_and_restricts_a_loose_one() {
        let p = scratch("new");
        let got = prepare(&p, uid()).unwrap();
        assert!(got.to_string_lossy().ends_with('/'));
        let m = std::fs::metadata(&p).unwrap();
        assert_eq!(m.mode() & 0o777, 0o700);
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
        prepare(&p, uid()).unwrap();
        assert_eq!(std::fs::metadata(&p).unwrap().mode() & 0o777, 0o700);
        std::fs::remove_dir_all(&p).unwrap();
    }

    #[test]
    fn refuses_what_is_not_the_users_directory() {
        let p = scratch("other");
        std::fs::create_dir(&p).unwrap();
        let e = prepare(&p, uid() + 1).unwrap_err();
        assert!(e.problem.contains("belongs to uid"), "{e}");
        assert!(e.to_string().contains(ROOT_ENV), "{e}");
        let link = scratch("link");
        std::os::unix::fs::symlink(&p, &link).unwrap();
        let e = prepare(&link, uid()).unwrap_err();
        assert!(e.problem.contains("symbolic link"), "{e}");
        let file = scratch("file");
        std::fs::write(&file, b"x").unwrap();
        assert!(prepare(&file, uid())
            .unwrap_err()
            .problem
            .contains("not a directory"));
        assert!(prepare(Path::new("relative/dir"), uid()).is_err());
        let long = PathBuf::from(format!("/tmp/{}", "x".repeat(60)));
        assert!(prepare(&long, uid())
            .unwrap_err()
            .problem
            .contains("bytes long"));
        for q in [&p, &link, &file] {
            let _ = std::fs::remove_file(q);
            let _ = std::fs::remove_dir_all(q);
        }
    }
}
