//! Channels by name: which of a sensor's channels feeds each channel a pipeline reads.
//!
//! A pipeline names the channels it reads (`vibration`, or `x y z` …); a sensor publishes frames whose
//! channels have names too (`DE`, `linear_acceleration.z`, …). [`resolve_channels`] matches them, the
//! same way in `robodiag features`, `robodiag replay` and the daemon, so a model trained on one channel
//! order runs on a sensor that publishes another:
//!
//! 1. a [`ChannelMap`] renames pipeline channels to sensor channels (`vibration=linear_acceleration.z`,
//!    from `--channel-map` or a config's `channels = { … }`);
//! 2. every pipeline channel (after renaming) is looked up by name among the sensor's channels;
//! 3. a one-channel pipeline on a one-channel sensor takes that channel whatever its name (there is
//!    nothing to confuse: a CWRU recording's `DE` feeds `vibration`), unless the map names another;
//! 4. anything else that does not match is a [`ChannelError`] naming the sensor, the channel sought and
//!    the channels the sensor has. Position is never guessed for several channels.
//!
//! A publisher that sends no names (an empty name list) gets rule 3 only, or the config's explicit
//! `channel = N` (the pipeline's channels are then taken from position `N` on, in order).
//!
//! ```
//! use robodiag::channels::{resolve_channels, ChannelMap};
//! let pipeline = ["x".to_owned(), "y".to_owned()];
//! let mut out = [0usize; 8];
//! // The sensor publishes y before x: matched by name, not position.
//! resolve_channels("arm", &pipeline, &ChannelMap::default(), None, "y,x,z", 3, &mut out).unwrap();
//! assert_eq!(&out[..2], &[1, 0]);
//! // A one-channel pipeline on an Imu: say which field feeds it.
//! let map: ChannelMap = "vibration=linear_acceleration.z".parse().unwrap();
//! let imu = "linear_acceleration.x,linear_acceleration.y,linear_acceleration.z";
//! resolve_channels("imu", &["vibration".to_owned()], &map, None, imu, 3, &mut out).unwrap();
//! assert_eq!(out[0], 2);
//! ```

use std::fmt;
use std::str::FromStr;

/// Renames pipeline channels to sensor channels: `(pipeline channel, sensor channel)` pairs.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ChannelMap {
    pairs: Vec<(String, String)>,
}

/// A `--channel-map` entry or a config's `channels` table that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ChannelMapError {
    /// Not `PIPELINE=SENSOR` with both names non-empty.
    #[error("channel map entry {entry:?}: expected PIPELINE_CHANNEL=SENSOR_CHANNEL")]
    Syntax {
        /// The entry given.
        entry: String,
    },
    /// A pipeline channel renamed twice.
    #[error("channel map renames pipeline channel {channel:?} twice")]
    Duplicate {
        /// The pipeline channel.
        channel: String,
    },
    /// A name with a comma or a control character (names travel comma-joined).
    #[error("channel map: {name:?} is not a channel name (no commas or control characters)")]
    BadName {
        /// The name.
        name: String,
    },
}

impl ChannelMap {
    /// A map from `(pipeline channel, sensor channel)` pairs.
    ///
    /// # Errors
    ///
    /// [`ChannelMapError`] for an empty or malformed name, or a pipeline channel given twice.
    pub fn from_pairs<I, A, B>(pairs: I) -> Result<Self, ChannelMapError>
    where
        I: IntoIterator<Item = (A, B)>,
        A: Into<String>,
        B: Into<String>,
    {
        let mut map = ChannelMap::default();
        for (a, b) in pairs {
            map.insert(a.into(), b.into())?;
        }
        Ok(map)
    }

    /// Adds one renaming.
    ///
    /// # Errors
    ///
    /// [`ChannelMapError`] for a bad name or a pipeline channel already renamed.
    pub fn insert(&mut self, pipeline: String, sensor: String) -> Result<(), ChannelMapError> {
        for name in [&pipeline, &sensor] {
            if !valid_name(name) {
                return Err(ChannelMapError::BadName { name: name.clone() });
            }
        }
        if self.pairs.iter().any(|(p, _)| *p == pipeline) {
            return Err(ChannelMapError::Duplicate { channel: pipeline });
        }
        self.pairs.push((pipeline, sensor));
        Ok(())
    }

    /// Adds every renaming of `other` that this map does not already have (entries of `self` win).
    pub fn extend_missing(&mut self, other: &ChannelMap) {
        for (p, s) in &other.pairs {
            if !self.pairs.iter().any(|(q, _)| q == p) {
                self.pairs.push((p.clone(), s.clone()));
            }
        }
    }

