//! The bridge's configuration: the `[zenoh]` and `[ros2]` sections of a TOML file — the daemon's own
//! config file can hold them (the engine accepts and ignores them), or a file of their own. Other
//! sections are left to the engine.
//!
//! ```toml
//! [zenoh]
//! mode = "peer"                         # peer | client (a client needs a router in `connect`)
//! connect = ["tcp/127.0.0.1:7447"]      # endpoints to connect to (rmw_zenoh's router by default)
//! listen = []                           # endpoints to listen on
//! robot = "robot1"                      # the fleet name: robodiag/<robot>/...
//! multicast_scouting = false            # off unless asked (rmw_zenoh's default too)
//!
//! [ros2]
//! domain_id = 0                         # ROS_DOMAIN_ID
//! namespace = ""                        # the node's namespace (topic /diagnostics stays absolute)
//! diagnostics = true                    # publish /diagnostics
//! diagnostics_period_s = 1.0            # and on every level change
//! diagnostics_on_verdict = false        # also on every verdict (the latency bench; busier)
//! input_queue = 64                      # blocks queued to the daemon (a full queue drops, counted)
//!
//! [[ros2.input]]                        # a ROS 2 topic into the daemon (any number of entries)
//! topic = "/imu"                        # the topic (absolute)
//! type = "sensor_msgs/msg/Imu"          # built in; another type needs `definition`/`definition_file`
//! sensor = "joint3"                     # the daemon's sensor (at most 31 bytes)
//! rate_hz = 1000.0                      # optional: else estimated from the header stamps
//! block_frames = 256                    # frames per sample block
//! max_message_bytes = 1048576           # a larger message is refused
//! # definition = "float64 x\n…"          # the .msg text (nested types after `MSG: pkg/Type` lines)
//! # definition_file = "Wrench.msg"      # or a file (relative to this config file)
//! # type_hash = "RIHS01_…"              # optional: the exact key (and a liveliness token); else `*`
//! [ros2.input.channels]                 # optional: field path = channel name (default: every field)
//! linear_acceleration.z = "vibration"
//! ```

use std::path::{Path, PathBuf};

use serde::Deserialize;

/// The largest config file read (the engine's: both read the same file).
pub const MAX_CONFIG_BYTES: u64 = robodiag::config::MAX_CONFIG_BYTES;

/// What is wrong with a bridge configuration.
#[derive(Debug, thiserror::Error)]
pub enum BridgeConfigError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, or an unknown field in `[zenoh]` / `[ros2]`.
    #[error("{path}: {message}")]
    Toml {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A field out of range.
    #[error("config field `{field}`: {expected}, got {got}")]
    Invalid {
        /// E.g. `zenoh.mode`.
        field: &'static str,
        /// What is allowed.
        expected: &'static str,
        /// What came.
        got: String,
    },
}

#[derive(Debug, Default, Deserialize)]
struct File {
    #[serde(default)]
    zenoh: ZenohSection,
    #[serde(default)]
    ros2: Ros2Section,
}

/// `[zenoh]` as written.
#[derive(Debug, Default, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohSection {
    /// `peer` or `client`.
    pub mode: Option<String>,
    /// Endpoints to connect to.
    pub connect: Option<Vec<String>>,
    /// Endpoints to listen on.
    pub listen: Option<Vec<String>>,
    /// The fleet name.
    pub robot: Option<String>,
    /// Multicast scouting (default off).
    pub multicast_scouting: Option<bool>,
}

/// `[ros2]` as written.
#[derive(Debug, Default, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ros2Section {
    /// ROS_DOMAIN_ID.
    pub domain_id: Option<u32>,
    /// The node's namespace.
    pub namespace: Option<String>,
    /// Publish /diagnostics.
    pub diagnostics: Option<bool>,
    /// The period of /diagnostics.
    pub diagnostics_period_s: Option<f64>,
    /// Also publish /diagnostics on every verdict.
    pub diagnostics_on_verdict: Option<bool>,
    /// Blocks queued from the ROS 2 inputs to the daemon.
    pub input_queue: Option<usize>,
    /// `[[ros2.input]]`.
    pub input: Option<Vec<InputSection>>,
}

