//! The envelope power spectrum the fault-band features read.
//!
//! For a window `x` of `n` samples at `fs`: the analytic signal by FFT (negative frequencies zeroed,
//! positive ones doubled — the Hilbert transform), restricted to a band `[lo, hi]` Hz when one is given
//! (the resonance band the impacts excite: every bin outside it is zeroed too), the envelope `|z|` with its
//! mean removed, and its one-sided power spectrum `|FFT(env)|² / n` on bins `k · fs / n`, `k = 0 ..= n/2`.
//!
//! This small planned stage was written before `robodiag-dsp::envelope` landed; moving the fault bands onto
//! that module is a follow-up (the two should agree; this one is checked by the doc example, the CWRU test
//! and a slow complex-FFT reference in its tests). Both forward transforms take real input (`realfft`: half
//! the work of a complex FFT); only the inverse of the analytic spectrum is a complex FFT. Allocates only in
//! [`EnvelopeSpectrumPlan::new`].
//!
//! ```
//! use robodiag_features::envelope::EnvelopeSpectrumPlan;
//! // A 3 kHz carrier amplitude-modulated at 100 Hz: the envelope spectrum peaks at 100 Hz.
//! let (fs, n) = (12_000.0, 1200);
//! let x: Vec<f64> = (0..n).map(|i| {
//!     let t = i as f64 / fs;
//!     (1.0 + 0.5 * (2.0 * std::f64::consts::PI * 100.0 * t).cos()) * (2.0 * std::f64::consts::PI * 3000.0 * t).sin()
//! }).collect();
//! let mut plan = EnvelopeSpectrumPlan::new(n, fs, Some([2000.0, 4000.0])).unwrap();
//! let mut power = vec![0.0; plan.n_bins()];
//! plan.process(&x, &mut power).unwrap();
//! let peak = (1..power.len()).max_by(|&a, &b| power[a].total_cmp(&power[b])).unwrap();
//! assert_eq!(peak as f64 * plan.bin_hz(), 100.0);
//! ```

use std::sync::Arc;

use realfft::RealToComplex;
use rustfft::Fft;
use rustfft::num_complex::Complex64;

use crate::fft::FftPlanners;
use crate::stats::sum_lanes;

/// Bad envelope-spectrum settings or input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvelopeSpectrumError {
    /// Window too short or sample rate not positive.
    #[error(
        "envelope spectrum: need a window of at least 4 samples and a positive sample rate, got {n} at {fs} Hz"
    )]
    Layout {
        /// Window.
        n: usize,
        /// Sample rate.
        fs: f64,
    },
    /// A band that is not `0 <= lo < hi <= fs/2`.
    #[error(
        "envelope spectrum: band [{lo}, {hi}] Hz must satisfy 0 <= lo < hi <= {nyquist} (Nyquist)"
    )]
    Band {
        /// Low edge.
        lo: f64,
        /// High edge.
        hi: f64,
        /// Nyquist frequency.
        nyquist: f64,
    },
    /// Wrong buffer length.
    #[error("envelope spectrum: {what} needs {expected} values, got {got}")]
    Buffer {
        /// Which buffer.
        what: &'static str,
        /// Length needed.
        expected: usize,
        /// Length given.
        got: usize,
    },
}

/// A planned envelope power spectrum for windows of one length.
pub struct EnvelopeSpectrumPlan {
    n: usize,
    fs: f64,
    /// Inclusive range of positive-frequency bins kept for the analytic signal.
    keep: (usize, usize),
    /// Real-input forward transform (`n` samples → `n / 2 + 1` bins).
    forward: Arc<dyn RealToComplex<f64>>,
    /// Complex inverse transform of the analytic spectrum.
    inverse: Arc<dyn Fft<f64>>,
    /// `n` real samples: the window, then the envelope (each clobbered by the forward transform).
    real: Vec<f64>,
    /// `n / 2 + 1` bins of a forward transform.
    half: Vec<Complex64>,
    /// `n` points: the analytic spectrum, then the analytic signal.
    analytic: Vec<Complex64>,
    fft_scratch: Vec<Complex64>,
}

impl std::fmt::Debug for EnvelopeSpectrumPlan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EnvelopeSpectrumPlan")
            .field("n", &self.n)
            .field("fs", &self.fs)
            .field("keep", &self.keep)
            .finish_non_exhaustive()
    }
}

