//! [`LogReader`]: learns a log in one linear pass that keeps no samples, then streams its blocks in
//! log-time order with [`LogReader::blocks`].
//!
//! The details are in [`LogReader`]'s documentation.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::cdr_imu;
use super::json_samples::{self, JSON_ENCODING};
use super::labels::{self, SEGMENT_METADATA_NAME, SegmentLabel, WindowLabel};
use super::ros2::cdr::Decoded;
use super::ros2::{Ros2ChannelPlan, Ros2Mode, Ros2Refusal};
use super::sample_msg::{self, SAMPLE_ENCODING};
use super::{LABEL_METADATA_NAME, LogBlock, LogError, ROS2_BLOCK_FRAMES, RecordingLabel};

mod feed;
mod fields;
mod stream;

use feed::{Feed, Source};
pub use stream::LogBlocks;

/// Default [`LogReaderOptions::record_length_limit`]: 64 MiB.
pub const DEFAULT_RECORD_LENGTH_LIMIT: usize = 64 << 20;
/// Default [`LogReaderOptions::max_held_bytes`]: 16 MiB.
pub const DEFAULT_MAX_HELD_BYTES: usize = 16 << 20;
/// Default [`LogReaderOptions::max_sensors`]: 1024 sensors in one log.
pub const DEFAULT_MAX_LOG_SENSORS: usize = 1024;
/// Default [`LogReaderOptions::max_channels`]: 4096 MCAP channels in one log.
pub const DEFAULT_MAX_LOG_CHANNELS: usize = 4096;
/// Default [`LogReaderOptions::segment_bytes`]: 1 MiB.
pub const SEGMENT_BYTES: usize = 1 << 20;

/// How a sensor's samples were encoded in the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorEncoding {
    /// robodiag's own `robodiag.samples.v1`.
    Robodiag,
    /// ROS 2 messages of any type in CDR (`ros2msg` schema), every numeric field a channel.
    Ros2,
    /// JSON sample arrays.
    Json,
}

/// One sensor of a log.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorInfo {
    /// Sensor name.
    pub name: String,
    /// Channel names.
    pub channels: Vec<String>,
    /// Sample rate in Hz (of the first block). A ROS 2 sensor of one frame a message whose rate
    /// changes (see [`crate::rate`]) has blocks at other rates too: each block carries its own.
    pub sample_rate_hz: f64,
    /// The MCAP topic it came from.
    pub topic: String,
    /// How it was encoded.
    pub encoding: SensorEncoding,
    /// Number of blocks.
    pub blocks: u64,
    /// Number of frames over all blocks.
    pub frames: u64,
    /// `t_first_ns` of the earliest block.
    pub t_first_ns: u64,
}

/// Why a channel was skipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkipReason {
    /// A CDR channel whose schema is neither `ros2msg` nor `ros2idl` (or has no schema).
    UnsupportedRosType,
    /// A CDR channel with a `ros2idl` schema: IDL is not parsed.
    Ros2IdlSchema,
    /// The `ros2msg` schema does not parse (the detail says where).
    BadSchema,
    /// The message type has no numeric field outside the header.
    NoNumericFields,
    /// The message type has more than [`MAX_ROS_CHANNELS`](super::ros2::MAX_ROS_CHANNELS) values.
    TooManyChannels,
    /// A message's sequences have other lengths than the first message's (the detail names it).
    LayoutChanged,
    /// The first message of a ROS 2 channel does not decode by its schema (the detail says why).
    UndecodableMessage,
    /// A message encoding this reader does not know (ROS 1, protobuf, `wrong_format`, …).
    UnknownEncoding,
    /// A JSON channel whose first message is not a robodiag JSON sample message.
    NotJsonSamples,
    /// A ROS 2 channel (one frame a message) with fewer than two messages: no sample rate.
    TooFewMessages,
    /// The channel's schema id was never defined.
    MissingSchema,
    /// Messages refer to a channel id that no Channel record defines (before them).
    UndefinedChannel,
}

impl std::fmt::Display for SkipReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::UnsupportedRosType => "CDR channel without a ros2msg schema",
            Self::Ros2IdlSchema => "ros2idl schemas are not supported",
            Self::BadSchema => "ros2msg schema does not parse",
            Self::NoNumericFields => "message type has no numeric field",
            Self::TooManyChannels => "message type has more than 1024 numeric values",
            Self::LayoutChanged => "sequence lengths change between messages",
            Self::UndecodableMessage => "first message does not decode by the schema",
            Self::UnknownEncoding => "unknown message encoding",
            Self::NotJsonSamples => "JSON messages are not robodiag sample arrays",
            Self::TooFewMessages => "fewer than two messages, no sample rate",
            Self::MissingSchema => "schema not defined in the file",
            Self::UndefinedChannel => "channel not defined in the file",
        })
    }
}

/// A channel the reader could not use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SkippedChannel {
    /// Topic.
    pub topic: String,
    /// Schema name (empty if none).
    pub schema_name: String,
    /// Schema encoding (empty if none).
    pub schema_encoding: String,
    /// Message encoding.
    pub message_encoding: String,
    /// Messages on it.
    pub messages: u64,
    /// Why.
    pub reason: SkipReason,
    /// More about why (the schema error, the message whose layout changed), or empty.
    pub detail: String,
}

