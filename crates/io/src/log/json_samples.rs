//! JSON-encoded sample arrays (message encoding `json`).
//!
//! One message is one block:
//!
//! ```json
//! {"sensor": "wrist", "sample_rate_hz": 1000.0, "t_first_ns": 5000000, "sequence": 3,
//!  "channels": ["x", "y"], "samples": [[0.1, 0.2], [0.3, 0.4]]}
//! ```
//!
//! - `samples` is either an array of frames (each an array of `channels.len()` numbers) or one flat,
//!   interleaved array (`[0.1, 0.2, 0.3, 0.4]`). `null` stands for NaN (JSON has no NaN).
//! - `channels` and `sample_rate_hz` are required. `sensor` defaults to the topic (without its
//!   leading `/`), `t_first_ns` to the message's log time, `sequence` to the message's position in the
//!   channel.
//! - Values are parsed as `f64` and rounded to `f32`.

use serde::{Deserialize, Serialize};

use super::LogBlock;

/// Schema name of robodiag's JSON sample channels.
pub const JSON_SCHEMA_NAME: &str = "robodiag.JsonSamples";
/// Schema encoding of the JSON schema.
pub const JSON_SCHEMA_ENCODING: &str = "jsonschema";
/// Message encoding of JSON channels.
pub const JSON_ENCODING: &str = "json";

/// The JSON schema registered for JSON sample channels.
pub const JSON_SCHEMA_TEXT: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "robodiag.JsonSamples",
  "type": "object",
  "required": ["sample_rate_hz", "channels", "samples"],
  "properties": {
    "sensor": {"type": "string"},
    "sample_rate_hz": {"type": "number", "exclusiveMinimum": 0},
    "t_first_ns": {"type": "integer", "minimum": 0},
    "sequence": {"type": "integer", "minimum": 0},
    "channels": {"type": "array", "items": {"type": "string"}, "minItems": 1},
    "samples": {"oneOf": [
      {"type": "array", "items": {"type": ["number", "null"]}},
      {"type": "array", "items": {"type": "array", "items": {"type": ["number", "null"]}}}
    ]}
  }
}"#;

/// One JSON sample message as it appears on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JsonSamples {
    /// Sensor name (defaults to the topic).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<String>,
    /// Sample rate in Hz.
    pub sample_rate_hz: f64,
    /// Timestamp of the first frame (defaults to the log time).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_first_ns: Option<u64>,
    /// Block sequence number (defaults to the message's position in its channel).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sequence: Option<u64>,
    /// Channel names.
    pub channels: Vec<String>,
    /// The samples, frames or flat.
    pub samples: JsonSampleArray,
}

/// The two accepted shapes of `samples`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum JsonSampleArray {
    /// Interleaved values.
    Flat(Vec<Option<f64>>),
    /// One array per frame.
    Frames(Vec<Vec<Option<f64>>>),
}

/// What is wrong with a JSON sample message.
#[derive(Debug, thiserror::Error)]
pub enum JsonSamplesError {
    /// Not JSON, or not the documented object.
    #[error("not a robodiag JSON sample message: {0}")]
    Parse(#[from] serde_json::Error),
    /// Rate not finite and positive.
    #[error("sample_rate_hz {found} is not finite and positive")]
    BadRate {
        /// The rate found.
        found: f64,
    },
    /// No channels.
    #[error("channels is empty")]
    NoChannels,
    /// A frame has the wrong number of values, or the flat array is not whole frames.
    #[error("frame {frame} has {found} values, expected {expected} (one per channel)")]
    FrameWidth {
        /// Frame index (for a flat array: the number of whole frames).
        frame: usize,
        /// Values found.
        found: usize,
        /// Channels.
        expected: usize,
    },
}

/// Decodes a JSON sample message. `default_sensor`, `log_time` and `index` fill the optional fields.
///
/// # Errors
///
/// Malformed JSON, a bad rate, no channels, ragged frames.
pub fn decode_json_samples(
    buf: &[u8],
    default_sensor: &str,
    log_time: u64,
    index: u64,
) -> Result<LogBlock, JsonSamplesError> {
    let msg: JsonSamples = serde_json::from_slice(buf)?;
    if !(msg.sample_rate_hz.is_finite() && msg.sample_rate_hz > 0.0) {
        return Err(JsonSamplesError::BadRate {
            found: msg.sample_rate_hz,
        });
    }
    let width = msg.channels.len();
    if width == 0 {
        return Err(JsonSamplesError::NoChannels);
    }
    let to_f32 = |v: &Option<f64>| v.map_or(f32::NAN, |x| x as f32);
    let samples: Vec<f32> = match &msg.samples {
        JsonSampleArray::Flat(v) => {
            if v.len() % width != 0 {
                return Err(JsonSamplesError::FrameWidth {
                    frame: v.len() / width,
                    found: v.len() % width,
                    expected: width,
                });
            }
            v.iter().map(to_f32).collect()
        }
        JsonSampleArray::Frames(frames) => {
            let mut out = Vec::with_capacity(frames.len() * width);
            for (i, f) in frames.iter().enumerate() {
                if f.len() != width {
                    return Err(JsonSamplesError::FrameWidth {
                        frame: i,
                        found: f.len(),
                        expected: width,
                    });
                }
                out.extend(f.iter().map(to_f32));
            }
            out
        }
    };
    Ok(LogBlock {
        sensor: msg.sensor.unwrap_or_else(|| default_sensor.to_owned()),
        channels: msg.channels,
        sample_rate_hz: msg.sample_rate_hz,
        t_first_ns: msg.t_first_ns.unwrap_or(log_time),
        sequence: msg.sequence.unwrap_or(index),
        samples,
    })
}

/// Encodes `block` as a JSON sample message with frames (NaN and infinities become `null`).
pub fn encode_json_samples(block: &LogBlock) -> Vec<u8> {
    let width = block.channels.len().max(1);
    let frames = block
        .samples
        .chunks(width)
        .map(|f| {
            f.iter()
                .map(|&x| x.is_finite().then_some(f64::from(x)))
                .collect()
        })
        .collect();
    let msg = JsonSamples {
        sensor: Some(block.sensor.clone()),
        sample_rate_hz: block.sample_rate_hz,
        t_first_ns: Some(block.t_first_ns),
        sequence: Some(block.sequence),
        channels: block.channels.clone(),
        samples: JsonSampleArray::Frames(frames),
    };
    // Serializing plain data with string keys cannot fail.
    serde_json::to_vec(&msg).unwrap_or_default()
}
