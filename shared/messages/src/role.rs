//! The processes of a run (and the supervisor's recorder thread), by the names their iceoryx2
//! nodes and `ps` show.

/// The roles of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// `puma-supervisor`.
    Supervisor,
    /// `puma-plant`.
    Plant,
    /// `puma-controller`.
    Controller,
    /// The supervisor's MCAP writer thread.
    Logger,
}

impl Role {
    /// Process (or thread) name.
    pub fn name(self) -> &'static str {
        match self {
            Role::Supervisor => "puma-supervisor",
            Role::Plant => "puma-plant",
            Role::Controller => "puma-controller",
            Role::Logger => "puma-logger",
        }
    }

    /// Parse a node name `"<role>/<run id>"`.
    pub fn parse_node_name(name: &str) -> Option<(Role, &str)> {
        let (role, run) = name.split_once('/')?;
        let role = [
            Role::Supervisor,
            Role::Plant,
            Role::Controller,
            Role::Logger,
        ]
        .into_iter()
        .find(|r| r.name() == role)?;
        Some((role, run))
    }
}
