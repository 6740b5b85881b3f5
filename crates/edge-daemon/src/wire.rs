//! The fixed-size, `#[repr(C)]`, zero-copy types the daemon exchanges over shared memory.
//!
//! Three types travel between processes, each on its own iceoryx2 publish-subscribe service:
//!
//! | type | default service | sent by | holds |
//! |---|---|---|---|
//! | [`SampleBlock`] | `robodiag/samples` | sensors (`robodiag publish`) | up to [`BLOCK_CAPACITY`] interleaved `f32` samples of one sensor |
//! | [`WireVerdict`] | `robodiag/verdicts` | the daemon | one fused verdict, with the sensor and class names |
//! | [`Health`] | `robodiag/health` | the daemon, every health period | counters since start and since the last report |
//!
//! **Names travel with the data.** A sensor is named by a NUL-padded UTF-8 byte array of
//! [`NAME_LEN`] bytes in every block, its channels by [`CHANNEL_NAMES_LEN`] bytes of comma-joined names
//! (so the daemon matches them to the pipeline's by name, whatever their order), and every verdict carries its sensor's name and its bundle's class
//! names ([`CLASS_NAME_LEN`] bytes each). No name table has to be exchanged first, so a listener that
//! joins late (or a daemon restarted under a running sensor) can print every message on its own. The
//! class names cost 768 bytes per verdict, which is nothing next to a sample block. The numeric
//! `sensor_id` fields are informational (the publisher's id; the engine's sensor index in a verdict).
//!
//! **Timestamps.** `t_first_ns` / `t_end_ns` are the samples' own clock (the sensor's, or the log's).
//! `t_sent_ns` is the publisher's wall clock (`CLOCK_REALTIME`, ns since the Unix epoch) at send; the
//! daemon measures sample-to-verdict latency from it. Both ends run on one machine, so one clock.
//!
//! Every type starts with a `version` ([`WIRE_VERSION`]); a block of another version is refused and
//! counted. Each type's size is a constant of its own ([`SAMPLE_BLOCK_SIZE`], [`WIRE_VERDICT_SIZE`],
//! [`HEALTH_COUNTERS_SIZE`], [`HEALTH_SIZE`]: what a peer in another language must match) asserted at
//! compile time with the alignment, so a layout change cannot slip through unnoticed.
//!
//! ```
//! use robodiag_edge_daemon::wire::{SampleBlock, BLOCK_CAPACITY};
//!
//! let mut block = SampleBlock::default();
//! block.set_header("joint3", 1, 12_000.0, 7, 0).unwrap();
//! block.samples_mut(256).unwrap().fill(0.5);
//! block.set_channel_names(&["vibration"]).unwrap();
//! assert_eq!(block.sensor_name(), Ok("joint3"));
//! assert_eq!(block.channel_names(), Ok("vibration"));
//! assert_eq!(block.samples().map(<[f32]>::len), Ok(256));
//! assert!(256 <= BLOCK_CAPACITY);
//! ```

use std::fmt::Write as _;

use iceoryx2::prelude::ZeroCopySend;
use robodiag::verdict::COMPONENT_NAME_LEN;
use robodiag::{MAX_CLASSES, Rule};

/// Layout version of every wire type (3: the verdict's `alarm` byte and the health's alarm table; 4: a single
/// evidence's rule byte is [`RULE_SINGLE`] = 255, no longer voting's 6).
pub const WIRE_VERSION: u16 = 4;
/// Most interleaved samples (frames × channels) one [`SampleBlock`] holds.
pub const BLOCK_CAPACITY: usize = 4096;
/// Most channels per sensor.
pub const MAX_CHANNELS: usize = 8;
/// Most frames per block at [`MAX_CHANNELS`] channels (a 1-channel block holds [`BLOCK_CAPACITY`] frames).
pub const MAX_FRAMES_AT_MAX_CHANNELS: usize = BLOCK_CAPACITY / MAX_CHANNELS;
/// Bytes of a sensor name (UTF-8, NUL-padded; a name of exactly this length has no NUL).
pub const NAME_LEN: usize = 32;
/// Bytes of a block's channel names (UTF-8, joined with commas, NUL-padded; all NUL: unnamed).
pub const CHANNEL_NAMES_LEN: usize = 128;
/// Bytes of a class name (UTF-8, NUL-padded).
pub const CLASS_NAME_LEN: usize = 24;

/// A name that does not fit a fixed byte array, or bytes that are not a name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    /// The name is longer than the array.
    #[error("name {name:?} is {len} bytes long, at most {max} fit the wire format")]
    TooLong {
        /// The name (truncated to 64 characters).
        name: String,
        /// Its length in bytes.
        len: usize,
        /// The array's length.
        max: usize,
    },
    /// The name is empty.
    #[error("empty name")]
    Empty,
    /// The bytes are not UTF-8.
    #[error("name bytes are not UTF-8")]
    NotUtf8,
}

