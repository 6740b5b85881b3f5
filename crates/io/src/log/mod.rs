//! robodiag's sample logs in MCAP: [`LogWriter`] writes them, [`LogReader`] reads them back together
//! with ROS 2 messages of any type and JSON sample channels recorded by other tools.
//!
//! A log holds:
//!
//! - **Sample channels**, one per sensor: topic `/robodiag/samples/<sensor>`, schema
//!   `robodiag.SampleBlock` with schema encoding `robodiag.samples.v1` (the schema data is the layout
//!   below as text), message encoding `robodiag.samples.v1`. Each message is one [`LogBlock`] of
//!   a few hundred frames (256 by default), its log time the timestamp of its first frame. The channel
//!   metadata repeats `sensor`, `channels` (comma-joined) and `sample_rate_hz` for tools that do not
//!   decode the messages.
//! - **Labels**: one MCAP metadata record per labelled sensor, named `robodiag.label`, with the keys
//!   `sensor` and `label` (the [`RecordingLabel`] as JSON). Replay and `robodiag features` read them
//!   with [`LogReader::labels`].
//! - **Segment labels**: metadata records named `robodiag.segment` that label a stretch
//!   `[t_start_ns, t_end_ns)` of one sensor ([`SegmentLabel`], see [`labels`]); read with
//!   [`LogReader::segments`] and [`LogReader::label_at`].
//!
//! ## The sample message (`robodiag.samples.v1`)
//!
//! All integers and floats little-endian:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `RDSM` |
//! | 4 | 2 | `u16` version = 1 |
//! | 6 | 2 | `u16` flags = 0 (reserved) |
//! | 8 | 8 | `f64` sample rate in Hz (finite, > 0) |
//! | 16 | 8 | `u64` timestamp of frame 0, ns |
//! | 24 | 8 | `u64` sequence number (block number within the sensor, from 0) |
//! | 32 | 4 | `u32` frame count F |
//! | 36 | 2 | `u16` channel count C (≥ 1) |
//! | 38 | 2 | `u16` sensor-name length S |
//! | 40 | S | sensor name, UTF-8 |
//! | … | | C times: `u16` length L, then L bytes of UTF-8 channel name |
//! | … | 0–3 | zero padding so the samples start at a multiple of 4 from the message start |
//! | … | 4·F·C | `f32` samples, interleaved: frame 0 channel 0, frame 0 channel 1, …, frame 1 channel 0, … |
//!
//! The message length must equal the header's description exactly; the samples keep their bits (NaN
//! payloads too). See [`sample_msg`].
//!
//! ## Other channels the reader accepts
//!
//! - ROS 2 messages of any type (schema encoding `ros2msg`, message encoding `cdr`): the schema
//!   text in the file is parsed ([`ros2::msg`]) and each message decoded by it ([`ros2::cdr`]). The
//!   topic becomes a sensor named after it (leading `/` dropped) whose channels are the message's
//!   numeric fields by path (`orientation.x` … `linear_acceleration.z`, `orientation_covariance[0]`,
//!   …; the top-level `header` is the frame time, not a channel). Messages that carry a block of
//!   samples with their rate are one block each; the rules (channel set fixed by the first message,
//!   at most [`ros2::MAX_ROS_CHANNELS`] channels) are in [`ros2`]. `ros2idl` schemas are skipped
//!   ([`SkipReason::Ros2IdlSchema`]), a schema that does not parse too ([`SkipReason::BadSchema`],
//!   the error in [`SkippedChannel::detail`]).
//!
//!   **Frame times and rates** (one frame a message): the header stamps, or the log times when the
//!   stamps are zero or not increasing for at least 90 % of the messages. The stamps are split into
//!   runs at gaps (a step over 3 nominal steps, or not positive) and at real changes of rate (the
//!   mean step over 128 frames moving by more than 0.5 %), and each run's rate is 1e9 / the
//!   least-squares slope of its stamps, pooled over runs at the same rate ([`crate::rate`]). So
//!   integer-ns stamps of a 12 kHz IMU (steps of 83 333 / 83 334 ns) give 12 000 Hz within 1e-6 Hz,
//!   where the median step gave 12 000.048 Hz. Consecutive messages are grouped into blocks of up to
//!   [`ROS2_BLOCK_FRAMES`] frames within a run; each block's `t_first_ns` is the time of its first
//!   message on that clock. A real change of rate (12 kHz then 24 kHz, or 1 % off) starts a new
//!   run and new blocks at the new rate: each block carries its run's rate, and
//!   [`SensorInfo::sample_rate_hz`] is the first block's (robodiag and JSON sensors must keep one
//!   rate, else [`LogError::SensorMismatch`]). The open pass keeps 24 bytes a message (stamp, log
//!   time, position) of these channels, as before, and 8 more a step of one channel at a time while
//!   it plans that channel (the median step, as before).
//! - JSON sample arrays (message encoding `json`), documented in [`json_samples`].
//!
//! Everything else (ROS 1 messages, CDR without a `ros2msg` schema, unknown encodings such as
//! `wrong_format`) is skipped and listed by [`LogReader::skipped_channels`]. A damaged file (truncated, bytes flipped, a
//! chunk that never closes) is one [`LogError`] naming the file, from [`LogReader::open`].
//!
//! ## Memory
//!
//! [`LogReader::open`] learns the log in one pass that keeps no samples; [`LogReader::blocks`] then
//! streams the blocks in log-time order, one record decoded at a time: records are bounded by
//! [`LogReaderOptions::record_length_limit`], and a log whose blocks are not in log-time order in
//! the file is put in order holding at most [`LogReaderOptions::max_held_bytes`] of blocks. See
//! [`LogReader`] for the details.
//!
//! ```
//! use robodiag_io::log::{LogReader, LogWriter, LogWriterOptions, LogCompression, RecordingLabel};
//! let path = std::env::temp_dir().join(format!("log-doc-{}.mcap", std::process::id()));
//! let options = LogWriterOptions { compression: LogCompression::Lz4, ..LogWriterOptions::default() };
//! let mut w = LogWriter::create(&path, options).unwrap();
//! let samples: Vec<f32> = (0..1000).map(|i| i as f32).collect();
//! let blocks = w.write_recording("arm", &["x".into(), "y".into()], 500.0, 0, &samples, 256).unwrap();
//! assert_eq!(blocks, 2); // 500 frames: 256 + 244
//! w.set_label("arm", &RecordingLabel::normal("doc")).unwrap();
//! w.finish().unwrap();
//!
//! let r = LogReader::open(&path).unwrap(); // one pass: sensors, labels, no samples kept
//! assert_eq!(r.sensors()[0].frames, 500);
//! let back: Vec<f32> = r.blocks().flat_map(|b| b.unwrap().samples).collect();
//! assert_eq!(back, samples);
//! # std::fs::remove_file(&path).ok();
//! ```

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