impl std::fmt::Display for SkippedChannel {
    /// `topic (schema, encoding): reason, N messages`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let schema = if self.schema_name.is_empty() {
            "no schema"
        } else {
            &self.schema_name
        };
        write!(
            f,
            "{} ({schema}, {}): {}, {} messages",
            self.topic, self.message_encoding, self.reason, self.messages
        )?;
        if !self.detail.is_empty() {
            write!(f, " ({})", self.detail)?;
        }
        Ok(())
    }
}

/// Limits of a [`LogReader`].
///
/// ```
/// use robodiag_io::log::{LogError, LogReader, LogReaderOptions, LogWriter, LogWriterOptions};
/// let path = std::env::temp_dir().join(format!("log-options-doc-{}.mcap", std::process::id()));
/// let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
/// w.write_recording("arm", &["x".into()], 100.0, 0, &[0.5; 1000], 1000).unwrap();
/// w.finish().unwrap();
/// // One message of 4000 samples bytes: over a 1 KiB limit.
/// let options = LogReaderOptions { record_length_limit: 1024, ..LogReaderOptions::default() };
/// let err = LogReader::open_with_options(&path, options).unwrap_err();
/// assert!(matches!(err, LogError::RecordTooLarge { limit: 1024, .. }));
/// assert!(err.to_string().contains("limit of 1024 bytes"));
/// assert!(LogReader::open(&path).is_ok());
/// # std::fs::remove_file(&path).ok();
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogReaderOptions {
    /// Longest record accepted, in bytes: a message, schema, metadata or attachment record, a
    /// chunk's header, or the compressed bytes buffered at once for a chunk's decompressor. The
    /// reader's buffers stay within a few times this.
    pub record_length_limit: usize,
    /// Most bytes of blocks (samples and names) that [`LogReader::blocks`] holds while it puts a log
    /// whose blocks are out of log-time order into order; one block is always allowed.
    pub max_held_bytes: usize,
    /// Message bytes per segment of the reader's index of the file (a segment is whole top-level
    /// records, at least one). Smaller segments let an out-of-order pass skip more of the file and
    /// cost more index memory (about 40 bytes and 8 per usable channel a segment).
    pub segment_bytes: usize,
    /// Most sensors a log may hold ([`DEFAULT_MAX_LOG_SENSORS`]): each sensor costs its consumers state
    /// (the engine's rings and plans), so a log of thousands is refused with [`LogError::TooMany`].
    pub max_sensors: usize,
    /// Most MCAP channels (Channel records) a log may define ([`DEFAULT_MAX_LOG_CHANNELS`]).
    pub max_channels: usize,
}

impl Default for LogReaderOptions {
    fn default() -> Self {
        Self {
            record_length_limit: DEFAULT_RECORD_LENGTH_LIMIT,
            max_held_bytes: DEFAULT_MAX_HELD_BYTES,
            segment_bytes: SEGMENT_BYTES,
            max_sensors: DEFAULT_MAX_LOG_SENSORS,
            max_channels: DEFAULT_MAX_LOG_CHANNELS,
        }
    }
}

/// A log, learnt in one pass; its blocks stream from [`LogReader::blocks`].
///
/// [`LogReader::open`] reads the whole file once without keeping samples: a damaged file, a message
/// that does not decode, a malformed label or blocks of one sensor that disagree fail here, before
/// any block is produced. [`LogReader::blocks`] reads the file again, each time it is called, and
/// yields the blocks in log-time order (ties in file order).
///
/// # Passes and memory
///
/// [`LogReader::open`] scans the file front to back with the `mcap` crate's sans-IO
/// [`LinearReader`], one record at a time (a compressed chunk is decompressed record by record, never
/// whole): it validates the container (CRCs, framing), decodes every message's header (a ROS 2
/// message whole, for its stamps and to check its layout), and keeps only what it learns — channels, labels, per-sensor
/// counts, the ROS 2 stamps (24 bytes a message, for the sample rate and the grouping into blocks)
/// and an index of the file in segments of about [`LogReaderOptions::segment_bytes`] of messages
/// (1 MiB by default), each with its first message and the range of block keys in it. The summary
/// section is checked but not relied on: frames per sensor, ROS 2 stamps and the classification of
/// JSON channels live in the messages, so files without summary or index read the same as indexed
/// ones.
///
/// [`LogReader::blocks`] then decodes the blocks again, one record at a time. A log whose blocks
/// come in log-time order in the file (the common case) streams straight through, one block held at
/// a time. Otherwise (sensors written one after the other, ROS 2 blocks that close after other
/// blocks started) the iterator selects the next blocks in log-time order in passes over the
/// segments that can hold them, holding at most [`LogReaderOptions::max_held_bytes`] of blocks.
///
/// Every record is bounded by [`LogReaderOptions::record_length_limit`]; a longer one is a
/// [`LogError::RecordTooLarge`] naming the file, the offset and the limit.
///
/// ```
/// use robodiag_io::log::{LogReader, LogError};
/// let err = LogReader::from_bytes(b"not an mcap file".to_vec(), "junk.mcap").unwrap_err();
/// assert!(matches!(err, LogError::Mcap { .. }));
/// assert!(err.to_string().starts_with("junk.mcap: "));
/// ```
#[derive(Debug)]
pub struct LogReader {
    path: PathBuf,
    source: Source,
    options: LogReaderOptions,
    labels: BTreeMap<String, RecordingLabel>,
    segment_labels: Vec<SegmentLabel>,
    sensors: Vec<SensorInfo>,
    skipped: Vec<SkippedChannel>,
    messages: u64,
    channels: HashMap<u16, ChannelInfo>,
    imu: HashMap<u16, RosPlan>,
    segments: Vec<Segment>,
    /// Messages per usable channel slot over the whole file.
    final_counts: Box<[u64]>,
    /// The channels each sensor's blocks come from.
    sensor_channels: HashMap<String, Vec<u16>>,
    /// Offset of the footer: the blocks' passes read records up to here.
    data_end: u64,
    /// Whether the blocks come in log-time order in the file (then one pass streams them).
    in_order: bool,
}

