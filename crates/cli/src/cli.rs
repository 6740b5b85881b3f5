//! Argument parsing and dispatch.
//!
//! Each command's arguments live beside its implementation in [`crate::commands`]; this module only
//! assembles them into one parser.

use std::ffi::OsString;

use anyhow::bail;
use clap::{Parser, Subcommand, ValueEnum};

use crate::commands;

/// robodiag: streaming fault diagnosis for robots.
#[derive(Debug, Parser)]
#[command(name = "robodiag", version, about, long_about = None)]
pub struct Cli {
    /// How log lines on stderr look: `text` for people, `json` for one JSON object per line (e.g. under
    /// journald). Default: `$ROBODIAG_LOG_FORMAT`, else `text`. The level comes from `$ROBODIAG_LOG`, else
    /// `$RUST_LOG` (e.g. `debug`, `warn,robodiag_edge_daemon=debug`), else `info`.
    #[arg(long, global = true, value_enum, value_name = "FORMAT")]
    pub log_format: Option<LogFormat>,
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The environment variable that sets the log format when `--log-format` is not given.
pub const LOG_FORMAT_ENV: &str = "ROBODIAG_LOG_FORMAT";

/// The look of the log lines on stderr.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// `robodiag daemon: listening on …`, `robodiag daemon: warning: overrun … sensor=joint3 …`: one
    /// line per event, no timestamps (a terminal or journald has its own).
    Text,
    /// One JSON object per line: `{"timestamp":…,"level":"WARN","message":…,"sensor":…,"target":…}`.
    Json,
}

impl Cli {
    /// The log format: `--log-format`, else `$ROBODIAG_LOG_FORMAT` (`text` or `json`), else text.
    ///
    /// # Errors
    ///
    /// `$ROBODIAG_LOG_FORMAT` set to something else.
    pub fn log_format(&self) -> anyhow::Result<LogFormat> {
        if let Some(f) = self.log_format {
            return Ok(f);
        }
        match std::env::var(LOG_FORMAT_ENV) {
            Err(_) => Ok(LogFormat::Text),
            Ok(v) if v.trim().is_empty() => Ok(LogFormat::Text),
            Ok(v) => match LogFormat::from_str(v.trim(), true) {
                Ok(f) => Ok(f),
                Err(_) => bail!("${LOG_FORMAT_ENV} must be text or json, got {v:?}"),
            },
        }
    }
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
    /// Replay a log into a self-contained HTML report (DIR/index.html, figures as inline SVG).
    Report(commands::report::ReportArgs),
    /// Draw one figure as SVG: an envelope spectrum, a spectrum, a verdict timeline.
    #[command(subcommand)]
    Plot(commands::plot::PlotCommand),
    /// Rewrite a sample log for another tool (Foxglove).
    #[command(subcommand)]
    Export(commands::export::ExportCommand),
    /// Feed recorded samples (MCAP log or .npy) into shared memory as a sensor would.
    Publish(commands::publish::PublishArgs),
    /// Print verdicts (or health) from shared memory as JSON lines.
    Listen(commands::listen::ListenArgs),
}

/// Parses `args` (the program name first) and runs the command (without installing a logger; the binary
/// installs one first).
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
        Command::Report(args) => commands::report::run(args),
        Command::Plot(cmd) => commands::plot::run(cmd),
        Command::Export(cmd) => commands::export::run(cmd),
        Command::Publish(args) => commands::publish::run(args),
        Command::Listen(args) => commands::listen::run(args),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_plot_and_export_parse() {
        let cli = Cli::try_parse_from(["robodiag", "report", "x.mcap", "--out", "d"]).unwrap();
        let Command::Report(a) = cli.command else {
            panic!("not report");
        };
        assert_eq!((a.max_sensors, a.envelope_windows), (12, 6));
        assert!(
            Cli::try_parse_from(["robodiag", "report", "x.mcap"]).is_err(),
            "--out is required"
        );
        let cli = Cli::try_parse_from([
            "robodiag",
            "plot",
            "envelope",
            "--input",
            "x.npy",
            "--sample-rate",
            "12000",
            "--rpm",
            "1797",
            "--out",
            "f.svg",
        ])
        .unwrap();
        assert!(matches!(
            cli.command,
            Command::Plot(commands::plot::PlotCommand::Envelope(_))
        ));
        let cli = Cli::try_parse_from([
            "robodiag", "export", "foxglove", "x.mcap", "--out", "y.mcap", "--every", "4",
        ])
        .unwrap();
        let Command::Export(commands::export::ExportCommand::Foxglove(a)) = cli.command else {
            panic!("not export foxglove");
        };
        assert_eq!(a.every, 4);
        assert!(Cli::try_parse_from(["robodiag", "export", "foxglove", "x.mcap"]).is_err());
    }

    #[test]
    fn log_format_is_global_and_checked() {
        for args in [
            &["robodiag", "--log-format", "json", "listen"][..],
            &["robodiag", "listen", "--log-format", "json"][..],
        ] {
            let cli = Cli::try_parse_from(args).unwrap();
            assert_eq!(cli.log_format, Some(LogFormat::Json), "{args:?}");
            assert_eq!(cli.log_format().unwrap(), LogFormat::Json);
        }
        let cli = Cli::try_parse_from(["robodiag", "listen"]).unwrap();
        assert_eq!(cli.log_format, None);
        assert!(Cli::try_parse_from(["robodiag", "--log-format", "xml", "listen"]).is_err());
    }
}