pub mod cdr_imu;
pub mod json_samples;
pub mod labels;
mod reader;
pub mod ros2;
pub mod sample_msg;
mod writer;

pub use cdr_imu::{CdrError, Imu};
pub use json_samples::JsonSamplesError;
pub use labels::{SEGMENT_METADATA_NAME, SegmentLabel, SegmentProblem, WindowLabel};
pub use reader::{
    DEFAULT_MAX_HELD_BYTES, DEFAULT_MAX_LOG_CHANNELS, DEFAULT_MAX_LOG_SENSORS,
    DEFAULT_RECORD_LENGTH_LIMIT, LogBlocks, LogReader, LogReaderOptions, SEGMENT_BYTES,
    SensorEncoding, SensorInfo, SkipReason, SkippedChannel,
};
pub use sample_msg::SampleMessageError;
pub use writer::{LogCompression, LogWriter, LogWriterOptions, RecordingPart, frame_offset_ns};

/// Name of the metadata records that carry labels.
pub const LABEL_METADATA_NAME: &str = "robodiag.label";
/// Topic prefix of robodiag's sample channels.
pub const SAMPLE_TOPIC_PREFIX: &str = "/robodiag/samples/";
/// Default frames per block written by the tools.
pub const DEFAULT_BLOCK_FRAMES: usize = 256;
/// Most frames per block when grouping ROS 2 messages (one frame each) into blocks.
pub const ROS2_BLOCK_FRAMES: usize = 256;