/// What is wrong with a [`SampleBlock`]'s header.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireBlockError {
    /// Another layout version.
    #[error("sample block version {got}, expected {expected}")]
    Version {
        /// [`WIRE_VERSION`].
        expected: u16,
        /// What came.
        got: u16,
    },
    /// Channel count outside 1..=[`MAX_CHANNELS`].
    #[error("sample block has {got} channels, expected 1..={max}")]
    Channels {
        /// [`MAX_CHANNELS`].
        max: usize,
        /// What came.
        got: usize,
    },
    /// More samples than [`BLOCK_CAPACITY`] or no frame at all.
    #[error(
        "sample block has {frames} frames of {channels} channels, expected 1..={capacity} samples"
    )]
    Frames {
        /// Frames claimed.
        frames: usize,
        /// Channels claimed.
        channels: usize,
        /// [`BLOCK_CAPACITY`].
        capacity: usize,
    },
    /// Sample rate not finite and positive.
    #[error("sample block has sample rate {got} Hz, expected a finite rate > 0")]
    SampleRate {
        /// What came.
        got: f64,
    },
    /// A bad sensor name.
    #[error("sample block sensor name: {0}")]
    Name(#[from] NameError),
    /// The channel names do not fit, are not one per channel, or contain a comma or control character.
    #[error(
        "sample block channel names {names:?}: expected {channels} names without commas or control characters, at most {max} bytes joined with commas"
    )]
    ChannelNames {
        /// The names, comma-joined (truncated to 160 characters).
        names: String,
        /// Channels per frame.
        channels: usize,
        /// [`CHANNEL_NAMES_LEN`].
        max: usize,
    },
}

/// Writes `name` into a NUL-padded byte array.
///
/// # Errors
///
/// [`NameError::TooLong`] or [`NameError::Empty`].
pub fn encode_name<const N: usize>(name: &str, out: &mut [u8; N]) -> Result<(), NameError> {
    if name.is_empty() {
        return Err(NameError::Empty);
    }
    if name.len() > N {
        return Err(NameError::TooLong {
            name: name.chars().take(64).collect(),
            len: name.len(),
            max: N,
        });
    }
    out.fill(0);
    out[..name.len()].copy_from_slice(name.as_bytes());
    Ok(())
}

/// Reads a NUL-padded name.
///
/// # Errors
///
/// [`NameError::Empty`] or [`NameError::NotUtf8`].
pub fn decode_name(bytes: &[u8]) -> Result<&str, NameError> {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    if end == 0 {
        return Err(NameError::Empty);
    }
    std::str::from_utf8(&bytes[..end]).map_err(|_| NameError::NotUtf8)
}

/// Reads comma-joined, NUL-padded channel names and checks there is one per channel (all NUL: unnamed,
/// `""`).
///
/// # Errors
///
/// [`WireBlockError::ChannelNames`] when the bytes are not UTF-8 or not `channels` valid names.
pub fn decode_channel_names(bytes: &[u8], channels: usize) -> Result<&str, WireBlockError> {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    let bad = || WireBlockError::ChannelNames {
        names: String::from_utf8_lossy(&bytes[..end])
            .chars()
            .take(160)
            .collect(),
        channels,
        max: CHANNEL_NAMES_LEN,
    };
    let names = std::str::from_utf8(&bytes[..end]).map_err(|_| bad())?;
    if names.is_empty() {
        return Ok("");
    }
    let mut count = 0;
    for n in names.split(',') {
        if !robodiag::channels::valid_name(n) {
            return Err(bad());
        }
        count += 1;
    }
    if count != channels {
        return Err(bad());
    }
    Ok(names)
}

/// Flag bit of [`SampleBlock::flags`]: the publisher restarted its stream (sequence restarts).
pub const FLAG_STREAM_START: u32 = 1;

/// One block of one sensor's samples, interleaved (`f0c0 f0c1 … f1c0 …`).
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("robodiag::wire::SampleBlock.v2")]
pub struct SampleBlock {
    /// Per-sensor block counter; a jump is a gap.
    pub sequence: u64,
    /// Timestamp of the first frame, ns (the sensor's clock).
    pub t_first_ns: u64,
    /// Publisher's wall clock at send, ns since the Unix epoch (0: unknown).
    pub t_sent_ns: u64,
    /// Sample rate, Hz.
    pub sample_rate_hz: f64,
    /// [`WIRE_VERSION`].
    pub version: u16,
    /// Channels per frame, 1..=[`MAX_CHANNELS`].
    pub n_channels: u16,
    /// Frames in this block; `n_frames × n_channels ≤ BLOCK_CAPACITY`.
    pub n_frames: u32,
    /// The publisher's numeric id for the sensor (informational).
    pub sensor_id: u32,
    /// Flag bits, e.g. [`FLAG_STREAM_START`].
    pub flags: u32,
    /// Sensor name, UTF-8, NUL-padded.
    pub sensor: [u8; NAME_LEN],
    /// The channels' names, UTF-8, joined with commas, NUL-padded; all NUL when the publisher names
    /// none. The daemon matches them to the pipeline's channels by name.
    pub channel_names: [u8; CHANNEL_NAMES_LEN],
    /// The samples; only the first `n_frames × n_channels` are meaningful.
    pub samples: [f32; BLOCK_CAPACITY],
}

/// Bytes of a [`SampleBlock`]: the 48-byte header, the sensor and channel names, the samples; no
/// padding.
pub const SAMPLE_BLOCK_SIZE: usize = 48 + NAME_LEN + CHANNEL_NAMES_LEN + 4 * BLOCK_CAPACITY;
const _: () = assert!(size_of::<SampleBlock>() == SAMPLE_BLOCK_SIZE);
const _: () = assert!(align_of::<SampleBlock>() == 8);