/// One `[[ros2.input]]` as written.
#[derive(Debug, Default, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputSection {
    /// The topic.
    pub topic: Option<String>,
    /// `pkg/msg/Type`.
    #[serde(rename = "type")]
    pub type_name: Option<String>,
    /// The daemon's sensor name.
    pub sensor: Option<String>,
    /// Field path → channel name (nested tables are joined with `.`).
    pub channels: Option<toml::Table>,
    /// The sample rate.
    pub rate_hz: Option<f64>,
    /// Frames per block.
    pub block_frames: Option<usize>,
    /// Largest message taken.
    pub max_message_bytes: Option<usize>,
    /// The `.msg` definition.
    pub definition: Option<String>,
    /// A file holding it.
    pub definition_file: Option<PathBuf>,
    /// The REP-2016 type hash.
    pub type_hash: Option<String>,
}

/// Largest `max_message_bytes`.
pub const MAX_MESSAGE_BYTES: usize = 64 << 20;
/// Most `[[ros2.input]]` entries.
pub const MAX_INPUTS: usize = 64;

/// A checked `[[ros2.input]]`.
#[derive(Debug, Clone, PartialEq)]
pub struct InputConfig {
    /// The topic (absolute).
    pub topic: String,
    /// `pkg/msg/Type`.
    pub type_name: String,
    /// The daemon's sensor.
    pub sensor: String,
    /// Field path → channel name, in the channel order (sorted by path); empty: every field.
    pub channels: Vec<(String, String)>,
    /// The stated rate.
    pub rate_hz: Option<f64>,
    /// Frames per block.
    pub block_frames: usize,
    /// Largest message taken, bytes.
    pub max_message_bytes: usize,
    /// The `.msg` definition (with its nested types).
    pub definition: String,
    /// The type hash of the data key (`None`: any hash; the liveliness token then has Imu's built-in
    /// hash, or none is declared).
    pub type_hash: Option<String>,
}

/// The Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// A peer (rmw_zenoh's default).
    Peer,
    /// A client of a router.
    Client,
}

/// A checked bridge configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeConfig {
    /// Session mode.
    pub mode: Mode,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// The fleet name (a valid key chunk).
    pub robot: String,
    /// Multicast scouting.
    pub multicast_scouting: bool,
    /// ROS_DOMAIN_ID (0..=232).
    pub domain_id: u32,
    /// The node's namespace (`""` or `/name…`).
    pub namespace: String,
    /// Publish /diagnostics.
    pub diagnostics: bool,
    /// Its period, seconds.
    pub diagnostics_period_s: f64,
    /// Also on every verdict (not only on level changes).
    pub diagnostics_on_verdict: bool,
    /// `[[ros2.input]]` entries.
    pub inputs: Vec<InputConfig>,
    /// Blocks queued from the inputs to the daemon.
    pub input_queue: usize,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            mode: Mode::Peer,
            connect: vec!["tcp/127.0.0.1:7447".to_owned()],
            listen: Vec::new(),
            robot: "robot".to_owned(),
            multicast_scouting: false,
            domain_id: 0,
            namespace: String::new(),
            diagnostics: true,
            diagnostics_period_s: 1.0,
            diagnostics_on_verdict: false,
            inputs: Vec::new(),
            input_queue: 64,
        }
    }
}

/// A name that can be one chunk of a Zenoh key expression: non-empty, no `/`, no wildcard or reserved
/// character (`*`, `$`, `?`, `#`), not starting with `@` (a verbatim chunk), printable.
pub fn valid_chunk(s: &str) -> bool {
    !s.is_empty()
        && !s.starts_with('@')
        && s.chars()
            .all(|c| !c.is_control() && !matches!(c, '/' | '*' | '$' | '?' | '#'))
}

