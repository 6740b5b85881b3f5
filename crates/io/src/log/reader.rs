//! [`LogReader`]: reads a whole MCAP file linearly and decodes every usable channel into
//! [`LogBlock`]s.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::cdr_imu::{self, IMU_SCHEMA_NAME};
use super::json_samples::{self, JSON_ENCODING};
use super::sample_msg::{self, SAMPLE_ENCODING};
use super::{IMU_BLOCK_FRAMES, LABEL_METADATA_NAME, LogBlock, LogError, RecordingLabel};

/// How a sensor's samples were encoded in the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorEncoding {
    /// robodiag's own `robodiag.samples.v1`.
    Robodiag,
    /// ROS 2 `sensor_msgs/msg/Imu` in CDR (linear acceleration).
    Ros2Imu,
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
    /// Sample rate in Hz (of the first block).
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
    /// A ROS 2 (CDR) message type other than `sensor_msgs/msg/Imu`.
    UnsupportedRosType,
    /// A message encoding this reader does not know (ROS 1, protobuf, `wrong_format`, …).
    UnknownEncoding,
    /// A JSON channel whose first message is not a robodiag JSON sample message.
    NotJsonSamples,
    /// An `Imu` channel with fewer than two messages: no sample rate can be estimated.
    TooFewMessages,
    /// The channel's schema id was never defined.
    MissingSchema,
    /// Messages refer to a channel id that no Channel record defines (before them).
    UndefinedChannel,
}

impl std::fmt::Display for SkipReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::UnsupportedRosType => "ROS 2 message type other than sensor_msgs/msg/Imu",
            Self::UnknownEncoding => "unknown message encoding",
            Self::NotJsonSamples => "JSON messages are not robodiag sample arrays",
            Self::TooFewMessages => "fewer than two Imu messages, no sample rate",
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
        )
    }
}

/// A log read into memory.
///
/// [`LogReader::open`] reads and decodes the whole file at once (a linear scan of every record, so
/// files without summary or index read the same as indexed ones); the blocks are then held in memory
/// in log-time order. Memory is about the size of the decoded samples.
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
    blocks: Vec<LogBlock>,
    labels: BTreeMap<String, RecordingLabel>,
    sensors: Vec<SensorInfo>,
    skipped: Vec<SkippedChannel>,
    messages: u64,
}

struct SchemaInfo {
    name: String,
    encoding: String,
}

enum Kind {
    Samples,
    Imu(Vec<(u64, u64, [f64; 3])>),
    Json { ok: bool },
    Skip(SkipReason),
}

struct ChannelState {
    topic: String,
    schema_name: String,
    schema_encoding: String,
    message_encoding: String,
    kind: Kind,
    messages: u64,
}

struct Pending {
    /// (log_time, order) sort key, channel id and the block.
    blocks: Vec<(u64, u64, u16, LogBlock)>,
    order: u64,
}