/// The sort key of a block: log time, then file order for robodiag and JSON blocks (`a` = the
/// message's position in the file), then ROS 2 blocks of one frame a message by channel id (`a`) and sequence (`b`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Key {
    log_time: u64,
    imu: bool,
    a: u64,
    b: u64,
}

/// How the reader uses a channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Samples,
    /// ROS 2, one frame a message.
    Ros2Frames,
    /// ROS 2, one block a message.
    Ros2Block,
    Json,
    Skip(SkipReason),
}

#[derive(Debug)]
struct ChannelInfo {
    topic: String,
    schema_name: String,
    schema_encoding: String,
    message_encoding: String,
    kind: Kind,
    /// Messages on it.
    messages: u64,
    /// Messages in the file before its Channel record: those of them on this id are orphans.
    defined_at: u64,
    /// Its index in the segments' per-channel message counts (usable channels only).
    slot: Option<usize>,
    /// JSON: the first message decoded.
    json_ok: bool,
    /// ROS 2: the schema plan (frame mode: channels learnt from the first message).
    ros2: Option<Box<Ros2ChannelPlan>>,
    /// ROS 2, frame mode: whether the first message was learnt.
    learnt: bool,
    /// Why the channel is skipped, in words (the schema error), or empty.
    detail: String,
}

/// How one ROS 2 channel (one frame a message) becomes blocks, decided from all its stamps.
#[derive(Debug)]
pub(super) struct RosPlan {
    sensor: String,
    channels: Vec<String>,
    groups: Vec<RosGroup>,
}

/// One block of a ROS 2 channel of one frame a message: consecutive messages of it.
#[derive(Debug, Clone, Copy)]
struct RosGroup {
    /// Positions in the file (over all messages) of its first and last message.
    first_msg: u64,
    last_msg: u64,
    /// Messages (frames) in it.
    len: u32,
    t_first_ns: u64,
    /// Log time of its first message (the sort key).
    log_time: u64,
    sequence: u64,
    /// Its rate (of its run, see [`crate::rate`]).
    rate: f64,
}

/// A stretch of the file's data section: whole top-level records, from the one holding message
/// `first_msg` to the next segment.
#[derive(Debug)]
struct Segment {
    offset: u64,
    first_msg: u64,
    /// Messages before it per usable channel slot (slots defined later: 0).
    counts: Box<[u64]>,
    /// Smallest and largest key of the blocks with a message in it.
    keys: Option<(Key, Key)>,
}

impl Segment {
    fn add(&mut self, k: Key) {
        self.keys = Some(match self.keys {
            None => (k, k),
            Some((lo, hi)) => (lo.min(k), hi.max(k)),
        });
    }
}

struct RosStamp {
    stamp: u64,
    log_time: u64,
    msg: u64,
}

struct Layout {
    channels: Vec<String>,
    rate: f64,
}

impl Layout {
    fn same(&self, channels: &[String], rate: f64) -> bool {
        self.channels == channels && self.rate.to_bits() == rate.to_bits()
    }
    fn describe(&self) -> String {
        format!("channels {:?} at {} Hz", self.channels, self.rate)
    }
}

/// What the scan knows of a sensor: its first block in key order and layout, and the first block in
/// key order whose layout differs (a [`LogError::SensorMismatch`]).
struct SensorTrack {
    first_key: Key,
    first_channel: u16,
    /// The channels its blocks came from.
    channel_ids: Vec<u16>,
    first: Layout,
    other: Option<(Key, Layout)>,
    blocks: u64,
    frames: u64,
    t_first_ns: u64,
}

/// One decoded block's facts, for the scan's bookkeeping.
struct BlockFacts {
    sensor: String,
    channels: Vec<String>,
    rate: f64,
    /// ROS 2, one frame a message: the rate may change between runs (each block has its run's).
    rate_may_change: bool,
    frames: u64,
    t_first_ns: u64,
}

#[derive(Default)]
struct Scan {
    schemas: HashMap<u16, (String, String, String)>,
    ros2_scratch: Decoded,
    channels: HashMap<u16, ChannelInfo>,
    labels: BTreeMap<String, RecordingLabel>,
    segment_labels: Vec<SegmentLabel>,
    messages: u64,
    orphans: BTreeMap<u16, u64>,
    ros_stamps: HashMap<u16, Vec<RosStamp>>,
    sensors: HashMap<String, SensorTrack>,
    segments: Vec<Segment>,
    segment_bytes: usize,
    segment_limit: usize,
    last_message_record: Option<u64>,
    slot_counts: Vec<u64>,
    /// Robodiag and JSON blocks: whether keys never went down in file order, and the last key.
    out_of_order: bool,
    last_key: Option<Key>,
    other_blocks: u64,
    data_end: Option<u64>,
}