/// One block of samples of one sensor, decoded from any supported channel.
#[derive(Debug, Clone, PartialEq)]
pub struct LogBlock {
    /// Sensor name, e.g. `105_DE`.
    pub sensor: String,
    /// Channel names, e.g. `["DE"]`.
    pub channels: Vec<String>,
    /// Sample rate in Hz.
    pub sample_rate_hz: f64,
    /// Timestamp of the first frame, ns.
    pub t_first_ns: u64,
    /// Block number within the sensor.
    pub sequence: u64,
    /// Interleaved frames: f0c0 f0c1 … f1c0 ….
    pub samples: Vec<f32>,
}

impl LogBlock {
    /// Number of whole frames (`samples.len() / channels.len()`, 0 without channels).
    pub fn frames(&self) -> usize {
        self.samples
            .len()
            .checked_div(self.channels.len())
            .unwrap_or(0)
    }
}

/// The label of a recording (one sensor): what fault it shows, under which conditions, from where.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordingLabel {
    /// Class name, e.g. `inner_0.007`, `normal`, `F2_root_leakage`.
    pub class: String,
    /// Fault kind, e.g. `inner`, `normal`, `root_leakage`.
    pub fault: String,
    /// Fault diameter in inches (bearings), if any.
    #[serde(default)]
    pub diameter_in: Option<f64>,
    /// Motor load in hp, if known.
    #[serde(default)]
    pub load_hp: Option<u32>,
    /// Shaft speed in rpm, if known.
    #[serde(default)]
    pub rpm: Option<f64>,
    /// Where the recording comes from, e.g. `cwru:105`, `sim:bearing:seed=1`.
    pub source: String,
    /// Anything else, free-form.
    #[serde(default)]
    pub extra: BTreeMap<String, String>,
    /// The group the recording belongs to, for honest train/test splits (a machine, a day, a test
    /// rig run): recordings of one group go to the same side. Absent from the JSON when `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub group: Option<String>,
}

impl RecordingLabel {
    /// A `normal` label with no diameter, load or speed.
    pub fn normal(source: &str) -> Self {
        Self {
            class: "normal".into(),
            fault: "normal".into(),
            diameter_in: None,
            load_hp: None,
            rpm: None,
            source: source.into(),
            extra: BTreeMap::new(),
            group: None,
        }
    }
}

