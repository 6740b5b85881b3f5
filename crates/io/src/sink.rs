//! Where verdicts go: [`VerdictSink`] writes verdict JSON lines to nowhere, a JSON-lines file or an
//! MCAP file with one channel per sensor, `/robodiag/verdicts/<sensor>` ([`VERDICT_TOPIC`] + `/` + the
//! line's `sensor`; [`VERDICT_TOPIC`] itself for a line without one), whose JSON schema
//! ([`VERDICT_SCHEMA`]) Foxglove plots.
//!
//! The lines are given as text: the engine formats its verdicts, this writes them. In an MCAP file the
//! keys of a line's `masses` object are made addressable by Foxglove's message path syntax (which splits
//! on `.`): every character but ASCII letters, digits and `_` becomes `_` (`inner_0.007` →
//! `inner_0_007`, `*` (Θ) → `theta`), a clash gets a numeric suffix, so `/robodiag/verdicts/097_DE.masses.inner_0_007`
//! plots a class's mass. The JSON-lines file keeps the class names as they are.
//!
//! ```
//! use robodiag_io::sink::VerdictSink;
//! let dir = std::env::temp_dir().join(format!("sink-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! for name in ["v.jsonl", "v.mcap"] {
//!     let path = dir.join(name);
//!     let mut sink = VerdictSink::open(Some(&path)).unwrap();
//!     assert!(sink.is_open());
//!     sink.write(r#"{"sensor":"arm","window":0}"#, 1_000).unwrap();
//!     sink.finish().unwrap();
//! }
//! let text = std::fs::read_to_string(dir.join("v.jsonl")).unwrap();
//! assert_eq!(text, "{\"sensor\":\"arm\",\"window\":0}\n");
//! assert!(!VerdictSink::open(None).unwrap().is_open());
//! let err = VerdictSink::open(Some(&dir.join("v.csv"))).err().unwrap();
//! assert!(err.to_string().ends_with("unknown verdict format .csv (expected .jsonl or .mcap)"));
//! # std::fs::remove_dir_all(&dir).ok();
//! ```

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Topic of the verdict channel in an MCAP verdict file.
pub const VERDICT_TOPIC: &str = "/robodiag/verdicts";

/// Schema name of the verdict channel.
pub const VERDICT_SCHEMA_NAME: &str = "robodiag.Verdict";

/// The JSON schema of the verdict channel (for Foxglove and other MCAP tools).
pub const VERDICT_SCHEMA: &str = r#"{"title":"robodiag verdict","type":"object","properties":{
"sensor":{"type":"string"},"window":{"type":"integer"},"t_end_ns":{"type":"integer"},
"class":{"type":"string"},"class_id":{"type":["integer","null"]},"belief":{"type":"number"},
"plausibility":{"type":"number"},"uncertainty":{"type":"number"},"conflict":{"type":"number"},
"rule":{"type":"string"},"evidences":{"type":"integer"},"masses":{"type":"object"},
"decimation":{"type":"integer"},"novel":{"type":"boolean"},
"latency_us":{"type":"number"},"label":{"type":"string"}}}"#;

/// What can go wrong writing verdicts. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum SinkError {
    /// The file could not be created.
    #[error("{path}: cannot create: {problem}")]
    Create {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        problem: std::io::Error,
    },
    /// The extension names no verdict format.
    #[error("{path}: unknown verdict format .{extension} (expected .jsonl or .mcap)")]
    UnknownFormat {
        /// The file.
        path: PathBuf,
        /// The extension found.
        extension: String,
    },
    /// The MCAP file could not be started (header, schema or channel).
    #[error("{path}: cannot {what}: {problem}")]
    McapStart {
        /// The file.
        path: PathBuf,
        /// `start an MCAP file`, `write the schema` or `write the channel`.
        what: &'static str,
        /// What the MCAP layer reported.
        problem: mcap::McapError,
    },
    /// A JSON-lines write or flush failed.
    #[error("{path}: write failed: {problem}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        problem: std::io::Error,
    },
    /// An MCAP message write failed.
    #[error("{path}: write failed: {problem}")]
    McapWrite {
        /// The file.
        path: PathBuf,
        /// What the MCAP layer reported.
        problem: mcap::McapError,
    },
    /// More sensors than an MCAP verdict file takes channels for.
    #[error("{path}: more than {max} sensors: no channel for another one")]
    TooManyChannels {
        /// The file.
        path: PathBuf,
        /// [`MAX_VERDICT_CHANNELS`].
        max: usize,
    },
    /// The MCAP file could not be finished (summary, footer).
    #[error("{path}: cannot finish the MCAP file: {problem}")]
    McapFinish {
        /// The file.
        path: PathBuf,
        /// What the MCAP layer reported.
        problem: mcap::McapError,
    },
}

/// Where verdict lines go: nowhere, a JSON-lines file, or an MCAP verdict channel.
pub struct VerdictSink {
    out: Out,
}

