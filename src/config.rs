//! Engine configuration: sensors, their pipelines and model bundles, fusion and decision settings.
//!
//! A config is read from TOML (or built in) into [`EngineConfigFile`], then validated into an
//! [`EngineConfig`] whose every field has been checked; an invalid file gives one [`ConfigError`] naming
//! the field.
//!
//! ```toml
//! [engine]
//! max_sensors = 64          # sensors beyond this are refused and counted
//!
//! [default_sensor]          # applies to every sensor that publishes and has no [[sensor]] entry
//! bundle = "models/default" # relative paths are relative to the config file
//! # channels are matched to the pipeline's by name; rename them where they differ:
//! channels = { vibration = "linear_acceleration.z" }
//! # channel = 0             # or, for a publisher that names no channels: the first one's position
//!
//! [[sensor]]
//! name = "joint3"
//! bundle = "models/default"
//! group = "joint3-bearing"  # sensors of one group fuse their evidence (e.g. drive end + fan end)
//! # The monitored bearing and its shaft speed: envelope analysis at the bearing's defect frequencies
//! # becomes evidence fused with the bundle's models (which need a taxonomy), or alone without a bundle.
//! bearing = { balls = 9, ball_diameter = 7.94, pitch_diameter = 39.04, contact_angle_deg = 0.0 }
//! rpm = 1797
//! rpm_search = 0.04         # the nominal rpm refined to the shaft harmonics within ±4 % (0: as given)
//! physics_average_windows = 4  # defect lines also sought in the mean SES of the last 4 windows (1: off)
//! physics_thresholds_db = [3.1, 4.2, 3.3, 4.0]  # fitted on healthy windows (replay --calibrate-physics)
//! physics_decides_component = true             # a detected defect decides the component (default)
//! # physics_normal_without_baseline = false    # a line-free window is health only with fitted thresholds
//! speed_channel = "speed_rpm"                  # the shaft speed per sample: order tracking (optional)
//! speed_unit = "rpm"                           # rpm | hz | rad_s | pulses (a tachometer)
//! # speed_pulses_per_rev = 1                   # with speed_unit = "pulses"
//!
//! [fusion]                  # every field optional: the bundle's settings apply otherwise
//! rule = "improved"         # dempster | improved | murphy | deng | yager | voting | auto
//! conflict_threshold = 0.7  # for rule = "auto": Dempster below it, improved above
//! temporal_window = 3       # windows of one sensor fused together
//! min_belief = 0.5
//! max_uncertainty = 0.5
//! min_margin = 0.1
//! models = ["dbn"]          # use only these models of the bundle (default: all)
//! healthy_baseline = true   # refuse a healthy verdict for windows far from the bundle's healthy
//!                           # baseline (when the bundle has one; default true)
//! max_evidence_age_s = 2.0  # another member's (group sensor's, second bundle's) newest evidence is
//!                           # fused only if at most this much older than the window (else dropped, counted)
//!
//! [resample]
//! mode = "auto"             # auto: decimate integer-multiple rates with an anti-aliasing FIR; off: refuse
//!
//! [alarm]                   # per-sensor levels OK/WARN/ERROR/STALE (see `robodiag::alarm`); defaults shown
//! raise = 3                 # consecutive windows above the level that raise it
//! clear = 5                 # consecutive windows below the level that lower it
//! stale_after_s = 5.0       # sample time without a window: STALE
//! healthy = ["normal"]      # class or component names that are healthy
//! error_min_belief = 0.5    # a decided fault with this belief is ERROR, below it WARN
//! warn_conflict = 0.9       # a healthy decision with more conflict is WARN
//! warn_uncertainty = 0.5    # a healthy decision with more mass on Θ is WARN
//! undecided = "warn"        # the level of an undecided window: ok | warn | error
//! failed = "warn"           # the level of a failed window: ok | warn | error
//! ```
//!
//! `[zenoh]` and `[ros2]` belong to the network bridge (`robodiag-bridge`), which reads the same file:
//! the engine accepts them and leaves them alone.

use std::path::{Path, PathBuf};

use robodiag_fusion::RuleChoice;

use robodiag_features::bearing::BearingGeometry;

use crate::alarm::{AlarmLevel, AlarmOptions};
use crate::channels::ChannelMap;
use serde::Deserialize;

/// What is wrong with a configuration. Every variant names the field.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The config file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The TOML could not be parsed or has unknown fields.
    #[error("{path}: {message}")]
    Toml {
        /// The config file.
        path: PathBuf,
        /// The parser's message (names the key and line).
        message: String,
    },
    /// The file is larger than [`MAX_CONFIG_BYTES`].
    #[error("{path}: a config file is at most {max} bytes; this one is larger")]
    TooLarge {
        /// The config file.
        path: PathBuf,
        /// The limit.
        max: u64,
    },
    /// A field has a value outside its range.
    #[error("config field `{field}`: {expected}, got {got}")]
    Invalid {
        /// The field, e.g. `fusion.min_belief`.
        field: String,
        /// What is allowed.
        expected: &'static str,
        /// What was given.
        got: String,
    },
}

/// The largest engine config file read (4 MiB; a config is a few kilobytes).
pub const MAX_CONFIG_BYTES: u64 = 4 << 20;

/// The TOML file as written (all fields optional where the engine has a default).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EngineConfigFile {
    /// `[engine]`.
    #[serde(default)]
    pub engine: EngineSection,
    /// `[default_sensor]`.
    pub default_sensor: Option<SensorSection>,
    /// `[[sensor]]` entries.
    #[serde(default)]
    pub sensor: Vec<SensorSection>,
    /// `[fusion]`.
    #[serde(default)]
    pub fusion: FusionSection,
    /// `[resample]`.
    #[serde(default)]
    pub resample: ResampleSection,
    /// `[alarm]`.
    #[serde(default)]
    pub alarm: AlarmSection,
    /// `[zenoh]`: the network bridge's (`robodiag-bridge`); not read by the engine.
    pub zenoh: Option<toml::Table>,
    /// `[ros2]`: the network bridge's (`robodiag-bridge`); not read by the engine.
    pub ros2: Option<toml::Table>,
}

