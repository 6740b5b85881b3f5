//! A sample log rewritten for Foxglove: one JSON message per frame, so that its Plot panel draws the
//! signal over time beside the verdicts (`robodiag export foxglove`).
//!
//! robodiag's own sample channels hold blocks of a few hundred interleaved `f32` frames in a binary
//! layout (`robodiag.samples.v1`) that Foxglove cannot decode, and a block is one message: Foxglove's
//! Plot panel draws one value per message. [`export_foxglove`] writes, per sensor, a topic
//! `/robodiag/signal/<sensor>` (message encoding `json`, a `jsonschema` schema per topic) with one
//! message per frame (or per `every`-th frame) at the frame's time as log and publish time:
//!
//! ```json
//! {"t_ns": 1000083333, "DE": 0.0123}
//! ```
//!
//! Keys are the channel names made addressable by Foxglove's message paths, which split on `.`
//! ([`robodiag_io::sink::foxglove_key`]: `linear_acceleration.z` → `linear_acceleration_z`; a clash
//! gets a numeric suffix); a NaN sample is `null`. So `/robodiag/signal/097_DE.DE` plots the signal.
//! Values are the samples' own `f32` values: the shortest decimal that reads back as the same `f32`
//! (through `f64`, as JSON readers parse numbers). With `verdicts`, the channels of a verdict MCAP
//! file (`robodiag replay --out V.mcap`) are copied in as they are, so one file holds both and
//! `/robodiag/verdicts/097_DE.belief` plots beside the signal.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use robodiag_io::log::{LogError, LogReader, frame_offset_ns};
use robodiag_io::sink::foxglove_key;

/// The topic prefix of the exported signals.
pub const SIGNAL_TOPIC_PREFIX: &str = "/robodiag/signal/";

/// Largest verdict file copied in (bytes): it is read whole.
pub const MAX_VERDICT_FILE_BYTES: u64 = 1 << 30;

/// What went wrong exporting.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The input log does not read.
    #[error(transparent)]
    Log(#[from] LogError),
    /// `every` is 0.
    #[error("every {every}: expected at least 1 (every frame)")]
    Every {
        /// The value given.
        every: usize,
    },
    /// The output cannot be created.
    #[error("{path}: cannot create: {problem}")]
    Create {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        problem: std::io::Error,
    },
    /// Writing the output failed.
    #[error("{path}: cannot write: {problem}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The MCAP layer's error.
        problem: mcap::McapError,
    },
    /// The verdict file does not read.
    #[error("{path}: cannot read the verdicts: {problem}")]
    VerdictRead {
        /// The file.
        path: PathBuf,
        /// The reading error.
        problem: robodiag_io::limits::ReadLimitError,
    },
    /// The verdict file is not a readable MCAP file.
    #[error("{path}: not a readable MCAP verdict file: {problem}")]
    Verdicts {
        /// The file.
        path: PathBuf,
        /// The MCAP layer's error.
        problem: mcap::McapError,
    },
    /// The log has no sample channel to export.
    #[error("{path}: no sample channel to export")]
    Nothing {
        /// The log.
        path: PathBuf,
    },
}

/// What an export wrote.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ExportCounts {
    /// Sensors (signal topics).
    pub sensors: usize,
    /// Signal messages (frames).
    pub frames: u64,
    /// Verdict messages copied.
    pub verdicts: u64,
}

/// The JSON keys of `channels`: [`foxglove_key`], a clash suffixed `_2`, `_3`, … (and never `t_ns`).
pub fn channel_keys(channels: &[String]) -> Vec<String> {
    let mut keys: Vec<String> = Vec::with_capacity(channels.len());
    for c in channels {
        let base = foxglove_key(c);
        let mut k = base.clone();
        let mut n = 2;
        while k == "t_ns" || keys.contains(&k) {
            k = format!("{base}_{n}");
            n += 1;
        }
        keys.push(k);
    }
    keys
}

/// The JSON schema of a signal topic with `keys`.
pub fn signal_schema(sensor: &str, keys: &[String]) -> String {
    let mut props = serde_json::Map::new();
    props.insert("t_ns".into(), serde_json::json!({"type": "integer"}));
    for k in keys {
        props.insert(k.clone(), serde_json::json!({"type": ["number", "null"]}));
    }
    serde_json::json!({
        "title": format!("robodiag signal {sensor}"),
        "type": "object",
        "properties": props,
    })
    .to_string()
}

/// `x` as JSON text: `null` for NaN or an infinity, else the shortest decimal that reads back, through
/// `f64`, as the same `f32`.
pub fn sample_json(x: f32, out: &mut String) {
    use std::fmt::Write as _;
    if !x.is_finite() {
        out.push_str("null");
        return;
    }
    let start = out.len();
    let _ = write!(out, "{x}");
    let back: Option<f64> = out[start..].parse().ok();
    #[allow(clippy::cast_possible_truncation)]
    if back.map(|b| b as f32) != Some(x) {
        out.truncate(start);
        let _ = write!(out, "{}", f64::from(x));
    }
}

