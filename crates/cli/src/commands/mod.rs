//! One module per command of the `robodiag` binary.

pub mod daemon;
pub mod dsp;
pub mod features;
pub mod fuse;
pub mod import;
pub mod listen;
pub mod model;
pub mod publish;
pub mod replay;
pub mod simulate;
