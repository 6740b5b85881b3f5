//! `robodiag import manifest`: a CSV manifest of a user's own recordings (WAV, CSV, `.npy`, `.mat`,
//! MCAP) into one robodiag sample log, with recording and segment labels.
//!
//! # The manifest
//!
//! A CSV file with a header row and one row per recording, channel or labelled segment (blank cells are
//! absent values; lines starting with `#` are comments). Columns, in any order:
//!
//! | column | meaning |
//! |---|---|
//! | `path` | the data file, relative to the manifest's directory (required); its extension picks the reader |
//! | `sensor` | the sensor it becomes in the log (required) |
//! | `channel` | the channel name within the sensor (default `vibration`) |
//! | `source` | what to take from the file (see below) |
//! | `sample_rate_hz` | the sample rate, where the file does not carry one |
//! | `class` | a label: the class name (also the label's `fault`) |
//! | `group` | the label's group (a machine, a day, a rig run: for honest train/test splits) |
//! | `rpm` | the label's shaft speed |
//! | `t_start_s`, `t_end_s` | the label covers `[t_start_s, t_end_s)` of the file (seconds from its first sample; default its start and its end) |
//!
//! Any other column is an error that lists these.
//!
//! `source` and the rate by file type:
//!
//! - `.wav` (integer PCM scaled to [-1, 1) by 2^(bits-1), or float): `source` is the channel index
//!   (default 0 for a mono file, required otherwise); the rate is the file's.
//! - `.csv` (a numeric table, with or without a header row: a first row that is not all numbers is a
//!   header): `source` is a column name or a 0-based column index (default 0 for a one-column file);
//!   `sample_rate_hz` is required.
//! - `.npy` (`<f4` or `<f8`): a 1-D array, or `source` = the row of a 2-D array (default 0 for one
//!   row); `sample_rate_hz` is required.
//! - `.mat` (MATLAB level 5, see [`super::mat`]): `source` is the variable name (default: the only
//!   vector variable), a vector; the rate is `sample_rate_hz`, else a scalar variable named
//!   `sample_rate_hz`, `fs` or `Fs` in the file.
//! - `.mcap` (any log [`LogReader`] reads): `source` is `TOPIC:FIELD`, FIELD a channel name as
//!   [`LogReader`] names it (`/imu:ax`, `/robodiag/samples/arm:x`); the rate is the sensor's. The
//!   blocks' samples are taken one after the other (their timestamps and the file's labels are not
//!   kept).
//!
//! A `sample_rate_hz` given for a file that carries a rate must agree with it.
//!
//! # How rows become the log
//!
//! - Rows of one `sensor` with different `channel`s form one multi-channel sensor: the files of its
//!   channels must have the same length and rate.
//! - Several files for one sensor and channel are **parts** placed one after the other, as the CWRU
//!   importer does: part k+1 starts 1 s after part k ends, rounded up to a whole second, and its first
//!   block's sequence number skips one (a gap: the engine resets there, so no window spans two parts).
//!   Every channel of a sensor needs the same number of parts, at the same rate (within 100 ppm: rates
//!   estimated from stamps differ in their last digits). Each sensor's first part starts at time 0.
//! - Rows on the same file and channel (same `path` and `source`) are one stream; their `class`es
//!   label it. A row with a `class` and no times labels its whole file; with `t_start_s`/`t_end_s`,
//!   that stretch. A sensor with one part and one whole-file label gets a recording label
//!   ([`RecordingLabel`], `robodiag.label`); otherwise every label is a segment
//!   ([`SegmentLabel`], `robodiag.segment`) in log time. Labels of one sensor may not overlap (the
//!   same label repeated on the rows of several channels counts once).
//! - Labels carry `class`, `fault` = `class`, `group`, `rpm`, `source` = the row's `path`, and in
//!   `extra` the manifest line.
//!
//! Every file is bounded before it is read: [`MAX_FILE_BYTES`] per file, [`MAX_STREAM_SAMPLES`] per
//! stream, [`MAX_MANIFEST_BYTES`] for the manifest. All rows are checked before the log is created;
//! a file that fails while the log is written removes the partial log.
//!
//! Every error names the manifest, the row's line (1-based, the header is line 1) and the column.
//!
//! ```
//! use robodiag_sim::import::manifest::{import_manifest, ManifestImport};
//! use robodiag_io::log::LogReader;
//! let dir = std::env::temp_dir().join(format!("manifest-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! std::fs::write(dir.join("a.csv"), "x\n0.5\n-0.5\n0.25\n0\n").unwrap();
//! std::fs::write(
//!     dir.join("m.csv"),
//!     "path,sensor,sample_rate_hz,class,t_start_s,t_end_s\n\
//!      a.csv,arm,2,normal,0,1\n\
//!      a.csv,arm,2,inner,1,2\n",
//! ).unwrap();
//! let out = dir.join("out.mcap");
//! let summary = import_manifest(&ManifestImport::new(dir.join("m.csv"), &out)).unwrap();
//! assert_eq!((summary.sensors, summary.frames, summary.segments), (1, 4, 2));
//! let r = LogReader::open(&out).unwrap();
//! assert_eq!(r.label_at("arm", 1_000_000_000, 2_000_000_000).unwrap().label.class, "inner");
//! # std::fs::remove_dir_all(&dir).ok();
//! ```

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use robodiag_io::log::{
    DEFAULT_BLOCK_FRAMES, LogBlock, LogCompression, LogError, LogReader, LogWriter,
    LogWriterOptions, RecordingLabel, SegmentLabel, frame_offset_ns,
};
use robodiag_io::npy::{NpyArray, NpyData, NpyError};

use super::mat::{MatError, MatLimits, read_mat};

/// Largest manifest read: 16 MiB.
pub const MAX_MANIFEST_BYTES: u64 = 16 << 20;
/// Largest data file read: 4 GiB.
pub const MAX_FILE_BYTES: u64 = 4 << 30;
/// Most samples taken from one file (one channel): 2^28.
pub const MAX_STREAM_SAMPLES: usize = 1 << 28;
/// The manifest's columns.
pub const COLUMNS: [&str; 10] = [
    "path",
    "sensor",
    "channel",
    "source",
    "sample_rate_hz",
    "class",
    "group",
    "rpm",
    "t_start_s",
    "t_end_s",
];

/// What `robodiag import manifest` does.
#[derive(Debug, Clone)]
pub struct ManifestImport {
    /// The manifest CSV.
    pub manifest: PathBuf,
    /// The log to write.
    pub out: PathBuf,
    /// Chunk compression: zstd, lz4 or none.
    pub compression: String,
    /// Frames per sample message.
    pub block_frames: usize,
}

