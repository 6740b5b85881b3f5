//! robodiag's own sample message, `robodiag.samples.v1`: encoding and decoding.
//!
//! The byte layout is given in the [module docs of `log`](super#the-sample-message-robodiagsamplesv1).

use super::LogBlock;

/// The four magic bytes that open every sample message.
pub const SAMPLE_MAGIC: [u8; 4] = *b"RDSM";
/// The layout version this code writes and reads.
pub const SAMPLE_VERSION: u16 = 1;
/// Message encoding (and schema encoding) of robodiag's sample channels.
pub const SAMPLE_ENCODING: &str = "robodiag.samples.v1";
/// Schema name of robodiag's sample channels.
pub const SAMPLE_SCHEMA_NAME: &str = "robodiag.SampleBlock";
/// Size of the fixed part of the header, before the sensor name.
pub const SAMPLE_FIXED_HEADER_LEN: usize = 40;

/// The schema data registered for sample channels: a plain-text description of the layout, so that
/// other tools can see what the messages are.
pub const SAMPLE_SCHEMA_TEXT: &str = "\
robodiag.samples.v1 -- one block of interleaved f32 frames, all integers little-endian
offset size field
0      4    magic \"RDSM\"
4      2    u16 version = 1
6      2    u16 flags = 0 (reserved)
8      8    f64 sample_rate_hz (finite, > 0)
16     8    u64 t_first_ns (timestamp of frame 0, ns)
24     8    u64 sequence (block number within the sensor, from 0)
32     4    u32 frame_count
36     2    u16 channel_count (>= 1)
38     2    u16 sensor name length S (bytes)
40     S    sensor name, UTF-8
then channel_count times: u16 length L, L bytes UTF-8 channel name
then 0..3 zero bytes so the samples start at a multiple of 4 from the message start
then frame_count * channel_count f32: frame 0 channel 0, frame 0 channel 1, ..., frame 1 channel 0, ...
";

/// What is wrong with a sample message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SampleMessageError {
    /// The message does not start with `RDSM`.
    #[error("bad magic {found:02x?} (expected \"RDSM\")")]
    BadMagic {
        /// The first four bytes.
        found: [u8; 4],
    },
    /// The version is not one this reader knows.
    #[error("unsupported sample message version {found} (expected {SAMPLE_VERSION})")]
    UnsupportedVersion {
        /// The version in the message.
        found: u16,
    },
    /// The message ends before a field it announces.
    #[error(
        "message truncated: {field} needs {needed} bytes at offset {offset}, message has {len}"
    )]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Its offset.
        offset: usize,
        /// Bytes it needs.
        needed: usize,
        /// Message length.
        len: usize,
    },
    /// The message is longer or shorter than its header says.
    #[error("message is {found} bytes but its header describes {expected}")]
    LengthMismatch {
        /// Bytes the header describes.
        expected: usize,
        /// Bytes present.
        found: usize,
    },
    /// A name is not UTF-8.
    #[error("{field} is not valid UTF-8")]
    BadUtf8 {
        /// Which name.
        field: &'static str,
    },
    /// The sample rate is not finite and positive.
    #[error("sample rate {found} Hz is not finite and positive")]
    BadRate {
        /// The rate found.
        found: f64,
    },
    /// There are no channels.
    #[error("channel count is 0")]
    NoChannels,
    /// A name is longer than 65535 bytes or there are more than 65535 channels (writing).
    #[error("{field} is too long for the format ({len} > 65535)")]
    TooLong {
        /// Which field.
        field: &'static str,
        /// Its length.
        len: usize,
    },
    /// The samples are not a whole number of frames (writing).
    #[error("{samples} samples are not a whole number of {channels}-channel frames")]
    PartialFrame {
        /// Samples given.
        samples: usize,
        /// Channels per frame.
        channels: usize,
    },
    /// More than `u32::MAX` frames in one block (writing).
    #[error("{frames} frames do not fit one block (at most {max})", max = u32::MAX)]
    TooManyFrames {
        /// Frames given.
        frames: usize,
    },
}

