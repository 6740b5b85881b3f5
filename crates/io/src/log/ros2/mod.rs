//! ROS 2 messages of any type (schema encoding `ros2msg`, message encoding `cdr`) as robodiag
//! sensors: [`msg`] parses the schema, [`cdr`] decodes messages by it, [`Ros2ChannelPlan`] decides
//! which values are channels.
//!
//! # Channels
//!
//! Every numeric field of the message is a channel, named by its field path: `linear_acceleration.z`,
//! `wrench.force.x`, `data[3]` for an element of an array or sequence, `a[2].b` nested. Integers,
//! floats and `bool` (as 0 or 1), `byte` and `char` (as 0–255) become `f32` samples (via `f64`, so a
//! `float64` rounds once, exactly as `value as f32` in Python/NumPy would). Strings are not channels.
//! The top-level `header` (a `std_msgs/Header`) is not a channel: its stamp is the frame time.
//!
//! The channel set is fixed by the **first message** of the topic: a later message whose sequences
//! have other lengths (so other channels) makes the reader skip the topic with
//! [`SkipReason::LayoutChanged`](super::SkipReason::LayoutChanged), naming the message. A message
//! type with more than [`MAX_ROS_CHANNELS`] values is skipped
//! ([`SkipReason::TooManyChannels`](super::SkipReason::TooManyChannels)), one with none too
//! ([`SkipReason::NoNumericFields`](super::SkipReason::NoNumericFields)).
//!
//! # Several samples per message
//!
//! A message type is a **block of samples** when its top level has
//!
//! - exactly one sequence (`T[]` or `T[<=N]`) of a numeric primitive: the samples,
//! - a numeric field named `sample_rate`, `sample_rate_hz` or `rate_hz`: their rate in Hz,
//! - optionally an integer field named `channel_count`, `num_channels` or `channels`: the samples are
//!   interleaved frames of that many channels (frame 0 channel 0, frame 0 channel 1, …); without it
//!   there is one channel.
//!
//! Each such message is one block of `len / channels` frames at that rate, its first frame at the
//! header stamp (or the log time when the stamp is zero or there is no header); the channels are named
//! after the sequence (`samples`, or `samples[0]`, `samples[1]`, … for several). Its other fields are
//! not channels. A rate that is not finite and positive, a channel count of 0 or over
//! [`MAX_ROS_CHANNELS`], or samples that are not whole frames are errors of that message. Any other
//! message type (`std_msgs/msg/Float32MultiArray` included: it has no rate) is one frame per
//! message, its rate estimated from the stamps by [`crate::rate`].
//!
//! ```
//! use robodiag_io::log::ros2::{Ros2ChannelPlan, Ros2Mode, cdr::Decoded};
//! // A block of samples: one sequence of numbers and a rate field.
//! let plan = Ros2ChannelPlan::new("daq/msg/Block", "float64 rate_hz\nint16[] samples\n").unwrap();
//! assert!(matches!(plan.mode, Ros2Mode::Block { .. }));
//! let mut msg = vec![0, 1, 0, 0];
//! msg.extend_from_slice(&2000.0f64.to_le_bytes());
//! msg.extend_from_slice(&3u32.to_le_bytes());
//! for v in [1i16, -2, 3] {
//!     msg.extend_from_slice(&v.to_le_bytes());
//! }
//! let mut scratch = Decoded::default();
//! let m = plan.decode(&msg, &mut scratch).unwrap();
//! assert_eq!((m.frames, m.block), (3, Some((2000.0, 1))));
//! let mut samples = Vec::new();
//! plan.push_samples(&scratch, &mut samples);
//! assert_eq!(samples, [1.0, -2.0, 3.0]);
//! assert_eq!(plan.block_channels(1), ["samples"]);
//!
//! // Anything else: one frame a message, every number a channel, learnt from the first message.
//! let mut plan = Ros2ChannelPlan::new("geometry_msgs/msg/Point", "float64 x\nfloat64 y\nfloat64 z\n").unwrap();
//! let mut msg = vec![0, 1, 0, 0];
//! for v in [1.0f64, 2.0, 3.0] {
//!     msg.extend_from_slice(&v.to_le_bytes());
//! }
//! plan.learn(&msg, &mut scratch).unwrap().unwrap();
//! assert_eq!(plan.channels, ["x", "y", "z"]);
//! ```

pub mod cdr;
pub mod msg;

use cdr::{CdrDecodeError, Decoded};
use msg::{Arity, FieldType, MsgError, Primitive, Schema};

/// Most channels of one ROS 2 sensor (values per message, without the header).
pub const MAX_ROS_CHANNELS: usize = 1024;
/// Names of the rate field of a block-of-samples message.
pub const RATE_FIELDS: [&str; 3] = ["sample_rate", "sample_rate_hz", "rate_hz"];
/// Names of the channel-count field of a block-of-samples message.
pub const CHANNEL_COUNT_FIELDS: [&str; 3] = ["channel_count", "num_channels", "channels"];