impl ManifestImport {
    /// An import of `manifest` into `out` with zstd and [`DEFAULT_BLOCK_FRAMES`].
    pub fn new(manifest: impl Into<PathBuf>, out: impl Into<PathBuf>) -> Self {
        Self {
            manifest: manifest.into(),
            out: out.into(),
            compression: "zstd".into(),
            block_frames: DEFAULT_BLOCK_FRAMES,
        }
    }
}

/// What a manifest import wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ManifestSummary {
    /// Sensors written.
    pub sensors: usize,
    /// Streams (file and source) read.
    pub streams: usize,
    /// Frames written over all sensors.
    pub frames: u64,
    /// Recording labels written.
    pub labels: usize,
    /// Segment labels written.
    pub segments: usize,
}

/// What can go wrong importing a manifest. Every variant names the manifest; row errors its line and
/// column.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// The manifest could not be read.
    #[error("{manifest}: {problem}")]
    Io {
        /// The manifest.
        manifest: PathBuf,
        /// The I/O error.
        problem: std::io::Error,
    },
    /// The manifest is over [`MAX_MANIFEST_BYTES`].
    #[error("{manifest}: longer than the limit of {limit} bytes")]
    TooLarge {
        /// The manifest.
        manifest: PathBuf,
        /// The limit.
        limit: u64,
    },
    /// The manifest is not CSV (or a row has another number of cells than the header).
    #[error("{manifest}: line {line}: not a CSV row like the header: {problem}")]
    Csv {
        /// The manifest.
        manifest: PathBuf,
        /// The line.
        line: u64,
        /// What the CSV parser said.
        problem: csv::Error,
    },
    /// A header names a column the importer does not know.
    #[error("{manifest}: line 1: unknown column {column:?} (known columns: {known})")]
    UnknownColumn {
        /// The manifest.
        manifest: PathBuf,
        /// The column.
        column: String,
        /// The known columns, comma-joined.
        known: String,
    },
    /// A column appears twice in the header.
    #[error("{manifest}: line 1: column {column:?} appears twice")]
    DuplicateColumn {
        /// The manifest.
        manifest: PathBuf,
        /// The column.
        column: String,
    },
    /// A required column is missing from the header.
    #[error("{manifest}: line 1: no {column:?} column (required)")]
    MissingColumn {
        /// The manifest.
        manifest: PathBuf,
        /// The column.
        column: &'static str,
    },
    /// The manifest has no rows: nothing to import.
    #[error("{manifest}: no rows: nothing to import")]
    NoRows {
        /// The manifest.
        manifest: PathBuf,
    },
    /// A row is wrong.
    #[error("{manifest}: line {line}, column {column}: {problem}")]
    Row {
        /// The manifest.
        manifest: PathBuf,
        /// The row's line, 1-based (the header is line 1).
        line: u64,
        /// The column at fault.
        column: &'static str,
        /// What is wrong.
        problem: Box<RowProblem>,
    },
    /// The compression name is not zstd, lz4 or none.
    #[error("--compression {found:?}: expected zstd, lz4 or none")]
    Compression {
        /// The name given.
        found: String,
    },
    /// `--block-frames 0`.
    #[error("--block-frames 0: expected at least 1")]
    BlockFrames,
    /// Writing the log failed.
    #[error(transparent)]
    Log(#[from] LogError),
}

