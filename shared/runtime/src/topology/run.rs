//! [`Topology`], the services of one run (its prefix, namespace and run id), its
//! [`TopologyBuilder`], and the names of its services and nodes.

use super::config::config_of;
use super::naming::file_name;
use super::{Access, Role, TopologyError, NAMESPACE, PREFIX};
use iceoryx2::prelude::*;

/// The services of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topology {
    pub(super) prefix: FileName,
    pub(super) namespace: String,
    pub(super) run_id: String,
    /// Open the role services, never create them ([`Topology::joining`]).
    pub(super) join_only: bool,
}

/// Builds a [`Topology`] with another prefix or namespace than the project's (iceoryx2 style:
/// `Topology::builder().prefix(b"pumabench_").namespace("pumabench/ipc").run_id(id).create()`).
#[derive(Debug, Clone)]
pub struct TopologyBuilder {
    prefix: Vec<u8>,
    namespace: String,
    run_id: Option<String>,
}

impl TopologyBuilder {
    /// The iceoryx2 file-name prefix of every resource (default [`PREFIX`]). A prefix of its own
    /// keeps a topology's nodes out of the project's dead-node scans and vice versa.
    pub fn prefix(mut self, prefix: &[u8]) -> Self {
        self.prefix = prefix.to_vec();
        self
    }

    /// The first part of every service name, `<namespace>/<run>/<name>` (default [`NAMESPACE`]).
    pub fn namespace(mut self, namespace: &str) -> Self {
        self.namespace = namespace.to_string();
        self
    }

    /// The run id (default: [`Topology::fresh_run_id`]).
    pub fn run_id(mut self, run_id: &str) -> Self {
        self.run_id = Some(run_id.to_string());
        self
    }

    /// The topology, once the prefix is a valid file name and the names valid service names.
    pub fn create(self) -> Result<Topology, TopologyError> {
        let topo = Topology {
            prefix: file_name(&self.prefix)?,
            namespace: self.namespace,
            run_id: self.run_id.unwrap_or_else(Topology::fresh_run_id),
            join_only: false,
        };
        topo.service_name("x")?;
        Ok(topo)
    }
}

impl Topology {
    /// The topology of run `run_id` (letters, digits, `-`), with the project's prefix and
    /// namespace.
    pub fn new(run_id: &str) -> Self {
        Topology {
            prefix: file_name(PREFIX).expect("valid prefix"),
            namespace: NAMESPACE.to_string(),
            run_id: run_id.to_string(),
            join_only: false,
        }
    }

    /// This topology for a process that joins a run (plant, controller): it opens the role
    /// services the supervisor created and never creates one, so a process started for a run
    /// that does not exist (a wrong run id, another user's root) fails instead of waiting in a
    /// run of its own.
    pub fn joining(mut self) -> Self {
        self.join_only = true;
        self
    }

    pub(super) fn role_access(&self) -> Access {
        if self.join_only {
            Access::Open
        } else {
            Access::OpenOrCreate
        }
    }

    /// A topology with another prefix or namespace (see [`TopologyBuilder`]).
    pub fn builder() -> TopologyBuilder {
        TopologyBuilder {
            prefix: PREFIX.to_vec(),
            namespace: NAMESPACE.to_string(),
            run_id: None,
        }
    }

    /// The iceoryx2 configuration of this topology (its prefix and the uid, the user's root).
    pub fn config(&self) -> Result<Config, TopologyError> {
        config_of(&self.prefix)
    }

    /// A fresh run id: pid and time.
    pub fn fresh_run_id() -> String {
        format!(
            "{}-{:x}",
            std::process::id(),
            crate::clock::monotonic_ns() ^ (std::process::id() as u64).rotate_left(40)
        )
    }

    /// The run id.
    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    /// What every service name of this run starts with, `<namespace>/<run id>` (the services
    /// are `<this>/tick`, `<this>/plant/wake`, ...).
    pub fn service_prefix(&self) -> String {
        format!("{}/{}", self.namespace, self.run_id)
    }

    /// The node name of `role` in this run.
    pub fn node_name(&self, role: Role) -> String {
        format!("{}/{}", role.name(), self.run_id)
    }

    pub(super) fn service_name(&self, suffix: &str) -> Result<ServiceName, TopologyError> {
        let s = format!("{}/{}/{suffix}", self.namespace, self.run_id);
        ServiceName::new(&s).map_err(|_| TopologyError::Name(s))
    }
}