impl LogReader {
    /// Opens the log at `path` and learns it (one pass over the file, no samples kept), with the
    /// default [`LogReaderOptions`].
    ///
    /// # Errors
    ///
    /// [`LogError::Io`] if the file cannot be read, [`LogError::Mcap`] if the container is damaged,
    /// [`LogError::RecordTooLarge`] for a record over the limit, the `Bad*Message` variants if a
    /// message of a usable channel cannot be decoded, [`LogError::BadLabel`] for a malformed label, [`LogError::BadSegment`] for a malformed or overlapping segment label,
    /// [`LogError::SensorMismatch`] if blocks of one sensor disagree.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LogError> {
        Self::open_with_options(path, LogReaderOptions::default())
    }

    /// [`LogReader::open`] with explicit limits.
    ///
    /// # Errors
    ///
    /// As [`LogReader::open`].
    pub fn open_with_options(
        path: impl AsRef<Path>,
        options: LogReaderOptions,
    ) -> Result<Self, LogError> {
        let path = path.as_ref().to_path_buf();
        Self::scan(Source::File(path.clone()), path, options)
    }

    /// Learns a log held in memory (copied once); `name` is used in errors.
    ///
    /// # Errors
    ///
    /// As [`LogReader::open`], without the I/O error.
    pub fn from_bytes(bytes: impl AsRef<[u8]>, name: impl AsRef<Path>) -> Result<Self, LogError> {
        Self::from_bytes_with_options(bytes, name, LogReaderOptions::default())
    }

    /// [`LogReader::from_bytes`] with explicit limits.
    ///
    /// # Errors
    ///
    /// As [`LogReader::open`], without the I/O error.
    pub fn from_bytes_with_options(
        bytes: impl AsRef<[u8]>,
        name: impl AsRef<Path>,
        options: LogReaderOptions,
    ) -> Result<Self, LogError> {
        let bytes: Arc<[u8]> = Arc::from(bytes.as_ref());
        Self::scan(Source::Bytes(bytes), name.as_ref().to_path_buf(), options)
    }

    fn scan(source: Source, path: PathBuf, options: LogReaderOptions) -> Result<Self, LogError> {
        let limit = options.record_length_limit;
        let mut feed = Feed::new(source.range(&path, 0, u64::MAX)?, 0, true);
        let mut reader = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_record_length_limit(limit)
                .with_validate_chunk_crcs(true)
                .with_validate_data_section_crc(true)
                .with_validate_summary_section_crc(true),
        );
        let mut scan = Scan {
            segment_limit: options.segment_bytes,
            ..Scan::default()
        };
        while let Some(event) = reader.next_event() {
            match event {
                Err(problem) => return Err(feed.error(&path, problem, limit)),
                Ok(LinearReadEvent::ReadRequest(need)) => feed.fill(&mut reader, need, &path)?,
                Ok(LinearReadEvent::Record { data, opcode }) => {
                    let at = feed.record_start();
                    if opcode == op::FOOTER && scan.data_end.is_none() {
                        scan.data_end = Some(at);
                    }
                    fields::check(opcode, data).map_err(|e| LogError::BadRecordField {
                        path: path.clone(),
                        offset: at,
                        opcode,
                        field: e.field,
                        len: e.len,
                        available: e.available,
                    })?;
                    let record =
                        mcap::parse_record(opcode, data).map_err(|problem| LogError::Mcap {
                            path: path.clone(),
                            problem,
                        })?;
                    scan.record(&path, at, record)?;
                    let too_many = |what, max| LogError::TooMany {
                        path: path.clone(),
                        what,
                        max,
                    };
                    if scan.channels.len() > options.max_channels {
                        return Err(too_many("channels", options.max_channels));
                    }
                    if scan.sensors.len() > options.max_sensors {
                        return Err(too_many("sensors", options.max_sensors));
                    }
                }
            }
        }
        let (max, at) = (options.max_sensors, path.clone());
        let log = scan.finish(source, path, options)?;
        if log.sensors().len() > max {
            return Err(LogError::TooMany {
                path: at,
                what: "sensors",
                max,
            });
        }
        Ok(log)
    }

    /// The file this log was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The limits it was opened with.
    pub fn options(&self) -> LogReaderOptions {
        self.options
    }

    /// Labels by sensor name.
    pub fn labels(&self) -> &BTreeMap<String, RecordingLabel> {
        &self.labels
    }

    /// The segment labels (`robodiag.segment`), sorted by sensor, then start.
    pub fn segments(&self) -> &[SegmentLabel] {
        &self.segment_labels
    }

    /// The label of the window `[t_start_ns, t_end_ns)` of `sensor`: the segment that contains the
    /// whole window (and its index among the sensor's segments); for a sensor without segments, its
    /// recording label. A window that straddles a segment boundary or lies outside every segment is
    /// unlabelled (`None`). See [`super::labels`].
    pub fn label_at(
        &self,
        sensor: &str,
        t_start_ns: u64,
        t_end_ns: u64,
    ) -> Option<WindowLabel<'_>> {
        labels::label_at(
            &self.segment_labels,
            &self.labels,
            sensor,
            t_start_ns,
            t_end_ns,
        )
    }

    /// The sensors, in order of their first block.
    pub fn sensors(&self) -> &[SensorInfo] {
        &self.sensors
    }

    /// Channels that could not be used.
    pub fn skipped_channels(&self) -> &[SkippedChannel] {
        &self.skipped
    }

    /// Number of MCAP message records in the file (all channels, used or not).
    pub fn message_count(&self) -> u64 {
        self.messages
    }

    /// Number of blocks over all sensors.
    pub fn block_count(&self) -> u64 {
        self.sensors.iter().map(|s| s.blocks).sum()
    }

    /// Whether the blocks come in log-time order in the file, so that [`LogReader::blocks`] streams
    /// them in one pass holding one block at a time; otherwise it orders them within
    /// [`LogReaderOptions::max_held_bytes`].
    pub fn is_in_file_order(&self) -> bool {
        self.in_order
    }

    /// Streams the blocks in log-time order (ties in file order), reading the file again. Decoding
    /// errors were reported by [`LogReader::open`]; an item is an error only if the file cannot be
    /// read again or changed since, and the iterator ends after it.
    pub fn blocks(&self) -> LogBlocks<'_> {
        LogBlocks::new(self, None)
    }

    /// Streams the blocks of these sensors only, as [`LogReader::blocks`] would give them: samples of
    /// other sensors are not decoded, and stretches of the file without the sensors' channels are
    /// skipped. Names that are not sensors of the log select nothing.
    ///
    /// ```
    /// use robodiag_io::log::{LogReader, LogWriter, LogWriterOptions};
    /// let path = std::env::temp_dir().join(format!("blocks-of-doc-{}.mcap", std::process::id()));
    /// let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
    /// w.write_recording("a", &["x".into()], 1000.0, 0, &[1.0; 1000], 250).unwrap();
    /// w.write_recording("b", &["x".into()], 1000.0, 0, &[2.0; 1000], 250).unwrap();
    /// w.finish().unwrap();
    /// let r = LogReader::open(&path).unwrap();
    /// let b: Vec<_> = r.blocks_of(&["b"]).collect::<Result<_, _>>().unwrap();
    /// assert_eq!(b.len(), 4);
    /// assert!(b.iter().all(|b| b.sensor == "b" && b.samples[0] == 2.0));
    /// # std::fs::remove_file(&path).ok();
    /// ```
    pub fn blocks_of<S: AsRef<str>>(&self, sensors: &[S]) -> LogBlocks<'_> {
        let names: Vec<String> = sensors.iter().map(|s| s.as_ref().to_owned()).collect();
        LogBlocks::new(self, Some(names))
    }

    /// Every block in log-time order, in memory: a convenience for tests and small logs that
    /// allocates the whole decoded log. Prefer [`LogReader::blocks`].
    ///
    /// # Errors
    ///
    /// The first error of [`LogReader::blocks`].
    pub fn read_all_blocks(&self) -> Result<Vec<LogBlock>, LogError> {
        self.blocks().collect()
    }
}