    /// The sensor channel that feeds pipeline channel `pipeline`, if renamed.
    pub fn get(&self, pipeline: &str) -> Option<&str> {
        self.pairs
            .iter()
            .find(|(p, _)| p == pipeline)
            .map(|(_, s)| s.as_str())
    }

    /// No renaming at all.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// The pairs, in the order given.
    pub fn pairs(&self) -> &[(String, String)] {
        &self.pairs
    }
}

impl FromStr for ChannelMap {
    type Err = ChannelMapError;

    /// One or more `PIPELINE=SENSOR` entries separated by `;` (one `--channel-map` value).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut map = ChannelMap::default();
        for entry in s.split(';').filter(|e| !e.trim().is_empty()) {
            let (a, b) = entry
                .split_once('=')
                .map(|(a, b)| (a.trim(), b.trim()))
                .filter(|(a, b)| !a.is_empty() && !b.is_empty())
                .ok_or_else(|| ChannelMapError::Syntax {
                    entry: entry.to_owned(),
                })?;
            map.insert(a.to_owned(), b.to_owned())?;
        }
        if map.is_empty() {
            return Err(ChannelMapError::Syntax {
                entry: s.to_owned(),
            });
        }
        Ok(map)
    }
}

impl fmt::Display for ChannelMap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, (p, s)) in self.pairs.iter().enumerate() {
            if i > 0 {
                f.write_str(";")?;
            }
            write!(f, "{p}={s}")?;
        }
        Ok(())
    }
}

/// Whether `name` can be a channel name: non-empty, no comma, no control character.
pub fn valid_name(name: &str) -> bool {
    !name.is_empty() && !name.chars().any(|c| c == ',' || c.is_control())
}

/// Why a sensor's channels cannot feed a pipeline.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ChannelError {
    /// The channel a pipeline channel needs is not among the sensor's.
    #[error(
        "sensor {sensor}: no channel {wanted:?}{renamed} (the pipeline reads {pipeline:?}); the sensor has {available}{hint}",
        renamed = if wanted == pipeline_channel { String::new() } else { format!(" (mapped from pipeline channel {pipeline_channel:?})") },
        pipeline = pipeline_channel,
        hint = if wanted == pipeline_channel { format!("; map one with --channel-map {pipeline_channel}=CHANNEL or channels = {{ {pipeline_channel} = \"CHANNEL\" }}") } else { String::new() },
    )]
    Missing {
        /// The sensor.
        sensor: String,
        /// The pipeline channel.
        pipeline_channel: String,
        /// The sensor channel sought (the pipeline channel, or what the map renames it to).
        wanted: String,
        /// The sensor's channels, comma-separated (or "no names").
        available: String,
    },
    /// The sensor publishes no channel names and the pipeline reads several channels (or a map names
    /// one): nothing says which is which.
    #[error(
        "sensor {sensor}: its {n_channels} channels carry no names, and the pipeline reads {pipeline}; name the channels where they are published, or set channel = N (the pipeline's channels are then taken in order from position N)"
    )]
    Unnamed {
        /// The sensor.
        sensor: String,
        /// The pipeline's channels, comma-separated.
        pipeline: String,
        /// Channels the sensor has.
        n_channels: usize,
    },
    /// `channel = N` points past the sensor's channels.
    #[error(
        "sensor {sensor}: channel = {first} with {needed} pipeline channel(s) needs {} channels, the sensor has {n_channels}",
        first + needed
    )]
    Position {
        /// The sensor.
        sensor: String,
        /// The configured first channel.
        first: usize,
        /// Channels the pipeline reads.
        needed: usize,
        /// Channels the sensor has.
        n_channels: usize,
    },
    /// The same sensor channel would feed two pipeline channels.
    #[error("sensor {sensor}: channel {channel:?} would feed two pipeline channels")]
    Twice {
        /// The sensor.
        sensor: String,
        /// The sensor channel.
        channel: String,
    },
}

