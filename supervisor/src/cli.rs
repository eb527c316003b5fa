//! The command line of `puma-supervisor` (clap).

use clap::{Parser, Subcommand, ValueEnum};
use puma_shared::scenario::ControllerChoice;
use std::path::PathBuf;

/// puma-rt supervisor: runs the PUMA 560 under the ANSMC or the classical SMC.
#[derive(Debug, Parser)]
#[command(name = "puma-supervisor", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scenario (a file, or a built-in name; default joint-uncertain) and write
    /// summary.json and the plots into the run folder.
    Run(RunArgs),
    /// Run ANSMC and SMC on the same scenario and print them side by side with the ratios.
    Compare(CompareArgs),
}

/// How plant and controller run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// One process, tick by tick, as fast as possible.
    Inprocess,
}

impl Mode {
    /// The name used in files.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Inprocess => "inprocess",
        }
    }
}

/// A control law on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ControllerArg {
    /// Adaptive neuro-sliding-mode control (the paper's).
    Ansmc,
    /// Classical sliding-mode control (eq. 30).
    Smc,
}

impl From<ControllerArg> for ControllerChoice {
    fn from(c: ControllerArg) -> Self {
        match c {
            ControllerArg::Ansmc => ControllerChoice::Ansmc,
            ControllerArg::Smc => ControllerChoice::Smc,
        }
    }
}

/// Options shared by `run` and `compare`.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// How plant and controller run.
    #[arg(long, value_enum, default_value_t = Mode::Inprocess)]
    pub mode: Mode,
    /// Output folder (default: runs/<UTC time>-<scenario>-<controller>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the scenario's duration, s of simulated time.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Skip writing the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
}

/// `run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Scenario file, or a built-in name (joint-nominal, joint-uncertain, butterfly-nominal,
    /// butterfly-uncertain).
    pub scenario: Option<String>,
    /// Control law (default: the scenario's `controller.kind`).
    #[arg(long, value_enum)]
    pub controller: Option<ControllerArg>,
    /// Shared options.
    #[command(flatten)]
    pub common: CommonArgs,
}

/// `compare`.
#[derive(Debug, Clone, clap::Args)]
pub struct CompareArgs {
    /// Scenario file, or a built-in name.
    pub scenario: String,
    /// Shared options.
    #[command(flatten)]
    pub common: CommonArgs,
}
