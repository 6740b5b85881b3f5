//! One module per command of the `robodiag` binary.

pub mod dsp;
pub mod model;
pub mod import;
pub mod simulate;