/// What is wrong with a manifest row.
#[derive(Debug, thiserror::Error)]
pub enum RowProblem {
    /// A required value is blank.
    #[error("empty, a value is required")]
    Missing,
    /// Not a number.
    #[error("{found:?} is not a number")]
    NotANumber {
        /// The cell.
        found: String,
    },
    /// A rate that is not a positive finite number.
    #[error("{found} is not a positive sample rate in Hz")]
    BadRate {
        /// The value.
        found: f64,
    },
    /// A time that is negative or not finite.
    #[error("{found} is not a time in seconds >= 0")]
    BadTime {
        /// The value.
        found: f64,
    },
    /// `t_end_s` not after `t_start_s`.
    #[error("t_end_s {end} is not after t_start_s {start}")]
    TimeOrder {
        /// Start.
        start: f64,
        /// End.
        end: f64,
    },
    /// A time past the file's end.
    #[error("{t} s is past the end of the file at {duration} s")]
    PastEnd {
        /// The time.
        t: f64,
        /// The file's duration.
        duration: f64,
    },
    /// `group`, `rpm` or times without a `class`.
    #[error("given without a class")]
    NeedsClass,
    /// A file extension the importer does not read.
    #[error("{path}: unknown file type {found:?} (expected .wav, .csv, .npy, .mat or .mcap)")]
    UnknownExtension {
        /// The file.
        path: PathBuf,
        /// The extension.
        found: String,
    },
    /// The file could not be opened or read.
    #[error("{path}: {problem}")]
    Open {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        problem: std::io::Error,
    },
    /// The file is over [`MAX_FILE_BYTES`].
    #[error("{path}: {len} bytes, over the limit of {limit}")]
    FileTooLarge {
        /// The file.
        path: PathBuf,
        /// Its length.
        len: u64,
        /// The limit.
        limit: u64,
    },
    /// The stream is over [`MAX_STREAM_SAMPLES`].
    #[error("{path}: {found} samples, over the limit of {limit}")]
    TooManySamples {
        /// The file.
        path: PathBuf,
        /// Samples it holds.
        found: u64,
        /// The limit.
        limit: usize,
    },
    /// The stream holds no samples.
    #[error("{path}: no samples")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// A WAV file could not be read.
    #[error("{path}: bad WAV file: {problem}")]
    Wav {
        /// The file.
        path: PathBuf,
        /// What hound said.
        problem: hound::Error,
    },
    /// A CSV data file could not be parsed.
    #[error("{path}: bad CSV file: {problem}")]
    DataCsv {
        /// The file.
        path: PathBuf,
        /// What the CSV parser said.
        problem: csv::Error,
    },
    /// A CSV data cell is not a number.
    #[error("{path}: line {line}, column {column}: {found:?} is not a number")]
    DataValue {
        /// The file.
        path: PathBuf,
        /// Its line.
        line: u64,
        /// Its 0-based column.
        column: usize,
        /// The cell.
        found: String,
    },
    /// A `.npy` file could not be read.
    #[error(transparent)]
    Npy(NpyError),
    /// A `.mat` file could not be read.
    #[error("{path}: {problem}")]
    Mat {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: MatError,
    },
    /// An MCAP file could not be read.
    #[error(transparent)]
    Mcap(Box<LogError>),
    /// The file has no such source.
    #[error("{path} has no {what} {found:?} (it has: {available})")]
    NoSuchSource {
        /// The file.
        path: PathBuf,
        /// `channel`, `column`, `row`, `variable`, `topic` or `field`.
        what: &'static str,
        /// The source given.
        found: String,
        /// What the file has, comma-joined.
        available: String,
    },
    /// The file has several candidates and no `source` says which.
    #[error("{path} has {count} {what}; say which in the source column")]
    SourceNeeded {
        /// The file.
        path: PathBuf,
        /// How many.
        count: usize,
        /// `channels`, `columns`, `rows`, `vector variables`.
        what: &'static str,
    },
    /// The MCAP source is not `TOPIC:FIELD`.
    #[error("{found:?} is not TOPIC:FIELD")]
    NotTopicField {
        /// The source given.
        found: String,
    },
    /// The `.mat` variable is not a vector.
    #[error("{path}: variable {name:?} has dimensions {dims:?}, expected a vector")]
    NotAVector {
        /// The file.
        path: PathBuf,
        /// The variable.
        name: String,
        /// Its dimensions.
        dims: Vec<usize>,
    },
    /// The `.npy` array is not 1-D or 2-D.
    #[error("{path}: shape {shape:?}, expected a 1-D or 2-D array")]
    NpyRank {
        /// The file.
        path: PathBuf,
        /// Its shape.
        shape: Vec<usize>,
    },
    /// No rate in the file or the manifest.
    #[error("{path} carries no sample rate: give sample_rate_hz")]
    RateNeeded {
        /// The file.
        path: PathBuf,
    },
    /// The manifest's rate disagrees with the file's (or another row's).
    #[error("{given} Hz, but {whose} says {found} Hz")]
    RateDiffers {
        /// The rate in this row.
        given: f64,
        /// `the file` or `line N`.
        whose: String,
        /// The other rate.
        found: f64,
    },
    /// The channels of a sensor disagree on length or rate.
    #[error(
        "channel {channel:?}: {frames} frames at {rate} Hz, but the sensor's channel {other:?} (line {other_line}) has {other_frames} frames at {other_rate} Hz"
    )]
    ChannelMismatch {
        /// This row's channel.
        channel: String,
        /// Its frames.
        frames: usize,
        /// Its rate.
        rate: f64,
        /// The sensor's first channel.
        other: String,
        /// Where that channel's part comes from.
        other_line: u64,
        /// Its frames.
        other_frames: usize,
        /// Its rate.
        other_rate: f64,
    },
    /// The channels of a sensor have different numbers of files.
    #[error(
        "sensor {sensor:?} channel {channel:?} has {parts} files, but channel {other:?} has {other_parts}: every channel needs one file per part"
    )]
    PartsMismatch {
        /// The sensor.
        sensor: String,
        /// This channel.
        channel: String,
        /// Its files.
        parts: usize,
        /// The sensor's first channel.
        other: String,
        /// Its files.
        other_parts: usize,
    },
    /// Two parts of one sensor have different rates.
    #[error("sensor {sensor:?}: this file is at {rate} Hz, the sensor's first file at {first} Hz")]
    PartRate {
        /// The sensor.
        sensor: String,
        /// This part's rate.
        rate: f64,
        /// The first part's rate.
        first: f64,
    },
    /// Two labels of one sensor overlap.
    #[error(
        "the label [{start}, {end}) s of {path} overlaps the label [{other_start}, {other_end}) s of line {other_line}"
    )]
    Overlap {
        /// The file.
        path: String,
        /// This label's start, s.
        start: f64,
        /// Its end, s.
        end: f64,
        /// The other label's line.
        other_line: u64,
        /// Its start, s.
        other_start: f64,
        /// Its end, s.
        other_end: f64,
    },
}

/// One manifest row, parsed.
#[derive(Debug, Clone)]
struct Row {
    line: u64,
    path: String,
    sensor: String,
    channel: String,
    source: Option<String>,
    rate: Option<f64>,
    class: Option<String>,
    group: Option<String>,
    rpm: Option<f64>,
    t_start_s: Option<f64>,
    t_end_s: Option<f64>,
}

/// One file and source: the samples of one channel of one part.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct StreamKey {
    path: String,
    source: Option<String>,
}

/// A sensor: its channels, each with its parts (streams) in manifest order.
#[derive(Debug)]
struct SensorPlan {
    name: String,
    /// (channel, its streams with the line of their first row).
    channels: Vec<(String, Vec<(StreamKey, u64)>)>,
}

struct Ctx<'a> {
    manifest: &'a Path,
    dir: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, line: u64, column: &'static str, problem: RowProblem) -> ManifestError {
        ManifestError::Row {
            manifest: self.manifest.to_path_buf(),
            line,
            column,
            problem: Box::new(problem),
        }
    }
}

/// Imports the manifest as `args` say.
///
/// # Errors
///
/// [`ManifestError`]: a bad option, an unreadable or malformed manifest, a bad row (naming its line and
/// column), a file that cannot be read, a failing write. A manifest with no rows is
/// [`ManifestError::NoRows`]: an import never writes an empty log.
pub fn import_manifest(args: &ManifestImport) -> Result<ManifestSummary, ManifestError> {
    let compression: LogCompression =
        args.compression
            .parse()
            .map_err(|_| ManifestError::Compression {
                found: args.compression.clone(),
            })?;
    if args.block_frames == 0 {
        return Err(ManifestError::BlockFrames);
    }
    let rows = read_rows(&args.manifest)?;
    let dir = args.manifest.parent().unwrap_or(Path::new(""));
    let ctx = Ctx {
        manifest: &args.manifest,
        dir,
    };
    let plans = plan(&ctx, &rows)?;
    let rates = stream_rates(&ctx, &rows)?;
    let mut writer = LogWriter::create(
        &args.out,
        LogWriterOptions {
            compression,
            ..LogWriterOptions::default()
        },
    )?;
    let result = write_all(&ctx, &rows, &plans, &rates, &mut writer, args.block_frames);
    let finished = result.and_then(|s| writer.finish().map(|()| s).map_err(Into::into));
    if finished.is_err() {
        // No partial log.
        let _ = std::fs::remove_file(&args.out);
    }
    finished
}