/// A sensor name as a key chunk: every character a chunk cannot hold becomes `_`.
pub fn chunk_of(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_control() || matches!(c, '/' | '*' | '$' | '?' | '#') {
                '_'
            } else {
                c
            }
        })
        .collect();
    match s.strip_prefix('@') {
        Some(rest) => format!("_{rest}"),
        None if s.is_empty() => "_".to_owned(),
        None => s,
    }
}

fn endpoints(
    field: &'static str,
    v: Option<Vec<String>>,
    d: Vec<String>,
) -> Result<Vec<String>, BridgeConfigError> {
    let v = v.unwrap_or(d);
    for e in &v {
        // Only the TCP transport is compiled in (see the workspace's zenoh features).
        if !e.starts_with("tcp/") || e.len() <= 4 {
            return Err(BridgeConfigError::Invalid {
                field,
                expected: "endpoints of the form tcp/<host>:<port> (the TCP transport is the one built in)",
                got: format!("{e:?}"),
            });
        }
    }
    Ok(v)
}

impl BridgeConfig {
    /// Reads `[zenoh]` and `[ros2]` from a TOML file (other sections are not the bridge's).
    ///
    /// # Errors
    ///
    /// [`BridgeConfigError`] naming the file or the field.
    pub fn from_toml_file(path: &Path) -> Result<Self, BridgeConfigError> {
        // The engine's bounded read: a file over the limit is refused, never parsed truncated.
        let text = robodiag::config::read_config_text(path).map_err(|e| match e {
            robodiag::config::ConfigError::Io { path, source } => {
                BridgeConfigError::Io { path, source }
            }
            other => BridgeConfigError::Toml {
                path: path.to_owned(),
                message: other.to_string(),
            },
        })?;
        Self::from_toml_str_in(&text, path.parent()).map_err(|e| match e {
            BridgeConfigError::Toml { message, .. } => BridgeConfigError::Toml {
                path: path.to_owned(),
                message,
            },
            other => other,
        })
    }

    /// Parses and checks TOML text.
    ///
    /// # Errors
    ///
    /// [`BridgeConfigError`] naming the field.
    pub fn from_toml_str(text: &str) -> Result<Self, BridgeConfigError> {
        Self::from_toml_str_in(text, None)
    }