/// What is wrong with one ROS 2 message of a usable channel.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Ros2MessageError {
    /// The CDR bytes do not decode by the schema.
    #[error("{problem}")]
    Cdr {
        /// What the decoder found.
        problem: CdrDecodeError,
    },
    /// Its sequences have other lengths than the first message's (the file changed since it was
    /// opened).
    #[error("message has {found} values, the first message of the topic has {expected}")]
    LayoutChanged {
        /// Values of the first message.
        expected: usize,
        /// Values of this one.
        found: usize,
    },
    /// A block-of-samples message's rate is not finite and positive.
    #[error("sample rate field is {found}, expected a finite rate > 0 Hz")]
    BadRate {
        /// The value.
        found: f64,
    },
    /// A block-of-samples message's channel count is 0, too large, or does not divide the samples.
    #[error(
        "channel count {channels} does not fit {samples} samples (expected 1..={max} channels dividing the samples)"
    )]
    BadChannelCount {
        /// The channel count field.
        channels: f64,
        /// Samples in the message.
        samples: usize,
        /// [`MAX_ROS_CHANNELS`].
        max: usize,
    },
}

impl From<CdrDecodeError> for Ros2MessageError {
    fn from(problem: CdrDecodeError) -> Self {
        Self::Cdr { problem }
    }
}

/// How a channel's messages become samples.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ros2Mode {
    /// One message is one frame.
    Frames,
    /// One message is a block of samples (indices of the root's fields).
    Block {
        /// The samples sequence.
        samples: usize,
        /// The rate field.
        rate: usize,
        /// The channel-count field, if any.
        channel_count: Option<usize>,
    },
}

/// One ROS 2 channel's schema and how its values become channels.
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2ChannelPlan {
    /// The parsed schema.
    pub schema: Schema,
    /// Frames or blocks.
    pub mode: Ros2Mode,
    /// The root field `header` (a `std_msgs/Header` whose first field is a
    /// `builtin_interfaces/Time stamp`), if any.
    pub header: Option<usize>,
    /// Frame mode, once the first message is seen: the channel names.
    pub channels: Vec<String>,
    /// Frame mode: the first message's sequence lengths.
    shape: Vec<u32>,
}

/// One message decoded by a [`Ros2ChannelPlan`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ros2Message {
    /// The header stamp in ns, if the type has a header and its stamp is not negative.
    pub stamp_ns: Option<u64>,
    /// Frames it carries (1 in frame mode).
    pub frames: usize,
    /// Block mode: the rate (Hz) and the channel count.
    pub block: Option<(f64, usize)>,
}

/// Why [`Ros2ChannelPlan::learn`] refuses a channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ros2Refusal {
    /// No numeric field outside the header.
    NoNumericFields,
    /// More than [`MAX_ROS_CHANNELS`] values.
    TooManyChannels,
}

impl Ros2ChannelPlan {
    /// Parses a `ros2msg` schema and decides the mode.
    ///
    /// # Errors
    ///
    /// The [`MsgError`] of the schema.
    pub fn new(schema_name: &str, schema_text: &str) -> Result<Self, MsgError> {
        let schema = msg::parse_ros2msg(schema_name, schema_text)?;
        let root = schema.root();
        let numeric_single = |i: usize, names: &[&str], int_only: bool| {
            let f = &root.fields[i];
            names.contains(&f.name.as_str())
                && f.arity == Arity::Single
                && matches!(f.ty, FieldType::Primitive(p) if p.is_numeric()
                    && (!int_only || !matches!(p, Primitive::F32 | Primitive::F64 | Primitive::Bool)))
        };
        let seqs: Vec<usize> = (0..root.fields.len())
            .filter(|&i| {
                let f = &root.fields[i];
                matches!(f.arity, Arity::Bounded(_) | Arity::Unbounded)
                    && matches!(f.ty, FieldType::Primitive(p) if p.is_numeric())
            })
            .collect();
        let rate = (0..root.fields.len()).find(|&i| numeric_single(i, &RATE_FIELDS, false));
        let channel_count =
            (0..root.fields.len()).find(|&i| numeric_single(i, &CHANNEL_COUNT_FIELDS, true));
        let mode = match (seqs.as_slice(), rate) {
            ([samples], Some(rate)) => Ros2Mode::Block {
                samples: *samples,
                rate,
                channel_count,
            },
            _ => Ros2Mode::Frames,
        };
        let header = root.fields.iter().position(|f| {
            f.name == "header"
                && f.arity == Arity::Single
                && matches!(f.ty, FieldType::Message(h) if is_header(&schema, h))
        });
        Ok(Self {
            schema,
            mode,
            header,
            channels: Vec::new(),
            shape: Vec::new(),
        })
    }