/// `[alarm]` (every field optional; see [`crate::alarm::AlarmOptions`] for the defaults).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlarmSection {
    /// Consecutive windows above the level that raise it.
    pub raise: Option<u32>,
    /// Consecutive windows below the level that lower it.
    pub clear: Option<u32>,
    /// Seconds of sample time without a window after which a sensor is STALE.
    pub stale_after_s: Option<f64>,
    /// Class or component names that are healthy.
    pub healthy: Option<Vec<String>>,
    /// A decided fault with at least this belief is ERROR.
    pub error_min_belief: Option<f64>,
    /// A healthy decision with more conflict is WARN.
    pub warn_conflict: Option<f64>,
    /// A healthy decision with more mass on Θ is WARN.
    pub warn_uncertainty: Option<f64>,
    /// The level of an undecided window (`ok`, `warn`, `error`).
    pub undecided: Option<String>,
    /// The level of a failed window (`ok`, `warn`, `error`).
    pub failed: Option<String>,
}

/// `[engine]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EngineSection {
    /// Most sensors the engine keeps state for.
    pub max_sensors: Option<usize>,
}

/// `[default_sensor]` and `[[sensor]]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSection {
    /// Sensor name (required in `[[sensor]]`, not allowed in `[default_sensor]`).
    pub name: Option<String>,
    /// Model bundle directory.
    pub bundle: Option<PathBuf>,
    /// Several bundles for this sensor (instead of `bundle`), fused: the first one's windows give the
    /// verdicts, fusing the newest evidence of the others (each with its own pipeline, window and hop);
    /// another bundle's classes must all be classes of the first (by name).
    pub bundles: Option<Vec<PathBuf>>,
    /// Position of the first pipeline channel within the sensor's frames, for publishers that name no
    /// channels (channels are matched by name otherwise).
    pub channel: Option<usize>,
    /// Pipeline channel → sensor channel renamings, e.g. `{ vibration = "linear_acceleration.z" }`.
    pub channels: Option<std::collections::BTreeMap<String, String>>,
    /// Fusion group; sensors of a group fuse their evidence.
    pub group: Option<String>,
    /// The monitored bearing's geometry: turns on the physics evidence (envelope analysis at its defect
    /// frequencies), fused with the bundle's models, or alone when no bundle is given.
    pub bearing: Option<BearingGeometry>,
    /// The shaft speed in rpm (required with `bearing`).
    pub rpm: Option<f64>,
    /// How far (relative, `[0, 0.2]`, default 0.04) each physics window may move `rpm` to where the
    /// window's own shaft harmonics are (`robodiag_physics::speed`): a nameplate or set-point speed is
    /// nominal, an induction motor runs a few per cent slow. 0 takes `rpm` as exact. Not applied to a
    /// speed channel's or a recording label's speed, which are measured.
    pub rpm_search: Option<f64>,
    /// How many consecutive physics windows (of one steady speed) the stage also seeks the defect lines
    /// in, averaged (`1..=64`, default [`DEFAULT_PHYSICS_AVERAGE_WINDOWS`]; 1: each window alone): a
    /// family a few dB over the floor in every window stands out of their mean
    /// (`robodiag_physics::SesAverage`).
    pub physics_average_windows: Option<usize>,
    /// Use the physics evidence (default: whenever `bearing` is given).
    pub physics: Option<bool>,
    /// The physics stage's detection thresholds (dB; inner race, outer race, ball, cage) fitted on this
    /// machine's healthy windows, as `robodiag replay LOG --config … --calibrate-physics` prints them;
    /// absent: the white-noise default ([`robodiag_physics::calibration::Calibration::white_noise_default`]).
    pub physics_thresholds_db: Option<[f64; 4]>,
    /// With a bundle: a defect the physics stage detects decides the verdict's component (the models'
    /// class then stands only if it is of that component, else the class is left undecided and the
    /// component answers); without a detection the fused evidence decides as usual (default true).
    /// `false`: the physics evidence is only fused with the models' by the configured rule.
    pub physics_decides_component: Option<bool>,
    /// Let the physics evidence call a window without defect lines healthy even with the white-noise
    /// thresholds (default false: only `physics_thresholds_db` fitted on this machine's healthy windows
    /// make the absence of lines evidence of health; without them such a window is undecided unless a
    /// bundle's models say otherwise — `robodiag_physics::evidence`, "No baseline, no health").
    pub physics_normal_without_baseline: Option<bool>,
    /// The sensor's channel that carries the shaft speed (a tachometer's speed, a joint's encoder
    /// velocity), e.g. `"speed_rpm"`: the physics stage then takes each window's speed from it, and
    /// resamples a window whose speed changes within it to constant shaft angle (order tracking) before
    /// the envelope analysis. `rpm` stays the nominal speed (the order tracking's resolution).
    pub speed_channel: Option<String>,
    /// The speed channel's unit: `rpm` (default), `hz` (revolutions per second), `rad_s`, or `pulses`
    /// (a tachometer's pulse train: the speed from the times of its rising edges, with
    /// `speed_pulses_per_rev` pulses per revolution).
    pub speed_unit: Option<String>,
    /// Tachometer pulses per shaft revolution (`speed_unit = "pulses"`; default 1).
    pub speed_pulses_per_rev: Option<usize>,
}