/// What can go wrong writing or reading a log. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be opened, read or written.
    #[error("{path}: {problem}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        problem: std::io::Error,
    },
    /// The MCAP container is damaged (truncated, bad CRC, bad record) or could not be written.
    #[error("{path}: not a readable MCAP file: {problem}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the MCAP layer reported.
        problem: mcap::McapError,
    },
    /// Writing the MCAP container failed (other than by an I/O error, which is [`LogError::Io`]).
    #[error("{path}: cannot write the MCAP log: {problem}")]
    McapWrite {
        /// The file.
        path: PathBuf,
        /// What the MCAP layer reported.
        problem: mcap::McapError,
    },
    /// A record (or a chunk's header or buffered compressed data) is longer than
    /// [`LogReaderOptions::record_length_limit`].
    #[error(
        "{path}: not a readable MCAP file: {what} at byte {offset} is {len} bytes long, over the record length limit of {limit} bytes"
    )]
    RecordTooLarge {
        /// The file.
        path: PathBuf,
        /// `the record`, `a record in the chunk` or `the chunk`.
        what: &'static str,
        /// Offset in the file of the top-level record (for a record inside a chunk: of the chunk).
        offset: u64,
        /// The length found.
        len: u64,
        /// The limit.
        limit: usize,
    },
    /// A length prefix inside a record (a string, byte array or map) is longer than the rest of the
    /// record: refused before anything is allocated for it.
    #[error(
        "{path}: not a readable MCAP file: the record at byte {offset} (opcode {opcode:#04x}) has a `{field}` of {len} bytes, but only {available} bytes are left in it"
    )]
    BadRecordField {
        /// The file.
        path: PathBuf,
        /// Offset in the file of the top-level record (for a record inside a chunk: of the chunk).
        offset: u64,
        /// The record's opcode.
        opcode: u8,
        /// The field's name in the MCAP specification.
        field: &'static str,
        /// The length it claims.
        len: u64,
        /// Bytes left in the record.
        available: u64,
    },
    /// More sensors or channels than [`LogReaderOptions`] allows.
    #[error(
        "{}: more than {max} {what} in the log (LogReaderOptions::max_{what})",
        path.display()
    )]
    TooMany {
        /// The file.
        path: PathBuf,
        /// `sensors` or `channels`.
        what: &'static str,
        /// The limit.
        max: usize,
    },
    /// A robodiag sample message could not be decoded.
    #[error("{path}: topic {topic}, message {index}: bad robodiag sample message: {problem}")]
    BadSampleMessage {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// Position of the message in its channel, from 0.
        index: u64,
        /// What is wrong.
        problem: SampleMessageError,
    },
    /// A ROS 2 message of a usable channel could not be decoded by its schema.
    #[error("{path}: topic {topic}, message {index}: bad {schema_name} CDR message: {problem}")]
    BadRosMessage {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// The message type (schema name), e.g. `sensor_msgs/msg/Imu`.
        schema_name: String,
        /// Position of the message in its channel, from 0.
        index: u64,
        /// What is wrong.
        problem: Box<ros2::Ros2MessageError>,
    },
    /// A JSON sample message (after the first good one of its channel) could not be decoded.
    #[error("{path}: topic {topic}, message {index}: bad JSON sample message: {problem}")]
    BadJsonMessage {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// Position of the message in its channel, from 0.
        index: u64,
        /// What is wrong.
        problem: JsonSamplesError,
    },
    /// A `robodiag.label` metadata record is malformed.
    #[error("{path}: bad robodiag.label metadata record for sensor {sensor:?}: {problem}")]
    BadLabel {
        /// The file.
        path: PathBuf,
        /// The sensor it names (empty if missing).
        sensor: String,
        /// What is wrong.
        problem: serde_json::Error,
    },
    /// A `robodiag.label` metadata record lacks the `sensor` or `label` key.
    #[error("{path}: robodiag.label metadata record has no {key:?} key")]
    LabelKeyMissing {
        /// The file.
        path: PathBuf,
        /// The missing key.
        key: &'static str,
    },
    /// A `robodiag.segment` metadata record is malformed, or a segment given to
    /// [`LogWriter::add_segment`] is empty or overlaps another of its sensor.
    #[error("{path}: bad robodiag.segment label for sensor {sensor:?}: {problem}")]
    BadSegment {
        /// The file.
        path: PathBuf,
        /// The sensor it names (empty if missing).
        sensor: String,
        /// What is wrong.
        problem: SegmentProblem,
    },
    /// Blocks of one sensor disagree on channels or rate (reading or writing).
    #[error("{path}: sensor {sensor}: block has {found}, earlier blocks have {expected}")]
    SensorMismatch {
        /// The file.
        path: PathBuf,
        /// The sensor.
        sensor: String,
        /// The earlier layout.
        expected: String,
        /// The offending block's layout.
        found: String,
    },
    /// A block given to the writer cannot be encoded.
    #[error("{path}: sensor {sensor}: cannot write block: {problem}")]
    BadBlock {
        /// The file.
        path: PathBuf,
        /// The sensor.
        sensor: String,
        /// What is wrong.
        problem: SampleMessageError,
    },
    /// A writer option is invalid.
    #[error("{path}: {what}")]
    BadOptions {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: &'static str,
    },
    /// A compression name is not `zstd`, `lz4` or `none`.
    #[error("unknown compression {found:?} (expected zstd, lz4 or none)")]
    UnknownCompression {
        /// The name given.
        found: String,
    },
}