impl Scan {
    fn record(&mut self, path: &Path, at: u64, record: Record<'_>) -> Result<(), LogError> {
        match record {
            Record::Schema { header, data } => {
                self.schemas.entry(header.id).or_insert_with(|| {
                    let text = String::from_utf8_lossy(&data).into_owned();
                    (header.name, header.encoding, text)
                });
            }
            Record::Channel(ch) => {
                if self.channels.contains_key(&ch.id) {
                    return Ok(());
                }
                let mut info = classify(&ch, &self.schemas, self.messages);
                if !matches!(info.kind, Kind::Skip(_)) {
                    info.slot = Some(self.slot_counts.len());
                    self.slot_counts.push(0);
                }
                self.channels.insert(ch.id, info);
            }
            Record::Message { header, data } => self.message(path, at, &header, &data)?,
            Record::Metadata(m) if m.name == LABEL_METADATA_NAME => {
                let sensor = m.metadata.get("sensor").ok_or(LogError::LabelKeyMissing {
                    path: path.to_path_buf(),
                    key: "sensor",
                })?;
                let json = m.metadata.get("label").ok_or(LogError::LabelKeyMissing {
                    path: path.to_path_buf(),
                    key: "label",
                })?;
                let label: RecordingLabel =
                    serde_json::from_str(json).map_err(|problem| LogError::BadLabel {
                        path: path.to_path_buf(),
                        sensor: sensor.clone(),
                        problem,
                    })?;
                self.labels.insert(sensor.clone(), label);
            }
            Record::Metadata(m) if m.name == SEGMENT_METADATA_NAME => {
                self.segment_labels
                    .push(labels::from_metadata(path, &m.metadata)?);
            }
            _ => {}
        }
        Ok(())
    }