/// `[fusion]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FusionSection {
    /// Combination rule.
    pub rule: Option<String>,
    /// Conflict threshold for `auto`.
    pub conflict_threshold: Option<f64>,
    /// Windows per sensor fused together.
    pub temporal_window: Option<usize>,
    /// Minimum belief of the decided class.
    pub min_belief: Option<f64>,
    /// Maximum mass on Θ.
    pub max_uncertainty: Option<f64>,
    /// Minimum margin of the decided class over the runner-up.
    pub min_margin: Option<f64>,
    /// Fuse the sensors of a group (default true).
    pub across_group: Option<bool>,
    /// Use only these models of the bundle (by name); default: all.
    pub models: Option<Vec<String>>,
    /// Apply the bundle's healthy baseline (default true).
    pub healthy_baseline: Option<bool>,
    /// The largest age (s) of another member's evidence fused with a window (default 2).
    pub max_evidence_age_s: Option<f64>,
}

/// `[resample]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResampleSection {
    /// `auto` or `off`.
    pub mode: Option<String>,
}

/// Fusion overrides: `None` keeps the bundle's setting.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FusionOverrides {
    /// Rule: one of the fusion crate's rules, or `auto`.
    pub rule: Option<RuleChoice>,
    /// Conflict threshold for `auto`.
    pub conflict_threshold: Option<f64>,
    /// Windows per sensor fused together (≥ 1).
    pub temporal_window: Option<usize>,
    /// Minimum belief.
    pub min_belief: Option<f64>,
    /// Maximum mass on Θ.
    pub max_uncertainty: Option<f64>,
    /// Minimum margin.
    pub min_margin: Option<f64>,
    /// Fuse across the sensors of a group.
    pub across_group: Option<bool>,
    /// Use only these models of the bundle (by name); `None`: all.
    pub models: Option<Vec<String>>,
    /// Apply the bundle's healthy baseline (`None`: yes, when the bundle has one).
    pub healthy_baseline: Option<bool>,
    /// The largest age of another member's evidence fused with a window, ns (`None`:
    /// [`DEFAULT_MAX_EVIDENCE_AGE_NS`]).
    pub max_evidence_age_ns: Option<u64>,
}

/// The default largest age of another member's evidence: 2 s of sample time.
pub const DEFAULT_MAX_EVIDENCE_AGE_NS: u64 = 2_000_000_000;

/// Most bundles one sensor runs.
pub const MAX_SENSOR_BUNDLES: usize = 4;

/// One sensor's checked settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorConfig {
    /// Model bundle directory (`None`: physics evidence alone, see [`PhysicsSetup`]); with several, the
    /// first.
    pub bundle: Option<PathBuf>,
    /// The sensor's further bundles, fused with the first's windows (see [`SensorSection::bundles`]).
    pub extra_bundles: Vec<PathBuf>,
    /// The physics evidence for this sensor's bearing (`None`: models alone, unless
    /// `physics_from_bundle`).
    pub physics: Option<PhysicsSetup>,
    /// With no bearing configured (and `physics` not set to `false`): the bundle's own bearing, if its
    /// pipeline has a fault-bands block, turns the physics evidence on — that block's geometry, its `rpm`
    /// as the nominal speed (a recording label's rpm, where a replay has one, overrides it), tuned by the
    /// section's physics settings (thresholds, `rpm_search`, …). A bundle trained on one machine knows
    /// that machine's bearing. `None`: off.
    pub physics_from_bundle: Option<PhysicsTuning>,
    /// Position of the first pipeline channel within the sensor's frames (`None`: by name, see
    /// [`crate::channels`]).
    pub channel: Option<usize>,
    /// Pipeline channel → sensor channel renamings.
    pub channels: ChannelMap,
    /// Fusion group (`None`: the sensor fuses alone).
    pub group: Option<String>,
}

/// The physics evidence of a sensor: its bearing and shaft speed, and how the evidence is tuned.
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicsSetup {
    /// The bearing geometry (validated).
    pub geometry: BearingGeometry,
    /// Shaft speed, rpm.
    pub rpm: f64,
    /// The speed channel and how to read it ([`SensorSection::speed_channel`]).
    pub speed: Option<(String, SpeedReading)>,
    /// Thresholds, speed search and the decision settings.
    pub tuning: PhysicsTuning,
}

/// How a sensor's physics evidence is tuned, whether its bearing is configured or the bundle's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicsTuning {
    /// Detection thresholds fitted on healthy windows (`None`: the white-noise default).
    pub thresholds_db: Option<[f64; 4]>,
    /// A detected defect decides the component (see [`SensorSection::physics_decides_component`]).
    pub decides_component: bool,
    /// A line-free window is evidence of health even without fitted thresholds (see
    /// [`SensorSection::physics_normal_without_baseline`]).
    pub normal_without_baseline: bool,
    /// The relative range within which each window refines `rpm` (see [`SensorSection::rpm_search`]).
    pub rpm_search: f64,
    /// Windows in the stage's mean SES (see [`SensorSection::physics_average_windows`]).
    pub average_windows: usize,
}

impl Default for PhysicsTuning {
    /// White-noise thresholds, a detection decides the component, no normal without a baseline,
    /// [`DEFAULT_RPM_SEARCH`].
    fn default() -> Self {
        Self {
            thresholds_db: None,
            decides_component: true,
            normal_without_baseline: false,
            rpm_search: DEFAULT_RPM_SEARCH,
            average_windows: DEFAULT_PHYSICS_AVERAGE_WINDOWS,
        }
    }
}

/// How a speed channel is read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpeedReading {
    /// A speed: the factor from its unit to revolutions per second.
    Speed(f64),
    /// A tachometer pulse train with this many pulses per revolution.
    Pulses(usize),
}

/// A checked engine configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct EngineConfig {
    /// Most sensors the engine keeps state for.
    pub max_sensors: usize,
    /// Settings for sensors without an entry of their own (`None`: unknown sensors are refused).
    pub default_sensor: Option<SensorConfig>,
    /// Named sensors.
    pub sensors: Vec<(String, SensorConfig)>,
    /// Fusion overrides.
    pub fusion: FusionOverrides,
    /// Decimate sensors whose rate is an integer multiple of the pipeline's.
    pub resample_auto: bool,
    /// The alarm stage's settings.
    pub alarm: AlarmOptions,
}

