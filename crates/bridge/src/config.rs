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
        Self::from_toml_str(&text).map_err(|e| match e {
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
        })
    }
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
    fn sensor_names_become_key_chunks() {
        assert_eq!(chunk_of("105_DE"), "105_DE");
        assert_eq!(chunk_of("a/b*c"), "a_b_c");
        assert_eq!(chunk_of("@x"), "_x");
        assert!(valid_chunk(&chunk_of("$?#\n")));
    }
}
