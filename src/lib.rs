//! robodiag: a streaming fault-diagnosis engine for robots.
//!
//! This crate is the engine, sans IO: it takes sample blocks and emits one [`Verdict`] per window, with
//! no clock, thread or file of its own, so the daemon (`robodiag-edge-daemon`) and `robodiag replay`
//! (`robodiag-cli`) are thin drivers around the same code and agree bit for bit.
//!
//! # Main types
//!
//! - [`EngineConfig`] ([`config`]): which bundle each sensor runs and the fusion overrides, from TOML
//!   ([`EngineConfig::from_toml_file`]) or built in ([`EngineConfig::builtin_default`]: one bundle for
//!   every sensor that publishes).
//! - [`Engine`] ([`engine`]): loads and validates the bundles, then [`Engine::push`] takes one
//!   [`stream::SampleBlockRef`] (a sensor's interleaved `f32` frames with rate, sequence number and
//!   timestamp) and calls back with each finished window's [`Verdict`]. Errors are typed:
//!   [`EngineError`] at load, [`EnginePushError`] per block (the engine keeps running and counts it in
//!   [`EngineHealth`]).
//! - [`stream`]: the per-sensor stream front — gap, NaN and rate-change resets, decimation of
//!   integer-multiple rates, the pipeline's low-pass.
//! - [`Verdict`] ([`verdict`]): the fused masses over the classes and Θ, the decision (or undecided),
//!   belief, plausibility, conflict, the [`Rule`] that combined the evidences, the sensor's alarm
//!   level, and its JSON line.
//! - [`AlarmTracker`] ([`alarm`]): per-sensor levels OK / WARN / ERROR / STALE with hysteresis, and
//!   their change events ([`Engine::alarms_mut`] drains them).
//!
//! The stage crates are re-exported so that one dependency is enough: [`dsp`] (wavelets, VMD, Kalman,
//! envelope), [`features`] (pipeline specs and feature extraction), [`models`] (bundles, DBN, forests),
//! [`fusion`] (Dempster–Shafer mass functions, combination rules, decisions).
//!
//! # Example
//!
//! The bundled model on one second of a synthetic 12 kHz vibration signal, pushed in blocks of 256
//! frames as a sensor would publish them:
//!
//! ```
//! use robodiag::stream::SampleBlockRef;
//! use robodiag::{Engine, EngineConfig};
//!
//! let mut engine = Engine::new(&EngineConfig::builtin_default("models/default"))?;
//! let rate = 12_000.0;
//! let signal: Vec<f32> = (0..12_000)
//!     .map(|i| {
//!         let t = f64::from(i) / rate;
//!         (0.3 * (2.0 * std::f64::consts::PI * 29.5 * t).sin() + 0.05 * (9.1 * t * 1e3).sin()) as f32
//!     })
//!     .collect();
//! let mut verdicts = Vec::new();
//! for (seq, frames) in signal.chunks(256).enumerate() {
//!     let block = SampleBlockRef {
//!         sensor: "joint3",
//!         n_channels: 1,
//!         sample_rate_hz: rate,
//!         t_first_ns: seq as u64 * 256 * 1_000_000_000 / 12_000,
//!         sequence: seq as u64,
//!         channel_names: "",
//!         samples: frames,
//!     };
//!     engine.push(&block, &mut |v| verdicts.push(*v))?;
//! }
//! assert!(!verdicts.is_empty());
//! for v in &verdicts {
//!     let sum: f64 = v.masses().iter().sum();
//!     assert!((sum - 1.0).abs() < 1e-9);
//!     let classes = engine.class_names(v.sensor);
//!     let mut line = String::new();
//!     v.write_json(engine.sensor_name(v.sensor), classes, None, None, &mut line);
//!     assert!(line.starts_with("{\"sensor\":\"joint3\""));
//! }
//! assert_eq!(engine.health().windows, verdicts.len() as u64);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod alarm;
pub mod channels;
pub mod config;
pub mod engine;
pub mod stream;
pub mod verdict;

pub use alarm::{AlarmEvent, AlarmLevel, AlarmOptions, AlarmTracker};
pub use config::{ConfigError, EngineConfig};
pub use engine::{
    Engine, EngineError, EngineHealth, EnginePushError, FusionSetupError, PhysicsStageView,
    PipelineProblem, SensorSetupError, WindowError,
};
pub use robodiag_dsp as dsp;
pub use robodiag_features as features;
pub use robodiag_fusion as fusion;
pub use robodiag_fusion::{Rule, RuleChoice};
pub use robodiag_models as models;
pub use verdict::{MAX_CLASSES, Verdict};