/// Reads and parses the manifest's rows.
fn read_rows(manifest: &Path) -> Result<Vec<Row>, ManifestError> {
    let io = |problem| ManifestError::Io {
        manifest: manifest.to_path_buf(),
        problem,
    };
    let file = std::fs::File::open(manifest).map_err(io)?;
    let mut bytes = Vec::new();
    file.take(MAX_MANIFEST_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > MAX_MANIFEST_BYTES {
        return Err(ManifestError::TooLarge {
            manifest: manifest.to_path_buf(),
            limit: MAX_MANIFEST_BYTES,
        });
    }
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(&bytes[..]);
    let csv_err = |problem: csv::Error| ManifestError::Csv {
        manifest: manifest.to_path_buf(),
        line: problem.position().map_or(1, csv::Position::line),
        problem,
    };
    let header = reader.headers().map_err(csv_err)?.clone();
    // Column index of each known column.
    let mut index: [Option<usize>; COLUMNS.len()] = [None; COLUMNS.len()];
    for (i, name) in header.iter().enumerate() {
        let Some(k) = COLUMNS.iter().position(|c| *c == name) else {
            return Err(ManifestError::UnknownColumn {
                manifest: manifest.to_path_buf(),
                column: name.to_owned(),
                known: COLUMNS.join(", "),
            });
        };
        if index[k].replace(i).is_some() {
            return Err(ManifestError::DuplicateColumn {
                manifest: manifest.to_path_buf(),
                column: name.to_owned(),
            });
        }
    }
    for required in ["path", "sensor"] {
        if COLUMNS
            .iter()
            .position(|c| *c == required)
            .and_then(|k| index[k])
            .is_none()
        {
            return Err(ManifestError::MissingColumn {
                manifest: manifest.to_path_buf(),
                column: required,
            });
        }
    }
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.map_err(csv_err)?;
        let line = record.position().map_or(0, csv::Position::line);
        let cell = |column: &str| {
            COLUMNS
                .iter()
                .position(|c| *c == column)
                .and_then(|k| index[k])
                .and_then(|i| record.get(i))
                .filter(|s| !s.is_empty())
                .map(str::to_owned)
        };
        let bad = |column: &'static str, problem| ManifestError::Row {
            manifest: manifest.to_path_buf(),
            line,
            column,
            problem: Box::new(problem),
        };
        let number = |column: &'static str| -> Result<Option<f64>, ManifestError> {
            cell(column)
                .map(|s| {
                    s.parse::<f64>()
                        .map_err(|_| bad(column, RowProblem::NotANumber { found: s.clone() }))
                })
                .transpose()
        };
        let time = |column: &'static str| -> Result<Option<f64>, ManifestError> {
            match number(column)? {
                Some(t) if !(t.is_finite() && t >= 0.0) => {
                    Err(bad(column, RowProblem::BadTime { found: t }))
                }
                t => Ok(t),
            }
        };
        let rate = match number("sample_rate_hz")? {
            Some(r) if !(r.is_finite() && r > 0.0) => {
                return Err(bad("sample_rate_hz", RowProblem::BadRate { found: r }));
            }
            r => r,
        };
        let row = Row {
            line,
            path: cell("path").ok_or_else(|| bad("path", RowProblem::Missing))?,
            sensor: cell("sensor").ok_or_else(|| bad("sensor", RowProblem::Missing))?,
            channel: cell("channel").unwrap_or_else(|| "vibration".to_owned()),
            source: cell("source"),
            rate,
            class: cell("class"),
            group: cell("group"),
            rpm: number("rpm")?,
            t_start_s: time("t_start_s")?,
            t_end_s: time("t_end_s")?,
        };
        if row.class.is_none() {
            let without = [
                ("group", row.group.is_some()),
                ("rpm", row.rpm.is_some()),
                ("t_start_s", row.t_start_s.is_some()),
                ("t_end_s", row.t_end_s.is_some()),
            ];
            if let Some((column, _)) = without.iter().find(|(_, given)| *given) {
                return Err(bad(column, RowProblem::NeedsClass));
            }
        }
        if let (Some(start), Some(end)) = (row.t_start_s, row.t_end_s)
            && end <= start
        {
            return Err(bad("t_end_s", RowProblem::TimeOrder { start, end }));
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(ManifestError::NoRows {
            manifest: manifest.to_path_buf(),
        });
    }
    Ok(rows)
}

fn key_of(row: &Row) -> StreamKey {
    StreamKey {
        path: row.path.clone(),
        source: row.source.clone(),
    }
}

/// Groups the rows into sensors, channels and parts, and checks that every channel of a sensor has
/// the same number of parts.
fn plan(ctx: &Ctx<'_>, rows: &[Row]) -> Result<Vec<SensorPlan>, ManifestError> {
    let mut plans: Vec<SensorPlan> = Vec::new();
    for row in rows {
        let i = match plans.iter().position(|p| p.name == row.sensor) {
            Some(i) => i,
            None => {
                plans.push(SensorPlan {
                    name: row.sensor.clone(),
                    channels: Vec::new(),
                });
                plans.len() - 1
            }
        };
        let p = &mut plans[i];
        let c = match p.channels.iter().position(|(c, _)| *c == row.channel) {
            Some(c) => c,
            None => {
                p.channels.push((row.channel.clone(), Vec::new()));
                p.channels.len() - 1
            }
        };
        let key = key_of(row);
        let parts = &mut p.channels[c].1;
        if !parts.iter().any(|(k, _)| *k == key) {
            parts.push((key, row.line));
        }
    }
    for p in &plans {
        let (first, first_parts) = &p.channels[0];
        for (channel, parts) in &p.channels[1..] {
            if parts.len() != first_parts.len() {
                return Err(ctx.err(
                    parts[0].1,
                    "channel",
                    RowProblem::PartsMismatch {
                        sensor: p.name.clone(),
                        channel: channel.clone(),
                        parts: parts.len(),
                        other: first.clone(),
                        other_parts: first_parts.len(),
                    },
                ));
            }
        }
    }
    Ok(plans)
}

/// The rate the manifest gives each stream (rows of one stream must agree), with its line.
fn stream_rates(
    ctx: &Ctx<'_>,
    rows: &[Row],
) -> Result<BTreeMap<StreamKey, (f64, u64)>, ManifestError> {
    let mut rates: BTreeMap<StreamKey, (f64, u64)> = BTreeMap::new();
    for row in rows {
        let Some(rate) = row.rate else { continue };
        match rates.get(&key_of(row)) {
            Some(&(r, line)) if r.to_bits() != rate.to_bits() => {
                return Err(ctx.err(
                    row.line,
                    "sample_rate_hz",
                    RowProblem::RateDiffers {
                        given: rate,
                        whose: format!("line {line}"),
                        found: r,
                    },
                ));
            }
            Some(_) => {}
            None => {
                rates.insert(key_of(row), (rate, row.line));
            }
        }
    }
    Ok(rates)
}