enum Out {
    None,
    Jsonl(BufWriter<File>, PathBuf),
    Mcap {
        writer: Box<mcap::Writer<BufWriter<File>>>,
        schema: u16,
        /// Topic → (channel, next sequence number).
        channels: BTreeMap<String, (u16, u32)>,
        path: PathBuf,
    },
}

/// Most channels (sensors) an MCAP verdict file gets; a line of a further sensor is an error.
pub const MAX_VERDICT_CHANNELS: usize = 4096;

/// A name addressable by Foxglove's message path syntax: ASCII letters, digits and `_` kept, anything
/// else `_`; `*` (Θ in the masses) is `theta`; an empty name `_`.
pub fn foxglove_key(name: &str) -> String {
    if name == "*" {
        return "theta".to_owned();
    }
    let k: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if k.is_empty() { "_".to_owned() } else { k }
}

/// The line with its `masses` keys made Foxglove-addressable ([`foxglove_key`], clashes suffixed `_2`,
/// `_3`, …), and its sensor; the line unchanged when it is not a JSON object.
fn for_foxglove(line: &str) -> (std::borrow::Cow<'_, str>, Option<String>) {
    let Ok(serde_json::Value::Object(mut v)) = serde_json::from_str::<serde_json::Value>(line)
    else {
        return (line.into(), None);
    };
    let sensor = v.get("sensor").and_then(|s| s.as_str()).map(str::to_owned);
    if let Some(serde_json::Value::Object(m)) = v.get_mut("masses") {
        let mut renamed = serde_json::Map::new();
        for (k, x) in std::mem::take(m) {
            let base = foxglove_key(&k);
            let mut key = base.clone();
            let mut n = 1;
            while renamed.contains_key(&key) {
                n += 1;
                key = format!("{base}_{n}");
            }
            renamed.insert(key, x);
        }
        *m = renamed;
    }
    (serde_json::Value::Object(v).to_string().into(), sensor)
}

impl std::fmt::Debug for VerdictSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (kind, path) = match &self.out {
            Out::None => ("none", None),
            Out::Jsonl(_, p) => ("jsonl", Some(p)),
            Out::Mcap { path, .. } => ("mcap", Some(path)),
        };
        f.debug_struct("VerdictSink")
            .field("format", &kind)
            .field("path", &path)
            .finish()
    }
}

impl VerdictSink {
    /// A sink for `path` by its extension: `.mcap` for an MCAP verdict channel, `.jsonl`, `.json`,
    /// `.ndjson` or none for JSON lines; `None` for no output. The file is created (truncated).
    ///
    /// # Errors
    ///
    /// [`SinkError::Create`], [`SinkError::UnknownFormat`], [`SinkError::McapStart`].
    pub fn open(path: Option<&Path>) -> Result<Self, SinkError> {
        let Some(path) = path else {
            return Ok(Self { out: Out::None });
        };
        let extension = path.extension().and_then(|e| e.to_str());
        if let Some(other) =
            extension.filter(|e| !matches!(*e, "mcap" | "jsonl" | "json" | "ndjson"))
        {
            return Err(SinkError::UnknownFormat {
                path: path.to_owned(),
                extension: other.to_owned(),
            });
        }
        let file = File::create(path).map_err(|problem| SinkError::Create {
            path: path.to_owned(),
            problem,
        })?;
        let w = BufWriter::new(file);
        if extension != Some("mcap") {
            return Ok(Self {
                out: Out::Jsonl(w, path.to_owned()),
            });
        }
        let start = |what, problem| SinkError::McapStart {
            path: path.to_owned(),
            what,
            problem,
        };
        let mut writer = mcap::WriteOptions::new()
            .profile("")
            .create(w)
            .map_err(|e| start("start an MCAP file", e))?;
        let schema = writer
            .add_schema(VERDICT_SCHEMA_NAME, "jsonschema", VERDICT_SCHEMA.as_bytes())
            .map_err(|e| start("write the schema", e))?;
        Ok(Self {
            out: Out::Mcap {
                writer: Box::new(writer),
                schema,
                channels: BTreeMap::new(),
                path: path.to_owned(),
            },
        })
    }

    /// Whether lines go anywhere (a caller may skip formatting them otherwise).
    pub fn is_open(&self) -> bool {
        !matches!(self.out, Out::None)
    }