impl EnvelopeSpectrumPlan {
    /// Plans the FFTs and allocates the buffers.
    ///
    /// # Errors
    ///
    /// [`EnvelopeSpectrumError::Layout`], [`EnvelopeSpectrumError::Band`].
    pub fn new(
        n: usize,
        fs: f64,
        band_hz: Option<[f64; 2]>,
    ) -> Result<Self, EnvelopeSpectrumError> {
        Self::with_planners(n, fs, band_hz, &mut FftPlanners::new())
    }

    /// [`EnvelopeSpectrumPlan::new`] taking its FFTs from `planners` (shared with the other stages planned
    /// there).
    ///
    /// # Errors
    ///
    /// As [`EnvelopeSpectrumPlan::new`].
    pub fn with_planners(
        n: usize,
        fs: f64,
        band_hz: Option<[f64; 2]>,
        planners: &mut FftPlanners,
    ) -> Result<Self, EnvelopeSpectrumError> {
        if n < 4 || !(fs.is_finite() && fs > 0.0) {
            return Err(EnvelopeSpectrumError::Layout { n, fs });
        }
        let nyquist = fs / 2.0;
        let df = fs / n as f64;
        let last_positive = n.div_ceil(2) - 1; // bins 1..=last_positive are strictly positive frequencies
        let keep = match band_hz {
            None => (1, last_positive),
            Some([lo, hi]) => {
                if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo < hi && hi <= nyquist) {
                    return Err(EnvelopeSpectrumError::Band { lo, hi, nyquist });
                }
                let a = ((lo / df).ceil() as usize).max(1);
                let b = ((hi / df).floor() as usize).min(last_positive);
                if b < a {
                    return Err(EnvelopeSpectrumError::Band { lo, hi, nyquist });
                }
                (a, b)
            }
        };
        let forward = planners.real_forward(n);
        let inverse = planners.complex_inverse(n);
        let scratch_len = forward
            .get_scratch_len()
            .max(inverse.get_inplace_scratch_len());
        let zero = Complex64::new(0.0, 0.0);
        Ok(Self {
            n,
            fs,
            keep,
            real: forward.make_input_vec(),
            half: forward.make_output_vec(),
            analytic: vec![zero; n],
            fft_scratch: vec![zero; scratch_len],
            forward,
            inverse,
        })
    }

    /// Number of output bins, `n / 2 + 1`.
    pub fn n_bins(&self) -> usize {
        self.n / 2 + 1
    }

    /// Bin spacing `fs / n` in Hz.
    pub fn bin_hz(&self) -> f64 {
        self.fs / self.n as f64
    }

    /// Writes the envelope power spectrum of `x` into `power`. Allocates nothing.
    ///
    /// # Errors
    ///
    /// [`EnvelopeSpectrumError::Buffer`] for wrong lengths. (Finiteness is the caller's check.)
    pub fn process(&mut self, x: &[f64], power: &mut [f64]) -> Result<(), EnvelopeSpectrumError> {
        if x.len() != self.n {
            return Err(EnvelopeSpectrumError::Buffer {
                what: "input",
                expected: self.n,
                got: x.len(),
            });
        }
        if power.len() != self.n_bins() {
            return Err(EnvelopeSpectrumError::Buffer {
                what: "spectrum",
                expected: self.n_bins(),
                got: power.len(),
            });
        }
        let inv_n = 1.0 / self.n as f64;
        let (a, b) = self.keep;
        self.real.copy_from_slice(x);
        let done = self.forward.process_with_scratch(
            &mut self.real,
            &mut self.half,
            &mut self.fft_scratch,
        );
        // The buffers were made by the plans themselves, so the lengths always fit.
        debug_assert!(done.is_ok(), "{done:?}");
        // The analytic spectrum: bins a..=b doubled (a ≥ 1 and b < n/2 + 1: positive frequencies only),
        // every other bin zero.
        let zero = Complex64::new(0.0, 0.0);
        self.analytic[..a].fill(zero);
        for (z, &c) in self.analytic[a..=b].iter_mut().zip(&self.half[a..=b]) {
            *z = c * 2.0;
        }
        self.analytic[b + 1..].fill(zero);
        self.inverse
            .process_with_scratch(&mut self.analytic, &mut self.fft_scratch);
        magnitudes_centred(&self.analytic, inv_n, &mut self.real);
        let done = self.forward.process_with_scratch(
            &mut self.real,
            &mut self.half,
            &mut self.fft_scratch,
        );
        debug_assert!(done.is_ok(), "{done:?}");
        for (p, c) in power.iter_mut().zip(&self.half) {
            *p = c.norm_sqr() * inv_n;
        }
        Ok(())
    }
}

