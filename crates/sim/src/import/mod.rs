//! Importers: a CSV manifest of the user's own files ([`manifest`]: WAV, CSV, `.npy`, `.mat`, MCAP,
//! with recording and segment labels), any MCAP log the reader accepts ([`import_mcap`]), and the
//! CWRU bearing data set (float32 `.npy` files and
//! `manifest.json`, see `../shared/data/cwru/README.md`) into one MCAP sample log.
//!
//! - One sensor per recording channel, named `<id>_<channel>` (`105_DE`, `097_FE`), with one channel
//!   named after the accelerometer (`DE`), at the recording's true sample rate: 12 kHz for the fault
//!   recordings, 48 kHz for the normal baseline 097 (its native file; `--normal-12k` uses the derived
//!   12 kHz files `npy/097_*_12k.npy` instead).
//! - Labels per sensor ([`RecordingLabel`]): class `normal` or `<fault>_<diameter>` (`inner_0.007`),
//!   fault, diameter (null for normal), load, the file's rpm, source `cwru:<id>`; `extra` holds the file,
//!   the channel, the sample rate and the slice.
//! - Recordings follow one another in time: each starts 1 s after the previous one ended (rounded up to
//!   a whole second), so a replay plays them in manifest order; the channels of one recording share their
//!   timestamps.
//! - Every file is checked before use: its sha256 against the manifest, dtype `<f4`, shape `(n_samples,)`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use sha2::{Digest, Sha256};

use robodiag_io::log::{
    LogCompression, LogError, LogWriter, LogWriterOptions, RecordingLabel, RecordingPart,
};
use robodiag_io::npy::{NpyArray, NpyData, NpyError};

pub mod manifest;
pub mod mat;

/// What `robodiag import mcap` does: which file, where to, how compressed.
#[derive(Debug, Clone)]
pub struct McapImport {
    /// The MCAP file to read.
    pub input: PathBuf,
    /// The robodiag log to write.
    pub out: PathBuf,
    /// Chunk compression: zstd, lz4 or none.
    pub compression: String,
}

/// Re-writes every usable channel of `args.input` (and its labels) as a robodiag log; returns the
/// number of blocks and the skipped channels' topics.
///
/// # Errors
///
/// [`ImportError::Log`] naming the file that could not be read or written;
/// [`ImportError::NoUsableChannel`] (and no log written) if the file has no channel to import.
pub fn import_mcap(args: &McapImport) -> Result<(usize, Vec<String>), ImportError> {
    let compression: LogCompression =
        args.compression.parse().map_err(|_| ImportError::Option {
            option: "compression",
            what: format!("{:?} is not zstd, lz4 or none", args.compression),
        })?;
    let reader = robodiag_io::log::LogReader::open(&args.input)?;
    if reader.sensors().is_empty() {
        return Err(ImportError::NoUsableChannel {
            path: args.input.clone(),
            skipped: reader
                .skipped_channels()
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("; "),
        });
    }
    let mut w = LogWriter::create(
        &args.out,
        LogWriterOptions {
            compression,
            ..LogWriterOptions::default()
        },
    )?;
    for (sensor, label) in reader.labels() {
        w.set_label(sensor, label)?;
    }
    // Streamed: one block held at a time (or the reader's ordering window), never the whole log.
    let mut blocks = 0;
    for b in reader.blocks() {
        w.write_block(&b?)?;
        blocks += 1;
    }
    w.finish()?;
    let skipped = reader
        .skipped_channels()
        .iter()
        .map(|s| s.topic.clone())
        .collect();
    Ok((blocks, skipped))
}

/// What `robodiag import cwru` imports: the data set, its selection and the log's layout.
#[derive(Debug, Clone)]
pub struct CwruImport {
    /// The data set directory (holds manifest.json and npy/).
    pub dir: PathBuf,
    /// The MCAP log to write.
    pub out: PathBuf,
    /// Only these labels (normal, inner, ball, outer), comma-separated.
    pub labels: Vec<String>,
    /// Only these loads in hp, comma-separated.
    pub loads: Vec<u32>,
    /// Only these recording ids (`105` or `097`), comma-separated.
    pub ids: Vec<String>,
    /// Accelerometer channels to import (DE, FE, BA); recordings without one skip it.
    pub channels: Vec<String>,
    /// Start of the imported slice of every recording, as a fraction of its length in [0, 1).
    pub start: f64,
    /// Length of the imported slice in seconds (default: to the end).
    pub duration: Option<f64>,
    /// Use the derived 12 kHz files for the 48 kHz normal recording 097.
    pub normal_12k: bool,
    /// Chunk compression: zstd, lz4 or none.
    pub compression: String,
    /// Frames per sample message.
    pub block_frames: usize,
}

