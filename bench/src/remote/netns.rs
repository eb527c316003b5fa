//! Two "hosts" on one machine: a network namespace each, joined by a veth pair, removed again
//! when dropped (also on an error path).

use std::process::{Command, Output};

/// Why the namespaces could not be made.
#[derive(Debug, thiserror::Error)]
pub enum NetnsError {
    /// `ip` could not run.
    #[error("ip {args}: {source}")]
    Spawn {
        /// The arguments.
        args: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// `ip` failed (not root? no netns support?).
    #[error("ip {args}: {stderr} (puma-bench remote needs root and network namespaces)")]
    Failed {
        /// The arguments.
        args: String,
        /// Its stderr.
        stderr: String,
    },
}

/// Run `ip ARGS`.
fn ip(args: &[&str]) -> Result<Output, NetnsError> {
    let joined = args.join(" ");
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|source| NetnsError::Spawn {
            args: joined.clone(),
            source,
        })?;
    if !out.status.success() {
        return Err(NetnsError::Failed {
            args: joined,
            stderr: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        });
    }
    Ok(out)
}

/// A pair of network namespaces joined by a veth pair: the plant's (`10.77.0.1/24`) and the
/// controller's (`10.77.0.2/24`).
pub struct TwoHosts {
    /// The plant host's namespace.
    pub plant: String,
    /// The controller host's namespace.
    pub controller: String,
}

impl TwoHosts {
    /// Make them (named after `tag` and this process's pid).
    pub fn new(tag: &str) -> Result<Self, NetnsError> {
        let pid = std::process::id();
        let h = TwoHosts {
            plant: format!("pumab-p-{pid}-{tag}"),
            controller: format!("pumab-c-{pid}-{tag}"),
        };
        let short = format!("{}", pid % 1_000_000);
        let (va, vb) = (format!("pba{short}"), format!("pbb{short}"));
        ip(&["netns", "add", &h.plant])?;
        // From here on, a failure removes what was made (drop).
        ip(&["netns", "add", &h.controller])?;
        ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb])?;
        ip(&["link", "set", &va, "netns", &h.plant])?;
        ip(&["link", "set", &vb, "netns", &h.controller])?;
        for (ns, dev, addr) in [
            (&h.plant, &va, super::PLANT_ADDR),
            (&h.controller, &vb, super::CONTROLLER_ADDR),
        ] {
            ip(&["-n", ns, "addr", "add", &format!("{addr}/24"), "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(h)
    }

    /// A command run in namespace `ns` (`ip netns exec NS PROGRAM`).
    pub fn exec(ns: &str, program: &std::path::Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]).arg(program);
        c
    }

    /// A shell command run in the controller's namespace, in a mount namespace of its own with
    /// an empty tmpfs on `/dev/shm` and `/tmp` (nothing shared with the plant's side).
    pub fn isolated_controller(&self, command: &str) -> Command {
        let mut c = Command::new("ip");
        c.args([
            "netns",
            "exec",
            &self.controller,
            "unshare",
            "-m",
            "sh",
            "-c",
        ])
        .arg(format!(
            "mount -t tmpfs none /dev/shm && mount -t tmpfs none /tmp && exec {command}"
        ));
        c
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        for ns in [&self.plant, &self.controller] {
            let _ = Command::new("ip").args(["netns", "delete", ns]).output();
        }
    }
}