/// `env[i] = |z[i]| · scale`, then the mean of `env` removed: the envelope, centred.
///
/// `|z|` without `hypot`'s overflow care: envelope values are far from the f64 limits, and this is the hot
/// loop of the fault-band features (hypot cost 10 % of a replay). The square roots are most of the cost, and
/// they run at the same rate per value whatever the vector width, so there is no CPU dispatch here; the mean
/// is a fixed-lane sum (vectorized, the same bits on every CPU).
fn magnitudes_centred(z: &[Complex64], scale: f64, env: &mut [f64]) {
    debug_assert_eq!(z.len(), env.len());
    for (e, c) in env.iter_mut().zip(z) {
        *e = (c.re * c.re + c.im * c.im).sqrt() * scale;
    }
    let mean = sum_lanes(env) * (1.0 / env.len() as f64);
    for e in env.iter_mut() {
        *e -= mean;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustfft::FftPlanner;

    /// The envelope spectrum with complex FFTs throughout (the stage as first written): the analytic
    /// signal from the full spectrum, `|z|`, the mean removed, the full spectrum of the envelope.
    fn reference(x: &[f64], fs: f64, band: Option<[f64; 2]>) -> Vec<f64> {
        let n = x.len();
        let plan = EnvelopeSpectrumPlan::new(n, fs, band).unwrap();
        let (a, b) = plan.keep;
        let mut planner = FftPlanner::<f64>::new();
        let mut buf: Vec<Complex64> = x.iter().map(|&v| Complex64::new(v, 0.0)).collect();
        planner.plan_fft_forward(n).process(&mut buf);
        for (k, c) in buf.iter_mut().enumerate() {
            *c = if (a..=b).contains(&k) {
                *c * 2.0
            } else {
                Complex64::new(0.0, 0.0)
            };
        }
        planner.plan_fft_inverse(n).process(&mut buf);
        let env: Vec<f64> = buf.iter().map(|c| c.norm() / n as f64).collect();
        let mean = env.iter().sum::<f64>() / n as f64;
        let mut e: Vec<Complex64> = env.iter().map(|&v| Complex64::new(v - mean, 0.0)).collect();
        planner.plan_fft_forward(n).process(&mut e);
        e[..n / 2 + 1]
            .iter()
            .map(|c| c.norm_sqr() / n as f64)
            .collect()
    }

    #[test]
    fn real_input_transforms_agree_with_the_complex_reference() {
        let mut s = 99u64;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for (n, band) in [
            (2048, Some([2000.0, 4700.0])),
            (2048, None),
            (1200, Some([2000.0, 4000.0])),
            (1001, None),
            (16, Some([1000.0, 5000.0])),
        ] {
            let fs = 12_000.0;
            let x: Vec<f64> = (0..n)
                .map(|i| {
                    let t = i as f64 / fs;
                    (1.0 + 0.5 * (2.0 * std::f64::consts::PI * 97.0 * t).cos())
                        * (2.0 * std::f64::consts::PI * 3100.0 * t).sin()
                        + 0.3 * next()
                })
                .collect();
            let want = reference(&x, fs, band);
            let mut plan = EnvelopeSpectrumPlan::new(n, fs, band).unwrap();
            let mut got = vec![f64::NAN; plan.n_bins()];
            // Twice: the buffers the transforms clobber must not leak into the next window.
            for _ in 0..2 {
                plan.process(&x, &mut got).unwrap();
                let top = want.iter().fold(0.0f64, |m, &v| m.max(v));
                for (k, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert!(
                        (g - w).abs() <= 1e-12 * top,
                        "n {n} band {band:?} bin {k}: {g} vs {w}"
                    );
                }
            }
        }
    }
}
