//! # puma-supervisor
//!
//! The command users run. Each subcommand turns its flags into options and calls the library
//! crates: `puma-stack` runs a run, `puma-recording` writes and reads `run.mcap`,
//! `puma-analysis` computes the metrics and draws the figures, `puma-campaign` runs campaigns.

pub mod cli;
pub mod commands;
pub mod output;
pub mod replay;
