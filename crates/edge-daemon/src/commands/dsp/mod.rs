//! `robodiag dsp ...`: one DSP stage on a signal file, for analysis and checking.
//!
//! Each stage has its own submodule with its arguments and its implementation.

use clap::Subcommand;

/// The DSP stages the command line exposes.
#[derive(Debug, Subcommand)]
pub enum DspCommand {}

/// Runs one DSP stage.
///
/// # Errors
///
/// Bad input files, invalid stage options, or a failing write.
pub fn run(cmd: DspCommand) -> anyhow::Result<()> {
    match cmd {}
}
