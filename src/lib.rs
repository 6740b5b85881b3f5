//! robodiag: a streaming fault-diagnosis engine for robots.
//!
//! This crate is the engine: its configuration ([`config`]), the verdict it emits per window
//! ([`verdict`]) and the sans-IO worker that turns sample blocks into verdicts. It re-exports the stage
//! crates so that a user needs one dependency.

pub mod config;
pub mod engine;
pub mod stream;
pub mod verdict;

pub use config::{ConfigError, EngineConfig};
pub use engine::{Engine, EngineError, EngineHealth, EnginePushError};
pub use robodiag_dsp as dsp;
pub use robodiag_features as features;
pub use robodiag_fusion as fusion;
pub use robodiag_fusion::{Rule, RuleChoice};
pub use robodiag_models as models;
pub use verdict::{MAX_CLASSES, Verdict};