impl Default for SampleBlock {
    fn default() -> Self {
        Self {
            sequence: 0,
            t_first_ns: 0,
            t_sent_ns: 0,
            sample_rate_hz: 0.0,
            version: WIRE_VERSION,
            n_channels: 0,
            n_frames: 0,
            sensor_id: 0,
            flags: 0,
            sensor: [0; NAME_LEN],
            channel_names: [0; CHANNEL_NAMES_LEN],
            samples: [0.0; BLOCK_CAPACITY],
        }
    }
}

impl SampleBlock {
    /// Sets every header field but the frame count (set by [`Self::samples_mut`]) and the channel
    /// names (cleared: set them with [`Self::set_channel_names`]).
    ///
    /// # Errors
    ///
    /// [`WireBlockError`] for a bad name, channel count or rate.
    pub fn set_header(
        &mut self,
        sensor: &str,
        n_channels: usize,
        sample_rate_hz: f64,
        sequence: u64,
        t_first_ns: u64,
    ) -> Result<(), WireBlockError> {
        if !(1..=MAX_CHANNELS).contains(&n_channels) {
            return Err(WireBlockError::Channels {
                max: MAX_CHANNELS,
                got: n_channels,
            });
        }
        if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
            return Err(WireBlockError::SampleRate {
                got: sample_rate_hz,
            });
        }
        encode_name(sensor, &mut self.sensor)?;
        self.channel_names.fill(0);
        self.version = WIRE_VERSION;
        self.n_channels = n_channels as u16;
        self.sample_rate_hz = sample_rate_hz;
        self.sequence = sequence;
        self.t_first_ns = t_first_ns;
        Ok(())
    }

    /// Names the channels (one name per channel of the header, in frame order).
    ///
    /// # Errors
    ///
    /// [`WireBlockError::ChannelNames`] when the count is not the header's channel count, a name is
    /// empty or has a comma or control character, or the names joined with commas exceed
    /// [`CHANNEL_NAMES_LEN`] bytes.
    pub fn set_channel_names<S: AsRef<str>>(&mut self, names: &[S]) -> Result<(), WireBlockError> {
        let channels = usize::from(self.n_channels);
        let joined_len =
            names.iter().map(|n| n.as_ref().len()).sum::<usize>() + names.len().saturating_sub(1);
        let valid = names.len() == channels
            && joined_len <= CHANNEL_NAMES_LEN
            && names
                .iter()
                .all(|n| robodiag::channels::valid_name(n.as_ref()));
        if !valid {
            let mut shown = String::new();
            for (i, n) in names.iter().enumerate() {
                if i > 0 {
                    shown.push(',');
                }
                shown.push_str(n.as_ref());
            }
            return Err(WireBlockError::ChannelNames {
                names: shown.chars().take(160).collect(),
                channels,
                max: CHANNEL_NAMES_LEN,
            });
        }
        self.channel_names.fill(0);
        let mut at = 0;
        for (i, n) in names.iter().enumerate() {
            if i > 0 {
                self.channel_names[at] = b',';
                at += 1;
            }
            let b = n.as_ref().as_bytes();
            self.channel_names[at..at + b.len()].copy_from_slice(b);
            at += b.len();
        }
        Ok(())
    }

    /// The channel names joined with commas (`""`: unnamed).
    ///
    /// # Errors
    ///
    /// [`WireBlockError::ChannelNames`] when the bytes are not UTF-8 or not one name per channel.
    pub fn channel_names(&self) -> Result<&str, WireBlockError> {
        decode_channel_names(&self.channel_names, usize::from(self.n_channels))
    }

    /// Sets the frame count and returns the samples to fill (`n_frames × n_channels` of them).
    ///
    /// # Errors
    ///
    /// [`WireBlockError::Frames`] when they do not fit, [`WireBlockError::Channels`] before [`Self::set_header`].
    pub fn samples_mut(&mut self, n_frames: usize) -> Result<&mut [f32], WireBlockError> {
        let channels = usize::from(self.n_channels);
        if !(1..=MAX_CHANNELS).contains(&channels) {
            return Err(WireBlockError::Channels {
                max: MAX_CHANNELS,
                got: channels,
            });
        }
        let n = n_frames.saturating_mul(channels);
        if n_frames == 0 || n > BLOCK_CAPACITY {
            return Err(WireBlockError::Frames {
                frames: n_frames,
                channels,
                capacity: BLOCK_CAPACITY,
            });
        }
        self.n_frames = n_frames as u32;
        Ok(&mut self.samples[..n])
    }

    /// Checks the header as a receiver must before trusting it.
    ///
    /// # Errors
    ///
    /// The first [`WireBlockError`] found.
    pub fn validate(&self) -> Result<(), WireBlockError> {
        if self.version != WIRE_VERSION {
            return Err(WireBlockError::Version {
                expected: WIRE_VERSION,
                got: self.version,
            });
        }
        let channels = usize::from(self.n_channels);
        if !(1..=MAX_CHANNELS).contains(&channels) {
            return Err(WireBlockError::Channels {
                max: MAX_CHANNELS,
                got: channels,
            });
        }
        let frames = self.n_frames as usize;
        if frames == 0 || frames * channels > BLOCK_CAPACITY {
            return Err(WireBlockError::Frames {
                frames,
                channels,
                capacity: BLOCK_CAPACITY,
            });
        }
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return Err(WireBlockError::SampleRate {
                got: self.sample_rate_hz,
            });
        }
        decode_name(&self.sensor)?;
        self.channel_names()?;
        Ok(())
    }

    /// The sensor name.
    ///
    /// # Errors
    ///
    /// [`NameError`] when the bytes are not a name.
    pub fn sensor_name(&self) -> Result<&str, NameError> {
        decode_name(&self.sensor)
    }

    /// The meaningful samples.
    ///
    /// # Errors
    ///
    /// [`WireBlockError::Frames`] when the header claims more than the capacity.
    pub fn samples(&self) -> Result<&[f32], WireBlockError> {
        let channels = usize::from(self.n_channels);
        let n = (self.n_frames as usize).saturating_mul(channels);
        if n > BLOCK_CAPACITY {
            return Err(WireBlockError::Frames {
                frames: self.n_frames as usize,
                channels,
                capacity: BLOCK_CAPACITY,
            });
        }
        Ok(&self.samples[..n])
    }
}

