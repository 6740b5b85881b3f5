//! `robodiag export foxglove IN.mcap --out OUT.mcap`: a sample log as JSON messages that Foxglove
//! plots, one per frame, with a verdict file's channels copied in (`robodiag_report::foxglove`).

use std::path::PathBuf;

use clap::{Args, Subcommand};

/// The formats `robodiag export` writes.
#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// A sample log (`robodiag import`, `simulate`, …) as Foxglove-plottable JSON: topic
    /// `/robodiag/signal/<sensor>`, one message per frame `{"t_ns": …, "<channel>": value}`, a JSON
    /// schema per topic, no dots inside keys; `--verdicts V.mcap` copies `robodiag replay --out
    /// V.mcap`'s verdict topics in, so a signal and its verdicts plot together.
    Foxglove(FoxgloveArgs),
}

/// Arguments of `robodiag export foxglove`.
#[derive(Debug, Args)]
pub struct FoxgloveArgs {
    /// The sample log.
    pub log: PathBuf,
    /// The MCAP file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Write every N-th frame only (1: all; a 12 kHz signal is 12 000 messages a second).
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// A verdict MCAP file (`robodiag replay LOG --out V.mcap`) whose topics are copied in.
    #[arg(long)]
    pub verdicts: Option<PathBuf>,
}

/// Runs `robodiag export`.
///
/// # Errors
///
/// An unreadable log or verdict file, an output that may not or cannot be written.
pub fn run(cmd: ExportCommand) -> anyhow::Result<()> {
    match cmd {
        ExportCommand::Foxglove(a) => {
            let mut inputs = vec![a.log.as_path()];
            if let Some(v) = &a.verdicts {
                inputs.push(v.as_path());
            }
            crate::output::check_output(&a.out, &inputs)?;
            let c = robodiag_report::foxglove::export_foxglove(
                &a.log,
                &a.out,
                a.every,
                a.verdicts.as_deref(),
            )?;
            crate::outln!(
                "wrote {}: {} signal topics, {} frame messages, {} verdict messages",
                a.out.display(),
                c.sensors,
                c.frames,
                c.verdicts
            )
        }
    }
}
