//! `robodiag import cwru DIR --out LOG.mcap`, `robodiag import mcap IN --out LOG.mcap` and
//! `robodiag import manifest MANIFEST.csv --out LOG.mcap`: the arguments; the importers are in
//! [`robodiag_sim::import`] (the manifest's format in [`robodiag_sim::import::manifest`]). An import
//! that would write nothing is an error.

use std::path::PathBuf;

use clap::{Args, Subcommand};
use robodiag_io::log::DEFAULT_BLOCK_FRAMES;
use robodiag_sim::import::manifest::{ManifestImport, import_manifest};
use robodiag_sim::import::{CwruImport, McapImport, import_cwru, import_mcap};

/// The data sets `robodiag import` knows.
#[derive(Debug, Subcommand)]
pub enum ImportCommand {
    /// The CWRU bearing data (manifest.json + npy/) into one MCAP log.
    Cwru(CwruArgs),
    /// Any log the reader accepts (robodiag, ROS 2 messages of any type, JSON samples) into a robodiag log.
    Mcap(McapArgs),
    /// Your own recordings listed in a CSV manifest (WAV, CSV, .npy, .mat, MCAP; columns path,
    /// sensor, channel, source, sample_rate_hz, class, group, rpm, t_start_s, t_end_s) into one log
    /// with recording and segment labels.
    Manifest(ManifestArgs),
}

/// Arguments of `robodiag import manifest`.
#[derive(Debug, Clone, Args)]
pub struct ManifestArgs {
    /// The manifest CSV (paths in it are relative to its directory).
    pub manifest: PathBuf,
    /// The robodiag log to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Chunk compression: zstd, lz4 or none.
    #[arg(long, default_value = "zstd")]
    pub compression: String,
    /// Frames per sample message.
    #[arg(long, default_value_t = DEFAULT_BLOCK_FRAMES)]
    pub block_frames: usize,
}

impl From<ManifestArgs> for ManifestImport {
    fn from(a: ManifestArgs) -> Self {
        Self {
            manifest: a.manifest,
            out: a.out,
            compression: a.compression,
            block_frames: a.block_frames,
        }
    }
}

/// Arguments of `robodiag import mcap`.
#[derive(Debug, Clone, Args)]
pub struct McapArgs {
    /// The MCAP file to read.
    pub input: PathBuf,
    /// The robodiag log to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Chunk compression: zstd, lz4 or none.
    #[arg(long, default_value = "zstd")]
    pub compression: String,
}

impl From<McapArgs> for McapImport {
    fn from(a: McapArgs) -> Self {
        Self {
            input: a.input,
            out: a.out,
            compression: a.compression,
        }
    }
}

/// Arguments of `robodiag import cwru`.
#[derive(Debug, Clone, Args)]
pub struct CwruArgs {
    /// The data set directory (holds manifest.json and npy/).
    pub dir: PathBuf,
    /// The MCAP log to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Only these labels (normal, inner, ball, outer), comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub labels: Vec<String>,
    /// Only these loads in hp, comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub loads: Vec<u32>,
    /// Only these recording ids (`105` or `097`), comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub ids: Vec<String>,
    /// Accelerometer channels to import (DE, FE, BA); recordings without one skip it.
    #[arg(long, value_delimiter = ',', default_values_t = ["DE".to_owned(), "FE".to_owned()])]
    pub channels: Vec<String>,
    /// Start of the imported slice of every recording, as a fraction of its length in [0, 1).
    #[arg(long, default_value_t = 0.0)]
    pub start: f64,
    /// Length of the imported slice in seconds (default: to the end).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Use the derived 12 kHz files for the 48 kHz normal recording 097.
    #[arg(long)]
    pub normal_12k: bool,
    /// Chunk compression: zstd, lz4 or none.
    #[arg(long, default_value = "zstd")]
    pub compression: String,
    /// Frames per sample message.
    #[arg(long, default_value_t = DEFAULT_BLOCK_FRAMES)]
    pub block_frames: usize,
}

impl From<CwruArgs> for CwruImport {
    fn from(a: CwruArgs) -> Self {
        Self {
            dir: a.dir,
            out: a.out,
            labels: a.labels,
            loads: a.loads,
            ids: a.ids,
            channels: a.channels,
            start: a.start,
            duration: a.duration,
            normal_12k: a.normal_12k,
            compression: a.compression,
            block_frames: a.block_frames,
        }
    }
}

/// Runs `robodiag import`.
///
/// # Errors
///
/// [`robodiag_sim::import::ImportError`] or [`robodiag_sim::import::manifest::ManifestError`] as one
/// line naming the file (and for a manifest the line and column).
pub fn run(cmd: ImportCommand) -> anyhow::Result<()> {
    match cmd {
        ImportCommand::Cwru(args) => {
            let out = args.out.clone();
            crate::output::check_output(&out, &[&args.dir])?;
            let summary = import_cwru(&args.into())?;
            tracing::info!(
                "wrote {} sensors from {} recordings ({} frames) to {}",
                summary.sensors,
                summary.recordings,
                summary.frames,
                out.display()
            );
            Ok(())
        }
        ImportCommand::Mcap(args) => {
            let out = args.out.clone();
            crate::output::check_output(&out, &[&args.input])?;
            let (blocks, skipped) = import_mcap(&args.into())?;
            if !skipped.is_empty() {
                tracing::warn!(
                    "skipped {} channels it cannot use: {}",
                    skipped.len(),
                    skipped.join(", ")
                );
            }
            tracing::info!("wrote {blocks} blocks to {}", out.display());
            Ok(())
        }
        ImportCommand::Manifest(args) => {
            let out = args.out.clone();
            crate::output::check_output(&out, &[&args.manifest])?;
            let s = import_manifest(&args.into())?;
            tracing::info!(
                "wrote {} sensors ({} frames from {} streams, {} recording labels, {} segment labels) to {}",
                s.sensors,
                s.frames,
                s.streams,
                s.labels,
                s.segments,
                out.display()
            );
            Ok(())
        }
    }
}
