//! Features for robodiag: wavelet-packet energy entropy, permutation and multiscale permutation entropy, the
//! cloud model, time-domain statistics, bearing fault-band energies, relative spectral band powers, and the pipeline specs that chain them.
//!
//! | module | holds |
//! |---|---|
//! | [`permutation`] | [`permutation::PermutationEntropyPlan`], [`permutation::MultiscalePermutationEntropyPlan`] |
//! | [`energy`] | node energies, the energy-entropy vector and its normalizations (first paper, §3.2) |
//! | [`cloud`] | backward / forward normal cloud generators (second paper, §3.3) |
//! | [`stats`] | time-domain statistics (RMS, kurtosis, crest, …) |
//! | [`bearing`] | bearing geometry, defect frequencies and envelope fault-band levels |
//! | [`spectrum`] | relative band powers of the window's spectrum (load-robust resonance shape) |
//! | [`fft`] | [`fft::FftPlanners`]: the FFT plans the spectral stages share |
//! | [`spec`] | [`spec::PipelineSpec`]: TOML/JSON pipelines, validation, stable hash, built-ins |
//! | [`extractor`] | [`extractor::FeatureExtractor`]: a spec planned for a sample rate, one window → one row |
//! | [`sidecar`] | the JSON sidecar of a feature file |
//!
//! Every stage is *plan, then process*: a plan validates its options once and says how much scratch it
//! needs; `process` takes input, scratch and output and never allocates.
//!
//! ```
//! use robodiag_features::stats::{time_stats_into, N_TIME_STATS};
//! let mut out = [0.0; N_TIME_STATS];
//! time_stats_into(&[0.0, 3.0, 0.0, -3.0], &mut out).unwrap();
//! assert_eq!(out[2], 3.0); // peak
//! ```

pub mod bearing;
pub mod cloud;
pub mod energy;
pub mod extractor;
pub mod fft;
pub mod permutation;
pub mod sidecar;
pub mod spec;
pub mod spectrum;
pub mod stats;