    fn message(
        &mut self,
        path: &Path,
        at: u64,
        header: &mcap::records::MessageHeader,
        data: &[u8],
    ) -> Result<(), LogError> {
        let msg = self.messages;
        self.messages += 1;
        // A new segment starts at the top-level record of a message once the current one is full.
        if self.last_message_record != Some(at) {
            if self.segments.is_empty() || self.segment_bytes >= self.segment_limit {
                self.segments.push(Segment {
                    offset: at,
                    first_msg: msg,
                    counts: self.slot_counts.clone().into_boxed_slice(),
                    keys: None,
                });
                self.segment_bytes = 0;
            }
            self.last_message_record = Some(at);
        }
        self.segment_bytes = self.segment_bytes.saturating_add(data.len());
        let id = header.channel_id;
        let Some(ch) = self.channels.get_mut(&id) else {
            // A message whose channel was never defined (before it): counted and reported, not
            // decodable.
            *self.orphans.entry(id).or_insert(0) += 1;
            return Ok(());
        };
        let index = ch.messages;
        ch.messages += 1;
        if let Some(slot) = ch.slot {
            self.slot_counts[slot] += 1;
        }
        let facts = match ch.kind {
            Kind::Samples => {
                let h = sample_msg::decode_sample_header(data).map_err(|problem| {
                    LogError::BadSampleMessage {
                        path: path.to_path_buf(),
                        topic: ch.topic.clone(),
                        index,
                        problem,
                    }
                })?;
                BlockFacts {
                    sensor: h.sensor,
                    channels: h.channels,
                    rate: h.sample_rate_hz,
                    rate_may_change: false,
                    frames: h.frames as u64,
                    t_first_ns: h.t_first_ns,
                }
            }
            Kind::Ros2Frames => {
                let bad = |problem| LogError::BadRosMessage {
                    path: path.to_path_buf(),
                    topic: ch.topic.clone(),
                    schema_name: ch.schema_name.clone(),
                    index,
                    problem: Box::new(problem),
                };
                let Some(plan) = ch.ros2.as_mut() else {
                    return Ok(());
                };
                if !ch.learnt {
                    ch.learnt = true;
                    let learnt = match plan.learn(data, &mut self.ros2_scratch) {
                        Ok(l) => l,
                        Err(problem) => {
                            // The first message does not decode by the schema: the schema does not
                            // describe these bytes (as a JSON channel whose first message is not
                            // samples), skipped. A later message that does not decode is an error.
                            ch.kind = Kind::Skip(SkipReason::UndecodableMessage);
                            ch.detail = format!("message 0: {problem}");
                            return Ok(());
                        }
                    };
                    match learnt {
                        Ok(()) => {}
                        Err(Ros2Refusal::NoNumericFields) => {
                            ch.kind = Kind::Skip(SkipReason::NoNumericFields);
                            return Ok(());
                        }
                        Err(Ros2Refusal::TooManyChannels) => {
                            ch.kind = Kind::Skip(SkipReason::TooManyChannels);
                            return Ok(());
                        }
                    }
                }
                let m = match plan.decode(data, &mut self.ros2_scratch) {
                    Ok(m) => m,
                    Err(super::ros2::Ros2MessageError::LayoutChanged { expected, found }) => {
                        // The channel set is fixed by the first message: this topic cannot be one
                        // sensor. Skipped, not an error, so the rest of the log reads.
                        ch.kind = Kind::Skip(SkipReason::LayoutChanged);
                        ch.detail =
                            format!("message {index} has {found} values, the first has {expected}");
                        self.ros_stamps.remove(&id);
                        return Ok(());
                    }
                    Err(problem) => return Err(bad(problem)),
                };
                self.ros_stamps.entry(id).or_default().push(RosStamp {
                    stamp: m.stamp_ns.unwrap_or(0),
                    log_time: header.log_time,
                    msg,
                });
                return Ok(());
            }
            Kind::Ros2Block => {
                let Some(plan) = ch.ros2.as_ref() else {
                    return Ok(());
                };
                let m = match plan.decode(data, &mut self.ros2_scratch) {
                    Ok(m) => m,
                    Err(problem) if index == 0 => {
                        // As for one frame a message: a first message that does not decode skips.
                        ch.kind = Kind::Skip(SkipReason::UndecodableMessage);
                        ch.detail = format!("message 0: {problem}");
                        return Ok(());
                    }
                    Err(problem) => {
                        return Err(LogError::BadRosMessage {
                            path: path.to_path_buf(),
                            topic: ch.topic.clone(),
                            schema_name: ch.schema_name.clone(),
                            index,
                            problem: Box::new(problem),
                        });
                    }
                };
                let (rate, c) = m.block.unwrap_or((1.0, 1));
                BlockFacts {
                    sensor: sensor_of_topic(&ch.topic),
                    channels: plan.block_channels(c),
                    rate,
                    rate_may_change: false,
                    frames: m.frames as u64,
                    t_first_ns: block_time(m.stamp_ns, header.log_time),
                }
            }
            Kind::Json => {
                match json_samples::decode_json_samples(
                    data,
                    &sensor_of_topic(&ch.topic),
                    header.log_time,
                    index,
                ) {
                    Ok(b) => {
                        ch.json_ok = true;
                        BlockFacts {
                            frames: b.frames() as u64,
                            sensor: b.sensor,
                            channels: b.channels,
                            rate: b.sample_rate_hz,
                            rate_may_change: false,
                            t_first_ns: b.t_first_ns,
                        }
                    }
                    Err(problem) if !ch.json_ok && index == 0 => {
                        ch.kind = Kind::Skip(SkipReason::NotJsonSamples);
                        ch.detail = format!("message 0: {problem}");
                        return Ok(());
                    }
                    Err(problem) => {
                        return Err(LogError::BadJsonMessage {
                            path: path.to_path_buf(),
                            topic: ch.topic.clone(),
                            index,
                            problem,
                        });
                    }
                }
            }
            Kind::Skip(_) => return Ok(()),
        };
        let key = Key {
            log_time: header.log_time,
            imu: false,
            a: msg,
            b: 0,
        };
        if self.last_key.is_some_and(|last| key < last) {
            self.out_of_order = true;
        }
        self.last_key = Some(key);
        self.other_blocks += 1;
        if let Some(seg) = self.segments.last_mut() {
            seg.add(key);
        }
        track(&mut self.sensors, key, id, facts);
        Ok(())
    }

