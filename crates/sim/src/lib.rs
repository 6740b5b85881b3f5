//! Deterministic synthetic signals with known faults, for tests, demos and the `simulate` command, and
//! importers of public data sets into robodiag sample logs.
//!
//! - [`bearing`]: rolling-element bearing vibration (shaft harmonics, a damped structural resonance rung
//!   by impacts at BPFO / BPFI / 2×BSF with the right modulation, noise).
//! - [`soft_actuator`]: a pneumatic soft bending actuator's output force and inductance at 512 Hz under
//!   the faults F0–F3.
//!
//! Every simulation draws from [`rng::SimRng`] (xoshiro256++ seeded by SplitMix64), so a seed gives
//! the same samples, bit for bit, everywhere.
//!
//! ```
//! use robodiag_sim::bearing::{simulate_bearing, BearingFault, BearingSimOptions};
//! let o = BearingSimOptions { fault: BearingFault::Outer, seconds: 0.5, seed: 7, ..Default::default() };
//! let a = simulate_bearing(&o).unwrap();
//! assert_eq!(a.len(), 6000);
//! assert_eq!(a, simulate_bearing(&o).unwrap());
//! ```

pub mod bearing;
pub mod import;
pub mod rng;
pub mod soft_actuator;

/// What can go wrong setting up a simulation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimulateError {
    /// A numeric option is out of range.
    #[error("--{name} {value}: expected {expected}")]
    BadOption {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The valid range.
        expected: &'static str,
    },
    /// The fault name is not one of the kind's.
    #[error("--fault {found:?} is not a {kind} fault (expected {expected})")]
    UnknownFault {
        /// `bearing` or `soft-actuator`.
        kind: &'static str,
        /// The name given.
        found: String,
        /// The valid names.
        expected: &'static str,
    },
}