/// A label of a sensor, in seconds from the start of its part.
struct LabelSpec {
    line: u64,
    part: usize,
    start: f64,
    end: f64,
    whole: bool,
    label: RecordingLabel,
}

fn write_all(
    ctx: &Ctx<'_>,
    rows: &[Row],
    plans: &[SensorPlan],
    rates: &BTreeMap<StreamKey, (f64, u64)>,
    writer: &mut LogWriter,
    block_frames: usize,
) -> Result<ManifestSummary, ManifestError> {
    let mut summary = ManifestSummary {
        sensors: 0,
        streams: 0,
        frames: 0,
        labels: 0,
        segments: 0,
    };
    for p in plans {
        let names: Vec<String> = p.channels.iter().map(|(c, _)| c.clone()).collect();
        let width = names.len();
        let parts = p.channels[0].1.len();
        // Per part: t0, frames, rate.
        let mut part_spans: Vec<(u64, usize, f64)> = Vec::with_capacity(parts);
        let mut t0_ns = 0u64;
        let mut sequence = 0u64;
        let mut sensor_rate: Option<f64> = None;
        for k in 0..parts {
            // Load every channel of part k; they must agree on length and rate.
            let mut loaded: Vec<Vec<f32>> = Vec::with_capacity(width);
            let mut layout: Option<(usize, f64, u64)> = None;
            for (channel, streams) in &p.channels {
                let (key, line) = &streams[k];
                let given = rates.get(key).map(|&(r, _)| r);
                let (samples, rate) = load_stream(ctx, *line, key, given)?;
                summary.streams += 1;
                match layout {
                    None => layout = Some((samples.len(), rate, *line)),
                    Some((n, r, other_line))
                        if n != samples.len() || r.to_bits() != rate.to_bits() =>
                    {
                        return Err(ctx.err(
                            *line,
                            "channel",
                            RowProblem::ChannelMismatch {
                                channel: channel.clone(),
                                frames: samples.len(),
                                rate,
                                other: names[0].clone(),
                                other_line,
                                other_frames: n,
                                other_rate: r,
                            },
                        ));
                    }
                    Some(_) => {}
                }
                loaded.push(samples);
            }
            let Some((frames, rate, first_line)) = layout else {
                continue;
            };
            match sensor_rate {
                // The same rate within 100 ppm (rates estimated from stamps differ in the last digits).
                Some(first) if (first - rate).abs() > 1e-4 * first => {
                    return Err(ctx.err(
                        first_line,
                        "path",
                        RowProblem::PartRate {
                            sensor: p.name.clone(),
                            rate,
                            first,
                        },
                    ));
                }
                _ => sensor_rate = Some(rate),
            }
            // One block at a time, interleaved; the sequence jumps by one between parts.
            let mut block = LogBlock {
                sensor: p.name.clone(),
                channels: names.clone(),
                sample_rate_hz: rate,
                t_first_ns: t0_ns,
                sequence,
                samples: Vec::with_capacity(block_frames * width),
            };
            let mut f = 0;
            while f < frames {
                let n = block_frames.min(frames - f);
                block.samples.clear();
                for i in f..f + n {
                    block.samples.extend(loaded.iter().map(|c| c[i]));
                }
                block.t_first_ns = t0_ns + frame_offset_ns(f, rate);
                block.sequence = sequence;
                writer.write_block(&block)?;
                sequence += 1;
                f += n;
            }
            // A part is a recording of its own: the next one starts after a sequence gap, so no window
            // of the engine (which resets at a gap) spans two parts.
            sequence += 1;
            part_spans.push((t0_ns, frames, rate));
            summary.frames += frames as u64;
            let seconds = (frames as f64 / rate).ceil() as u64 + 1;
            t0_ns += seconds * 1_000_000_000;
        }
        summary.sensors += 1;
        let specs = label_specs(ctx, rows, p, &part_spans)?;
        if parts == 1 && specs.len() == 1 && specs[0].whole {
            writer.set_label(&p.name, &specs[0].label)?;
            summary.labels += 1;
        } else {
            for s in specs {
                let (t0, frames, rate) = part_spans[s.part];
                let end_of_part = t0 + frame_offset_ns(frames, rate);
                let t_start_ns = t0 + (s.start * 1e9).round() as u64;
                let t_end_ns = if s.whole || s.end * rate >= frames as f64 {
                    end_of_part
                } else {
                    t0 + (s.end * 1e9).round() as u64
                };
                writer.add_segment(&SegmentLabel {
                    sensor: p.name.clone(),
                    t_start_ns,
                    t_end_ns,
                    label: s.label,
                })?;
                summary.segments += 1;
            }
        }
    }
    Ok(summary)
}

