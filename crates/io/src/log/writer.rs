//! [`LogWriter`]: writes sample blocks, labels, ROS 2 `Imu` and JSON sample messages to an MCAP file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};

use super::cdr_imu::{self, Imu};
use super::json_samples::{
    self, JSON_ENCODING, JSON_SCHEMA_ENCODING, JSON_SCHEMA_NAME, JSON_SCHEMA_TEXT,
};
use super::labels::{self, SegmentLabel};
use super::sample_msg::{self, SAMPLE_ENCODING, SAMPLE_SCHEMA_NAME, SAMPLE_SCHEMA_TEXT};
use super::{LABEL_METADATA_NAME, LogBlock, LogError, RecordingLabel, SAMPLE_TOPIC_PREFIX};

/// Chunk compression of a log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LogCompression {
    /// zstd (the default).
    #[default]
    Zstd,
    /// lz4 frames.
    Lz4,
    /// Uncompressed chunks.
    None,
}

impl std::str::FromStr for LogCompression {
    type Err = LogError;
    fn from_str(s: &str) -> Result<Self, LogError> {
        match s {
            "zstd" => Ok(Self::Zstd),
            "lz4" => Ok(Self::Lz4),
            "none" => Ok(Self::None),
            _ => Err(LogError::UnknownCompression {
                found: s.to_owned(),
            }),
        }
    }
}

impl std::fmt::Display for LogCompression {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Zstd => "zstd",
            Self::Lz4 => "lz4",
            Self::None => "none",
        })
    }
}

/// One sensor's part of a recording [`LogWriter::write_recordings`] writes: its name, its channels and
/// its frames (interleaved channels, `channels.len()` values a frame).
#[derive(Debug, Clone, Copy)]
pub struct RecordingPart<'a> {
    /// The sensor's name.
    pub sensor: &'a str,
    /// Its channel names.
    pub channels: &'a [String],
    /// Its samples, frame by frame.
    pub samples: &'a [f32],
}

/// Options of a [`LogWriter`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogWriterOptions {
    /// Chunk compression.
    pub compression: LogCompression,
    /// Target uncompressed chunk size in bytes (the mcap crate closes a chunk once it passes this).
    pub chunk_size: u64,
}

impl Default for LogWriterOptions {
    fn default() -> Self {
        Self {
            compression: LogCompression::Zstd,
            chunk_size: 1024 * 1024,
        }
    }
}

struct SensorChannel {
    id: u16,
    channels: Vec<String>,
    sample_rate_hz: f64,
    count: u32,
}

/// Writes a robodiag log.
///
/// One channel per sensor (topic `/robodiag/samples/<sensor>`, message encoding
/// `robodiag.samples.v1`), labels as MCAP metadata records named `robodiag.label`. Compression uses
/// one thread so the bytes depend only on the input. Call [`LogWriter::finish`] at the end; a writer
/// dropped without it leaves a file with no summary or footer.
///
/// ```
/// use robodiag_io::log::{LogReader, LogWriter, LogWriterOptions, RecordingLabel, LogBlock};
/// let path = std::env::temp_dir().join(format!("logwriter-doc-{}.mcap", std::process::id()));
/// let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
/// w.set_label("105_DE", &RecordingLabel::normal("doc")).unwrap();
/// let block = LogBlock {
///     sensor: "105_DE".into(), channels: vec!["DE".into()], sample_rate_hz: 12_000.0,
///     t_first_ns: 0, sequence: 0, samples: vec![0.5; 256],
/// };
/// w.write_block(&block).unwrap();
/// w.finish().unwrap();
/// let r = LogReader::open(&path).unwrap();
/// let back: Vec<_> = r.blocks().collect::<Result<_, _>>().unwrap();
/// assert_eq!(back, vec![block]);
/// assert_eq!(r.labels()["105_DE"].class, "normal");
/// # std::fs::remove_file(&path).ok();
/// ```
pub struct LogWriter {
    path: PathBuf,
    inner: mcap::Writer<BufWriter<File>>,
    sample_schema: Option<u16>,
    imu_schema: Option<u16>,
    json_schema: Option<u16>,
    sensors: BTreeMap<String, SensorChannel>,
    other_channels: BTreeMap<String, (u16, u32)>,
    segments: Vec<SegmentLabel>,
    buf: Vec<u8>,
}