fn u16_len(field: &'static str, len: usize) -> Result<u16, SampleMessageError> {
    u16::try_from(len).map_err(|_| SampleMessageError::TooLong { field, len })
}

/// Checks that `block` can be encoded (rate, channel names, whole frames).
///
/// # Errors
///
/// The first problem found.
pub fn validate_block(block: &LogBlock) -> Result<(), SampleMessageError> {
    if !(block.sample_rate_hz.is_finite() && block.sample_rate_hz > 0.0) {
        return Err(SampleMessageError::BadRate {
            found: block.sample_rate_hz,
        });
    }
    if block.channels.is_empty() {
        return Err(SampleMessageError::NoChannels);
    }
    u16_len("channel count", block.channels.len())?;
    u16_len("sensor name", block.sensor.len())?;
    for c in &block.channels {
        u16_len("channel name", c.len())?;
    }
    if !block.samples.len().is_multiple_of(block.channels.len()) {
        return Err(SampleMessageError::PartialFrame {
            samples: block.samples.len(),
            channels: block.channels.len(),
        });
    }
    let frames = block.samples.len() / block.channels.len();
    if u32::try_from(frames).is_err() {
        return Err(SampleMessageError::TooManyFrames { frames });
    }
    Ok(())
}

/// Length of the header (including padding) for these names.
fn header_len(sensor: &str, channels: &[String]) -> usize {
    let mut n = SAMPLE_FIXED_HEADER_LEN + sensor.len();
    for c in channels {
        n += 2 + c.len();
    }
    n.div_ceil(4) * 4
}

/// Encodes `block` into `out` (cleared first). Allocates only if `out` has to grow.
///
/// # Errors
///
/// [`validate_block`]'s errors.
pub fn encode_sample_message(
    block: &LogBlock,
    out: &mut Vec<u8>,
) -> Result<(), SampleMessageError> {
    validate_block(block)?;
    let frames = block.samples.len() / block.channels.len();
    out.clear();
    out.reserve(header_len(&block.sensor, &block.channels) + 4 * block.samples.len());
    out.extend_from_slice(&SAMPLE_MAGIC);
    out.extend_from_slice(&SAMPLE_VERSION.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&block.sample_rate_hz.to_le_bytes());
    out.extend_from_slice(&block.t_first_ns.to_le_bytes());
    out.extend_from_slice(&block.sequence.to_le_bytes());
    // Checked by validate_block.
    out.extend_from_slice(&(frames as u32).to_le_bytes());
    out.extend_from_slice(&(block.channels.len() as u16).to_le_bytes());
    out.extend_from_slice(&(block.sensor.len() as u16).to_le_bytes());
    out.extend_from_slice(block.sensor.as_bytes());
    for c in &block.channels {
        out.extend_from_slice(&(c.len() as u16).to_le_bytes());
        out.extend_from_slice(c.as_bytes());
    }
    while !out.len().is_multiple_of(4) {
        out.push(0);
    }
    for s in &block.samples {
        out.extend_from_slice(&s.to_bits().to_le_bytes());
    }
    Ok(())
}