    fn finish(
        mut self,
        source: Source,
        path: PathBuf,
        options: LogReaderOptions,
    ) -> Result<LogReader, LogError> {
        // The ROS 2 channels of one frame a message: rate and grouping need all stamps.
        let mut ids: Vec<u16> = self.channels.keys().copied().collect();
        ids.sort_unstable();
        let mut imu = HashMap::new();
        let mut skipped = Vec::new();
        for &id in &ids {
            let Some(ch) = self.channels.get_mut(&id) else {
                continue;
            };
            if ch.kind == Kind::Ros2Frames {
                let stamps = self.ros_stamps.remove(&id).unwrap_or_default();
                let channels = ch
                    .ros2
                    .as_ref()
                    .map(|p| p.channels.clone())
                    .unwrap_or_default();
                if stamps.len() < 2 {
                    ch.kind = Kind::Skip(SkipReason::TooFewMessages);
                } else {
                    let plan = ros_plan(&ch.topic, channels, &stamps);
                    for g in &plan.groups {
                        let key = Key {
                            log_time: g.log_time,
                            imu: true,
                            a: u64::from(id),
                            b: g.sequence,
                        };
                        // Every segment holding one of its messages may hold the block.
                        let first = segment_of(&self.segments, g.first_msg);
                        let last = segment_of(&self.segments, g.last_msg);
                        for seg in &mut self.segments[first..=last] {
                            seg.add(key);
                        }
                        track(
                            &mut self.sensors,
                            key,
                            id,
                            BlockFacts {
                                sensor: plan.sensor.clone(),
                                channels: plan.channels.clone(),
                                rate: g.rate,
                                rate_may_change: true,
                                frames: u64::from(g.len),
                                t_first_ns: g.t_first_ns,
                            },
                        );
                    }
                    imu.insert(id, plan);
                }
            }
            if let Kind::Skip(reason) = ch.kind {
                skipped.push(SkippedChannel {
                    topic: ch.topic.clone(),
                    schema_name: ch.schema_name.clone(),
                    schema_encoding: ch.schema_encoding.clone(),
                    message_encoding: ch.message_encoding.clone(),
                    messages: ch.messages,
                    reason,
                    detail: ch.detail.clone(),
                });
            }
        }
        for (id, n) in &self.orphans {
            skipped.push(SkippedChannel {
                topic: format!("(undefined channel {id})"),
                schema_name: String::new(),
                schema_encoding: String::new(),
                message_encoding: String::new(),
                messages: *n,
                reason: SkipReason::UndefinedChannel,
                detail: String::new(),
            });
        }
        // Blocks of one sensor that disagree: the first such block in key order is the error.
        let mismatch = self
            .sensors
            .iter()
            .filter_map(|(name, s)| s.other.as_ref().map(|(k, l)| (*k, name, s, l)))
            .min_by_key(|(k, ..)| *k);
        if let Some((_, name, s, other)) = mismatch {
            return Err(LogError::SensorMismatch {
                path,
                sensor: name.clone(),
                expected: s.first.describe(),
                found: other.describe(),
            });
        }
        let mut tracks: Vec<(String, SensorTrack)> = self.sensors.into_iter().collect();
        tracks.sort_by_key(|(_, s)| s.first_key);
        let sensor_channels = tracks
            .iter_mut()
            .map(|(name, s)| (name.clone(), std::mem::take(&mut s.channel_ids)))
            .collect();
        let sensors = tracks
            .into_iter()
            .map(|(name, s)| {
                let (topic, encoding) = match self.channels.get(&s.first_channel) {
                    Some(ch) => (ch.topic.clone(), encoding_of(ch.kind)),
                    None => (String::new(), SensorEncoding::Robodiag),
                };
                SensorInfo {
                    name,
                    channels: s.first.channels,
                    sample_rate_hz: s.first.rate,
                    topic,
                    encoding,
                    blocks: s.blocks,
                    frames: s.frames,
                    t_first_ns: s.t_first_ns,
                }
            })
            .collect();
        let in_order = !self.out_of_order
            && match imu.len() {
                0 => true,
                // One such ROS 2 channel alone: its groups in file order, if their keys do not go down.
                1 => {
                    self.other_blocks == 0
                        && imu
                            .values()
                            .all(|p| p.groups.windows(2).all(|w| w[0].log_time <= w[1].log_time))
                }
                _ => false,
            };
        let segment_labels = labels::sort_and_check(&path, self.segment_labels)?;
        Ok(LogReader {
            segment_labels,
            data_end: self.data_end.unwrap_or(u64::MAX),
            path,
            source,
            options,
            labels: self.labels,
            sensors,
            skipped,
            messages: self.messages,
            channels: self.channels,
            imu,
            segments: self.segments,
            final_counts: self.slot_counts.into_boxed_slice(),
            sensor_channels,
            in_order,
        })
    }
}

/// The segment holding message `msg` (segments are in file order by first message).
fn segment_of(segments: &[Segment], msg: u64) -> usize {
    segments
        .partition_point(|s| s.first_msg <= msg)
        .saturating_sub(1)
}