/// `class_id` of an undecided [`WireVerdict`].
pub const UNDECIDED: i32 = -1;

/// One verdict on the wire: [`robodiag::Verdict`] plus names and latency.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("robodiag::wire::Verdict.v4")]
pub struct WireVerdict {
    /// Window index in the sensor's stream.
    pub window: u64,
    /// Timestamp of the window's last frame, ns (the samples' clock).
    pub t_end_ns: u64,
    /// Sample-to-verdict latency: from the publisher's send of the block that completed the window to
    /// the daemon's publish of this verdict, ns.
    pub latency_ns: u64,
    /// Time the engine spent on the block that completed the window, ns.
    pub compute_ns: u64,
    /// The daemon's verdict counter since it started (a jump means a verdict was missed).
    pub sequence: u64,
    /// Fused masses; `masses[..n_classes]` singletons, `masses[n_classes]` Θ.
    pub masses: [f64; MAX_CLASSES + 1],
    /// Belief of the chosen class.
    pub belief: f64,
    /// Plausibility of the chosen class.
    pub plausibility: f64,
    /// Mass on Θ.
    pub uncertainty: f64,
    /// Conflict K.
    pub conflict: f64,
    /// Belief of the decided component's classes (of the best component when undecided).
    pub component_belief: f64,
    /// Plausibility of that set.
    pub component_plausibility: f64,
    /// Decided class, or [`UNDECIDED`].
    pub class_id: i32,
    /// The engine's sensor index.
    pub sensor_id: u32,
    /// Evidences fused.
    pub evidences: u32,
    /// Decimation applied before the pipeline.
    pub decimation: u32,
    /// [`WIRE_VERSION`].
    pub version: u16,
    /// Number of classes.
    pub n_classes: u16,
    /// [`Rule::code`] of the rule, or [`RULE_SINGLE`].
    pub rule: u8,
    /// Bit flags: [`VERDICT_NOVEL`] (the healthy baseline refused a healthy verdict); other bits zero.
    pub flags: u8,
    /// Components of the bundle's taxonomy (0: no component level).
    pub n_components: u8,
    /// The sensor's alarm level after this window, [`robodiag::AlarmLevel::code`] (the ROS 2
    /// `DiagnosticStatus` level: 0 OK, 1 WARN, 2 ERROR, 3 STALE).
    pub alarm: u8,
    /// Sensor name, UTF-8, NUL-padded.
    pub sensor: [u8; NAME_LEN],
    /// Class names (first `n_classes`), UTF-8, NUL-padded.
    pub class_names: [[u8; CLASS_NAME_LEN]; MAX_CLASSES],
    /// The decided component's name, UTF-8, NUL-padded (all NUL: undecided or none).
    pub component_name: [u8; COMPONENT_NAME_LEN],
}

/// Bytes of a [`WireVerdict`]: five `u64`, the masses, six `f64`, four 32-bit and six 8/16-bit
/// fields (8 bytes), the sensor name, the class names, the component name; no padding.
pub const WIRE_VERDICT_SIZE: usize = 5 * 8
    + 8 * (MAX_CLASSES + 1)
    + 6 * 8
    + 4 * 4
    + 8
    + NAME_LEN
    + CLASS_NAME_LEN * MAX_CLASSES
    + COMPONENT_NAME_LEN;
const _: () = assert!(size_of::<WireVerdict>() == WIRE_VERDICT_SIZE);
const _: () = assert!(align_of::<WireVerdict>() == 8);

/// [`WireVerdict::flags`] bit: the fusion chose the healthy class, but the window lies beyond the bundle's
/// healthy baseline, so the verdict is undecided (`robodiag::Verdict::novel`).
pub const VERDICT_NOVEL: u8 = 1;

impl Default for WireVerdict {
    fn default() -> Self {
        Self {
            window: 0,
            t_end_ns: 0,
            latency_ns: 0,
            compute_ns: 0,
            sequence: 0,
            masses: [0.0; MAX_CLASSES + 1],
            belief: 0.0,
            plausibility: 0.0,
            uncertainty: 0.0,
            conflict: 0.0,
            component_belief: 0.0,
            component_plausibility: 0.0,
            class_id: UNDECIDED,
            sensor_id: 0,
            evidences: 0,
            decimation: 1,
            version: WIRE_VERSION,
            n_classes: 0,
            rule: RULE_SINGLE,
            flags: 0,
            n_components: 0,
            alarm: 0,
            sensor: [0; NAME_LEN],
            class_names: [[0; CLASS_NAME_LEN]; MAX_CLASSES],
            component_name: [0; COMPONENT_NAME_LEN],
        }
    }
}

