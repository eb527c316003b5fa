//! The subcommands of `puma-supervisor`, one module each: flags to options, one call into the
//! library crates, the files and the printed report.

pub mod compare;
pub mod info;
pub mod replay;
pub mod review;
pub mod run;
pub mod sweep;
pub mod sweep_merge;

pub use compare::compare;
pub use info::{info, recover};
pub use replay::{replay, resim};
pub use review::review;
pub use run::{execute, execute_with, run, Prepared, RunOutput, SummaryFile};
pub use sweep::sweep;
pub use sweep_merge::sweep_merge;

/// Read errors of a file the user named are bad input (exit status 2).
pub(crate) fn input_error(e: puma_recording::mcap_read::ReadError) -> anyhow::Error {
    anyhow::Error::new(crate::output::BadInput(e.to_string()))
}
