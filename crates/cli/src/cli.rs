//! Argument parsing and dispatch.
//!
//! Each command's arguments live beside its implementation in [`crate::commands`]; this module only
//! assembles them into one parser.

use std::ffi::OsString;

use clap::{Parser, Subcommand};

use crate::commands;

/// robodiag: streaming fault diagnosis for robots.
#[derive(Debug, Parser)]
#[command(name = "robodiag", version, about, long_about = None)]
pub struct Cli {
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands of the `robodiag` binary.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Write a deterministic synthetic sample log with a known fault.
    Simulate(commands::simulate::SimulateArgs),
    /// Import a data set into an MCAP sample log.
    #[command(subcommand)]
    Import(commands::import::ImportCommand),
    /// Run one DSP stage on a signal file (.npy in, .npy out).
    #[command(subcommand)]
    Dsp(commands::dsp::DspCommand),
    /// Show a model bundle, or predict class probabilities for a feature file.
    #[command(subcommand)]
    Model(commands::model::ModelCommand),
    /// Combine mass functions given as JSON (Dempster–Shafer fusion) and print the result as JSON.
    Fuse(commands::fuse::FuseArgs),
    /// Windows + features for training: F.npy (rows × features) and the F.json sidecar.
    Features(commands::features::FeaturesArgs),
    /// The main job: samples in from shared memory, verdicts and health out, until SIGINT/SIGTERM.
    Daemon(commands::daemon::DaemonArgs),
    /// Run a recorded MCAP log through the engine; print a summary (accuracy where labels are present).
    Replay(commands::replay::ReplayArgs),
    /// Feed recorded samples (MCAP log or .npy) into shared memory as a sensor would.
    Publish(commands::publish::PublishArgs),
    /// Print verdicts (or health) from shared memory as JSON lines.
    Listen(commands::listen::ListenArgs),
}

/// Parses `args` (the program name first) and runs the command.
///
/// `--help` and `--version` print and exit the process, as clap does.
///
/// # Errors
///
/// Whatever the command reports; the binary prints it as one line and exits non-zero.
pub fn run<I, T>(args: I) -> anyhow::Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = Cli::parse_from(args);
    dispatch(cli.command)
}

/// Runs an already parsed command.
///
/// # Errors
///
/// Whatever the command reports.
pub fn dispatch(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Simulate(args) => commands::simulate::run(args),
        Command::Import(cmd) => commands::import::run(cmd),
        Command::Dsp(cmd) => commands::dsp::run(cmd),
        Command::Model(cmd) => commands::model::run(cmd),
        Command::Fuse(args) => commands::fuse::run(args),
        Command::Features(args) => commands::features::run(args),
        Command::Daemon(args) => commands::daemon::run(args),
        Command::Replay(args) => commands::replay::run(args),
        Command::Publish(args) => commands::publish::run(args),
        Command::Listen(args) => commands::listen::run(args),
    }
}
