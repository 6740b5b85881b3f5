//! robodiag: a streaming fault-diagnosis engine for robots.
//!
//! This crate is the engine: pipeline specs, the sans-IO worker and its configuration. It re-exports the
//! stage crates so that a user needs one dependency.

pub use robodiag_dsp as dsp;
pub use robodiag_features as features;
pub use robodiag_fusion as fusion;
pub use robodiag_models as models;