/// For each pipeline channel, the index among the sensor's channels that feeds it, into
/// `out[..pipeline.len()]`. `names` is the sensor's channel names joined with commas (empty: unnamed);
/// `n_channels` its channel count; `position` the config's explicit `channel = N`, if any. No
/// allocation unless it fails.
///
/// # Errors
///
/// [`ChannelError`] when a channel is missing, the sensor is unnamed and nothing is unambiguous, or
/// the position is out of range.
///
/// # Panics
///
/// If `out` is shorter than `pipeline` (a caller bug).
pub fn resolve_channels(
    sensor: &str,
    pipeline: &[String],
    map: &ChannelMap,
    position: Option<usize>,
    names: &str,
    n_channels: usize,
    out: &mut [usize],
) -> Result<(), ChannelError> {
    let needed = pipeline.len();
    if let Some(first) = position {
        if first.saturating_add(needed) > n_channels {
            return Err(ChannelError::Position {
                sensor: sensor.to_owned(),
                first,
                needed,
                n_channels,
            });
        }
        for (k, o) in out[..needed].iter_mut().enumerate() {
            *o = first + k;
        }
        return Ok(());
    }
    let single = needed == 1 && n_channels == 1 && map.get(&pipeline[0]).is_none();
    if names.is_empty() {
        if single {
            out[0] = 0;
            return Ok(());
        }
        return Err(ChannelError::Unnamed {
            sensor: sensor.to_owned(),
            pipeline: pipeline.join(","),
            n_channels,
        });
    }
    for (k, p) in pipeline.iter().enumerate() {
        let wanted = map.get(p).unwrap_or(p);
        match names.split(',').position(|n| n == wanted) {
            Some(i) if i < n_channels => out[k] = i,
            _ if single => out[k] = 0,
            _ => {
                return Err(ChannelError::Missing {
                    sensor: sensor.to_owned(),
                    pipeline_channel: p.clone(),
                    wanted: wanted.to_owned(),
                    available: names.replace(',', ", "),
                });
            }
        }
        if out[..k].contains(&out[k]) {
            return Err(ChannelError::Twice {
                sensor: sensor.to_owned(),
                channel: wanted.to_owned(),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn by_name_in_any_order() {
        let mut out = [9; 8];
        let p = names(&["a", "b", "c"]);
        resolve_channels("s", &p, &ChannelMap::default(), None, "c,a,b", 3, &mut out).unwrap();
        assert_eq!(&out[..3], &[1, 2, 0]);
    }

    #[test]
    fn one_channel_takes_the_only_one_unless_mapped_elsewhere() {
        let mut out = [9; 8];
        let p = names(&["vibration"]);
        resolve_channels("s", &p, &ChannelMap::default(), None, "DE", 1, &mut out).unwrap();
        assert_eq!(out[0], 0);
        resolve_channels("s", &p, &ChannelMap::default(), None, "", 1, &mut out).unwrap();
        assert_eq!(out[0], 0);
        let map: ChannelMap = "vibration=FE".parse().unwrap();
        let e = resolve_channels("s", &p, &map, None, "DE", 1, &mut out).unwrap_err();
        assert!(matches!(e, ChannelError::Missing { .. }), "{e}");
    }

    #[test]
    fn a_missing_channel_names_sensor_channel_and_what_it_has() {
        let mut out = [0; 8];
        let p = names(&["vibration"]);
        let e = resolve_channels(
            "imu",
            &p,
            &ChannelMap::default(),
            None,
            "ax,ay,az",
            3,
            &mut out,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("imu") && e.contains("\"vibration\"") && e.contains("ax, ay, az"),
            "{e}"
        );
        assert!(e.contains("--channel-map vibration="), "{e}");
    }

    #[test]
    fn several_unnamed_channels_are_never_taken_by_position() {
        let mut out = [0; 8];
        let p = names(&["x", "y"]);
        let e = resolve_channels("s", &p, &ChannelMap::default(), None, "", 2, &mut out);
        assert!(matches!(e, Err(ChannelError::Unnamed { .. })));
        resolve_channels("s", &p, &ChannelMap::default(), Some(1), "", 3, &mut out).unwrap();
        assert_eq!(&out[..2], &[1, 2]);
        let e = resolve_channels("s", &p, &ChannelMap::default(), Some(2), "", 3, &mut out);
        assert!(matches!(e, Err(ChannelError::Position { .. })));
    }

    #[test]
    fn map_parsing() {
        let m: ChannelMap = "a=b; c = d".parse().unwrap();
        assert_eq!(m.get("a"), Some("b"));
        assert_eq!(m.get("c"), Some("d"));
        assert_eq!(m.to_string(), "a=b;c=d");
        assert!("a".parse::<ChannelMap>().is_err());
        assert!("=b".parse::<ChannelMap>().is_err());
        assert!("a=b;a=c".parse::<ChannelMap>().is_err());
        assert!("a=b,c".parse::<ChannelMap>().is_err());
        let mut out = [0; 8];
        let p = names(&["x", "y"]);
        let m: ChannelMap = "x=z;y=z".parse().unwrap();
        let e = resolve_channels("s", &p, &m, None, "z,w", 2, &mut out);
        assert!(matches!(e, Err(ChannelError::Twice { .. })));
    }
}