/// [`WireVerdict::rule`] of a verdict with one evidence (nothing combined); every other value is a
/// [`Rule::code`]. (Version 3 used 6, which is also `voting`'s code: a single evidence read as voting.)
pub const RULE_SINGLE: u8 = 255;

/// The wire byte of a verdict's rule ([`Rule::code`], or [`RULE_SINGLE`]).
pub fn rule_code(rule: Option<Rule>) -> u8 {
    rule.map_or(RULE_SINGLE, Rule::code)
}

/// Encodes a table of class names for [`WireVerdict::class_names`] / [`Health::class_names`].
///
/// # Errors
///
/// [`NameError`] for a name that does not fit, or more than [`MAX_CLASSES`] names.
pub fn encode_class_names(
    names: &[String],
    out: &mut [[u8; CLASS_NAME_LEN]; MAX_CLASSES],
) -> Result<(), NameError> {
    if names.len() > MAX_CLASSES {
        return Err(NameError::TooLong {
            name: format!("{} class names", names.len()),
            len: names.len(),
            max: MAX_CLASSES,
        });
    }
    for (slot, name) in out.iter_mut().zip(names) {
        encode_name(name, slot)?;
    }
    for slot in out.iter_mut().skip(names.len()) {
        slot.fill(0);
    }
    Ok(())
}

impl WireVerdict {
    /// Fills this wire verdict from an engine verdict. `class_names` is the table pre-encoded with
    /// [`encode_class_names`] (copied, so the worker encodes each bundle's names once).
    ///
    /// # Errors
    ///
    /// [`NameError`] when the sensor name does not fit.
    pub fn fill_from(
        &mut self,
        v: &robodiag::Verdict,
        sensor: &str,
        class_names: &[[u8; CLASS_NAME_LEN]; MAX_CLASSES],
    ) -> Result<(), NameError> {
        encode_name(sensor, &mut self.sensor)?;
        self.version = WIRE_VERSION;
        self.window = v.window;
        self.t_end_ns = v.t_end_ns;
        self.masses = v.masses;
        self.belief = v.belief;
        self.plausibility = v.plausibility;
        self.uncertainty = v.uncertainty;
        self.conflict = v.conflict;
        self.class_id = v.class_id.map_or(UNDECIDED, i32::from);
        self.sensor_id = v.sensor;
        self.evidences = v.evidences;
        self.decimation = v.decimation;
        self.n_classes = v.n_classes;
        self.rule = rule_code(v.rule);
        self.flags = if v.novel { VERDICT_NOVEL } else { 0 };
        self.n_components = v.n_components;
        self.alarm = v.alarm.code();
        self.component_belief = v.component_belief;
        self.component_plausibility = v.component_plausibility;
        self.component_name = v.component_name;
        self.class_names = *class_names;
        Ok(())
    }

    /// The engine verdict this carries (latency and names aside).
    pub fn to_engine(&self) -> robodiag::Verdict {
        robodiag::Verdict {
            sensor: self.sensor_id,
            window: self.window,
            t_end_ns: self.t_end_ns,
            class_id: u16::try_from(self.class_id).ok(),
            n_classes: self.n_classes.min(MAX_CLASSES as u16),
            masses: self.masses,
            belief: self.belief,
            plausibility: self.plausibility,
            uncertainty: self.uncertainty,
            conflict: self.conflict,
            rule: Rule::from_code(self.rule),
            evidences: self.evidences,
            decimation: self.decimation,
            novel: self.flags & VERDICT_NOVEL != 0,
            n_components: self.n_components,
            component_name: self.component_name,
            component_belief: self.component_belief,
            component_plausibility: self.component_plausibility,
            physics: false,
            physics_db: [0.0; 4],
            physics_band_hz: [0.0; 2],
            physics_rpm: 0.0,
            physics_kurtosis: 0.0,
            alarm: robodiag::AlarmLevel::from_code(self.alarm)
                .unwrap_or(robodiag::AlarmLevel::Warn),
            // Not on the wire (v3): the per-bundle counts of a sensor with several bundles.
            ..robodiag::Verdict::EMPTY
        }
    }

    /// The class names (allocates: for printing).
    pub fn class_name_list(&self) -> Vec<String> {
        self.class_names
            .iter()
            .take(usize::from(self.n_classes).min(MAX_CLASSES))
            .map(|b| decode_name(b).unwrap_or("?").to_owned())
            .collect()
    }

    /// Appends the verdict as the JSON line of [`robodiag::Verdict::write_json`], with `latency_us`.
    pub fn write_json(&self, out: &mut String) {
        let names = self.class_name_list();
        let sensor = decode_name(&self.sensor).unwrap_or("?");
        self.to_engine().write_json(
            sensor,
            &names,
            Some(self.latency_ns as f64 / 1e3),
            None,
            out,
        );
    }
}