impl LogReader {
    /// Reads and decodes the log at `path`.
    ///
    /// # Errors
    ///
    /// [`LogError::Io`] if the file cannot be read, [`LogError::Mcap`] if the container is damaged, the
    /// `Bad*Message` variants if a message of a usable channel cannot be decoded, [`LogError::BadLabel`]
    /// for a malformed label, [`LogError::SensorMismatch`] if blocks of one sensor disagree.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LogError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|problem| LogError::Io {
            path: path.to_path_buf(),
            problem,
        })?;
        Self::from_bytes(bytes, path)
    }

    /// Decodes a log held in memory; `name` is used in errors.
    ///
    /// # Errors
    ///
    /// As [`LogReader::open`], without the I/O error.
    pub fn from_bytes(bytes: impl AsRef<[u8]>, name: impl AsRef<Path>) -> Result<Self, LogError> {
        let path = name.as_ref().to_path_buf();
        let buf = bytes.as_ref();
        let mcap_err = |problem| LogError::Mcap {
            path: path.clone(),
            problem,
        };
        let mut reader = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_record_length_limit(buf.len().max(64 << 20))
                .with_validate_chunk_crcs(true)
                .with_validate_data_section_crc(true)
                .with_validate_summary_section_crc(true),
        );
        let mut schemas: HashMap<u16, SchemaInfo> = HashMap::new();
        let mut channels: HashMap<u16, ChannelState> = HashMap::new();
        let mut labels = BTreeMap::new();
        let mut pending = Pending {
            blocks: Vec::new(),
            order: 0,
        };
        let mut messages = 0u64;
        let mut orphans: BTreeMap<u16, u64> = BTreeMap::new();
        let mut rest = buf;
        while let Some(event) = reader.next_event() {
            match event.map_err(mcap_err)? {
                LinearReadEvent::ReadRequest(need) => {
                    let n = need.min(rest.len());
                    reader.insert(n).copy_from_slice(&rest[..n]);
                    reader.notify_read(n);
                    rest = &rest[n..];
                }
                LinearReadEvent::Record { data, opcode } => {
                    let record = mcap::parse_record(opcode, data).map_err(mcap_err)?;
                    match record {
                        Record::Schema { header, .. } => {
                            schemas.entry(header.id).or_insert(SchemaInfo {
                                name: header.name,
                                encoding: header.encoding,
                            });
                        }
                        Record::Channel(ch) => {
                            if channels.contains_key(&ch.id) {
                                continue;
                            }
                            let state = classify(&ch, &schemas);
                            channels.insert(ch.id, state);
                        }
                        Record::Message { header, data } => {
                            messages += 1;
                            let Some(state) = channels.get_mut(&header.channel_id) else {
                                // A message whose channel was never defined (before it): counted
                                // and reported, not decodable.
                                *orphans.entry(header.channel_id).or_insert(0u64) += 1;
                                continue;
                            };
                            decode_message(
                                &path,
                                header.channel_id,
                                state,
                                header.log_time,
                                &data,
                                &mut pending,
                            )?;
                        }
                        Record::Metadata(m) if m.name == LABEL_METADATA_NAME => {
                            let sensor =
                                m.metadata.get("sensor").ok_or(LogError::LabelKeyMissing {
                                    path: path.clone(),
                                    key: "sensor",
                                })?;
                            let json =
                                m.metadata.get("label").ok_or(LogError::LabelKeyMissing {
                                    path: path.clone(),
                                    key: "label",
                                })?;
                            let label: RecordingLabel =
                                serde_json::from_str(json).map_err(|problem| {
                                    LogError::BadLabel {
                                        path: path.clone(),
                                        sensor: sensor.clone(),
                                        problem,
                                    }
                                })?;
                            labels.insert(sensor.clone(), label);
                        }
                        _ => {}
                    }
                }
            }
        }
        // Finish the Imu channels (their rate needs all stamps) and collect the skipped ones.
        let mut ids: Vec<u16> = channels.keys().copied().collect();
        ids.sort_unstable();
        let mut skipped = Vec::new();
        for id in ids {
            let Some(state) = channels.get_mut(&id) else {
                continue;
            };
            if let Kind::Imu(samples) = &mut state.kind {
                let samples = std::mem::take(samples);
                if samples.len() < 2 {
                    state.kind = Kind::Skip(SkipReason::TooFewMessages);
                } else {
                    imu_blocks(id, &state.topic, &samples, &mut pending);
                }
            }
            if let Kind::Skip(reason) = state.kind {
                skipped.push(SkippedChannel {
                    topic: state.topic.clone(),
                    schema_name: state.schema_name.clone(),
                    schema_encoding: state.schema_encoding.clone(),
                    message_encoding: state.message_encoding.clone(),
                    messages: state.messages,
                    reason,
                });
            }
        }
        for (id, n) in orphans {
            skipped.push(SkippedChannel {
                topic: format!("(undefined channel {id})"),
                schema_name: String::new(),
                schema_encoding: String::new(),
                message_encoding: String::new(),
                messages: n,
                reason: SkipReason::UndefinedChannel,
            });
        }
        pending.blocks.sort_by_key(|(t, order, _, _)| (*t, *order));
        // Sensor summaries, in order of first appearance.
        let mut sensors: Vec<SensorInfo> = Vec::new();
        let mut index: HashMap<String, usize> = HashMap::new();
        for (_, _, id, b) in &pending.blocks {
            match index.get(&b.sensor) {
                Some(&i) => {
                    let s = &mut sensors[i];
                    if s.channels != b.channels
                        || s.sample_rate_hz.to_bits() != b.sample_rate_hz.to_bits()
                    {
                        return Err(LogError::SensorMismatch {
                            path,
                            sensor: b.sensor.clone(),
                            expected: format!(
                                "channels {:?} at {} Hz",
                                s.channels, s.sample_rate_hz
                            ),
                            found: format!("channels {:?} at {} Hz", b.channels, b.sample_rate_hz),
                        });
                    }
                    s.blocks += 1;
                    s.frames += b.frames() as u64;
                    s.t_first_ns = s.t_first_ns.min(b.t_first_ns);
                }
                None => {
                    let (topic, encoding) = match channels.get(id) {
                        Some(state) => (state.topic.clone(), encoding_of(&state.kind)),
                        None => (String::new(), SensorEncoding::Robodiag),
                    };
                    index.insert(b.sensor.clone(), sensors.len());
                    sensors.push(SensorInfo {
                        name: b.sensor.clone(),
                        channels: b.channels.clone(),
                        sample_rate_hz: b.sample_rate_hz,
                        topic,
                        encoding,
                        blocks: 1,
                        frames: b.frames() as u64,
                        t_first_ns: b.t_first_ns,
                    });
                }
            }
        }
        Ok(Self {
            path,
            blocks: pending.blocks.into_iter().map(|(_, _, _, b)| b).collect(),
            labels,
            sensors,
            skipped,
            messages,
        })
    }

    /// The file this log was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Labels by sensor name.
    pub fn labels(&self) -> &BTreeMap<String, RecordingLabel> {
        &self.labels
    }

    /// The sensors, in order of their first block.
    pub fn sensors(&self) -> Vec<SensorInfo> {
        self.sensors.clone()
    }

    /// Channels that could not be used.
    pub fn skipped_channels(&self) -> &[SkippedChannel] {
        &self.skipped
    }

    /// Number of MCAP message records in the file (all channels, used or not).
    pub fn message_count(&self) -> u64 {
        self.messages
    }

    /// The blocks in log-time order (ties in file order). Each item is cloned from the decoded log;
    /// decoding errors were already reported by [`LogReader::open`], so every item is `Ok`.
    pub fn blocks(&self) -> impl Iterator<Item = Result<LogBlock, LogError>> + '_ {
        self.blocks.iter().cloned().map(Ok)
    }

    /// The decoded blocks, borrowed, in log-time order.
    pub fn block_slice(&self) -> &[LogBlock] {
        &self.blocks
    }

    /// Takes the decoded blocks, in log-time order, without copying.
    pub fn into_blocks(self) -> Vec<LogBlock> {
        self.blocks
    }
}