    /// [`Self::from_toml_str`] with `definition_file`s relative to `base`.
    fn from_toml_str_in(text: &str, base: Option<&Path>) -> Result<Self, BridgeConfigError> {
        let f: File = toml::from_str(text).map_err(|e| BridgeConfigError::Toml {
            path: PathBuf::from("<config>"),
            message: e.to_string().replace('\n', " "),
        })?;
        let d = Self::default();
        let z = f.zenoh;
        let r = f.ros2;
        let mode = match z.mode.as_deref() {
            None | Some("peer") => Mode::Peer,
            Some("client") => Mode::Client,
            Some(other) => {
                return Err(BridgeConfigError::Invalid {
                    field: "zenoh.mode",
                    expected: "peer or client",
                    got: format!("{other:?}"),
                });
            }
        };
        let connect = endpoints("zenoh.connect", z.connect, d.connect)?;
        let listen = endpoints("zenoh.listen", z.listen, d.listen)?;
        if mode == Mode::Client && connect.is_empty() {
            return Err(BridgeConfigError::Invalid {
                field: "zenoh.connect",
                expected: "at least one router endpoint in client mode",
                got: "none".to_owned(),
            });
        }
        let robot = z.robot.unwrap_or(d.robot);
        if !valid_chunk(&robot) {
            return Err(BridgeConfigError::Invalid {
                field: "zenoh.robot",
                expected: "a name without '/', '*', '$', '?', '#' or control characters, not starting with '@'",
                got: format!("{robot:?}"),
            });
        }
        let domain_id = r.domain_id.unwrap_or(0);
        if domain_id > 232 {
            return Err(BridgeConfigError::Invalid {
                field: "ros2.domain_id",
                expected: "a ROS domain id in 0..=232",
                got: domain_id.to_string(),
            });
        }
        let namespace = r.namespace.unwrap_or_default();
        if !(namespace.is_empty()
            || (namespace.starts_with('/')
                && namespace[1..].split('/').all(|p| {
                    !p.is_empty() && p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                })))
        {
            return Err(BridgeConfigError::Invalid {
                field: "ros2.namespace",
                expected: "empty or /name[/name…] of letters, digits and underscores",
                got: format!("{namespace:?}"),
            });
        }
        let period = r.diagnostics_period_s.unwrap_or(1.0);
        if !(period.is_finite() && (0.01..=3600.0).contains(&period)) {
            return Err(BridgeConfigError::Invalid {
                field: "ros2.diagnostics_period_s",
                expected: "seconds in 0.01..=3600",
                got: period.to_string(),
            });
        }
        Ok(Self {
            mode,
            connect,
            listen,
            robot,
            multicast_scouting: z.multicast_scouting.unwrap_or(false),
            domain_id,
            namespace,
            diagnostics: r.diagnostics.unwrap_or(true),
            diagnostics_period_s: period,
            diagnostics_on_verdict: r.diagnostics_on_verdict.unwrap_or(false),
            inputs: inputs(r.input.unwrap_or_default(), base)?,
            input_queue: match r.input_queue.unwrap_or(64) {
                n @ 1..=65_536 => n,
                n => {
                    return Err(BridgeConfigError::Invalid {
                        field: "ros2.input_queue",
                        expected: "blocks in 1..=65536",
                        got: n.to_string(),
                    });
                }
            },
        })
    }
}

fn invalid(
    field: &'static str,
    expected: &'static str,
    got: impl std::fmt::Debug,
) -> BridgeConfigError {
    BridgeConfigError::Invalid {
        field,
        expected,
        got: format!("{got:?}"),
    }
}

/// Field paths of a `channels` table: nested tables (`linear_acceleration.z = …` unquoted) joined with
/// `.`.
fn flatten(
    prefix: &str,
    t: &toml::Table,
    out: &mut Vec<(String, String)>,
) -> Result<(), BridgeConfigError> {
    for (k, v) in t {
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::String(name) => out.push((path, name.clone())),
            toml::Value::Table(inner) => flatten(&path, inner, out)?,
            other => {
                return Err(invalid(
                    "ros2.input.channels",
                    "field path = \"channel name\" strings",
                    format!("{path} = {other}"),
                ));
            }
        }
    }
    Ok(())
}

