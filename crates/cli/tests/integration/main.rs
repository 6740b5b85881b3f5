//! The `robodiag` binary's integration tests, one binary (as ripgrep does): each module runs the built
//! binary or the library crates behind it. Tests that need `../shared/data` say so in their name
//! (`*_real_data`) and are skipped when it is absent; the rest run on simulated data everywhere.

mod cli_bad_input;
mod daemon_config;
mod daemon_e2e;
mod daemon_faults;
mod daemon_harness;
mod daemon_lifecycle;
mod dsp_cli;
mod dsp_vmd_cli;
mod fuse_cli;
mod hostile_input;
mod import_cwru;
mod import_manifest;
mod own_robot;
mod physics_cli;
mod replay_cli;
mod report_cli;
mod simulate_signals;
