//! The envelope power spectrum the fault-band features read.
//!
//! For a window `x` of `n` samples at `fs`: the analytic signal by FFT (negative frequencies zeroed,
//! positive ones doubled — the Hilbert transform), restricted to a band `[lo, hi]` Hz when one is given
//! (the resonance band the impacts excite: every bin outside it is zeroed too), the envelope `|z|` with its
//! mean removed, and its one-sided power spectrum `|FFT(env)|² / n` on bins `k · fs / n`, `k = 0 ..= n/2`.
//!
//! This small planned stage was written before `robodiag-dsp::envelope` landed; moving the fault bands onto
//! that module is a follow-up (the two should agree; this one is checked by the doc example and the CWRU
//! test). Allocates only in [`EnvelopeSpectrumPlan::new`].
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

use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};

/// Bad envelope-spectrum settings or input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvelopeError {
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
    forward: Arc<dyn Fft<f64>>,
    inverse: Arc<dyn Fft<f64>>,
    buf: Vec<Complex64>,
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
    /// [`EnvelopeError::Layout`], [`EnvelopeError::Band`].
    pub fn new(n: usize, fs: f64, band_hz: Option<[f64; 2]>) -> Result<Self, EnvelopeError> {
        if n < 4 || !(fs.is_finite() && fs > 0.0) {
            return Err(EnvelopeError::Layout { n, fs });
        }
        let nyquist = fs / 2.0;
        let df = fs / n as f64;
        let last_positive = n.div_ceil(2) - 1; // bins 1..=last_positive are strictly positive frequencies
        let keep = match band_hz {
            None => (1, last_positive),
            Some([lo, hi]) => {
                if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo < hi && hi <= nyquist) {
                    return Err(EnvelopeError::Band { lo, hi, nyquist });
                }
                let a = ((lo / df).ceil() as usize).max(1);
                let b = ((hi / df).floor() as usize).min(last_positive);
                if b < a {
                    return Err(EnvelopeError::Band { lo, hi, nyquist });
                }
                (a, b)
            }
        };
        let mut planner = FftPlanner::<f64>::new();
        let forward = planner.plan_fft_forward(n);
        let inverse = planner.plan_fft_inverse(n);
        let scratch_len = forward
            .get_inplace_scratch_len()
            .max(inverse.get_inplace_scratch_len());
        Ok(Self {
            n,
            fs,
            keep,
            forward,
            inverse,
            buf: vec![Complex64::new(0.0, 0.0); n],
            fft_scratch: vec![Complex64::new(0.0, 0.0); scratch_len],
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
    /// [`EnvelopeError::Buffer`] for wrong lengths. (Finiteness is the caller's check.)
    pub fn process(&mut self, x: &[f64], power: &mut [f64]) -> Result<(), EnvelopeError> {
        if x.len() != self.n {
            return Err(EnvelopeError::Buffer {
                what: "input",
                expected: self.n,
                got: x.len(),
            });
        }
        if power.len() != self.n_bins() {
            return Err(EnvelopeError::Buffer {
                what: "spectrum",
                expected: self.n_bins(),
                got: power.len(),
            });
        }
        for (b, &v) in self.buf.iter_mut().zip(x) {
            *b = Complex64::new(v, 0.0);
        }
        self.forward
            .process_with_scratch(&mut self.buf, &mut self.fft_scratch);
        let (a, b) = self.keep;
        for (k, c) in self.buf.iter_mut().enumerate() {
            *c = if k >= a && k <= b {
                *c * 2.0
            } else {
                Complex64::new(0.0, 0.0)
            };
        }
        self.inverse
            .process_with_scratch(&mut self.buf, &mut self.fft_scratch);
        let inv_n = 1.0 / self.n as f64;
        let mut mean = 0.0;
        for c in self.buf.iter_mut() {
            // |c| without `hypot`'s overflow care: envelope values are far from the f64 limits, and this is
            // the hot loop of the fault-band features (hypot cost 10 % of a replay).
            let e = (c.re * c.re + c.im * c.im).sqrt() * inv_n;
            *c = Complex64::new(e, 0.0);
            mean += e;
        }
        mean *= inv_n;
        for c in self.buf.iter_mut() {
            c.re -= mean;
        }
        self.forward
            .process_with_scratch(&mut self.buf, &mut self.fft_scratch);
        for (p, c) in power.iter_mut().zip(&self.buf) {
            *p = c.norm_sqr() * inv_n;
        }
        Ok(())
    }
}