fn track(sensors: &mut HashMap<String, SensorTrack>, key: Key, channel: u16, b: BlockFacts) {
    let Some(s) = sensors.get_mut(&b.sensor) else {
        sensors.insert(
            b.sensor,
            SensorTrack {
                first_key: key,
                first_channel: channel,
                channel_ids: vec![channel],
                first: Layout {
                    channels: b.channels,
                    rate: b.rate,
                },
                other: None,
                blocks: 1,
                frames: b.frames,
                t_first_ns: b.t_first_ns,
            },
        );
        return;
    };
    s.blocks += 1;
    s.frames += b.frames;
    if !s.channel_ids.contains(&channel) {
        s.channel_ids.push(channel);
    }
    s.t_first_ns = s.t_first_ns.min(b.t_first_ns);
    let same = if b.rate_may_change {
        s.first.channels == b.channels
    } else {
        s.first.same(&b.channels, b.rate)
    };
    let layout = Layout {
        channels: b.channels,
        rate: b.rate,
    };
    if key < s.first_key {
        // The new first block; if its layout differs, the old first is the earliest other one.
        let old = std::mem::replace(&mut s.first, layout);
        if !same {
            s.other = Some((s.first_key, old));
        }
        s.first_key = key;
        s.first_channel = channel;
    } else if !same && s.other.as_ref().is_none_or(|(k, _)| key < *k) {
        s.other = Some((key, layout));
    }
}

/// A block-of-samples message's first frame time: the header stamp, or the log time when the stamp
/// is zero or missing.
pub(super) fn block_time(stamp: Option<u64>, log_time: u64) -> u64 {
    stamp.filter(|&s| s != 0).unwrap_or(log_time)
}

fn classify(
    ch: &mcap::records::Channel,
    schemas: &HashMap<u16, (String, String, String)>,
    defined_at: u64,
) -> ChannelInfo {
    let (schema_name, schema_encoding, schema_text, schema_ok) = if ch.schema_id == 0 {
        (String::new(), String::new(), "", true)
    } else {
        match schemas.get(&ch.schema_id) {
            Some((name, encoding, text)) => (name.clone(), encoding.clone(), text.as_str(), true),
            None => (String::new(), String::new(), "", false),
        }
    };
    let mut ros2 = None;
    let mut detail = String::new();
    let kind = if !schema_ok {
        Kind::Skip(SkipReason::MissingSchema)
    } else {
        match ch.message_encoding.as_str() {
            SAMPLE_ENCODING => Kind::Samples,
            cdr_imu::CDR_ENCODING => match schema_encoding.as_str() {
                cdr_imu::ROS2MSG_ENCODING => {
                    match Ros2ChannelPlan::new(&schema_name, schema_text) {
                        Ok(plan) => {
                            let kind = match plan.mode {
                                Ros2Mode::Frames => Kind::Ros2Frames,
                                Ros2Mode::Block { .. } => Kind::Ros2Block,
                            };
                            ros2 = Some(Box::new(plan));
                            kind
                        }
                        Err(e) => {
                            detail = e.to_string();
                            Kind::Skip(SkipReason::BadSchema)
                        }
                    }
                }
                "ros2idl" => Kind::Skip(SkipReason::Ros2IdlSchema),
                _ => Kind::Skip(SkipReason::UnsupportedRosType),
            },
            JSON_ENCODING => Kind::Json,
            _ => Kind::Skip(SkipReason::UnknownEncoding),
        }
    };
    ChannelInfo {
        topic: ch.topic.clone(),
        schema_name,
        schema_encoding,
        message_encoding: ch.message_encoding.clone(),
        kind,
        messages: 0,
        defined_at,
        slot: None,
        json_ok: false,
        ros2,
        learnt: false,
        detail,
    }
}

fn sensor_of_topic(topic: &str) -> String {
    topic.strip_prefix('/').unwrap_or(topic).to_owned()
}

fn encoding_of(kind: Kind) -> SensorEncoding {
    match kind {
        Kind::Ros2Frames | Kind::Ros2Block => SensorEncoding::Ros2,
        Kind::Json => SensorEncoding::Json,
        Kind::Samples | Kind::Skip(_) => SensorEncoding::Robodiag,
    }
}

/// Decides one ROS 2 channel's rates and blocks from its messages' stamps (at least two): runs and
/// rates by [`crate::rate::plan_runs`], blocks of up to [`ROS2_BLOCK_FRAMES`] frames within a run.
fn ros_plan(topic: &str, channels: Vec<String>, samples: &[RosStamp]) -> RosPlan {
    // Header stamps if they are set and increasing for most messages, else log times.
    let stamps_usable = {
        let increasing = samples
            .windows(2)
            .filter(|w| w[1].stamp > w[0].stamp)
            .count();
        samples.iter().all(|s| s.stamp != 0) && increasing * 10 >= (samples.len() - 1) * 9
    };
    let time = |s: &RosStamp| if stamps_usable { s.stamp } else { s.log_time };
    let mut runs = crate::rate::plan_runs_by(
        samples.len(),
        |i| time(&samples[i]),
        &crate::rate::RateOptions::default(),
    );
    if runs.is_empty() {
        // No step is positive (all times equal): one run at a nominal 1 GHz, as 1 ns steps.
        runs.push(crate::rate::RateRun {
            start: 0,
            end: samples.len(),
            rate_hz: 1e9,
        });
    }
    let mut groups = Vec::new();
    let mut sequence = 0u64;
    for run in &runs {
        let mut start = run.start;
        while start < run.end {
            let end = (start + ROS2_BLOCK_FRAMES).min(run.end);
            groups.push(RosGroup {
                first_msg: samples[start].msg,
                last_msg: samples[end - 1].msg,
                // At most ROS2_BLOCK_FRAMES.
                len: (end - start) as u32,
                t_first_ns: time(&samples[start]),
                log_time: samples[start].log_time,
                sequence,
                rate: run.rate_hz,
            });
            sequence += 1;
            start = end;
        }
    }
    RosPlan {
        sensor: sensor_of_topic(topic),
        channels,
        groups,
    }
}