struct Cursor<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, field: &'static str, n: usize) -> Result<&'a [u8], SampleMessageError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        match end {
            Some(end) => {
                let s = &self.buf[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            None => Err(SampleMessageError::Truncated {
                field,
                offset: self.pos,
                needed: n,
                len: self.buf.len(),
            }),
        }
    }
    fn u16(&mut self, field: &'static str) -> Result<u16, SampleMessageError> {
        let b = self.take(field, 2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self, field: &'static str) -> Result<u32, SampleMessageError> {
        let b = self.take(field, 4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self, field: &'static str) -> Result<u64, SampleMessageError> {
        let b = self.take(field, 8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }
    fn string(&mut self, field: &'static str, n: usize) -> Result<String, SampleMessageError> {
        let b = self.take(field, n)?;
        std::str::from_utf8(b)
            .map(str::to_owned)
            .map_err(|_| SampleMessageError::BadUtf8 { field })
    }
}

/// The header of a sample message: everything but the samples, checked against the message length.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleHeader {
    /// Sensor name.
    pub sensor: String,
    /// Channel names (at least one).
    pub channels: Vec<String>,
    /// Sample rate in Hz (finite, > 0).
    pub sample_rate_hz: f64,
    /// Timestamp of frame 0, ns.
    pub t_first_ns: u64,
    /// Block number within the sensor.
    pub sequence: u64,
    /// Number of frames.
    pub frames: usize,
    /// Where the samples start in the message.
    pub samples_offset: usize,
}

/// Decodes and checks the header of one sample message without reading its samples: the message
/// length must match the header exactly, as for [`decode_sample_message`].
///
/// # Errors
///
/// As [`decode_sample_message`].
pub fn decode_sample_header(buf: &[u8]) -> Result<SampleHeader, SampleMessageError> {
    let mut c = Cursor { buf, pos: 0 };
    let magic = c.take("magic", 4)?;
    if magic != SAMPLE_MAGIC {
        let mut found = [0u8; 4];
        found.copy_from_slice(magic);
        return Err(SampleMessageError::BadMagic { found });
    }
    let version = c.u16("version")?;
    if version != SAMPLE_VERSION {
        return Err(SampleMessageError::UnsupportedVersion { found: version });
    }
    let _flags = c.u16("flags")?;
    let sample_rate_hz = f64::from_bits(c.u64("sample_rate_hz")?);
    if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
        return Err(SampleMessageError::BadRate {
            found: sample_rate_hz,
        });
    }
    let t_first_ns = c.u64("t_first_ns")?;
    let sequence = c.u64("sequence")?;
    let frames = c.u32("frame_count")? as usize;
    let n_channels = c.u16("channel_count")? as usize;
    if n_channels == 0 {
        return Err(SampleMessageError::NoChannels);
    }
    let sensor_len = c.u16("sensor name length")? as usize;
    let sensor = c.string("sensor name", sensor_len)?;
    // At most 65535 names, each at least its 2-byte length field: the count is checked against the
    // bytes present before the vector is sized.
    let mut channels = Vec::with_capacity(n_channels.min(buf.len().saturating_sub(c.pos) / 2));
    for _ in 0..n_channels {
        let len = c.u16("channel name length")? as usize;
        channels.push(c.string("channel name", len)?);
    }
    let pad = c.pos.div_ceil(4) * 4 - c.pos;
    c.take("padding", pad)?;
    let n_samples = frames as u128 * n_channels as u128;
    let expected = c.pos as u128 + 4 * n_samples;
    if expected != buf.len() as u128 {
        return Err(SampleMessageError::LengthMismatch {
            expected: usize::try_from(expected).unwrap_or(usize::MAX),
            found: buf.len(),
        });
    }
    Ok(SampleHeader {
        sensor,
        channels,
        sample_rate_hz,
        t_first_ns,
        sequence,
        frames,
        samples_offset: c.pos,
    })
}

/// Decodes one sample message. The sample bits are kept exactly (NaN payloads included).
///
/// Never allocates more than the message length justifies: the frame count is checked against the
/// bytes present before the samples are read.
///
/// # Errors
///
/// Bad magic or version, truncation, a length that does not match the header, non-UTF-8 names, a bad
/// rate or no channels.
pub fn decode_sample_message(buf: &[u8]) -> Result<LogBlock, SampleMessageError> {
    Ok(decode_sample_header(buf)?.into_block(buf))
}

impl SampleHeader {
    /// The block: this header with the samples of `buf`, the message it was decoded from (a
    /// different buffer gives the samples after [`SampleHeader::samples_offset`] of that one).
    pub fn into_block(self, buf: &[u8]) -> LogBlock {
        let samples = buf
            .get(self.samples_offset..)
            .unwrap_or_default()
            .chunks_exact(4)
            .map(|b| f32::from_bits(u32::from_le_bytes([b[0], b[1], b[2], b[3]])))
            .collect();
        LogBlock {
            sensor: self.sensor,
            channels: self.channels,
            sample_rate_hz: self.sample_rate_hz,
            t_first_ns: self.t_first_ns,
            sequence: self.sequence,
            samples,
        }
    }
}
