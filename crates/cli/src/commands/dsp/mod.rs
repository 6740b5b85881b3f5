//! `robodiag dsp ...`: one DSP stage on a signal file, for analysis and checking.
//!
//! Each stage has its own submodule with its arguments and its implementation.

pub mod denoise;
pub mod envelope;
pub mod vmd;
pub mod wpt;

use clap::Subcommand;

/// The DSP stages the command line exposes.
#[derive(Debug, Subcommand)]
pub enum DspCommand {
    /// Wavelet packet transform: one row per level-L node (or per reconstructed node).
    Wpt(wpt::WptArgs),
    /// Wavelet (packet) threshold denoising; SNR/RMSE against --clean.
    Denoise(denoise::DenoiseArgs),
    /// Envelope or envelope spectrum (Hilbert transform), optionally band-passed.
    Envelope(envelope::EnvelopeArgs),
    /// Variational mode decomposition: K x N modes and a JSON sidecar with the centre frequencies.
    Vmd(vmd::VmdArgs),
}

/// Refuses `value` above `max` (the pipeline spec's limits, `robodiag_features::spec::DEFAULT_MAX_*`, so
/// that a `dsp` command and a pipeline accept the same sizes), before anything is planned.
///
/// # Errors
///
/// `{flag} {value}: at most {max} {unit} …`.
pub fn at_most(flag: &str, value: u64, max: u64, unit: &str) -> anyhow::Result<()> {
    if value > max {
        anyhow::bail!(
            "{flag} {value}: at most {max} {unit} are accepted (the pipeline spec's limit; see RELIABILITY.md)"
        );
    }
    Ok(())
}

/// Refuses a wavelet level above the spec's limit ([`robodiag_features::spec::DEFAULT_MAX_LEVEL`]).
///
/// # Errors
///
/// As [`at_most`].
pub fn check_level(flag: &str, level: usize) -> anyhow::Result<()> {
    at_most(
        flag,
        level as u64,
        robodiag_features::spec::DEFAULT_MAX_LEVEL as u64,
        "levels",
    )
}

/// Runs one DSP stage.
///
/// # Errors
///
/// Bad input files, invalid stage options, or a failing write.
pub fn run(cmd: DspCommand) -> anyhow::Result<()> {
    match cmd {
        DspCommand::Wpt(a) => wpt::run(a),
        DspCommand::Denoise(a) => denoise::run(a),
        DspCommand::Envelope(a) => envelope::run(a),
        DspCommand::Vmd(a) => vmd::run(a),
    }
}