impl LogWriter {
    /// Creates (truncates) the file at `path` and writes the MCAP header.
    ///
    /// # Errors
    ///
    /// [`LogError::Io`] if the file cannot be created, [`LogError::McapWrite`] if the header cannot be
    /// written, [`LogError::BadOptions`] for a zero chunk size.
    pub fn create(path: impl AsRef<Path>, options: LogWriterOptions) -> Result<Self, LogError> {
        let path = path.as_ref().to_path_buf();
        if options.chunk_size == 0 {
            return Err(LogError::BadOptions {
                path,
                what: "chunk size must be at least 1 byte",
            });
        }
        let file = File::create(&path).map_err(|problem| LogError::Io {
            path: path.clone(),
            problem,
        })?;
        let compression = match options.compression {
            LogCompression::Zstd => Some(mcap::Compression::Zstd),
            LogCompression::Lz4 => Some(mcap::Compression::Lz4),
            LogCompression::None => None,
        };
        let inner = mcap::WriteOptions::new()
            .compression(compression)
            .chunk_size(Some(options.chunk_size))
            .compression_threads(0)
            .profile("")
            .library(concat!("robodiag ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|problem| write_error(path.clone(), problem))?;
        Ok(Self {
            path,
            inner,
            sample_schema: None,
            imu_schema: None,
            json_schema: None,
            sensors: BTreeMap::new(),
            other_channels: BTreeMap::new(),
            segments: Vec::new(),
            buf: Vec::new(),
        })
    }

    fn mcap_err(&self) -> impl Fn(mcap::McapError) -> LogError + '_ {
        |problem| write_error(self.path.clone(), problem)
    }

    /// Writes `label` for `sensor` as one metadata record (`robodiag.label`, keys `sensor` and `label`,
    /// the label as JSON). The sensor need not have blocks yet. A later label for the same sensor wins
    /// when read.
    ///
    /// # Errors
    ///
    /// [`LogError::Io`] or [`LogError::McapWrite`] if writing fails.
    pub fn set_label(&mut self, sensor: &str, label: &RecordingLabel) -> Result<(), LogError> {
        let json = serde_json::to_string(label).unwrap_or_default();
        let metadata = Metadata {
            name: LABEL_METADATA_NAME.to_owned(),
            metadata: BTreeMap::from([
                ("sensor".to_owned(), sensor.to_owned()),
                ("label".to_owned(), json),
            ]),
        };
        let path = self.path.clone();
        self.inner
            .write_metadata(&metadata)
            .map_err(|problem| write_error(path, problem))
    }

    /// Writes `segment` as one metadata record (`robodiag.segment`, see [`super::labels`]). The
    /// sensor need not have blocks yet.
    ///
    /// # Errors
    ///
    /// [`LogError::BadSegment`] if the segment's end is not after its start or it overlaps a segment
    /// of the same sensor written before; [`LogError::Io`] or [`LogError::McapWrite`] if writing fails.
    pub fn add_segment(&mut self, segment: &SegmentLabel) -> Result<(), LogError> {
        labels::check_range(segment)
            .and_then(|()| labels::check_overlap(&self.segments, segment))
            .map_err(|problem| LogError::BadSegment {
                path: self.path.clone(),
                sensor: segment.sensor.clone(),
                problem,
            })?;
        let path = self.path.clone();
        self.inner
            .write_metadata(&labels::to_metadata(segment))
            .map_err(|problem| write_error(path, problem))?;
        self.segments.push(segment.clone());
        Ok(())
    }

    /// Writes one sample block. The first block of a sensor registers its channel; later blocks must
    /// have the same channel names and sample rate. The message's log time is `t_first_ns`.
    ///
    /// # Errors
    ///
    /// [`LogError::BadBlock`] if the block cannot be encoded, [`LogError::SensorMismatch`] if it does not
    /// match the sensor's earlier blocks, [`LogError::Io`] or [`LogError::McapWrite`] if writing fails.
    pub fn write_block(&mut self, block: &LogBlock) -> Result<(), LogError> {
        if let Err(problem) = sample_msg::validate_block(block) {
            return Err(LogError::BadBlock {
                path: self.path.clone(),
                sensor: block.sensor.clone(),
                problem,
            });
        }
        if !self.sensors.contains_key(&block.sensor) {
            let schema = match self.sample_schema {
                Some(id) => id,
                None => {
                    let id = self
                        .inner
                        .add_schema(
                            SAMPLE_SCHEMA_NAME,
                            SAMPLE_ENCODING,
                            SAMPLE_SCHEMA_TEXT.as_bytes(),
                        )
                        .map_err(self.mcap_err())?;
                    self.sample_schema = Some(id);
                    id
                }
            };
            let meta = BTreeMap::from([
                ("sensor".to_owned(), block.sensor.clone()),
                ("channels".to_owned(), block.channels.join(",")),
                (
                    "sample_rate_hz".to_owned(),
                    format!("{}", block.sample_rate_hz),
                ),
            ]);
            let topic = format!("{SAMPLE_TOPIC_PREFIX}{}", block.sensor);
            let id = self
                .inner
                .add_channel(schema, &topic, SAMPLE_ENCODING, &meta)
                .map_err(self.mcap_err())?;
            self.sensors.insert(
                block.sensor.clone(),
                SensorChannel {
                    id,
                    channels: block.channels.clone(),
                    sample_rate_hz: block.sample_rate_hz,
                    count: 0,
                },
            );
        }
        let Some(sensor) = self.sensors.get_mut(&block.sensor) else {
            unreachable!("sensor registered above")
        };
        if sensor.channels != block.channels
            || sensor.sample_rate_hz.to_bits() != block.sample_rate_hz.to_bits()
        {
            return Err(LogError::SensorMismatch {
                path: self.path.clone(),
                sensor: block.sensor.clone(),
                expected: format!(
                    "channels {:?} at {} Hz",
                    sensor.channels, sensor.sample_rate_hz
                ),
                found: format!(
                    "channels {:?} at {} Hz",
                    block.channels, block.sample_rate_hz
                ),
            });
        }
        let header = MessageHeader {
            channel_id: sensor.id,
            sequence: sensor.count,
            log_time: block.t_first_ns,
            publish_time: block.t_first_ns,
        };
        sensor.count = sensor.count.wrapping_add(1);
        // validate_block passed, so encoding cannot fail.
        let _ = sample_msg::encode_sample_message(block, &mut self.buf);
        let path = self.path.clone();
        self.inner
            .write_to_known_channel(&header, &self.buf)
            .map_err(|problem| write_error(path, problem))
    }

    /// Writes a whole recording of one sensor as blocks of `block_frames` frames (the last may be
    /// shorter), sequence numbers from 0 and `t_first_ns` of block `k` equal to
    /// `t0_ns + round(k * block_frames * 1e9 / sample_rate_hz)`. Returns the number of blocks written.
    /// Allocates one block's worth of samples.
    ///
    /// # Errors
    ///
    /// As [`LogWriter::write_block`]; [`LogError::BadOptions`] if `block_frames` is 0.
    pub fn write_recording(
        &mut self,
        sensor: &str,
        channels: &[String],
        sample_rate_hz: f64,
        t0_ns: u64,
        samples: &[f32],
        block_frames: usize,
    ) -> Result<u64, LogError> {
        let part = RecordingPart {
            sensor,
            channels,
            samples,
        };
        self.write_recordings(&[part], sample_rate_hz, t0_ns, block_frames)
    }

    /// Writes the recordings of several sensors made at the same time (one rate, one start) as
    /// [`LogWriter::write_recording`] writes one, with their blocks interleaved: block `k` of every
    /// sensor, in the order given, before block `k + 1` of any. The log is then in log-time order in
    /// the file, which [`super::LogReader::blocks`] streams in one pass holding one block (written
    /// one sensor after the other, the reader has to hold or re-read a whole recording's blocks to
    /// order them). Returns the number of blocks written. Allocates one block's worth of samples per
    /// sensor.
    ///
    /// # Errors
    ///
    /// As [`LogWriter::write_block`]; [`LogError::BadOptions`] if `block_frames` is 0.
    pub fn write_recordings(
        &mut self,
        parts: &[RecordingPart<'_>],
        sample_rate_hz: f64,
        t0_ns: u64,
        block_frames: usize,
    ) -> Result<u64, LogError> {
        if block_frames == 0 {
            return Err(LogError::BadOptions {
                path: self.path.clone(),
                what: "block frames must be at least 1",
            });
        }
        let mut blocks: Vec<(LogBlock, std::slice::Chunks<'_, f32>)> = parts
            .iter()
            .map(|p| {
                let width = p.channels.len().max(1);
                let block = LogBlock {
                    sensor: p.sensor.to_owned(),
                    channels: p.channels.to_vec(),
                    sample_rate_hz,
                    t_first_ns: t0_ns,
                    sequence: 0,
                    samples: Vec::with_capacity(block_frames * width),
                };
                (block, p.samples.chunks(block_frames * width))
            })
            .collect();
        let mut n = 0u64;
        for k in 0.. {
            let mut wrote = false;
            for (block, chunks) in &mut blocks {
                let Some(chunk) = chunks.next() else {
                    continue;
                };
                block.sequence = k as u64;
                block.t_first_ns = t0_ns + frame_offset_ns(k * block_frames, sample_rate_hz);
                block.samples.clear();
                block.samples.extend_from_slice(chunk);
                self.write_block(block)?;
                n += 1;
                wrote = true;
            }
            if !wrote {
                break;
            }
        }
        Ok(n)
    }

    fn other_channel(&mut self, topic: &str, which: OtherKind) -> Result<(u16, u32), LogError> {
        if let Some(&(id, seq)) = self.other_channels.get(topic) {
            return Ok((id, seq));
        }
        let (slot, name, enc, text, msg_enc) = match which {
            OtherKind::Imu => (
                &mut self.imu_schema,
                cdr_imu::IMU_SCHEMA_NAME,
                cdr_imu::ROS2MSG_ENCODING,
                cdr_imu::IMU_SCHEMA_TEXT,
                cdr_imu::CDR_ENCODING,
            ),
            OtherKind::Json => (
                &mut self.json_schema,
                JSON_SCHEMA_NAME,
                JSON_SCHEMA_ENCODING,
                JSON_SCHEMA_TEXT,
                JSON_ENCODING,
            ),
        };
        let schema = match *slot {
            Some(id) => id,
            None => {
                let id = self
                    .inner
                    .add_schema(name, enc, text.as_bytes())
                    .map_err(|problem| write_error(self.path.clone(), problem))?;
                *slot = Some(id);
                id
            }
        };
        let id = self
            .inner
            .add_channel(schema, topic, msg_enc, &BTreeMap::new())
            .map_err(self.mcap_err())?;
        self.other_channels.insert(topic.to_owned(), (id, 0));
        Ok((id, 0))
    }

    /// Writes one ROS 2 `sensor_msgs/msg/Imu` message (CDR) on `topic` at `log_time_ns`.
    ///
    /// # Errors
    ///
    /// [`LogError::Io`] or [`LogError::McapWrite`] if writing fails.
    pub fn write_imu(&mut self, topic: &str, imu: &Imu, log_time_ns: u64) -> Result<(), LogError> {
        let (id, seq) = self.other_channel(topic, OtherKind::Imu)?;
        cdr_imu::encode_imu(imu, &mut self.buf);
        self.write_other(topic, id, seq, log_time_ns)
    }

    /// Writes one sample block as a JSON sample message on `topic` at `log_time_ns`.
    ///
    /// # Errors
    ///
    /// [`LogError::Io`] or [`LogError::McapWrite`] if writing fails.
    pub fn write_json_block(
        &mut self,
        topic: &str,
        block: &LogBlock,
        log_time_ns: u64,
    ) -> Result<(), LogError> {
        let (id, seq) = self.other_channel(topic, OtherKind::Json)?;
        self.buf = json_samples::encode_json_samples(block);
        self.write_other(topic, id, seq, log_time_ns)
    }

    /// Writes raw bytes `data` on a JSON channel `topic` (for tests of foreign JSON messages).
    ///
    /// # Errors
    ///
    /// [`LogError::Io`] or [`LogError::McapWrite`] if writing fails.
    pub fn write_json_raw(
        &mut self,
        topic: &str,
        data: &[u8],
        log_time_ns: u64,
    ) -> Result<(), LogError> {
        let (id, seq) = self.other_channel(topic, OtherKind::Json)?;
        self.buf.clear();
        self.buf.extend_from_slice(data);
        self.write_other(topic, id, seq, log_time_ns)
    }

    fn write_other(
        &mut self,
        topic: &str,
        id: u16,
        seq: u32,
        log_time_ns: u64,
    ) -> Result<(), LogError> {
        let header = MessageHeader {
            channel_id: id,
            sequence: seq,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        if let Some(e) = self.other_channels.get_mut(topic) {
            e.1 = seq.wrapping_add(1);
        }
        let path = self.path.clone();
        self.inner
            .write_to_known_channel(&header, &self.buf)
            .map_err(|problem| write_error(path, problem))
    }

    /// Writes the summary and footer and flushes the file.
    ///
    /// # Errors
    ///
    /// [`LogError::Io`] or [`LogError::McapWrite`] if writing fails.
    pub fn finish(mut self) -> Result<(), LogError> {
        let path = self.path.clone();
        self.inner
            .finish()
            .map_err(|problem| write_error(path.clone(), problem))?;
        let buf = self.inner.into_inner();
        let file = buf.into_inner().map_err(|e| LogError::Io {
            path: path.clone(),
            problem: e.into_error(),
        })?;
        file.sync_all()
            .map_err(|problem| LogError::Io { path, problem })
    }
}

#[derive(Clone, Copy)]
enum OtherKind {
    Imu,
    Json,
}

/// Nanoseconds from frame 0 to frame `frame` at `sample_rate_hz`, rounded to the nearest ns.
pub fn frame_offset_ns(frame: usize, sample_rate_hz: f64) -> u64 {
    ((frame as f64) * 1e9 / sample_rate_hz).round() as u64
}

/// A failed write: an I/O error as itself (`/dev/full: No space left on device (os error 28)`; the
/// `mcap` crate's own wrapper drops the OS error's text), anything else as [`LogError::McapWrite`].
fn write_error(path: PathBuf, problem: mcap::McapError) -> LogError {
    match problem {
        mcap::McapError::Io(problem) => LogError::Io { path, problem },
        problem => LogError::McapWrite { path, problem },
    }
}
