//! [`FftPlanners`]: the FFT planners the spectral stages plan with (robodiag-dsp's
//! [`robodiag_dsp::fft::FftPlanners`], re-exported), so that the stages of one extractor — and the extractors
//! of many sensors, when the caller keeps one `FftPlanners` — share one plan per length.
//!
//! ```
//! use robodiag_features::extractor::FeatureExtractor;
//! use robodiag_features::fft::FftPlanners;
//! use robodiag_features::spec::PipelineSpec;
//! let spec = PipelineSpec::builtin("wpt-energy-entropy")?;
//! let mut planners = FftPlanners::new();
//! let a = FeatureExtractor::with_planners(&spec, 12_000.0, &mut planners)?;
//! let b = FeatureExtractor::with_planners(&spec, 12_000.0, &mut planners)?;
//! assert_eq!(a.n_features(), b.n_features());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub use robodiag_dsp::fft::FftPlanners;
