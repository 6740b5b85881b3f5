//! Where verdicts go: [`VerdictSink`] writes verdict JSON lines to nowhere, a JSON-lines file or an
//! MCAP file with one channel [`VERDICT_TOPIC`] whose JSON schema ([`VERDICT_SCHEMA`]) Foxglove plots.
//!
//! The lines are given as text: the engine formats its verdicts, this writes them.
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
        channel: u16,
        sequence: u32,
        path: PathBuf,
    },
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
        let channel = writer
            .add_channel(schema, VERDICT_TOPIC, "json", &BTreeMap::new())
            .map_err(|e| start("write the channel", e))?;
        Ok(Self {
            out: Out::Mcap {
                writer: Box::new(writer),
                channel,
                sequence: 0,
                path: path.to_owned(),
            },
        })
    }

    /// Whether lines go anywhere (a caller may skip formatting them otherwise).
    pub fn is_open(&self) -> bool {
        !matches!(self.out, Out::None)
    }

    /// Writes one verdict line; `t_ns` is its log and publish time in an MCAP file.
    ///
    /// # Errors
    ///
    /// [`SinkError::Write`] or [`SinkError::McapWrite`].
    pub fn write(&mut self, line: &str, t_ns: u64) -> Result<(), SinkError> {
        match &mut self.out {
            Out::None => {}
            Out::Jsonl(w, path) => writeln!(w, "{line}").map_err(|problem| SinkError::Write {
                path: path.clone(),
                problem,
            })?,
            Out::Mcap {
                writer,
                channel,
                sequence,
                path,
            } => {
                let header = mcap::records::MessageHeader {
                    channel_id: *channel,
                    sequence: *sequence,
                    log_time: t_ns,
                    publish_time: t_ns,
                };
                *sequence = sequence.wrapping_add(1);
                writer
                    .write_to_known_channel(&header, line.as_bytes())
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
        sink.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .collect();
        assert_eq!(msgs.len(), 3);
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
