//! Envelope analysis: the analytic signal (Hilbert transform via rustfft), the envelope, the envelope spectrum,
//! and an FFT-domain band-pass (a brick-wall mask on the FFT bins; zero phase, no transition band — simple and
//! exact on the bin grid, at the price of some time-domain ringing).
//!
//! Planned once for a length `n`; the calls take input, output and a complex scratch of
//! [`EnvelopePlan::scratch_len`] and do not allocate.
//!
//! - analytic signal: `X = FFT(x)`; keep bin 0 (and bin n/2 for even n), double bins `1..⌈n/2⌉`, zero the rest;
//!   `z = IFFT(X) / n` (as `scipy.signal.hilbert`).
//! - envelope: `|z|`.
//! - envelope spectrum: single-sided amplitude spectrum of the envelope with its mean removed,
//!   `S[k] = 2 |FFT(e − mean e)[k]| / n` for `k = 0..=n/2` (`S[0] = 0`); bin `k` is at `k · fs / n` Hz.
//! - with a band `[lo, hi]` Hz ([`EnvelopePlan::with_band`]): only the positive bins inside the band are kept when
//!   forming the analytic signal, i.e. the envelope of the band-passed signal (classic bearing envelope analysis).
//!
//! ```
//! use robodiag_dsp::envelope::EnvelopePlan;
//! let n = 1024;
//! let fs = 12_000.0;
//! // A 3 kHz carrier amplitude-modulated at 100 Hz (bin-aligned: 100 Hz ≈ bin 8.53 → use fs/n multiples).
//! let fm = 10.0 * fs / n as f64;
//! let x: Vec<f64> = (0..n).map(|i| {
//!     let t = i as f64 / fs;
//!     (1.0 + 0.5 * (2.0 * std::f64::consts::PI * fm * t).cos()) * (2.0 * std::f64::consts::PI * 3000.0 * t).cos()
//! }).collect();
//! let plan = EnvelopePlan::new(n)?.with_band(fs, 2000.0, 4000.0)?;
//! let mut spectrum = vec![0.0; plan.spectrum_len()];
//! let mut scratch = vec![Default::default(); plan.scratch_len()];
//! plan.envelope_spectrum(&x, &mut spectrum, &mut scratch)?;
//! let peak = (1..spectrum.len()).max_by(|&a, &b| spectrum[a].total_cmp(&spectrum[b])).unwrap();
//! assert_eq!(peak, 10);
//! assert!((spectrum[10] - 0.5).abs() < 1e-9);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::sync::Arc;

pub use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

use crate::real::{Real, first_non_finite};

/// Errors from [`EnvelopePlan::new`] and [`EnvelopePlan::with_band`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvelopePlanError {
    /// Length below 2.
    #[error("envelope length {n} is too short; expected at least 2 samples")]
    TooShort {
        /// Requested length.
        n: usize,
    },
    /// A band that is empty, negative, above Nyquist, or a non-positive sample rate.
    #[error(
        "band [{lo}, {hi}] Hz is invalid for sample rate {sample_rate} Hz; expected 0 <= lo < hi <= sample_rate / 2"
    )]
    Band {
        /// Lower edge.
        lo: f64,
        /// Upper edge.
        hi: f64,
        /// Sample rate.
        sample_rate: f64,
    },
}

/// Errors from the envelope calls.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EnvelopeError {
    /// A buffer has the wrong length.
    #[error("{buffer} has {actual} values; expected {expected}")]
    Length {
        /// Which buffer.
        buffer: &'static str,
        /// Required length.
        expected: usize,
        /// Given length.
        actual: usize,
    },
    /// A NaN or infinite input sample.
    #[error("input sample {index} is NaN or infinite; expected finite samples")]
    NonFinite {
        /// First bad sample.
        index: usize,
    },
}

/// A planned envelope analysis for `n`-sample signals.
#[derive(Clone)]
pub struct EnvelopePlan {
    n: usize,
    fwd: Arc<dyn Fft<f64>>,
    inv: Arc<dyn Fft<f64>>,
    fft_scratch: usize,
    /// Positive bins kept, `lo_bin..hi_bin` (in `1..=n/2`).
    lo_bin: usize,
    hi_bin: usize,
    keep_dc: bool,
}

impl core::fmt::Debug for EnvelopePlan {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("EnvelopePlan")
            .field("n", &self.n)
            .field("bins", &(self.lo_bin..self.hi_bin))
            .finish()
    }
}

impl EnvelopePlan {
    /// Plans for `n` samples, no band-pass.
    ///
    /// # Errors
    ///
    /// [`EnvelopePlanError::TooShort`] for `n < 2`.
    pub fn new(n: usize) -> Result<Self, EnvelopePlanError> {
        if n < 2 {
            return Err(EnvelopePlanError::TooShort { n });
        }
        let mut planner = FftPlanner::new();
        let fwd = planner.plan_fft_forward(n);
        let inv = planner.plan_fft_inverse(n);
        let fft_scratch = fwd
            .get_inplace_scratch_len()
            .max(inv.get_inplace_scratch_len());
        Ok(Self {
            n,
            fwd,
            inv,
            fft_scratch,
            lo_bin: 1,
            hi_bin: n / 2 + 1,
            keep_dc: true,
        })
    }