fn classify(ch: &mcap::records::Channel, schemas: &HashMap<u16, SchemaInfo>) -> ChannelState {
    let (schema_name, schema_encoding, schema_ok) = if ch.schema_id == 0 {
        (String::new(), String::new(), true)
    } else {
        match schemas.get(&ch.schema_id) {
            Some(s) => (s.name.clone(), s.encoding.clone(), true),
            None => (String::new(), String::new(), false),
        }
    };
    let kind = if !schema_ok {
        Kind::Skip(SkipReason::MissingSchema)
    } else {
        match ch.message_encoding.as_str() {
            SAMPLE_ENCODING => Kind::Samples,
            cdr_imu::CDR_ENCODING if schema_name == IMU_SCHEMA_NAME => Kind::Imu(Vec::new()),
            cdr_imu::CDR_ENCODING => Kind::Skip(SkipReason::UnsupportedRosType),
            JSON_ENCODING => Kind::Json { ok: false },
            _ => Kind::Skip(SkipReason::UnknownEncoding),
        }
    };
    ChannelState {
        topic: ch.topic.clone(),
        schema_name,
        schema_encoding,
        message_encoding: ch.message_encoding.clone(),
        kind,
        messages: 0,
    }
}

fn sensor_of_topic(topic: &str) -> String {
    topic.strip_prefix('/').unwrap_or(topic).to_owned()
}

fn encoding_of(kind: &Kind) -> SensorEncoding {
    match kind {
        Kind::Imu(_) => SensorEncoding::Ros2Imu,
        Kind::Json { .. } => SensorEncoding::Json,
        Kind::Samples | Kind::Skip(_) => SensorEncoding::Robodiag,
    }
}