fn inputs(
    v: Vec<InputSection>,
    base: Option<&Path>,
) -> Result<Vec<InputConfig>, BridgeConfigError> {
    use robodiag_edge_daemon::wire;
    if v.len() > MAX_INPUTS {
        return Err(invalid("ros2.input", "at most 64 entries", v.len()));
    }
    let mut out: Vec<InputConfig> = Vec::new();
    for e in v {
        let topic = e
            .topic
            .ok_or_else(|| invalid("ros2.input.topic", "a topic name", "none"))?;
        if !(topic.starts_with('/')
            && topic[1..]
                .split('/')
                .all(|p| !p.is_empty() && p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')))
        {
            return Err(invalid(
                "ros2.input.topic",
                "/name[/name…] of letters, digits and underscores",
                topic,
            ));
        }
        let type_name = e
            .type_name
            .ok_or_else(|| invalid("ros2.input.type", "a message type pkg/msg/Type", "none"))?;
        let parts: Vec<&str> = type_name.split('/').collect();
        if !(parts.len() == 3
            && parts
                .iter()
                .all(|p| !p.is_empty() && p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')))
        {
            return Err(invalid(
                "ros2.input.type",
                "a message type pkg/msg/Type",
                type_name,
            ));
        }
        let sensor = e
            .sensor
            .ok_or_else(|| invalid("ros2.input.sensor", "the daemon's sensor name", "none"))?;
        let mut b = [0u8; wire::NAME_LEN];
        if wire::encode_name(&sensor, &mut b).is_err() || !valid_chunk(&sensor) {
            return Err(invalid(
                "ros2.input.sensor",
                "a sensor name of at most 31 bytes without '/', '*', '$', '?', '#' or control characters",
                sensor,
            ));
        }
        if out.iter().any(|o| o.sensor == sensor || o.topic == topic) {
            return Err(invalid(
                "ros2.input",
                "one entry per topic and per sensor",
                format!("{topic} → {sensor}"),
            ));
        }
        let mut channels = Vec::new();
        if let Some(t) = &e.channels {
            flatten("", t, &mut channels)?;
        }
        channels.sort();
        if channels.len() > wire::MAX_CHANNELS {
            return Err(invalid(
                "ros2.input.channels",
                "at most 8 channels (a sample block's)",
                channels.len(),
            ));
        }
        for (_, name) in &channels {
            if !robodiag::channels::valid_name(name) {
                return Err(invalid(
                    "ros2.input.channels",
                    "channel names without commas or control characters",
                    name,
                ));
            }
        }
        let joined =
            channels.iter().map(|(_, n)| n.len()).sum::<usize>() + channels.len().saturating_sub(1);
        if joined > wire::CHANNEL_NAMES_LEN {
            return Err(invalid(
                "ros2.input.channels",
                "channel names of at most 128 bytes joined",
                joined,
            ));
        }
        if let Some(r) = e.rate_hz
            && !(r.is_finite() && r > 0.0 && r <= 10e6)
        {
            return Err(invalid("ros2.input.rate_hz", "a rate in Hz in (0, 1e7]", r));
        }
        let block_frames = e.block_frames.unwrap_or(256);
        if !(1..=wire::BLOCK_CAPACITY).contains(&block_frames) {
            return Err(invalid(
                "ros2.input.block_frames",
                "frames in 1..=4096",
                block_frames,
            ));
        }
        let max_message_bytes = e.max_message_bytes.unwrap_or(1 << 20);
        if !(4..=MAX_MESSAGE_BYTES).contains(&max_message_bytes) {
            return Err(invalid(
                "ros2.input.max_message_bytes",
                "bytes in 4..=67108864",
                max_message_bytes,
            ));
        }
        let definition = match (e.definition, e.definition_file) {
            (Some(_), Some(_)) => {
                return Err(invalid(
                    "ros2.input.definition",
                    "definition or definition_file, not both",
                    type_name,
                ));
            }
            (Some(d), None) => d,
            (None, Some(f)) => {
                let path = match base {
                    Some(b) if f.is_relative() => b.join(&f),
                    _ => f,
                };
                robodiag::config::read_config_text(&path).map_err(|err| {
                    BridgeConfigError::Toml {
                        path: path.clone(),
                        message: format!("ros2.input.definition_file: {err}"),
                    }
                })?
            }
            (None, None) if type_name == robodiag_io::log::cdr_imu::IMU_SCHEMA_NAME => {
                robodiag_io::log::cdr_imu::IMU_SCHEMA_TEXT.to_owned()
            }
            (None, None) => {
                return Err(invalid(
                    "ros2.input.definition",
                    "the message definition (`definition` or `definition_file`): only sensor_msgs/msg/Imu is built in",
                    type_name,
                ));
            }
        };
        let plan = robodiag_io::log::ros2::Ros2ChannelPlan::new(&type_name, &definition).map_err(
            |err| BridgeConfigError::Invalid {
                field: "ros2.input.definition",
                expected: "a .msg definition robodiag can decode",
                got: err.to_string(),
            },
        )?;
        if plan.header.is_none()
            && plan.mode == robodiag_io::log::ros2::Ros2Mode::Frames
            && e.rate_hz.is_none()
        {
            return Err(invalid(
                "ros2.input.rate_hz",
                "a rate: the type has no std_msgs/Header stamp to estimate it from",
                type_name,
            ));
        }
        let type_hash = match e.type_hash {
            Some(h) => {
                if !(h.starts_with("RIHS01_")
                    && h.len() == 71
                    && h[7..].chars().all(|c| c.is_ascii_hexdigit()))
                {
                    return Err(invalid(
                        "ros2.input.type_hash",
                        "RIHS01_ and 64 hex digits",
                        h,
                    ));
                }
                Some(h)
            }
            None => None,
        };
        out.push(InputConfig {
            topic,
            type_name,
            sensor,
            channels,
            rate_hz: e.rate_hz,
            block_frames,
            max_message_bytes,
            definition,
            type_hash,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_ignores_the_engine_sections() {
        let c = BridgeConfig::from_toml_str(
            "[default_sensor]\nbundle = \"x\"\n[alarm]\nraise = 2\n[zenoh]\nmode = \"client\"\nconnect = [\"tcp/127.0.0.1:7448\"]\nrobot = \"rover-3\"\n[ros2]\ndomain_id = 7\ndiagnostics_period_s = 0.5\n",
        )
        .unwrap();
        assert_eq!(c.mode, Mode::Client);
        assert_eq!(c.robot, "rover-3");
        assert_eq!(c.domain_id, 7);
        assert_eq!(c.diagnostics_period_s, 0.5);
        assert_eq!(
            BridgeConfig::from_toml_str("").unwrap(),
            BridgeConfig::default()
        );
    }

    #[test]
    fn a_file_over_the_limit_is_refused_not_parsed_truncated() {
        let dir = std::env::temp_dir().join(format!("robodiag-bridge-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let big = dir.join("big.toml");
        // A valid first line, then comments past the limit: a truncating reader would accept it.
        let mut text = String::from("[zenoh]\nrobot = \"r\"\n");
        while (text.len() as u64) <= MAX_CONFIG_BYTES {
            text.push_str("# padding padding padding padding padding padding padding padding\n");
        }
        std::fs::write(&big, &text).unwrap();
        let err = BridgeConfig::from_toml_file(&big).unwrap_err().to_string();
        assert!(err.contains("at most") && err.contains("big.toml"), "{err}");
        let missing = BridgeConfig::from_toml_file(&dir.join("missing.toml")).unwrap_err();
        assert!(matches!(missing, BridgeConfigError::Io { .. }), "{missing}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn errors_name_the_field() {
        for (text, field) in [
            ("[zenoh]\nmode = \"router\"", "zenoh.mode"),
            ("[zenoh]\nconnect = [\"udp/1.2.3.4:5\"]", "zenoh.connect"),
            ("[zenoh]\nmode = \"client\"\nconnect = []", "zenoh.connect"),
            ("[zenoh]\nrobot = \"a/b\"", "zenoh.robot"),
            ("[zenoh]\nrobot = \"*\"", "zenoh.robot"),
            ("[ros2]\ndomain_id = 300", "ros2.domain_id"),
            ("[ros2]\nnamespace = \"no-slash\"", "ros2.namespace"),
            (
                "[ros2]\ndiagnostics_period_s = 0.0",
                "ros2.diagnostics_period_s",
            ),
            ("[ros2]\ndomain = 1", "domain"),
        ] {
            let e = BridgeConfig::from_toml_str(text).unwrap_err();
            assert!(e.to_string().contains(field), "{text}: {e}");
        }
    }

    #[test]
    fn ros2_inputs_are_checked() {
        let head =
            "[[ros2.input]]\ntopic = \"/imu\"\ntype = \"sensor_msgs/msg/Imu\"\nsensor = \"j3\"\n";
        let c = BridgeConfig::from_toml_str(&format!(
            "{head}rate_hz = 800.0\n[ros2.input.channels]\nlinear_acceleration.z = \"vibration\"\n\"angular_velocity.x\" = \"g\"\n"
        ))
        .unwrap();
        let i = &c.inputs[0];
        assert_eq!(
            i.channels,
            [
                ("angular_velocity.x".to_owned(), "g".to_owned()),
                ("linear_acceleration.z".to_owned(), "vibration".to_owned())
            ]
        );
        assert_eq!(i.rate_hz, Some(800.0));
        assert!(
            i.definition.contains("MSG: geometry_msgs/Vector3"),
            "Imu is built in"
        );
        for (extra, field) in [
            ("rate_hz = -1.0\n", "ros2.input.rate_hz"),
            ("block_frames = 0\n", "ros2.input.block_frames"),
            ("max_message_bytes = 1\n", "ros2.input.max_message_bytes"),
            ("type_hash = \"RIHS01_zz\"\n", "ros2.input.type_hash"),
            ("frequency = 3\n", "frequency"),
            (
                "[ros2.input.channels]\nlinear_acceleration.z = 3\n",
                "ros2.input.channels",
            ),
            (
                "[ros2.input.channels]\n\"a\" = \"x,y\"\n",
                "ros2.input.channels",
            ),
        ] {
            let e = BridgeConfig::from_toml_str(&format!("{head}{extra}")).unwrap_err();
            assert!(e.to_string().contains(field), "{extra}: {e}");
        }
        for (text, field) in [
            (
                "[[ros2.input]]\ntype = \"a/msg/B\"\nsensor = \"s\"\n",
                "ros2.input.topic",
            ),
            (
                "[[ros2.input]]\ntopic = \"imu\"\ntype = \"a/msg/B\"\nsensor = \"s\"\n",
                "ros2.input.topic",
            ),
            (
                "[[ros2.input]]\ntopic = \"/x\"\ntype = \"Imu\"\nsensor = \"s\"\n",
                "ros2.input.type",
            ),
            (
                "[[ros2.input]]\ntopic = \"/x\"\ntype = \"a/msg/B\"\nsensor = \"s\"\n",
                "ros2.input.definition",
            ),
            (
                "[[ros2.input]]\ntopic = \"/x\"\ntype = \"a/msg/B\"\nsensor = \"s\"\ndefinition = \"float33 x\"\n",
                "float33",
            ),
            (
                "[[ros2.input]]\ntopic = \"/x\"\ntype = \"a/msg/B\"\nsensor = \"s\"\ndefinition = \"float64 x\"\n",
                "no std_msgs/Header",
            ),
            (
                "[[ros2.input]]\ntopic = \"/x\"\ntype = \"a/msg/B\"\nsensor = \"a_sensor_name_longer_than_31_bytes\"\n",
                "ros2.input.sensor",
            ),
            (
                "[[ros2.input]]\ntopic = \"/x\"\ntype = \"a/msg/B\"\nsensor = \"s\"\ndefinition_file = \"/nonexistent/B.msg\"\n",
                "definition_file",
            ),
            ("[ros2]\ninput_queue = 0\n", "ros2.input_queue"),
        ] {
            let e = BridgeConfig::from_toml_str(text).unwrap_err();
            assert!(e.to_string().contains(field), "{text}: {e}");
        }
        let twice = format!("{head}rate_hz = 1.0\n{head}rate_hz = 1.0\n");
        let e = BridgeConfig::from_toml_str(&twice).unwrap_err();
        assert!(e.to_string().contains("one entry per topic"), "{e}");
    }

    #[test]
    fn sensor_names_become_key_chunks() {
        assert_eq!(chunk_of("105_DE"), "105_DE");
        assert_eq!(chunk_of("a/b*c"), "a_b_c");
        assert_eq!(chunk_of("@x"), "_x");
        assert!(valid_chunk(&chunk_of("$?#\n")));
    }
}
