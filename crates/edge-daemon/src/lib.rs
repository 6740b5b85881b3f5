//! The `robodiag` command-line tool and edge daemon: CLI, MCAP and `.npy` I/O, data import and simulation.
//!
//! The binary is thin: [`cli::run`] parses the arguments with clap, each command validates them into a
//! checked configuration and calls the engine crates.

pub mod cli;
pub mod commands;
pub mod daemon;
pub mod defaults;
pub mod log;
pub mod npy;
pub mod simulate;
pub mod transport;
pub mod wire;