    /// Restricts the analytic signal to the band `[lo, hi]` Hz (bins whose centre lies in it).
    ///
    /// # Errors
    ///
    /// [`EnvelopePlanError::Band`] unless `0 <= lo < hi <= sample_rate / 2` and `sample_rate > 0`.
    pub fn with_band(
        mut self,
        sample_rate: f64,
        lo: f64,
        hi: f64,
    ) -> Result<Self, EnvelopePlanError> {
        let ok = sample_rate.is_finite()
            && sample_rate > 0.0
            && lo >= 0.0
            && lo < hi
            && hi <= sample_rate / 2.0;
        if !ok {
            return Err(EnvelopePlanError::Band {
                lo,
                hi,
                sample_rate,
            });
        }
        let df = sample_rate / self.n as f64;
        self.keep_dc = lo <= 0.0;
        self.lo_bin = ((lo / df).ceil() as usize).max(1);
        self.hi_bin = (((hi / df).floor() as usize) + 1).min(self.n / 2 + 1);
        Ok(self)
    }

    /// Signal length.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false (length ≥ 2); for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Envelope spectrum length: `n / 2 + 1`.
    pub fn spectrum_len(&self) -> usize {
        self.n / 2 + 1
    }

    /// Complex scratch length for every call.
    pub fn scratch_len(&self) -> usize {
        self.n + self.fft_scratch
    }

    fn check_in<T: Real>(&self, x: &[T]) -> Result<(), EnvelopeError> {
        if x.len() != self.n {
            return Err(EnvelopeError::Length {
                buffer: "input",
                expected: self.n,
                actual: x.len(),
            });
        }
        if let Some(index) = first_non_finite(x) {
            return Err(EnvelopeError::NonFinite { index });
        }
        Ok(())
    }

    fn check_scratch(&self, scratch: &[Complex<f64>]) -> Result<(), EnvelopeError> {
        if scratch.len() < self.scratch_len() {
            return Err(EnvelopeError::Length {
                buffer: "scratch",
                expected: self.scratch_len(),
                actual: scratch.len(),
            });
        }
        Ok(())
    }

    fn check(buffer: &'static str, expected: usize, actual: usize) -> Result<(), EnvelopeError> {
        if expected == actual {
            Ok(())
        } else {
            Err(EnvelopeError::Length {
                buffer,
                expected,
                actual,
            })
        }
    }

    /// The analytic signal of `x` (band-limited if a band is set) into `out` (length n). Does not allocate.
    ///
    /// # Errors
    ///
    /// [`EnvelopeError`] for wrong lengths or NaN/infinite samples.
    pub fn process_analytic<T: Real>(
        &self,
        x: &[T],
        out: &mut [Complex<f64>],
        scratch: &mut [Complex<f64>],
    ) -> Result<(), EnvelopeError> {
        self.check_in(x)?;
        Self::check("output", self.n, out.len())?;
        self.check_scratch(scratch)?;
        self.analytic_into(x, out, &mut scratch[..self.fft_scratch]);
        Ok(())
    }

    /// The envelope `|analytic(x)|` into `out` (length n). Does not allocate.
    ///
    /// # Errors
    ///
    /// As [`process_analytic`](Self::process_analytic).
    pub fn process_envelope<T: Real>(
        &self,
        x: &[T],
        out: &mut [f64],
        scratch: &mut [Complex<f64>],
    ) -> Result<(), EnvelopeError> {
        self.check_in(x)?;
        Self::check("output", self.n, out.len())?;
        self.check_scratch(scratch)?;
        let (z, fs) = scratch.split_at_mut(self.n);
        self.analytic_into(x, z, &mut fs[..self.fft_scratch]);
        for (o, v) in out.iter_mut().zip(z.iter()) {
            *o = v.norm();
        }
        Ok(())
    }

    /// The envelope spectrum of `x` (see the module docs) into `spectrum` (length [`spectrum_len`](Self::spectrum_len)).
    /// Does not allocate.
    ///
    /// # Errors
    ///
    /// As [`process_analytic`](Self::process_analytic).
    pub fn envelope_spectrum<T: Real>(
        &self,
        x: &[T],
        spectrum: &mut [f64],
        scratch: &mut [Complex<f64>],
    ) -> Result<(), EnvelopeError> {
        Self::check("spectrum", self.spectrum_len(), spectrum.len())?;
        self.check_scratch(scratch)?;
        let (z, fs) = scratch.split_at_mut(self.n);
        let fs = &mut fs[..self.fft_scratch];
        self.check_in(x)?;
        self.analytic_into(x, z, fs);
        let mean = z.iter().map(|v| v.norm()).sum::<f64>() / self.n as f64;
        for v in z.iter_mut() {
            *v = Complex::new(v.norm() - mean, 0.0);
        }
        self.fwd.process_with_scratch(z, fs);
        let scale = 2.0 / self.n as f64;
        for (k, s) in spectrum.iter_mut().enumerate() {
            *s = if k == 0 { 0.0 } else { z[k].norm() * scale };
        }
        if self.n.is_multiple_of(2) {
            spectrum[self.n / 2] *= 0.5;
        }
        Ok(())
    }

    fn analytic_into<T: Real>(&self, x: &[T], z: &mut [Complex<f64>], fs: &mut [Complex<f64>]) {
        for (o, &v) in z.iter_mut().zip(x) {
            *o = Complex::new(v.to_f64(), 0.0);
        }
        self.fwd.process_with_scratch(z, fs);
        let n = self.n;
        let inv_n = 1.0 / n as f64;
        for (k, v) in z.iter_mut().enumerate() {
            let gain = if k == 0 {
                if self.keep_dc { 1.0 } else { 0.0 }
            } else if k >= self.lo_bin && k < self.hi_bin {
                if n.is_multiple_of(2) && k == n / 2 {
                    1.0
                } else {
                    2.0
                }
            } else {
                0.0
            };
            *v *= gain * inv_n;
        }
        self.inv.process_with_scratch(z, fs);
    }

    /// Frequency in Hz of envelope-spectrum bin `k` at `sample_rate`.
    pub fn bin_frequency(&self, k: usize, sample_rate: f64) -> f64 {
        k as f64 * sample_rate / self.n as f64
    }
}
