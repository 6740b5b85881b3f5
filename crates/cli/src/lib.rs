//! The `robodiag` binary's arguments and dispatch.
//!
//! [`cli::run`] parses the arguments with clap; each command in [`commands`] validates them into a
//! checked configuration and calls the library crates: the engine (`robodiag`), `robodiag-io` for logs and
//! arrays, `robodiag-sim` for simulators and importers, `robodiag-edge-daemon` for the daemon and its
//! transport. [`defaults`] finds the bundled model and demo log; [`output`] writes standard output and checks
//! output paths.

pub mod cli;
pub mod commands;
pub mod defaults;
pub mod output;