    /// Writes one verdict line; `t_ns` is its log and publish time in an MCAP file, on its sensor's
    /// channel (module docs).
    ///
    /// # Errors
    ///
    /// [`SinkError::Write`] or [`SinkError::McapWrite`]; [`SinkError::TooManyChannels`] for the line of
    /// a sensor past [`MAX_VERDICT_CHANNELS`].
    pub fn write(&mut self, line: &str, t_ns: u64) -> Result<(), SinkError> {
        match &mut self.out {
            Out::None => {}
            Out::Jsonl(w, path) => writeln!(w, "{line}").map_err(|problem| SinkError::Write {
                path: path.clone(),
                problem,
            })?,
            Out::Mcap {
                writer,
                schema,
                channels,
                path,
            } => {
                let (data, sensor) = for_foxglove(line);
                let topic = match sensor {
                    Some(s) => format!("{VERDICT_TOPIC}/{s}"),
                    None => VERDICT_TOPIC.to_owned(),
                };
                let (channel, sequence) = match channels.get_mut(&topic) {
                    Some(c) => c,
                    None => {
                        if channels.len() >= MAX_VERDICT_CHANNELS {
                            return Err(SinkError::TooManyChannels {
                                path: path.clone(),
                                max: MAX_VERDICT_CHANNELS,
                            });
                        }
                        let id = writer
                            .add_channel(*schema, &topic, "json", &BTreeMap::new())
                            .map_err(|problem| SinkError::McapWrite {
                                path: path.clone(),
                                problem,
                            })?;
                        channels.entry(topic).or_insert((id, 0))
                    }
                };
                let header = mcap::records::MessageHeader {
                    channel_id: *channel,
                    sequence: *sequence,
                    log_time: t_ns,
                    publish_time: t_ns,
                };
                *sequence = sequence.wrapping_add(1);
                writer
                    .write_to_known_channel(&header, data.as_bytes())
                    .map_err(|problem| SinkError::McapWrite {
                        path: path.clone(),
                        problem,
                    })?;
            }
        }
        Ok(())
    }

    /// Flushes a JSON-lines file, or writes an MCAP file's summary and footer.
    ///
    /// # Errors
    ///
    /// [`SinkError::Write`] or [`SinkError::McapFinish`].
    pub fn finish(self) -> Result<(), SinkError> {
        match self.out {
            Out::None => {}
            Out::Jsonl(mut w, path) => w
                .flush()
                .map_err(|problem| SinkError::Write { path, problem })?,
            Out::Mcap {
                mut writer, path, ..
            } => {
                writer
                    .finish()
                    .map_err(|problem| SinkError::McapFinish { path, problem })?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mcap_sink_writes_a_readable_verdict_channel() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.mcap");
        let mut sink = VerdictSink::open(Some(&path)).unwrap();
        for i in 0..3u64 {
            sink.write(&format!("{{\"window\":{i}}}"), 10 * i).unwrap();
        }
        // A sensor's lines go to its own topic, the masses' keys addressable by Foxglove.
        for i in 0..2u64 {
            sink.write(
                &format!(
                    r#"{{"sensor":"097_DE","window":{i},"masses":{{"inner_0.007":0.25,"inner_0_007":0.5,"*":0.25}}}}"#
                ),
                100 + i,
            )
            .unwrap();
        }
        sink.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let all: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .collect();
        assert_eq!(all.len(), 5);
        let (msgs, sensor): (Vec<_>, Vec<_>) = all
            .into_iter()
            .partition(|m| m.channel.topic == VERDICT_TOPIC);
        assert_eq!(sensor.len(), 2);
        for (i, m) in sensor.iter().enumerate() {
            assert_eq!(m.channel.topic, "/robodiag/verdicts/097_DE");
            assert_eq!(m.sequence, i as u32);
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let keys: Vec<&str> = v["masses"]
                .as_object()
                .unwrap()
                .keys()
                .map(String::as_str)
                .collect();
            assert_eq!(keys, ["inner_0_007", "inner_0_007_2", "theta"], "{v}");
            assert_eq!(v["window"], i as u64);
        }
        for (i, m) in msgs.iter().enumerate() {
            assert_eq!(m.channel.topic, VERDICT_TOPIC);
            assert_eq!(m.channel.message_encoding, "json");
            let schema = m.channel.schema.as_ref().unwrap();
            assert_eq!(schema.name, VERDICT_SCHEMA_NAME);
            assert_eq!(schema.encoding, "jsonschema");
            assert_eq!(m.log_time, 10 * i as u64);
            assert_eq!(m.sequence, i as u32);
            assert_eq!(&m.data[..], format!("{{\"window\":{i}}}").as_bytes());
        }
        let schema: serde_json::Value = serde_json::from_str(VERDICT_SCHEMA).unwrap();
        assert_eq!(schema["type"], "object");
    }

    #[test]
    fn errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("no/such/dir/v.jsonl");
        let err = VerdictSink::open(Some(&missing)).unwrap_err();
        assert!(matches!(err, SinkError::Create { .. }));
        assert!(
            err.to_string()
                .starts_with(&format!("{}: cannot create: ", missing.display()))
        );
        let err = VerdictSink::open(Some(&dir.path().join("v.txt"))).unwrap_err();
        assert!(matches!(err, SinkError::UnknownFormat { .. }), "{err}");
        // Lines without an extension are JSON lines.
        let bare = dir.path().join("verdicts");
        let mut sink = VerdictSink::open(Some(&bare)).unwrap();
        sink.write("{}", 0).unwrap();
        sink.finish().unwrap();
        assert_eq!(std::fs::read_to_string(&bare).unwrap(), "{}\n");
    }
}