/// What can go wrong importing CWRU. Every variant names the file or the option.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// A file could not be read.
    #[error("{path}: {problem}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        problem: std::io::Error,
    },
    /// The manifest is not the documented JSON.
    #[error("{path}: bad manifest: {problem}")]
    Manifest {
        /// The manifest.
        path: PathBuf,
        /// The parse error (with the field path).
        problem: serde_json::Error,
    },
    /// The manifest parses but says something impossible.
    #[error("{path}: bad manifest: recording {id}: {what}")]
    ManifestValue {
        /// The manifest.
        path: PathBuf,
        /// The recording id.
        id: String,
        /// What is wrong.
        what: &'static str,
    },
    /// A data file has another dtype than the manifest's `<f4`.
    #[error("{path}: wrong dtype: expected {expected}, found {found}")]
    Dtype {
        /// The file.
        path: PathBuf,
        /// Expected dtype.
        expected: &'static str,
        /// Found dtype.
        found: String,
    },
    /// A data file's shape differs from the manifest.
    #[error("{path}: shape {found:?} does not match the manifest's ({expected},)")]
    Shape {
        /// The file.
        path: PathBuf,
        /// Samples expected.
        expected: usize,
        /// Shape found.
        found: Vec<usize>,
    },
    /// A data file's sha256 differs from the manifest.
    #[error("{path}: sha256 mismatch: manifest says {expected}, file has {found}")]
    Sha256 {
        /// The file.
        path: PathBuf,
        /// From the manifest.
        expected: String,
        /// Computed.
        found: String,
    },
    /// A `.npy` file could not be parsed.
    #[error(transparent)]
    Npy(#[from] NpyError),
    /// Writing the log failed.
    #[error(transparent)]
    Log(#[from] LogError),
    /// An option is invalid.
    #[error("--{option}: {what}")]
    Option {
        /// The option.
        option: &'static str,
        /// What is wrong.
        what: String,
    },
    /// An MCAP file has no channel the reader can use: nothing to import.
    #[error("{path}: no channel robodiag can read, nothing to import (skipped: {skipped})")]
    NoUsableChannel {
        /// The file.
        path: PathBuf,
        /// The skipped channels, described, `; `-joined (empty if none).
        skipped: String,
    },
    /// No selected recording has any of the `--channels`: nothing to import.
    #[error("{path}: no selected recording has any of the channels {channels:?}")]
    NoChannelSelected {
        /// The manifest.
        path: PathBuf,
        /// `--channels`.
        channels: Vec<String>,
    },
    /// The filters leave nothing to import.
    #[error(
        "{path}: no recording matches the selection (labels {labels:?}, loads {loads:?}, ids {ids:?})"
    )]
    NothingSelected {
        /// The manifest.
        path: PathBuf,
        /// `--labels`.
        labels: Vec<String>,
        /// `--loads`.
        loads: Vec<u32>,
        /// `--ids`.
        ids: Vec<String>,
    },
}

/// `manifest.json`, the fields the importer uses.
#[derive(Debug, Deserialize)]
pub struct Manifest {
    /// One entry per recording.
    pub recordings: Vec<ManifestRecording>,
}

/// One recording of the manifest.
#[derive(Debug, Deserialize)]
pub struct ManifestRecording {
    /// Zero-padded CWRU file number, e.g. `097`.
    pub id: String,
    /// `normal`, `inner`, `ball` or `outer`.
    pub label: String,
    /// Fault diameter in inches (0 for normal).
    pub fault_diameter_in: Option<f64>,
    /// Motor load in hp.
    pub load_hp: Option<u32>,
    /// The file's rpm.
    pub rpm: Option<f64>,
    /// Samples per second.
    pub sample_rate: f64,
    /// Samples per channel.
    pub n_samples: usize,
    /// Channel files by accelerometer name.
    pub channels: BTreeMap<String, ManifestChannel>,
    /// The derived 12 kHz version (097 only).
    #[serde(default)]
    pub derived_12k: Option<ManifestDerived>,
}

/// The derived 12 kHz version of a recording.
#[derive(Debug, Deserialize)]
pub struct ManifestDerived {
    /// Samples per second.
    pub sample_rate: f64,
    /// Samples per channel.
    pub n_samples: usize,
    /// Channel files.
    pub channels: BTreeMap<String, ManifestChannel>,
}

/// One channel file.
#[derive(Debug, Deserialize)]
pub struct ManifestChannel {
    /// Path relative to the data set directory.
    pub file: String,
    /// NumPy dtype string, `<f4`.
    pub dtype: String,
    /// Array shape.
    pub shape: Vec<usize>,
    /// Hex sha256 of the file.
    pub sha256: String,
}