/// Health counters over an interval (since start, or since the last report).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("robodiag::wire::HealthCounters.v1")]
pub struct HealthCounters {
    /// Sample blocks received from shared memory.
    pub blocks: u64,
    /// Frames received.
    pub frames: u64,
    /// Windows processed by the engine.
    pub windows: u64,
    /// Verdicts computed and published.
    pub verdicts: u64,
    /// Verdicts that were undecided.
    pub undecided: u64,
    /// Sequence gaps seen by the engine (an overrun also causes one).
    pub gaps: u64,
    /// Overrun events: blocks dropped because the ring was full.
    pub overruns: u64,
    /// Frames dropped in overruns.
    pub dropped_frames: u64,
    /// Bad (NaN / infinite) samples.
    pub bad_samples: u64,
    /// Blocks refused before the engine (bad header, version, name).
    pub bad_blocks: u64,
    /// Sample-rate changes.
    pub rate_changes: u64,
    /// Sensor stream resets in the engine.
    pub resets: u64,
    /// Sensors refused (beyond the maximum, or unknown without a default).
    pub refused_sensors: u64,
    /// Blocks the engine refused with an error.
    pub engine_errors: u64,
    /// WireVerdict deliveries that failed because a subscriber's buffer was full (per subscriber).
    pub verdicts_undelivered: u64,
    /// Sample publishers that went away (cleanly or dead).
    pub publishers_gone: u64,
    /// Dead iceoryx2 nodes cleaned up.
    pub dead_nodes_cleaned: u64,
    /// Sample-to-verdict latency, median, ns.
    pub latency_p50_ns: u64,
    /// Sample-to-verdict latency, 99th percentile, ns.
    pub latency_p99_ns: u64,
    /// Sample-to-verdict latency, maximum, ns.
    pub latency_max_ns: u64,
    /// Engine compute time per verdict-producing block, median, ns.
    pub compute_p50_ns: u64,
    /// Engine compute time, 99th percentile, ns.
    pub compute_p99_ns: u64,
    /// Engine compute time, maximum, ns.
    pub compute_max_ns: u64,
    /// Verdicts per class id (of the table in [`Health::class_names`]).
    pub per_class: [u64; MAX_CLASSES],
}

/// Bytes of a [`HealthCounters`]: 23 `u64` counters and the per-class counts.
pub const HEALTH_COUNTERS_SIZE: usize = 8 * (23 + MAX_CLASSES);
const _: () = assert!(size_of::<HealthCounters>() == HEALTH_COUNTERS_SIZE);
const _: () = assert!(align_of::<HealthCounters>() == 8);

/// One health report.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("robodiag::wire::Health.v2")]
pub struct Health {
    /// Report counter since the daemon started.
    pub sequence: u64,
    /// Wall clock at the report, ns since the Unix epoch.
    pub t_ns: u64,
    /// Time since the daemon started, ns.
    pub uptime_ns: u64,
    /// Time covered by [`Self::last`], ns.
    pub interval_ns: u64,
    /// Resident memory now, bytes.
    pub rss_bytes: u64,
    /// Resident memory at the first report, bytes.
    pub rss_start_bytes: u64,
    /// Ring capacity, frames × channels (samples).
    pub ring_capacity: u64,
    /// Highest ring fill seen since start, samples.
    pub ring_max_fill: u64,
    /// Counters since the daemon started.
    pub total: HealthCounters,
    /// Counters since the last report.
    pub last: HealthCounters,
    /// Sensors the engine knows.
    pub n_sensors: u32,
    /// [`WIRE_VERSION`].
    pub version: u16,
    /// Classes in [`Self::class_names`].
    pub n_classes: u16,
    /// 1 on the last report before the daemon exits.
    pub is_final: u8,
    /// Zero.
    pub reserved: u8,
    /// Reloads refused since start (SIGHUP with a bundle that did not load; the old one kept).
    pub reload_failures: u16,
    /// Reloads swapped in since start (SIGHUP).
    pub reloads: u32,
    /// Class names the per-class counters refer to (of the first sensor that produced a verdict).
    pub class_names: [[u8; CLASS_NAME_LEN]; MAX_CLASSES],
    /// Each sensor's alarm level (the first `n_alarms`, by the engine's sensor index).
    pub alarms: [SensorAlarmSlot; MAX_HEALTH_ALARMS],
    /// Sensors in [`Self::alarms`] (at most [`MAX_HEALTH_ALARMS`]; the rest are in no report).
    pub n_alarms: u32,
    /// Alarm level changes the engine could not queue (drained too late); zero normally.
    pub alarm_events_dropped: u32,
}

/// Sensors whose alarm level a [`Health`] report carries.
pub const MAX_HEALTH_ALARMS: usize = 32;

/// One sensor's alarm state in a [`Health`] report.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("robodiag::wire::SensorAlarmSlot.v1")]
pub struct SensorAlarmSlot {
    /// Sensor name, UTF-8, NUL-padded.
    pub sensor: [u8; NAME_LEN],
    /// Level changes since the engine started.
    pub changes: u32,
    /// [`robodiag::AlarmLevel::code`].
    pub level: u8,
    /// Zero.
    pub reserved: [u8; 3],
}

/// Bytes of a [`SensorAlarmSlot`].
pub const SENSOR_ALARM_SLOT_SIZE: usize = NAME_LEN + 8;
const _: () = assert!(size_of::<SensorAlarmSlot>() == SENSOR_ALARM_SLOT_SIZE);

/// Bytes of a [`Health`]: eight `u64`, two [`HealthCounters`], 16 bytes of small fields and padding
/// (`reserved`), the class names, the alarm table and its two counts.
pub const HEALTH_SIZE: usize = 8 * 8
    + 2 * HEALTH_COUNTERS_SIZE
    + 16
    + CLASS_NAME_LEN * MAX_CLASSES
    + SENSOR_ALARM_SLOT_SIZE * MAX_HEALTH_ALARMS
    + 8;