fn decode_message(
    path: &Path,
    channel_id: u16,
    state: &mut ChannelState,
    log_time: u64,
    data: &[u8],
    pending: &mut Pending,
) -> Result<(), LogError> {
    let index = state.messages;
    state.messages += 1;
    let block = match &mut state.kind {
        Kind::Samples => sample_msg::decode_sample_message(data).map_err(|problem| {
            LogError::BadSampleMessage {
                path: path.to_path_buf(),
                topic: state.topic.clone(),
                index,
                problem,
            }
        })?,
        Kind::Imu(acc) => {
            let imu = cdr_imu::decode_imu(data).map_err(|problem| LogError::BadImuMessage {
                path: path.to_path_buf(),
                topic: state.topic.clone(),
                index,
                problem,
            })?;
            acc.push((
                imu.stamp_ns().unwrap_or(0),
                log_time,
                imu.linear_acceleration,
            ));
            return Ok(());
        }
        Kind::Json { ok } => {
            match json_samples::decode_json_samples(
                data,
                &sensor_of_topic(&state.topic),
                log_time,
                index,
            ) {
                Ok(b) => {
                    *ok = true;
                    b
                }
                Err(_) if !*ok && index == 0 => {
                    state.kind = Kind::Skip(SkipReason::NotJsonSamples);
                    return Ok(());
                }
                Err(problem) => {
                    return Err(LogError::BadJsonMessage {
                        path: path.to_path_buf(),
                        topic: state.topic.clone(),
                        index,
                        problem,
                    });
                }
            }
        }
        Kind::Skip(_) => return Ok(()),
    };
    pending
        .blocks
        .push((log_time, pending.order, channel_id, block));
    pending.order += 1;
    Ok(())
}

/// Median of the positive differences of `t`, if there are any.
fn median_positive_step(t: impl Iterator<Item = u64>) -> Option<u64> {
    let t: Vec<u64> = t.collect();
    let mut d: Vec<u64> = t
        .windows(2)
        .filter(|w| w[1] > w[0])
        .map(|w| w[1] - w[0])
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_unstable();
    Some(d[d.len() / 2])
}

/// Groups one Imu channel's messages (`(stamp_ns, log_time, accel)`) into blocks.
fn imu_blocks(
    channel_id: u16,
    topic: &str,
    samples: &[(u64, u64, [f64; 3])],
    pending: &mut Pending,
) {
    // Header stamps if they are set and increasing for most messages, else log times.
    let stamps_usable = {
        let increasing = samples.windows(2).filter(|w| w[1].0 > w[0].0).count();
        samples.iter().all(|s| s.0 != 0) && increasing * 10 >= (samples.len() - 1) * 9
    };
    let time = |s: &(u64, u64, [f64; 3])| if stamps_usable { s.0 } else { s.1 };
    // samples.len() >= 2 here; if no step is positive the times are all equal: fall back to 1 ns.
    let step = median_positive_step(samples.iter().map(time))
        .unwrap_or(1)
        .max(1);
    let rate = 1e9 / step as f64;
    let sensor = sensor_of_topic(topic);
    let channels: Vec<String> = ["ax", "ay", "az"].iter().map(|s| (*s).to_owned()).collect();
    let mut sequence = 0u64;
    let mut start = 0usize;
    while start < samples.len() {
        let mut end = start + 1;
        while end < samples.len() && end - start < IMU_BLOCK_FRAMES {
            let prev = time(&samples[end - 1]);
            let next = time(&samples[end]);
            if next < prev || next - prev > 3 * step {
                break;
            }
            end += 1;
        }
        let mut out = Vec::with_capacity(3 * (end - start));
        for s in &samples[start..end] {
            out.extend(s.2.iter().map(|&v| v as f32));
        }
        let block = LogBlock {
            sensor: sensor.clone(),
            channels: channels.clone(),
            sample_rate_hz: rate,
            t_first_ns: time(&samples[start]),
            sequence,
            samples: out,
        };
        pending
            .blocks
            .push((samples[start].1, pending.order, channel_id, block));
        pending.order += 1;
        sequence += 1;
        start = end;
    }
}