/// Class name of a CWRU recording: `normal` or `<label>_<diameter with 3 decimals>`.
pub fn cwru_class(label: &str, diameter_in: Option<f64>) -> String {
    match (label, diameter_in) {
        ("normal", _) => "normal".to_owned(),
        (l, Some(d)) => format!("{l}_{d:.3}"),
        (l, None) => l.to_owned(),
    }
}

/// Reads and parses `DIR/manifest.json`.
///
/// # Errors
///
/// [`ImportError::Io`] or [`ImportError::Manifest`].
pub fn read_manifest(dir: &Path) -> Result<Manifest, ImportError> {
    let path = dir.join("manifest.json");
    let text = std::fs::read(&path).map_err(|problem| ImportError::Io {
        path: path.clone(),
        problem,
    })?;
    serde_json::from_slice(&text).map_err(|problem| ImportError::Manifest { path, problem })
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Reads one channel file, checking sha256, dtype and shape against the manifest.
fn read_channel(
    dir: &Path,
    ch: &ManifestChannel,
    n_samples: usize,
) -> Result<Vec<f32>, ImportError> {
    let path = dir.join(&ch.file);
    let bytes = std::fs::read(&path).map_err(|problem| ImportError::Io {
        path: path.clone(),
        problem,
    })?;
    let found = hex(&Sha256::digest(&bytes));
    if !found.eq_ignore_ascii_case(&ch.sha256) {
        return Err(ImportError::Sha256 {
            path,
            expected: ch.sha256.clone(),
            found,
        });
    }
    let array = NpyArray::from_bytes(&bytes, &path)?;
    let samples = match array.data {
        NpyData::F32(v) => v,
        NpyData::F64(_) => {
            return Err(ImportError::Dtype {
                path,
                expected: "<f4 (float32)",
                found: "<f8 (float64)".to_owned(),
            });
        }
    };
    if array.shape != [n_samples] {
        return Err(ImportError::Shape {
            path,
            expected: n_samples,
            found: array.shape,
        });
    }
    Ok(samples)
}

/// What an import wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImportSummary {
    /// Recordings imported.
    pub recordings: usize,
    /// Sensors written.
    pub sensors: usize,
    /// Frames written over all sensors.
    pub frames: u64,
}