const _: () = assert!(size_of::<Health>() == HEALTH_SIZE);
const _: () = assert!(align_of::<Health>() == 8);

impl Default for Health {
    fn default() -> Self {
        Self {
            sequence: 0,
            t_ns: 0,
            uptime_ns: 0,
            interval_ns: 0,
            rss_bytes: 0,
            rss_start_bytes: 0,
            ring_capacity: 0,
            ring_max_fill: 0,
            total: HealthCounters::default(),
            last: HealthCounters::default(),
            n_sensors: 0,
            version: WIRE_VERSION,
            n_classes: 0,
            is_final: 0,
            reserved: 0,
            reload_failures: 0,
            reloads: 0,
            class_names: [[0; CLASS_NAME_LEN]; MAX_CLASSES],
            alarms: [SensorAlarmSlot::default(); MAX_HEALTH_ALARMS],
            n_alarms: 0,
            alarm_events_dropped: 0,
        }
    }
}

impl HealthCounters {
    fn write_json(&self, class_names: &[[u8; CLASS_NAME_LEN]], out: &mut String) {
        let _ = write!(
            out,
            "{{\"blocks\":{},\"frames\":{},\"windows\":{},\"verdicts\":{},\"undecided\":{},\"gaps\":{},\
             \"overruns\":{},\"dropped_frames\":{},\"bad_samples\":{},\"bad_blocks\":{},\"rate_changes\":{},\
             \"resets\":{},\"refused_sensors\":{},\"engine_errors\":{},\"verdicts_undelivered\":{},\
             \"publishers_gone\":{},\"dead_nodes_cleaned\":{},\"latency_us\":{{\"p50\":{},\"p99\":{},\"max\":{}}},\
             \"compute_us\":{{\"p50\":{},\"p99\":{},\"max\":{}}},\"per_class\":{{",
            self.blocks,
            self.frames,
            self.windows,
            self.verdicts,
            self.undecided,
            self.gaps,
            self.overruns,
            self.dropped_frames,
            self.bad_samples,
            self.bad_blocks,
            self.rate_changes,
            self.resets,
            self.refused_sensors,
            self.engine_errors,
            self.verdicts_undelivered,
            self.publishers_gone,
            self.dead_nodes_cleaned,
            us(self.latency_p50_ns),
            us(self.latency_p99_ns),
            us(self.latency_max_ns),
            us(self.compute_p50_ns),
            us(self.compute_p99_ns),
            us(self.compute_max_ns),
        );
        for (i, (count, name)) in self.per_class.iter().zip(class_names).enumerate() {
            if i > 0 {
                out.push(',');
            }
            let name = decode_name(name).unwrap_or("?");
            let _ = write!(
                out,
                "{}:{count}",
                serde_json::to_string(name).unwrap_or_else(|_| "\"?\"".into())
            );
        }
        out.push_str("}}");
    }
}

fn us(ns: u64) -> f64 {
    (ns as f64 / 100.0).round() / 10.0
}