/// Writes `log`'s samples to `out` as Foxglove-plottable JSON (module docs), every `every`-th frame,
/// with the channels of the verdict file `verdicts` copied in.
///
/// # Errors
///
/// [`ExportError`] naming the file at fault.
pub fn export_foxglove(
    log: &Path,
    out: &Path,
    every: usize,
    verdicts: Option<&Path>,
) -> Result<ExportCounts, ExportError> {
    if every == 0 {
        return Err(ExportError::Every { every });
    }
    let reader = LogReader::open(log)?;
    if reader.sensors().is_empty() {
        return Err(ExportError::Nothing {
            path: log.to_owned(),
        });
    }
    let verdict_bytes = match verdicts {
        Some(p) => Some(
            robodiag_io::limits::read_limited(p, MAX_VERDICT_FILE_BYTES).map_err(|problem| {
                ExportError::VerdictRead {
                    path: p.to_owned(),
                    problem,
                }
            })?,
        ),
        None => None,
    };
    let file = File::create(out).map_err(|problem| ExportError::Create {
        path: out.to_owned(),
        problem,
    })?;
    let werr = |problem| ExportError::Write {
        path: out.to_owned(),
        problem,
    };
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("")
        .library(concat!("robodiag ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(werr)?;
    let mut counts = ExportCounts::default();
    // Sensor → (channel id, keys, next sequence number, frames seen).
    let mut topics: BTreeMap<String, (u16, Vec<String>, u32, u64)> = BTreeMap::new();
    let mut line = String::new();
    for block in reader.blocks() {
        let block = block?;
        let entry = match topics.get_mut(&block.sensor) {
            Some(e) => e,
            None => {
                let keys = channel_keys(&block.channels);
                let schema = w
                    .add_schema(
                        &format!("robodiag.signal.{}", foxglove_key(&block.sensor)),
                        "jsonschema",
                        signal_schema(&block.sensor, &keys).as_bytes(),
                    )
                    .map_err(werr)?;
                let id = w
                    .add_channel(
                        schema,
                        &format!("{SIGNAL_TOPIC_PREFIX}{}", block.sensor),
                        "json",
                        &BTreeMap::new(),
                    )
                    .map_err(werr)?;
                counts.sensors += 1;
                topics
                    .entry(block.sensor.clone())
                    .or_insert((id, keys, 0, 0))
            }
        };
        let width = block.channels.len().max(1);
        for (i, frame) in block.samples.chunks_exact(width).enumerate() {
            let n = entry.3;
            entry.3 += 1;
            if n % every as u64 != 0 {
                continue;
            }
            let t = block
                .t_first_ns
                .saturating_add(frame_offset_ns(i, block.sample_rate_hz));
            line.clear();
            line.push_str("{\"t_ns\":");
            line.push_str(&t.to_string());
            for (k, &x) in entry.1.iter().zip(frame) {
                line.push_str(",\"");
                line.push_str(k);
                line.push_str("\":");
                sample_json(x, &mut line);
            }
            line.push('}');
            let header = mcap::records::MessageHeader {
                channel_id: entry.0,
                sequence: entry.2,
                log_time: t,
                publish_time: t,
            };
            entry.2 = entry.2.wrapping_add(1);
            w.write_to_known_channel(&header, line.as_bytes())
                .map_err(werr)?;
            counts.frames += 1;
        }
    }
    if let (Some(bytes), Some(path)) = (verdict_bytes, verdicts) {
        let verr = |problem| ExportError::Verdicts {
            path: path.to_owned(),
            problem,
        };
        // Verdict channel id in its file → ours.
        let mut ids: BTreeMap<u16, u16> = BTreeMap::new();
        for m in mcap::MessageStream::new(&bytes).map_err(verr)? {
            let m = m.map_err(verr)?;
            let id = match ids.get(&m.channel.id) {
                Some(&id) => id,
                None => {
                    let schema = match &m.channel.schema {
                        Some(s) => w.add_schema(&s.name, &s.encoding, &s.data).map_err(werr)?,
                        None => 0,
                    };
                    let id = w
                        .add_channel(
                            schema,
                            &m.channel.topic,
                            &m.channel.message_encoding,
                            &m.channel.metadata,
                        )
                        .map_err(werr)?;
                    ids.insert(m.channel.id, id);
                    id
                }
            };
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            };
            w.write_to_known_channel(&header, &m.data).map_err(werr)?;
            counts.verdicts += 1;
        }
    }
    w.finish().map_err(werr)?;
    Ok(counts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_read_back_as_the_same_f32() {
        let mut s = String::new();
        for x in [0.1f32, -3.4028235e38, 1.0e-45, 0.333_333_34, 12345.678, 0.0] {
            s.clear();
            sample_json(x, &mut s);
            let back: f64 = s.parse().unwrap();
            #[allow(clippy::cast_possible_truncation)]
            let back = back as f32;
            assert_eq!(back.to_bits(), x.to_bits(), "{x} → {s}");
        }
        s.clear();
        sample_json(f32::NAN, &mut s);
        assert_eq!(s, "null");
    }

    #[test]
    fn keys_have_no_dots_and_no_clashes() {
        let k = channel_keys(&[
            "linear_acceleration.z".into(),
            "linear_acceleration_z".into(),
            "t_ns".into(),
        ]);
        assert_eq!(
            k,
            vec!["linear_acceleration_z", "linear_acceleration_z_2", "t_ns_2"]
        );
    }
}