/// Imports CWRU as `args` say.
///
/// # Errors
///
/// [`ImportError`]: a bad option, manifest or data file, or a failing write.
pub fn import_cwru(args: &CwruImport) -> Result<ImportSummary, ImportError> {
    let opt = |option, what: String| ImportError::Option { option, what };
    let compression: LogCompression = args.compression.parse().map_err(|_| {
        opt(
            "compression",
            format!("{:?} is not zstd, lz4 or none", args.compression),
        )
    })?;
    if args.block_frames == 0 {
        return Err(opt("block-frames", "must be at least 1".into()));
    }
    if !(0.0..1.0).contains(&args.start) {
        return Err(opt(
            "start",
            format!("{} is not a fraction in [0, 1)", args.start),
        ));
    }
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        return Err(opt(
            "duration",
            format!("{d} is not a positive number of seconds"),
        ));
    }
    for l in &args.labels {
        if !["normal", "inner", "ball", "outer"].contains(&l.as_str()) {
            return Err(opt(
                "labels",
                format!("unknown label {l:?} (expected normal, inner, ball, outer)"),
            ));
        }
    }
    for c in &args.channels {
        if !["DE", "FE", "BA"].contains(&c.as_str()) {
            return Err(opt(
                "channels",
                format!("unknown channel {c:?} (expected DE, FE, BA)"),
            ));
        }
    }
    let manifest_path = args.dir.join("manifest.json");
    let manifest = read_manifest(&args.dir)?;
    let id_matches = |id: &str| {
        args.ids.is_empty()
            || args.ids.iter().any(|want| {
                want == id
                    || (want.parse::<u32>().ok().is_some()
                        && want.parse::<u32>().ok() == id.parse::<u32>().ok())
            })
    };
    let selected: Vec<&ManifestRecording> = manifest
        .recordings
        .iter()
        .filter(|r| args.labels.is_empty() || args.labels.contains(&r.label))
        .filter(|r| args.loads.is_empty() || r.load_hp.is_some_and(|l| args.loads.contains(&l)))
        .filter(|r| id_matches(&r.id))
        .collect();
    if selected.is_empty() {
        return Err(ImportError::NothingSelected {
            path: manifest_path,
            labels: args.labels.clone(),
            loads: args.loads.clone(),
            ids: args.ids.clone(),
        });
    }
    let bad = |id: &str, what| ImportError::ManifestValue {
        path: manifest_path.clone(),
        id: id.to_owned(),
        what,
    };
    // Validate every selected entry before writing anything.
    for r in &selected {
        if !["normal", "inner", "ball", "outer"].contains(&r.label.as_str()) {
            return Err(bad(&r.id, "label is not normal, inner, ball or outer"));
        }
        if !(r.sample_rate.is_finite() && r.sample_rate > 0.0) {
            return Err(bad(&r.id, "sample_rate is not positive"));
        }
        if r.channels.is_empty() {
            return Err(bad(&r.id, "no channels"));
        }
        for ch in r
            .channels
            .values()
            .chain(r.derived_12k.iter().flat_map(|d| d.channels.values()))
        {
            if ch.dtype != "<f4" {
                return Err(bad(&r.id, "a channel's dtype is not <f4"));
            }
        }
        if args.normal_12k && r.label == "normal" && r.derived_12k.is_none() {
            return Err(bad(
                &r.id,
                "--normal-12k given but the recording has no derived_12k entry",
            ));
        }
    }
    let has_channel = |r: &&ManifestRecording| {
        let use_12k = args.normal_12k && r.label == "normal";
        let channels = match (&r.derived_12k, use_12k) {
            (Some(d), true) => &d.channels,
            _ => &r.channels,
        };
        args.channels.iter().any(|c| channels.contains_key(c))
    };
    if !selected.iter().any(has_channel) {
        return Err(ImportError::NoChannelSelected {
            path: manifest_path,
            channels: args.channels.clone(),
        });
    }

    let mut writer = LogWriter::create(
        &args.out,
        LogWriterOptions {
            compression,
            ..LogWriterOptions::default()
        },
    )?;
    let mut t0_ns = 0u64;
    let mut summary = ImportSummary {
        recordings: 0,
        sensors: 0,
        frames: 0,
    };
    for r in selected {
        let use_12k = args.normal_12k && r.label == "normal";
        let (rate, n, channels) = match (&r.derived_12k, use_12k) {
            (Some(d), true) => (d.sample_rate, d.n_samples, &d.channels),
            _ => (r.sample_rate, r.n_samples, &r.channels),
        };
        if !(rate.is_finite() && rate > 0.0) {
            return Err(bad(&r.id, "sample_rate is not positive"));
        }
        let first = ((args.start * n as f64).floor() as usize).min(n);
        let len = match args.duration {
            Some(d) => ((d * rate).round() as usize).min(n - first),
            None => n - first,
        };
        // The recording's channels, each a sensor of its own, written interleaved block by block
        // (they were recorded at the same time), so the log is in log-time order in the file.
        let mut parts: Vec<(String, &String, Vec<f32>)> = Vec::new();
        for name in &args.channels {
            let Some(ch) = channels.get(name) else {
                continue;
            };
            let samples = read_channel(&args.dir, ch, n)?;
            let sensor = format!("{}_{name}", r.id);
            let diameter = (r.label != "normal")
                .then_some(r.fault_diameter_in)
                .flatten();
            let mut extra = BTreeMap::from([
                ("file".to_owned(), ch.file.clone()),
                ("channel".to_owned(), name.clone()),
                ("sample_rate_hz".to_owned(), format!("{rate}")),
                ("slice_first_sample".to_owned(), first.to_string()),
                ("slice_samples".to_owned(), len.to_string()),
            ]);
            if use_12k {
                extra.insert(
                    "derived".to_owned(),
                    "12 kHz FIR decimation of the 48 kHz recording".to_owned(),
                );
            }
            let label = RecordingLabel {
                class: cwru_class(&r.label, diameter),
                fault: r.label.clone(),
                diameter_in: diameter,
                load_hp: r.load_hp,
                rpm: r.rpm,
                source: format!("cwru:{}", r.id),
                extra,
                group: None,
            };
            writer.set_label(&sensor, &label)?;
            parts.push((sensor, name, samples));
        }
        let written: Vec<RecordingPart<'_>> = parts
            .iter()
            .map(|(sensor, name, samples)| RecordingPart {
                sensor,
                channels: std::slice::from_ref(*name),
                samples: &samples[first..first + len],
            })
            .collect();
        writer.write_recordings(&written, rate, t0_ns, args.block_frames)?;
        summary.sensors += parts.len();
        summary.frames += (parts.len() * len) as u64;
        if !parts.is_empty() {
            summary.recordings += 1;
            let seconds = (len as f64 / rate).ceil() as u64 + 1;
            t0_ns += seconds * 1_000_000_000;
        }
    }
    writer.finish()?;
    Ok(summary)
}