impl Health {
    /// Appends the report as one JSON line (no newline): `{"health":seq, "final":…, "uptime_s":…,
    /// "rss_bytes":…, "rss_start_bytes":…, "ring_capacity":…, "ring_max_fill":…, "n_sensors":…,
    /// "reloads":…, "reload_failures":…,
    /// "total":{counters}, "last":{counters}}`; latencies in µs, `per_class` by class name.
    pub fn write_json(&self, out: &mut String) {
        let n = usize::from(self.n_classes).min(MAX_CLASSES);
        let _ = write!(
            out,
            "{{\"health\":{},\"final\":{},\"t_ns\":{},\"uptime_s\":{},\"interval_s\":{},\"rss_bytes\":{},\
             \"rss_start_bytes\":{},\"ring_capacity\":{},\"ring_max_fill\":{},\"n_sensors\":{},\"reloads\":{},\
             \"reload_failures\":{},\"total\":",
            self.sequence,
            self.is_final != 0,
            self.t_ns,
            self.uptime_ns as f64 / 1e9,
            self.interval_ns as f64 / 1e9,
            self.rss_bytes,
            self.rss_start_bytes,
            self.ring_capacity,
            self.ring_max_fill,
            self.n_sensors,
            self.reloads,
            self.reload_failures,
        );
        self.total.write_json(&self.class_names[..n], out);
        out.push_str(",\"last\":");
        self.last.write_json(&self.class_names[..n], out);
        out.push_str(",\"alarms\":{");
        let n_alarms = (self.n_alarms as usize).min(MAX_HEALTH_ALARMS);
        for (i, a) in self.alarms[..n_alarms].iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            let name = decode_name(&a.sensor).unwrap_or("?");
            let level =
                robodiag::AlarmLevel::from_code(a.level).map_or("?", robodiag::AlarmLevel::name);
            let _ = write!(
                out,
                "{}:{{\"level\":\"{level}\",\"changes\":{}}}",
                serde_json::to_string(name).unwrap_or_else(|_| "\"?\"".into()),
                a.changes
            );
        }
        let _ = write!(
            out,
            "}},\"alarm_events_dropped\":{}}}",
            self.alarm_events_dropped
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_refuse_what_does_not_fit() {
        let mut b = [0u8; 8];
        encode_name("abc", &mut b).unwrap();
        assert_eq!(decode_name(&b), Ok("abc"));
        encode_name("12345678", &mut b).unwrap();
        assert_eq!(decode_name(&b), Ok("12345678"));
        assert!(matches!(
            encode_name("123456789", &mut b),
            Err(NameError::TooLong { len: 9, max: 8, .. })
        ));
        assert_eq!(encode_name("", &mut b), Err(NameError::Empty));
        assert_eq!(decode_name(&[0xff, 0xfe, 0]), Err(NameError::NotUtf8));
    }

    #[test]
    fn block_header_is_validated() {
        let mut b = SampleBlock::default();
        assert!(b.validate().is_err());
        b.set_header("s", 2, 100.0, 0, 0).unwrap();
        assert!(matches!(
            b.samples_mut(BLOCK_CAPACITY / 2 + 1),
            Err(WireBlockError::Frames { .. })
        ));
        b.samples_mut(10).unwrap().fill(1.0);
        b.validate().unwrap();
        assert_eq!(b.samples().unwrap().len(), 20);
        b.n_channels = 9;
        assert_eq!(
            b.validate(),
            Err(WireBlockError::Channels { max: 8, got: 9 })
        );
        b.n_channels = 2;
        b.version = 7;
        assert_eq!(
            b.validate(),
            Err(WireBlockError::Version {
                expected: WIRE_VERSION,
                got: 7
            })
        );
        b.version = WIRE_VERSION;
        // Channel names: one per channel, no commas, within the array; all NUL is unnamed.
        assert_eq!(b.channel_names(), Ok(""));
        b.set_channel_names(&["x", "linear_acceleration.z"])
            .unwrap();
        assert_eq!(b.channel_names(), Ok("x,linear_acceleration.z"));
        b.validate().unwrap();
        assert!(b.set_channel_names(&["x"]).is_err());
        assert!(b.set_channel_names(&["x", "a,b"]).is_err());
        assert!(
            b.set_channel_names(&["x", &"y".repeat(CHANNEL_NAMES_LEN)])
                .is_err()
        );
        b.channel_names[0] = b',';
        assert!(matches!(
            b.validate(),
            Err(WireBlockError::ChannelNames { .. })
        ));
        b.set_header("s", 2, 100.0, 0, 0).unwrap();
        assert_eq!(b.channel_names(), Ok(""), "set_header clears the names");
        b.samples_mut(10).unwrap().fill(1.0);
        b.sample_rate_hz = f64::NAN;
        assert!(matches!(
            b.validate(),
            Err(WireBlockError::SampleRate { .. })
        ));
        assert!(matches!(
            b.set_header("s", 0, 1.0, 0, 0),
            Err(WireBlockError::Channels { got: 0, .. })
        ));
    }

    #[test]
    fn a_single_evidence_is_not_read_as_a_rule() {
        // Version 3's RULE_SINGLE was voting's code: a single evidence came back as `voting`.
        assert!(Rule::ALL.iter().all(|r| r.code() != RULE_SINGLE));
        assert_eq!(Rule::from_code(rule_code(None)), None);
        for r in Rule::ALL {
            assert_eq!(Rule::from_code(rule_code(Some(r))), Some(r));
        }
    }

    #[test]
    fn verdict_round_trips_through_the_wire_type() {
        let mut v = robodiag::Verdict::EMPTY;
        v.sensor = 3;
        v.window = 42;
        v.t_end_ns = 99;
        v.class_id = Some(1);
        v.n_classes = 2;
        v.masses[0] = 0.25;
        v.masses[1] = 0.7;
        v.masses[2] = 0.05;
        v.belief = 0.7;
        v.plausibility = 0.75;
        v.rule = Some(Rule::Improved);
        v.evidences = 3;
        v.alarm = robodiag::AlarmLevel::Error;
        let names = vec!["normal".to_owned(), "inner_0.007".to_owned()];
        let mut table = [[0u8; CLASS_NAME_LEN]; MAX_CLASSES];
        encode_class_names(&names, &mut table).unwrap();
        let mut w = WireVerdict::default();
        w.fill_from(&v, "105_DE", &table).unwrap();
        w.latency_ns = 12_340;
        assert_eq!(w.to_engine(), v);
        let mut a = String::new();
        w.write_json(&mut a);
        let mut b = String::new();
        v.write_json("105_DE", &names, Some(12.34), None, &mut b);
        assert_eq!(a, b);
        v.class_id = None;
        w.fill_from(&v, "105_DE", &table).unwrap();
        assert_eq!(w.class_id, UNDECIDED);
        assert_eq!(w.to_engine(), v);
    }

    #[test]
    fn health_json_parses() {
        let mut h = Health {
            n_classes: 1,
            ..Health::default()
        };
        encode_name("normal", &mut h.class_names[0]).unwrap();
        h.total.per_class[0] = 5;
        h.total.latency_p99_ns = 12_345;
        h.is_final = 1;
        encode_name("105_DE", &mut h.alarms[0].sensor).unwrap();
        h.alarms[0].level = 2;
        h.alarms[0].changes = 4;
        h.n_alarms = 1;
        let mut s = String::new();
        h.write_json(&mut s);
        let j: serde_json::Value = serde_json::from_str(&s).unwrap();
        assert_eq!(j["final"], true);
        assert_eq!(j["total"]["per_class"]["normal"], 5);
        assert_eq!(j["total"]["latency_us"]["p99"], 12.3);
        assert_eq!(j["alarms"]["105_DE"]["level"], "error");
        assert_eq!(j["alarms"]["105_DE"]["changes"], 4);
    }
}