/// The default maximum number of sensors.
pub const DEFAULT_MAX_SENSORS: usize = 64;

impl EngineConfig {
    /// The built-in default: the bundle at `bundle_dir` applied to every sensor that publishes (up to
    /// [`DEFAULT_MAX_SENSORS`]), channels matched by name, sensors named `<recording>_<channel>` grouped by recording,
    /// the bundle's fusion settings, automatic decimation.
    pub fn builtin_default(bundle_dir: impl Into<PathBuf>) -> Self {
        Self {
            max_sensors: DEFAULT_MAX_SENSORS,
            default_sensor: Some(SensorConfig {
                bundle: Some(bundle_dir.into()),
                extra_bundles: Vec::new(),
                physics: None,
                physics_from_bundle: Some(PhysicsTuning::default()),
                channel: None,
                channels: ChannelMap::default(),
                group: None,
            }),
            sensors: Vec::new(),
            fusion: FusionOverrides::default(),
            resample_auto: true,
            alarm: AlarmOptions::default(),
        }
    }

    /// Applies command-line channel renamings (`--channel-map`) to the default sensor and every named
    /// sensor: they win over the config's own `channels` entries for the same pipeline channel, and
    /// replace a positional `channel = N`.
    pub fn apply_channel_map(&mut self, map: &ChannelMap) {
        if map.is_empty() {
            return;
        }
        let sensors = self
            .default_sensor
            .iter_mut()
            .chain(self.sensors.iter_mut().map(|(_, s)| s));
        for s in sensors {
            let mut merged = map.clone();
            merged.extend_missing(&s.channels);
            s.channels = merged;
            s.channel = None;
        }
    }