/// The labels of sensor `p`'s rows, checked against the parts' durations and for overlaps.
fn label_specs(
    ctx: &Ctx<'_>,
    rows: &[Row],
    p: &SensorPlan,
    part_spans: &[(u64, usize, f64)],
) -> Result<Vec<LabelSpec>, ManifestError> {
    let mut specs: Vec<LabelSpec> = Vec::new();
    for row in rows.iter().filter(|r| r.sensor == p.name) {
        let Some(class) = &row.class else { continue };
        let Some(part) = p
            .channels
            .iter()
            .find(|(c, _)| *c == row.channel)
            .and_then(|(_, streams)| streams.iter().position(|(k, _)| *k == key_of(row)))
        else {
            continue;
        };
        let (_, frames, rate) = part_spans[part];
        let duration = frames as f64 / rate;
        let start = row.t_start_s.unwrap_or(0.0);
        let end = row.t_end_s.unwrap_or(duration);
        // A nanosecond of slack for times written with rounding.
        let slack = 1e-9;
        if start >= duration {
            return Err(ctx.err(
                row.line,
                "t_start_s",
                RowProblem::PastEnd { t: start, duration },
            ));
        }
        if end > duration + slack {
            return Err(ctx.err(
                row.line,
                "t_end_s",
                RowProblem::PastEnd { t: end, duration },
            ));
        }
        if end <= start {
            return Err(ctx.err(row.line, "t_start_s", RowProblem::TimeOrder { start, end }));
        }
        let whole = row.t_start_s.is_none() && row.t_end_s.is_none();
        let label = RecordingLabel {
            class: class.clone(),
            fault: class.clone(),
            diameter_in: None,
            load_hp: None,
            rpm: row.rpm,
            source: row.path.clone(),
            extra: BTreeMap::from([("manifest_line".to_owned(), row.line.to_string())]),
            group: row.group.clone(),
        };
        let same = |s: &LabelSpec| {
            s.part == part
                && s.start.to_bits() == start.to_bits()
                && s.end.to_bits() == end.to_bits()
                && s.label.class == label.class
                && s.label.group == label.group
                && s.label.rpm.map(f64::to_bits) == label.rpm.map(f64::to_bits)
        };
        if specs.iter().any(same) {
            // The same label on another channel's row.
            continue;
        }
        if let Some(o) = specs
            .iter()
            .find(|s| s.part == part && s.start < end && start < s.end)
        {
            return Err(ctx.err(
                row.line,
                if whole { "class" } else { "t_start_s" },
                RowProblem::Overlap {
                    path: row.path.clone(),
                    start,
                    end,
                    other_line: o.line,
                    other_start: o.start,
                    other_end: o.end,
                },
            ));
        }
        specs.push(LabelSpec {
            line: row.line,
            part,
            start,
            end,
            whole,
            label,
        });
    }
    specs.sort_by(|a, b| {
        (a.part, a.start)
            .partial_cmp(&(b.part, b.start))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    Ok(specs)
}

/// Reads one stream: its samples and rate.
fn load_stream(
    ctx: &Ctx<'_>,
    line: u64,
    key: &StreamKey,
    given_rate: Option<f64>,
) -> Result<(Vec<f32>, f64), ManifestError> {
    let path = ctx.dir.join(&key.path);
    let at = |column, problem| ctx.err(line, column, problem);
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if !["wav", "csv", "npy", "mat", "mcap"].contains(&ext.as_str()) {
        return Err(at(
            "path",
            RowProblem::UnknownExtension { path, found: ext },
        ));
    }
    let len = std::fs::metadata(&path)
        .map_err(|problem| {
            at(
                "path",
                RowProblem::Open {
                    path: path.clone(),
                    problem,
                },
            )
        })?
        .len();
    if len > MAX_FILE_BYTES {
        return Err(at(
            "path",
            RowProblem::FileTooLarge {
                path,
                len,
                limit: MAX_FILE_BYTES,
            },
        ));
    }
    let source = key.source.as_deref();
    let (samples, file_rate) = match ext.as_str() {
        "wav" => read_wav(&path, source).map_err(|(c, p)| at(c, p))?,
        "csv" => (read_csv(&path, source).map_err(|(c, p)| at(c, p))?, None),
        "npy" => (read_npy(&path, source).map_err(|(c, p)| at(c, p))?, None),
        "mat" => read_mat_stream(&path, source).map_err(|(c, p)| at(c, p))?,
        _ => read_mcap(&path, source).map_err(|(c, p)| at(c, p))?,
    };
    if samples.is_empty() {
        return Err(at("path", RowProblem::Empty { path }));
    }
    let rate = match (file_rate, given_rate) {
        (Some(f), Some(g)) if f.to_bits() != g.to_bits() => {
            return Err(at(
                "sample_rate_hz",
                RowProblem::RateDiffers {
                    given: g,
                    whose: "the file".to_owned(),
                    found: f,
                },
            ));
        }
        (Some(f), _) => f,
        (None, Some(g)) => g,
        (None, None) => return Err(at("sample_rate_hz", RowProblem::RateNeeded { path })),
    };
    if !(rate.is_finite() && rate > 0.0) {
        return Err(at("sample_rate_hz", RowProblem::BadRate { found: rate }));
    }
    Ok((samples, rate))
}

type ReadResult<T> = Result<T, (&'static str, RowProblem)>;

fn too_many(path: &Path, found: u64) -> ReadResult<()> {
    if found > MAX_STREAM_SAMPLES as u64 {
        return Err((
            "path",
            RowProblem::TooManySamples {
                path: path.to_path_buf(),
                found,
                limit: MAX_STREAM_SAMPLES,
            },
        ));
    }
    Ok(())
}

/// A source that is a 0-based index below `count`, or the default when `count` is 1.
fn index_source(
    path: &Path,
    source: Option<&str>,
    count: usize,
    what: &'static str,
    plural: &'static str,
) -> ReadResult<usize> {
    match source {
        None if count == 1 => Ok(0),
        None => Err((
            "source",
            RowProblem::SourceNeeded {
                path: path.to_path_buf(),
                count,
                what: plural,
            },
        )),
        Some(s) => match s.parse::<usize>() {
            Ok(i) if i < count => Ok(i),
            _ => Err((
                "source",
                RowProblem::NoSuchSource {
                    path: path.to_path_buf(),
                    what,
                    found: s.to_owned(),
                    available: format!("0 to {}", count.saturating_sub(1)),
                },
            )),
        },
    }
}

fn read_wav(path: &Path, source: Option<&str>) -> ReadResult<(Vec<f32>, Option<f64>)> {
    let wav = |problem| {
        (
            "path",
            RowProblem::Wav {
                path: path.to_path_buf(),
                problem,
            },
        )
    };
    let mut reader = hound::WavReader::open(path).map_err(wav)?;
    let spec = reader.spec();
    let channels = usize::from(spec.channels.max(1));
    let c = index_source(path, source, channels, "channel", "channels")?;
    let frames = u64::from(reader.duration());
    too_many(path, frames)?;
    // The header's count is only a capacity hint, and no more than the file's bytes can hold; the
    // samples come as they are read.
    let file_len = std::fs::metadata(path).map_or(0, |m| m.len());
    let bytes_per_frame = (u64::from(spec.bits_per_sample).div_ceil(8) * channels as u64).max(1);
    let mut out = Vec::with_capacity(frames.min(file_len / bytes_per_frame) as usize);
    match spec.sample_format {
        hound::SampleFormat::Float => {
            for (i, s) in reader.samples::<f32>().enumerate() {
                let s = s.map_err(wav)?;
                if i % channels == c {
                    out.push(s);
                }
            }
        }
        hound::SampleFormat::Int => {
            // Integer PCM of b bits scaled to [-1, 1) by 2^(b-1).
            let bits = u32::from(spec.bits_per_sample.clamp(1, 32));
            let scale = 1.0 / (1u64 << (bits - 1)) as f64;
            for (i, s) in reader.samples::<i32>().enumerate() {
                let s = s.map_err(wav)?;
                if i % channels == c {
                    out.push((f64::from(s) * scale) as f32);
                }
            }
        }
    }
    Ok((out, Some(f64::from(spec.sample_rate))))
}

fn read_csv(path: &Path, source: Option<&str>) -> ReadResult<Vec<f32>> {
    let bad_csv = |problem| {
        (
            "path",
            RowProblem::DataCsv {
                path: path.to_path_buf(),
                problem,
            },
        )
    };
    let file = std::fs::File::open(path).map_err(|problem| {
        (
            "path",
            RowProblem::Open {
                path: path.to_path_buf(),
                problem,
            },
        )
    })?;
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .trim(csv::Trim::All)
        .from_reader(file.take(MAX_FILE_BYTES));
    let mut records = reader.records();
    let Some(first) = records.next() else {
        return Err((
            "path",
            RowProblem::Empty {
                path: path.to_path_buf(),
            },
        ));
    };
    let first = first.map_err(bad_csv)?;
    let is_header = first.iter().any(|f| f.parse::<f64>().is_err());
    let columns = first.len();
    let col = match (source, is_header) {
        (Some(s), true) if first.iter().any(|f| f == s) => {
            first.iter().position(|f| f == s).unwrap_or(0)
        }
        (Some(s), true) if s.parse::<usize>().is_err() => {
            return Err((
                "source",
                RowProblem::NoSuchSource {
                    path: path.to_path_buf(),
                    what: "column",
                    found: s.to_owned(),
                    available: first.iter().collect::<Vec<_>>().join(", "),
                },
            ));
        }
        _ => index_source(path, source, columns, "column", "columns")?,
    };
    let mut out = Vec::new();
    let mut take = |record: &csv::StringRecord| -> ReadResult<()> {
        let cell = record.get(col).unwrap_or("");
        let v: f64 = cell.parse().map_err(|_| {
            (
                "path",
                RowProblem::DataValue {
                    path: path.to_path_buf(),
                    line: record.position().map_or(0, csv::Position::line),
                    column: col,
                    found: cell.to_owned(),
                },
            )
        })?;
        out.push(v as f32);
        too_many(path, out.len() as u64)
    };
    if !is_header {
        take(&first)?;
    }
    for record in records {
        take(&record.map_err(bad_csv)?)?;
    }
    Ok(out)
}

fn read_npy(path: &Path, source: Option<&str>) -> ReadResult<Vec<f32>> {
    let a = NpyArray::read(path).map_err(|e| ("path", RowProblem::Npy(e)))?;
    let (rows, cols) = match a.shape.as_slice() {
        [n] => (1, *n),
        [r, c] => (*r, *c),
        _ => {
            return Err((
                "path",
                RowProblem::NpyRank {
                    path: path.to_path_buf(),
                    shape: a.shape,
                },
            ));
        }
    };
    let r = index_source(path, source, rows, "row", "rows")?;
    too_many(path, cols as u64)?;
    let range = r * cols..(r + 1) * cols;
    Ok(match a.data {
        NpyData::F32(v) => v[range].to_vec(),
        NpyData::F64(v) => v[range].iter().map(|&x| x as f32).collect(),
    })
}

fn read_mat_stream(path: &Path, source: Option<&str>) -> ReadResult<(Vec<f32>, Option<f64>)> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(MAX_FILE_BYTES).read_to_end(&mut bytes))
        .map_err(|problem| {
            (
                "path",
                RowProblem::Open {
                    path: path.to_path_buf(),
                    problem,
                },
            )
        })?;
    let vars = read_mat(
        &bytes,
        MatLimits {
            max_bytes: MAX_FILE_BYTES as usize,
        },
    )
    .map_err(|problem| {
        (
            "path",
            RowProblem::Mat {
                path: path.to_path_buf(),
                problem,
            },
        )
    })?;
    let rate = ["sample_rate_hz", "fs", "Fs"].iter().find_map(|n| {
        vars.iter()
            .find(|v| v.name == *n && v.data.len() == 1)
            .map(|v| v.data[0])
    });
    let vectors: Vec<&str> = vars
        .iter()
        .filter(|v| v.is_vector() && v.data.len() > 1)
        .map(|v| v.name.as_str())
        .collect();
    let name = match source {
        Some(s) => s,
        None if vectors.len() == 1 => vectors[0],
        None => {
            return Err((
                "source",
                RowProblem::SourceNeeded {
                    path: path.to_path_buf(),
                    count: vectors.len(),
                    what: "vector variables",
                },
            ));
        }
    };
    let Some(v) = vars.iter().find(|v| v.name == name) else {
        return Err((
            "source",
            RowProblem::NoSuchSource {
                path: path.to_path_buf(),
                what: "variable",
                found: name.to_owned(),
                available: vars
                    .iter()
                    .map(|v| v.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            },
        ));
    };
    if !v.is_vector() {
        return Err((
            "source",
            RowProblem::NotAVector {
                path: path.to_path_buf(),
                name: v.name.clone(),
                dims: v.dims.clone(),
            },
        ));
    }
    too_many(path, v.data.len() as u64)?;
    Ok((v.data.iter().map(|&x| x as f32).collect(), rate))
}

fn read_mcap(path: &Path, source: Option<&str>) -> ReadResult<(Vec<f32>, Option<f64>)> {
    let Some(source) = source else {
        return Err(("source", RowProblem::Missing));
    };
    let Some((topic, field)) = source.rsplit_once(':') else {
        return Err((
            "source",
            RowProblem::NotTopicField {
                found: source.to_owned(),
            },
        ));
    };
    let r = LogReader::open(path).map_err(|e| ("path", RowProblem::Mcap(Box::new(e))))?;
    let no_such = |what, found: &str, available: Vec<&str>| {
        (
            "source",
            RowProblem::NoSuchSource {
                path: path.to_path_buf(),
                what,
                found: found.to_owned(),
                available: available.join(", "),
            },
        )
    };
    let Some(sensor) = r.sensors().iter().find(|s| s.topic == topic) else {
        return Err(no_such(
            "topic",
            topic,
            r.sensors().iter().map(|s| s.topic.as_str()).collect(),
        ));
    };
    let Some(c) = sensor.channels.iter().position(|c| c == field) else {
        return Err(no_such(
            "field",
            field,
            sensor.channels.iter().map(String::as_str).collect(),
        ));
    };
    too_many(path, sensor.frames)?;
    let width = sensor.channels.len();
    let mut out = Vec::with_capacity(sensor.frames as usize);
    for b in r.blocks_of(&[sensor.name.as_str()]) {
        let b = b.map_err(|e| ("path", RowProblem::Mcap(Box::new(e))))?;
        out.extend(b.samples.iter().skip(c).step_by(width));
    }
    Ok((out, Some(sensor.sample_rate_hz)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn run(dir: &Path, manifest: &str) -> Result<ManifestSummary, ManifestError> {
        let m = write(dir, "m.csv", manifest);
        import_manifest(&ManifestImport::new(m, dir.join("out.mcap")))
    }

    fn row_err(e: ManifestError) -> (u64, &'static str, RowProblem) {
        match e {
            ManifestError::Row {
                line,
                column,
                problem,
                ..
            } => (line, column, *problem),
            other => panic!("not a row error: {other}"),
        }
    }

    #[test]
    fn header_errors_name_the_column() {
        let d = tempfile::tempdir().unwrap();
        let e = run(d.path(), "path,sensor,speed\n").unwrap_err();
        assert!(matches!(&e, ManifestError::UnknownColumn { column, .. } if column == "speed"));
        assert!(e.to_string().ends_with(
            "line 1: unknown column \"speed\" (known columns: path, sensor, channel, source, sample_rate_hz, class, group, rpm, t_start_s, t_end_s)"
        ), "{e}");
        let e = run(d.path(), "path,channel\n").unwrap_err();
        assert!(matches!(
            e,
            ManifestError::MissingColumn {
                column: "sensor",
                ..
            }
        ));
        let e = run(d.path(), "path,sensor,path\n").unwrap_err();
        assert!(matches!(e, ManifestError::DuplicateColumn { .. }));
        let e = run(d.path(), "path,sensor\n# only a comment\n").unwrap_err();
        assert!(matches!(e, ManifestError::NoRows { .. }));
        assert!(!d.path().join("out.mcap").exists());
        let e = run(d.path(), "path,sensor\na.csv,s,extra\n").unwrap_err();
        assert!(matches!(e, ManifestError::Csv { line: 2, .. }), "{e}");
    }

    #[test]
    fn row_values_are_checked_with_line_and_column() {
        let d = tempfile::tempdir().unwrap();
        let cases = [
            (
                "path,sensor,sample_rate_hz\na.csv,s,fast\n",
                2,
                "sample_rate_hz",
            ),
            (
                "path,sensor,sample_rate_hz\na.csv,s,-5\n",
                2,
                "sample_rate_hz",
            ),
            ("path,sensor\na.csv,s\n,s\n", 3, "path"),
            ("path,sensor,rpm\na.csv,s,1800\n", 2, "rpm"),
            (
                "path,sensor,class,t_start_s,t_end_s\na.csv,s,x,2,1\n",
                2,
                "t_end_s",
            ),
            (
                "path,sensor,class,t_start_s\na.csv,s,x,-1\n",
                2,
                "t_start_s",
            ),
        ];
        for (text, line, column) in cases {
            let (l, c, _) = row_err(run(d.path(), text).unwrap_err());
            assert_eq!((l, c), (line, column), "{text}");
        }
    }

    #[test]
    fn csv_data_with_and_without_header() {
        let d = tempfile::tempdir().unwrap();
        let p = write(d.path(), "h.csv", "t, x ,y\n0,1,2\n1,3,4\n");
        assert_eq!(read_csv(&p, Some("y")).unwrap(), [2.0, 4.0]);
        assert_eq!(read_csv(&p, Some("1")).unwrap(), [1.0, 3.0]);
        assert!(matches!(
            read_csv(&p, Some("z")),
            Err(("source", RowProblem::NoSuchSource { .. }))
        ));
        assert!(matches!(
            read_csv(&p, None),
            Err(("source", RowProblem::SourceNeeded { count: 3, .. }))
        ));
        let p = write(d.path(), "n.csv", "0.5\n-1e-3\n");
        assert_eq!(read_csv(&p, None).unwrap(), [0.5, -1e-3]);
        let p = write(d.path(), "bad.csv", "x\n1\nabc\n");
        assert!(matches!(
            read_csv(&p, None),
            Err((
                "path",
                RowProblem::DataValue {
                    line: 3,
                    column: 0,
                    ..
                }
            ))
        ));
    }

    #[test]
    fn wav_integer_pcm_scales_to_unit_range() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("s.wav");
        let spec = hound::WavSpec {
            channels: 2,
            sample_rate: 8000,
            bits_per_sample: 16,
            sample_format: hound::SampleFormat::Int,
        };
        let mut w = hound::WavWriter::create(&p, spec).unwrap();
        for s in [i16::MIN, 1, 16384, -2, 32767, 0] {
            w.write_sample(s).unwrap();
        }
        w.finalize().unwrap();
        let (left, rate) = read_wav(&p, Some("0")).unwrap();
        assert_eq!(rate, Some(8000.0));
        assert_eq!(left, [-1.0, 0.5, 32767.0 / 32768.0]);
        let (right, _) = read_wav(&p, Some("1")).unwrap();
        assert_eq!(right, [1.0 / 32768.0, -2.0 / 32768.0, 0.0]);
        assert!(matches!(
            read_wav(&p, None),
            Err(("source", RowProblem::SourceNeeded { count: 2, .. }))
        ));
        assert!(matches!(
            read_wav(&p, Some("2")),
            Err(("source", RowProblem::NoSuchSource { .. }))
        ));
    }

    #[test]
    fn npy_rows_of_a_2d_array() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.npy");
        NpyArray {
            shape: vec![2, 3],
            data: NpyData::F64(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        }
        .write(&p)
        .unwrap();
        assert_eq!(read_npy(&p, Some("1")).unwrap(), [4.0, 5.0, 6.0]);
        assert!(matches!(
            read_npy(&p, None),
            Err(("source", RowProblem::SourceNeeded { count: 2, .. }))
        ));
    }

    #[test]
    fn overlapping_labels_and_times_past_the_end_are_refused() {
        let d = tempfile::tempdir().unwrap();
        write(d.path(), "a.csv", "1\n2\n3\n4\n");
        let e = run(
            d.path(),
            "path,sensor,sample_rate_hz,class,t_start_s,t_end_s\n\
             a.csv,s,2,x,0,1.5\n\
             a.csv,s,2,y,1,2\n",
        )
        .unwrap_err();
        let (line, column, p) = row_err(e);
        assert_eq!((line, column), (3, "t_start_s"));
        assert!(
            matches!(p, RowProblem::Overlap { other_line: 2, .. }),
            "{p}"
        );
        assert!(!d.path().join("out.mcap").exists());
        let e = run(
            d.path(),
            "path,sensor,sample_rate_hz,class,t_end_s\na.csv,s,2,x,2.5\n",
        )
        .unwrap_err();
        let (line, column, p) = row_err(e);
        assert_eq!((line, column), (2, "t_end_s"));
        assert!(
            matches!(p, RowProblem::PastEnd { duration: 2.0, .. }),
            "{p}"
        );
    }
}
