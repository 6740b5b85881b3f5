//! [`FftPlanners`]: the FFT planners the spectral stages plan with (the envelope here, the spectral features in
//! robodiag-features), so that the stages of one extractor — and the extractors of many sensors, when the
//! caller keeps one `FftPlanners` — share one plan per length.
//!
//! A plan is immutable and shared through an `Arc`; each stage keeps its own buffers and scratch. Planning a
//! 2048-point transform costs about as much as running it a few dozen times, so an engine that registers
//! many sensors plans each length once instead of once per sensor and stage. The planners pick the same
//! algorithm for a length whoever asks, so a stage's output does not depend on the planners it was planned
//! with.
//!
//! ```
//! use robodiag_dsp::envelope::EnvelopePlan;
//! use robodiag_dsp::fft::FftPlanners;
//! let mut planners = FftPlanners::new();
//! let a = EnvelopePlan::with_planners(2048, &mut planners)?;
//! let b = EnvelopePlan::with_planners(2048, &mut planners)?; // the same two FFT plans as `a`
//! assert_eq!(a.spectrum_len(), b.spectrum_len());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::sync::Arc;

use realfft::{RealFftPlanner, RealToComplex};
use rustfft::{Fft, FftPlanner};

/// Real-input and complex FFT planners for `f64` (each caches its plans by length).
pub struct FftPlanners {
    real: RealFftPlanner<f64>,
    complex: FftPlanner<f64>,
}

impl std::fmt::Debug for FftPlanners {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FftPlanners").finish_non_exhaustive()
    }
}

impl Default for FftPlanners {
    fn default() -> Self {
        Self::new()
    }
}

impl FftPlanners {
    /// Empty planners (nothing is planned until a stage asks).
    pub fn new() -> Self {
        Self {
            real: RealFftPlanner::new(),
            complex: FftPlanner::new(),
        }
    }

    /// The real-to-complex forward transform of `n` samples (`n / 2 + 1` bins out, unnormalized).
    pub fn real_forward(&mut self, n: usize) -> Arc<dyn RealToComplex<f64>> {
        self.real.plan_fft_forward(n)
    }

    /// The complex inverse transform of `n` points (unnormalized, as rustfft's).
    pub fn complex_inverse(&mut self, n: usize) -> Arc<dyn Fft<f64>> {
        self.complex.plan_fft_inverse(n)
    }
}