    /// Reads and validates a TOML file; relative bundle paths are resolved against its directory.
    ///
    /// # Errors
    ///
    /// [`ConfigError`] naming the file or the field.
    pub fn from_toml_file(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = read_config_text(path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::from_toml_str(&text, base).map_err(|e| match e {
            ConfigError::Toml { message, .. } => ConfigError::Toml {
                path: path.to_owned(),
                message,
            },
            other => other,
        })
    }

    /// Parses and validates TOML text; relative bundle paths are resolved against `base_dir`.
    ///
    /// # Errors
    ///
    /// [`ConfigError`] naming the field.
    pub fn from_toml_str(text: &str, base_dir: &Path) -> Result<Self, ConfigError> {
        let file: EngineConfigFile = toml::from_str(text).map_err(|e| ConfigError::Toml {
            path: PathBuf::from("<config>"),
            message: e.to_string().replace('\n', " "),
        })?;
        file.validate(base_dir)
    }
}

impl EngineConfigFile {
    /// Validates the file into an [`EngineConfig`].
    ///
    /// # Errors
    ///
    /// [`ConfigError::Invalid`] naming the first bad field.
    pub fn validate(&self, base_dir: &Path) -> Result<EngineConfig, ConfigError> {
        let max_sensors = self.engine.max_sensors.unwrap_or(DEFAULT_MAX_SENSORS);
        if !(1..=4096).contains(&max_sensors) {
            return Err(invalid(
                "engine.max_sensors",
                "an integer in 1..=4096",
                max_sensors,
            ));
        }
        let resolve = |p: &Path| {
            if p.is_absolute() {
                p.to_owned()
            } else {
                base_dir.join(p)
            }
        };
        let default_sensor = match &self.default_sensor {
            None => None,
            Some(s) => {
                if s.name.is_some() {
                    return Err(invalid(
                        "default_sensor.name",
                        "no name (the default applies to every unnamed sensor)",
                        format!("{:?}", s.name),
                    ));
                }
                let physics = physics_setup("default_sensor", s)?;
                let (bundle, extra_bundles) = bundle_list("default_sensor", s, &resolve)?;
                if bundle.is_none() && physics.is_none() {
                    return Err(ConfigError::Invalid {
                        field: "default_sensor.bundle".into(),
                        expected: "a model bundle directory (or a bearing and rpm for physics alone)",
                        got: "nothing".into(),
                    });
                }
                Some(SensorConfig {
                    bundle,
                    extra_bundles,
                    physics_from_bundle: physics_from_bundle("default_sensor", s)?,
                    physics,
                    channel: s.channel,
                    channels: channel_map("default_sensor", s)?,
                    group: s.group.clone(),
                })
            }
        };
        let mut sensors: Vec<(String, SensorConfig)> = Vec::new();
        for (i, s) in self.sensor.iter().enumerate() {
            let name = match s.name.as_deref() {
                Some(n) if !n.is_empty() => n.to_owned(),
                _ => {
                    return Err(invalid(
                        &format!("sensor[{i}].name"),
                        "a non-empty sensor name",
                        "nothing",
                    ));
                }
            };
            if sensors.iter().any(|(n, _)| *n == name) {
                return Err(invalid(
                    &format!("sensor[{i}].name"),
                    "a name not used by another sensor",
                    &name,
                ));
            }
            let physics = physics_setup(&format!("sensor[{i}]"), s)?;
            let (bundle, extra_bundles) = match bundle_list(&format!("sensor[{i}]"), s, &resolve)? {
                (None, _) => default_sensor.as_ref().map_or((None, Vec::new()), |d| {
                    (d.bundle.clone(), d.extra_bundles.clone())
                }),
                own => own,
            };
            if bundle.is_none() && physics.is_none() {
                return Err(ConfigError::Invalid {
                    field: format!("sensor[{i}].bundle"),
                    expected: "a model bundle directory (or a [default_sensor] bundle, or a bearing and rpm for physics alone)",
                    got: "nothing".into(),
                });
            }
            sensors.push((
                name,
                SensorConfig {
                    bundle,
                    extra_bundles,
                    physics_from_bundle: physics_from_bundle(&format!("sensor[{i}]"), s)?,
                    physics,
                    channel: s.channel,
                    channels: channel_map(&format!("sensor[{i}]"), s)?,
                    group: s.group.clone(),
                },
            ));
        }
        if default_sensor.is_none() && sensors.is_empty() {
            return Err(invalid(
                "sensor",
                "at least one [[sensor]] or a [default_sensor]",
                "neither",
            ));
        }
        if sensors.len() > max_sensors {
            return Err(invalid(
                "sensor",
                "no more sensors than engine.max_sensors",
                sensors.len(),
            ));
        }
        let f = &self.fusion;
        let unit = |field: &str, v: Option<f64>| -> Result<Option<f64>, ConfigError> {
            match v {
                Some(x) if !(x.is_finite() && (0.0..=1.0).contains(&x)) => {
                    Err(invalid(field, "a number in [0, 1]", x))
                }
                other => Ok(other),
            }
        };
        let fusion = FusionOverrides {
            rule: f
                .rule
                .as_deref()
                .map(|r| {
                    r.parse::<RuleChoice>().map_err(|e| ConfigError::Invalid {
                        field: "fusion.rule".to_owned(),
                        expected: e.expected,
                        got: format!("{:?}", e.got),
                    })
                })
                .transpose()?,
            conflict_threshold: unit("fusion.conflict_threshold", f.conflict_threshold)?,
            temporal_window: match f.temporal_window {
                Some(w) if !(1..=64).contains(&w) => {
                    return Err(invalid("fusion.temporal_window", "an integer in 1..=64", w));
                }
                other => other,
            },
            min_belief: unit("fusion.min_belief", f.min_belief)?,
            max_uncertainty: unit("fusion.max_uncertainty", f.max_uncertainty)?,
            min_margin: unit("fusion.min_margin", f.min_margin)?,
            across_group: f.across_group,
            healthy_baseline: f.healthy_baseline,
            max_evidence_age_ns: match f.max_evidence_age_s {
                None => None,
                Some(s) if s.is_finite() && (0.0..=3600.0).contains(&s) =>
                {
                    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                    Some((s * 1e9).round() as u64)
                }
                Some(s) => {
                    return Err(invalid(
                        "fusion.max_evidence_age_s",
                        "seconds in [0, 3600]",
                        s,
                    ));
                }
            },
            models: match &f.models {
                Some(m) if m.is_empty() => {
                    return Err(invalid(
                        "fusion.models",
                        "at least one model name",
                        "an empty list",
                    ));
                }
                other => other.clone(),
            },
        };
        let resample_auto = match self.resample.mode.as_deref() {
            None | Some("auto") => true,
            Some("off") => false,
            Some(other) => {
                return Err(invalid(
                    "resample.mode",
                    "auto or off",
                    format!("{other:?}"),
                ));
            }
        };
        Ok(EngineConfig {
            max_sensors,
            default_sensor,
            sensors,
            fusion,
            resample_auto,
            alarm: self.alarm.validate()?,
        })
    }
}

/// The default [`SensorSection::rpm_search`]: ±4 %.
pub const DEFAULT_RPM_SEARCH: f64 = 0.04;

/// The default [`SensorSection::physics_average_windows`]: 4 windows, about 2.7 s of signal at the
/// stage's 0.68 s windows — long enough to lift a steady family out of the floor's spread (3.5 dB for
/// the largest of 13 bins against 6.3 dB for one window), short enough that a machine's speed holds
/// and a fault that appears shows within seconds.
pub const DEFAULT_PHYSICS_AVERAGE_WINDOWS: usize = 4;

/// The text of a config file, read through a bound: at most [`MAX_CONFIG_BYTES`] (one byte more is
/// read, so `/dev/zero` or a runaway file ends with [`ConfigError::TooLarge`] instead of exhausting
/// memory, and a larger file is refused, never parsed truncated). Shared by every reader of the daemon's
/// TOML (the engine's sections, the bridge's).
///
/// # Errors
///
/// [`ConfigError::Io`], [`ConfigError::TooLarge`].
pub fn read_config_text(path: &Path) -> Result<String, ConfigError> {
    use std::io::Read;
    let io = |source| ConfigError::Io {
        path: path.to_owned(),
        source,
    };
    let mut text = String::new();
    std::fs::File::open(path)
        .map_err(io)?
        .take(MAX_CONFIG_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(io)?;
    if text.len() as u64 > MAX_CONFIG_BYTES {
        return Err(ConfigError::TooLarge {
            path: path.to_owned(),
            max: MAX_CONFIG_BYTES,
        });
    }
    Ok(text)
}

/// A section's `bundle` or `bundles`, resolved: the first bundle and the others.
fn bundle_list(
    section: &str,
    s: &SensorSection,
    resolve: &dyn Fn(&Path) -> PathBuf,
) -> Result<(Option<PathBuf>, Vec<PathBuf>), ConfigError> {
    let Some(list) = &s.bundles else {
        return Ok((s.bundle.as_deref().map(resolve), Vec::new()));
    };
    if s.bundle.is_some() {
        return Err(invalid(
            &format!("{section}.bundles"),
            "either bundle or bundles, not both",
            "both",
        ));
    }
    if list.is_empty() || list.len() > MAX_SENSOR_BUNDLES {
        return Err(invalid(
            &format!("{section}.bundles"),
            "1 to 4 bundle directories",
            format!("{} of them", list.len()),
        ));
    }
    let paths: Vec<PathBuf> = list.iter().map(|p| resolve(p)).collect();
    for (i, p) in paths.iter().enumerate() {
        if paths[..i].contains(p) {
            return Err(invalid(
                &format!("{section}.bundles"),
                "each bundle once",
                format!("{} twice", p.display()),
            ));
        }
    }
    let mut rest = paths.into_iter();
    let first = rest.next();
    Ok((first, rest.collect()))
}

/// Whether a section leaves the physics evidence to its bundle's bearing (no `bearing`, no `rpm`, no
/// `physics = false`; see [`SensorConfig::physics_from_bundle`]).
///
/// # Errors
///
/// [`ConfigError::Invalid`] from [`physics_tuning`].
fn physics_from_bundle(
    section: &str,
    s: &SensorSection,
) -> Result<Option<PhysicsTuning>, ConfigError> {
    if s.physics == Some(false) || s.bearing.is_some() || s.rpm.is_some() {
        return Ok(None);
    }
    physics_tuning(section, s).map(Some)
}

/// The section's physics tuning (thresholds, decision settings, speed search), checked.
fn physics_tuning(section: &str, s: &SensorSection) -> Result<PhysicsTuning, ConfigError> {
    let thresholds_db = match s.physics_thresholds_db {
        Some(t) if t.iter().all(|v| v.is_finite() && (0.0..=100.0).contains(v)) => Some(t),
        Some(t) => {
            return Err(invalid(
                &format!("{section}.physics_thresholds_db"),
                "four thresholds in [0, 100] dB (inner race, outer race, ball, cage)",
                format!("{t:?}"),
            ));
        }
        None => None,
    };
    let rpm_search = match s.rpm_search {
        None => DEFAULT_RPM_SEARCH,
        Some(r) if r.is_finite() && (0.0..=0.2).contains(&r) => r,
        Some(r) => {
            return Err(invalid(
                &format!("{section}.rpm_search"),
                "a relative range in [0, 0.2] (0: the rpm as given)",
                r,
            ));
        }
    };
    let average_windows = match s.physics_average_windows {
        None => DEFAULT_PHYSICS_AVERAGE_WINDOWS,
        Some(n) if (1..=robodiag_physics::MAX_AVERAGED_WINDOWS).contains(&n) => n,
        Some(n) => {
            return Err(invalid(
                &format!("{section}.physics_average_windows"),
                "1 to 64 windows (1: each window alone)",
                n,
            ));
        }
    };
    Ok(PhysicsTuning {
        thresholds_db,
        decides_component: s.physics_decides_component.unwrap_or(true),
        normal_without_baseline: s.physics_normal_without_baseline.unwrap_or(false),
        rpm_search,
        average_windows,
    })
}

impl AlarmSection {
    /// Validates `[alarm]` over [`AlarmOptions::default`].
    ///
    /// # Errors
    ///
    /// [`ConfigError::Invalid`] naming the first bad field.
    pub fn validate(&self) -> Result<AlarmOptions, ConfigError> {
        let mut o = AlarmOptions::default();
        let count = |field: &str, v: Option<u32>, d: u32| match v {
            None => Ok(d),
            Some(n) if (1..=10_000).contains(&n) => Ok(n),
            Some(n) => Err(invalid(field, "an integer in 1..=10000 (windows)", n)),
        };
        o.raise = count("alarm.raise", self.raise, o.raise)?;
        o.clear = count("alarm.clear", self.clear, o.clear)?;
        if let Some(s) = self.stale_after_s {
            // Up to a day; the lower bound keeps one window's hop from counting as silence by accident.
            if !(s.is_finite() && (0.001..=86_400.0).contains(&s)) {
                return Err(invalid(
                    "alarm.stale_after_s",
                    "seconds in 0.001..=86400",
                    s,
                ));
            }
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let ns = (s * 1e9).round() as u64;
            o.stale_after_ns = ns;
        }
        if let Some(h) = &self.healthy {
            if h.is_empty() || h.iter().any(String::is_empty) {
                return Err(invalid(
                    "alarm.healthy",
                    "a list of non-empty class or component names",
                    format!("{h:?}"),
                ));
            }
            o.healthy.clone_from(h);
        }
        let unit = |field: &str, v: Option<f64>, d: f64| match v {
            None => Ok(d),
            Some(x) if x.is_finite() && (0.0..=1.0).contains(&x) => Ok(x),
            Some(x) => Err(invalid(field, "a number in [0, 1]", x)),
        };
        o.error_min_belief = unit(
            "alarm.error_min_belief",
            self.error_min_belief,
            o.error_min_belief,
        )?;
        o.warn_conflict = unit("alarm.warn_conflict", self.warn_conflict, o.warn_conflict)?;
        o.warn_uncertainty = unit(
            "alarm.warn_uncertainty",
            self.warn_uncertainty,
            o.warn_uncertainty,
        )?;
        let level = |field: &str, v: &Option<String>, d: AlarmLevel| match v.as_deref() {
            None => Ok(d),
            Some(name) => match AlarmLevel::from_name(name) {
                Some(l) if l != AlarmLevel::Stale => Ok(l),
                _ => Err(invalid(field, "ok, warn or error", format!("{name:?}"))),
            },
        };
        o.undecided = level("alarm.undecided", &self.undecided, o.undecided)?;
        o.failed = level("alarm.failed", &self.failed, o.failed)?;
        Ok(o)
    }
}

/// The physics evidence of a sensor section: `bearing` and `rpm`, checked (`physics = false` turns it
/// off).
fn physics_setup(section: &str, s: &SensorSection) -> Result<Option<PhysicsSetup>, ConfigError> {
    if s.physics == Some(false) {
        return Ok(None);
    }
    let Some(g) = s.bearing else {
        if s.physics == Some(true) {
            return Err(invalid(
                &format!("{section}.bearing"),
                "a bearing = { balls, ball_diameter, pitch_diameter, contact_angle_deg } for physics = true",
                "nothing",
            ));
        }
        if let Some(rpm) = s.rpm {
            return Err(invalid(
                &format!("{section}.bearing"),
                "a bearing geometry with rpm (rpm is the physics evidence's shaft speed)",
                format!("rpm = {rpm} alone"),
            ));
        }
        return Ok(None);
    };
    let geometry = BearingGeometry::new(
        g.balls,
        g.ball_diameter,
        g.pitch_diameter,
        g.contact_angle_deg,
    )
    .map_err(|e| ConfigError::Invalid {
        field: format!("{section}.bearing"),
        expected: "a valid bearing geometry",
        got: e.to_string(),
    })?;
    let rpm = match s.rpm {
        Some(r) if r.is_finite() && r > 0.0 && r <= 1e6 => r,
        Some(r) => {
            return Err(invalid(
                &format!("{section}.rpm"),
                "a shaft speed in (0, 1e6] rpm",
                r,
            ));
        }
        None => {
            return Err(invalid(
                &format!("{section}.rpm"),
                "the shaft speed in rpm (the physics evidence needs it)",
                "nothing",
            ));
        }
    };
    let tuning = physics_tuning(section, s)?;
    let reading = match s.speed_unit.as_deref() {
        None | Some("rpm") => SpeedReading::Speed(1.0 / 60.0),
        Some("hz") => SpeedReading::Speed(1.0),
        Some("rad_s") => SpeedReading::Speed(1.0 / std::f64::consts::TAU),
        Some("pulses") => match s.speed_pulses_per_rev.unwrap_or(1) {
            ppr @ 1..=1024 => SpeedReading::Pulses(ppr),
            other => {
                return Err(invalid(
                    &format!("{section}.speed_pulses_per_rev"),
                    "1 ..= 1024 pulses per revolution",
                    other,
                ));
            }
        },
        Some(other) => {
            return Err(invalid(
                &format!("{section}.speed_unit"),
                "rpm, hz, rad_s or pulses",
                other,
            ));
        }
    };
    if s.speed_pulses_per_rev.is_some() && !matches!(reading, SpeedReading::Pulses(_)) {
        return Err(invalid(
            &format!("{section}.speed_pulses_per_rev"),
            "speed_unit = \"pulses\" for a pulse count to apply to",
            "another unit",
        ));
    }
    if s.speed_unit.is_some() && s.speed_channel.is_none() {
        return Err(invalid(
            &format!("{section}.speed_unit"),
            "a speed_channel for the unit to apply to",
            "speed_unit alone",
        ));
    }
    Ok(Some(PhysicsSetup {
        geometry,
        rpm,
        speed: s.speed_channel.clone().map(|c| (c, reading)),
        tuning,
    }))
}

/// The `channels` table of a sensor section, checked; `channel` and `channels` exclude each other.
fn channel_map(section: &str, s: &SensorSection) -> Result<ChannelMap, ConfigError> {
    let Some(table) = &s.channels else {
        return Ok(ChannelMap::default());
    };
    if s.channel.is_some() {
        return Err(invalid(
            &format!("{section}.channel"),
            "either channel (a position, for unnamed channels) or channels (by name), not both",
            "both",
        ));
    }
    ChannelMap::from_pairs(table.iter().map(|(k, v)| (k.clone(), v.clone()))).map_err(|e| {
        ConfigError::Invalid {
            field: format!("{section}.channels"),
            expected: "pipeline_channel = \"sensor channel\" pairs of non-empty names without commas",
            got: e.to_string(),
        }
    })
}

fn invalid(field: &str, expected: &'static str, got: impl ToString) -> ConfigError {
    ConfigError::Invalid {
        field: field.to_owned(),
        expected,
        got: got.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_config_file_ends_at_the_limit() {
        let e = EngineConfig::from_toml_file("/dev/zero").unwrap_err();
        assert!(matches!(e, ConfigError::TooLarge { .. }), "{e}");
        assert!(e.to_string().contains("/dev/zero"), "{e}");
    }

    #[test]
    fn channel_maps_from_the_file_and_the_command_line() {
        let text = r#"
            [default_sensor]
            bundle = "m"
            channels = { vibration = "linear_acceleration.z" }
            [[sensor]]
            name = "arm"
            channel = 2
        "#;
        let mut c = EngineConfig::from_toml_str(text, Path::new("/")).unwrap();
        let d = c.default_sensor.as_ref().unwrap();
        assert_eq!(d.channels.get("vibration"), Some("linear_acceleration.z"));
        assert_eq!(c.sensors[0].1.channel, Some(2));
        c.apply_channel_map(&"vibration=ax".parse().unwrap());
        assert_eq!(
            c.default_sensor.as_ref().unwrap().channels.get("vibration"),
            Some("ax")
        );
        assert_eq!(c.sensors[0].1.channel, None);
        assert_eq!(c.sensors[0].1.channels.get("vibration"), Some("ax"));
        let both = "[default_sensor]\nbundle = \"m\"\nchannel = 0\nchannels = { a = \"b\" }\n";
        let e = EngineConfig::from_toml_str(both, Path::new("/"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("default_sensor.channel"), "{e}");
        let bad = "[default_sensor]\nbundle = \"m\"\nchannels = { a = \"b,c\" }\n";
        let e = EngineConfig::from_toml_str(bad, Path::new("/"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("default_sensor.channels"), "{e}");
    }

    #[test]
    fn parses_a_full_config() {
        let text = r#"
            [engine]
            max_sensors = 8
            [default_sensor]
            bundle = "models/default"
            [[sensor]]
            name = "joint3"
            channel = 1
            group = "j3"
            [fusion]
            rule = "auto"
            conflict_threshold = 0.7
            temporal_window = 5
            min_belief = 0.4
            [resample]
            mode = "off"
        "#;
        let c = EngineConfig::from_toml_str(text, Path::new("/etc/robodiag")).unwrap();
        assert_eq!(c.max_sensors, 8);
        assert_eq!(c.sensors[0].0, "joint3");
        assert_eq!(c.sensors[0].1.channel, Some(1));
        assert_eq!(
            c.sensors[0].1.bundle.as_deref(),
            Some(Path::new("/etc/robodiag/models/default"))
        );
        assert_eq!(c.fusion.rule, Some(RuleChoice::Auto));
        assert_eq!(c.fusion.temporal_window, Some(5));
        assert!(!c.resample_auto);
    }

    #[test]
    fn errors_name_the_field() {
        let cases = [
            (
                "[fusion]\nrule = \"magic\"\n[default_sensor]\nbundle = \"b\"",
                "fusion.rule",
            ),
            (
                "[fusion]\nmin_belief = 1.5\n[default_sensor]\nbundle = \"b\"",
                "fusion.min_belief",
            ),
            (
                "[fusion]\ntemporal_window = 0\n[default_sensor]\nbundle = \"b\"",
                "fusion.temporal_window",
            ),
            (
                "[engine]\nmax_sensors = 0\n[default_sensor]\nbundle = \"b\"",
                "engine.max_sensors",
            ),
            ("[[sensor]]\nbundle = \"b\"", "sensor[0].name"),
            ("[[sensor]]\nname = \"a\"", "sensor[0].bundle"),
            ("", "sensor"),
            (
                "[resample]\nmode = \"sometimes\"\n[default_sensor]\nbundle = \"b\"",
                "resample.mode",
            ),
            (
                "[default_sensor]\nbundle = \"b\"\nbundles = [\"c\"]",
                "default_sensor.bundles",
            ),
            ("[default_sensor]\nbundles = []", "default_sensor.bundles"),
            (
                "[default_sensor]\nbundles = [\"a\", \"b\", \"c\", \"d\", \"e\"]",
                "default_sensor.bundles",
            ),
            (
                "[[sensor]]\nname = \"x\"\nbundles = [\"a\", \"./a\"]",
                "sensor[0].bundles",
            ),
            (
                "[fusion]\nmax_evidence_age_s = -1\n[default_sensor]\nbundle = \"b\"",
                "fusion.max_evidence_age_s",
            ),
            (
                "[default_sensor]\nbundle = \"b\"\nphysics_average_windows = 0",
                "default_sensor.physics_average_windows",
            ),
            (
                "[[sensor]]\nname = \"x\"\nbearing = { balls = 9, ball_diameter = 0.3, pitch_diameter = 1.5, contact_angle_deg = 0.0 }\nrpm = 1800\nphysics_average_windows = 65",
                "sensor[0].physics_average_windows",
            ),
        ];
        for (text, field) in cases {
            let err = EngineConfig::from_toml_str(text, Path::new(".")).unwrap_err();
            assert!(err.to_string().contains(field), "{text:?}: {err}");
        }
        let err = EngineConfig::from_toml_str("[fusion]\nrulez = 1", Path::new(".")).unwrap_err();
        assert!(err.to_string().contains("rulez"), "{err}");
    }

    #[test]
    fn several_bundles_per_sensor() {
        let c = EngineConfig::from_toml_str(
            "[fusion]\nmax_evidence_age_s = 0.5\n[default_sensor]\nbundles = [\"a\", \"b\"]\n[[sensor]]\nname = \"s\"\ngroup = \"g\"",
            Path::new("/base"),
        )
        .unwrap();
        let d = c.default_sensor.unwrap();
        assert_eq!(d.bundle.as_deref(), Some(Path::new("/base/a")));
        assert_eq!(d.extra_bundles, [Path::new("/base/b")]);
        // A sensor without a bundle of its own takes the default's, all of them.
        assert_eq!(c.sensors[0].1.extra_bundles, d.extra_bundles);
        assert_eq!(c.fusion.max_evidence_age_ns, Some(500_000_000));
    }

    #[test]
    fn the_alarm_section_is_validated_and_the_bridge_sections_tolerated() {
        let base = "[default_sensor]\nbundle = \"b\"\n";
        let c = EngineConfig::from_toml_str(base, Path::new(".")).unwrap();
        assert_eq!(c.alarm, AlarmOptions::default());
        let text = format!(
            "{base}[alarm]\nraise = 2\nclear = 7\nstale_after_s = 1.5\nhealthy = [\"ok\"]\n\
             undecided = \"ok\"\nfailed = \"error\"\nerror_min_belief = 0.8\n\
             [zenoh]\nmode = \"peer\"\nconnect = [\"tcp/127.0.0.1:7447\"]\n[ros2]\ndomain_id = 3\n"
        );
        let c = EngineConfig::from_toml_str(&text, Path::new(".")).unwrap();
        assert_eq!((c.alarm.raise, c.alarm.clear), (2, 7));
        assert_eq!(c.alarm.stale_after_ns, 1_500_000_000);
        assert_eq!(c.alarm.healthy, ["ok"]);
        assert_eq!(c.alarm.undecided, AlarmLevel::Ok);
        assert_eq!(c.alarm.failed, AlarmLevel::Error);
        assert_eq!(c.alarm.error_min_belief, 0.8);
        for (section, field) in [
            ("raise = 0", "alarm.raise"),
            ("clear = 100000", "alarm.clear"),
            ("stale_after_s = -1.0", "alarm.stale_after_s"),
            ("stale_after_s = nan", "alarm.stale_after_s"),
            ("healthy = []", "alarm.healthy"),
            ("warn_conflict = 1.5", "alarm.warn_conflict"),
            ("undecided = \"stale\"", "alarm.undecided"),
            ("failed = \"loud\"", "alarm.failed"),
            ("raize = 3", "raize"),
        ] {
            let err =
                EngineConfig::from_toml_str(&format!("{base}[alarm]\n{section}\n"), Path::new("."))
                    .unwrap_err();
            assert!(err.to_string().contains(field), "{section}: {err}");
        }
    }
}