    /// Frame mode: learns the channels from the first message (block mode: only checks it decodes).
    ///
    /// # Errors
    ///
    /// `Err` if the message does not decode; `Ok(Err(_))` if the channel cannot be used.
    pub fn learn(
        &mut self,
        data: &[u8],
        scratch: &mut Decoded,
    ) -> Result<Result<(), Ros2Refusal>, Ros2MessageError> {
        if self.mode != Ros2Mode::Frames {
            self.decode(data, scratch)?;
            return Ok(Ok(()));
        }
        cdr::decode_cdr(&self.schema, data, scratch)?;
        let header_len = self
            .header
            .map_or(0, |h| scratch.top[h].1 - scratch.top[h].0);
        let n = scratch.values.len() - header_len;
        if n == 0 {
            return Ok(Err(Ros2Refusal::NoNumericFields));
        }
        if n > MAX_ROS_CHANNELS {
            return Ok(Err(Ros2Refusal::TooManyChannels));
        }
        let mut names = Vec::new();
        cdr::decode_cdr_named(&self.schema, data, scratch, &mut names)?;
        if let Some(h) = self.header {
            let (a, b) = scratch.top[h];
            names.drain(a..b);
        }
        self.channels = names;
        self.shape = scratch.shape.clone();
        Ok(Ok(()))
    }

    /// Decodes one message into `scratch` and says what it carries.
    ///
    /// # Errors
    ///
    /// [`Ros2MessageError`]: bad CDR, frame mode: other sequence lengths than the first message,
    /// block mode: a bad rate or channel count.
    pub fn decode(
        &self,
        data: &[u8],
        scratch: &mut Decoded,
    ) -> Result<Ros2Message, Ros2MessageError> {
        cdr::decode_cdr(&self.schema, data, scratch)?;
        let stamp_ns = self.header.and_then(|h| {
            let (a, _) = scratch.top[h];
            let sec = scratch.values[a];
            let nsec = scratch.values[a + 1];
            (sec >= 0.0).then(|| sec as u64 * 1_000_000_000 + nsec as u64)
        });
        match self.mode {
            Ros2Mode::Frames => {
                if scratch.shape != self.shape {
                    let header_len = self
                        .header
                        .map_or(0, |h| scratch.top[h].1 - scratch.top[h].0);
                    return Err(Ros2MessageError::LayoutChanged {
                        expected: self.channels.len(),
                        found: scratch.values.len() - header_len,
                    });
                }
                Ok(Ros2Message {
                    stamp_ns,
                    frames: 1,
                    block: None,
                })
            }
            Ros2Mode::Block {
                samples,
                rate,
                channel_count,
            } => {
                let rate = scratch.values[scratch.top[rate].0];
                if !(rate.is_finite() && rate > 0.0) {
                    return Err(Ros2MessageError::BadRate { found: rate });
                }
                let (a, b) = scratch.top[samples];
                let n = b - a;
                let c = channel_count.map_or(1.0, |i| scratch.values[scratch.top[i].0]);
                let ok = c >= 1.0 && c <= MAX_ROS_CHANNELS as f64 && n % (c as usize) == 0;
                if !ok {
                    return Err(Ros2MessageError::BadChannelCount {
                        channels: c,
                        samples: n,
                        max: MAX_ROS_CHANNELS,
                    });
                }
                let c = c as usize;
                Ok(Ros2Message {
                    stamp_ns,
                    frames: n / c,
                    block: Some((rate, c)),
                })
            }
        }
    }

    /// Appends the channel values of the message last decoded into `scratch` to `out` as `f32`: frame
    /// mode: one frame (the values without the header), block mode: the samples.
    pub fn push_samples(&self, scratch: &Decoded, out: &mut Vec<f32>) {
        match self.mode {
            Ros2Mode::Frames => {
                let (ha, hb) = self.header.map_or((0, 0), |h| scratch.top[h]);
                let v = &scratch.values;
                out.extend(v[..ha].iter().chain(&v[hb..]).map(|&x| x as f32));
            }
            Ros2Mode::Block { samples, .. } => {
                let (a, b) = scratch.top[samples];
                out.extend(scratch.values[a..b].iter().map(|&x| x as f32));
            }
        }
    }

    /// Block mode: the channel names for `channels` channels.
    pub fn block_channels(&self, channels: usize) -> Vec<String> {
        let Ros2Mode::Block { samples, .. } = self.mode else {
            return self.channels.clone();
        };
        let name = &self.schema.root().fields[samples].name;
        if channels == 1 {
            vec![name.clone()]
        } else {
            (0..channels).map(|c| format!("{name}[{c}]")).collect()
        }
    }
}

/// Whether type `h` is a header: named `std_msgs/Header`, its first field `stamp` a
/// `builtin_interfaces/Time` (int32 sec, uint32 nanosec).
fn is_header(schema: &Schema, h: usize) -> bool {
    let t = &schema.types[h];
    if t.name != "std_msgs/Header" {
        return false;
    }
    let Some(stamp) = t.fields.first() else {
        return false;
    };
    let FieldType::Message(s) = stamp.ty else {
        return false;
    };
    let st = &schema.types[s];
    stamp.name == "stamp"
        && stamp.arity == Arity::Single
        && st.fields.len() == 2
        && st.fields[0].ty == FieldType::Primitive(Primitive::I32)
        && st.fields[1].ty == FieldType::Primitive(Primitive::U32)
        && st.fields.iter().all(|f| f.arity == Arity::Single)
}
