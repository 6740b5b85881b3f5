//! Envelope analysis, the one implementation of the workspace: the analytic signal (Hilbert transform), the
//! envelope, and the envelope's amplitude and power spectra, with an optional FFT-domain band-pass (a
//! brick-wall mask on the FFT bins; zero phase, no transition band — simple and exact on the bin grid, at the
//! price of some time-domain ringing).
//!
//! [`EnvelopePlan`] is planned once for a length `n`; its calls take input, output and a complex scratch of
//! [`EnvelopePlan::scratch_len`] values and do not allocate. Both forward transforms take real input
//! (`realfft`: half the work of a complex FFT); only the inverse of the analytic spectrum is a complex FFT.
//!
//! # Definitions
//!
//! For `x` of `n` samples at `fs`, `X = FFT(x)`, bin `k` at `k · fs / n` Hz ([`EnvelopePlan::bin_frequency`]):
//!
//! - **analytic signal** ([`EnvelopePlan::process_analytic`]): `z = IFFT(G · X)`, where the inverse FFT
//!   includes its `1 / n`. The gain `G[k]` is 2 on the positive-frequency bins `1 ..= ⌈n/2⌉ − 1` that are
//!   kept, 1 on the DC bin and (even `n`) the Nyquist bin `n/2` when they are kept, 0 on every other bin
//!   (all negative frequencies). Which bins are kept:
//!   - [`EdgeBins::Keep`] (the default, [`EnvelopePlan::new`]): every bin — exactly `scipy.signal.hilbert`;
//!   - [`EdgeBins::Drop`] ([`EnvelopePlan::with_edge_bins`]): DC and Nyquist are zeroed, only strictly positive
//!     frequencies remain (the envelope of the oscillation, without the signal's mean — what the bearing
//!     fault-band features use);
//!   - a band `[lo, hi]` Hz ([`EnvelopePlan::with_band`]): only the bins whose centre lies in the band (the
//!     DC bin when `lo = 0`, the Nyquist bin when `hi = fs / 2`, and only if [`EdgeBins`] keeps them): the
//!     envelope of the band-passed signal (classic bearing envelope analysis of the resonance the impacts
//!     excite).
//! - **envelope** ([`EnvelopePlan::process_envelope`]): `e = |z|`.
//! - the spectra are those of the envelope with its mean removed, `E = FFT(e − mean e)`, on bins
//!   `k = 0 ..= n/2` ([`EnvelopePlan::spectrum_len`] values), with two normalisations:
//!   - **amplitude spectrum** ([`EnvelopePlan::envelope_spectrum`]): single-sided, `A[k] = 2 |E[k]| / n` for
//!     `0 < k < n/2`, `A[n/2] = |E[n/2]| / n` for even `n`, `A[0] = 0`: an envelope component
//!     `a cos(2π k t / n)` gives `A[k] = a`;
//!   - **power spectrum** ([`EnvelopePlan::envelope_power_spectrum`]): `P[k] = |E[k]|² / n` on every bin
//!     (not doubled; `P[0]` is the rounding left of the removed mean): the periodogram the fault-band
//!     features integrate (`Σ_k P[k]` over `k = 0 .. n` would be `Σ (e − mean e)²`).
//!
//! # Rounding
//!
//! The sums run in a fixed order (the mean is a fixed-lane [`sum_lanes`], `|z|` is `√(re² + im²)`), so the
//! same input gives the same bits on every CPU that the FFT plans give the same bits on. The golden test
//! against scipy and a slow complex-FFT reference in this module's tests hold to 1e-10 and 1e-12.
//!
//! ```
//! use robodiag_dsp::envelope::EnvelopePlan;
//! let n = 1024;
//! let fs = 12_000.0;
//! // A 3 kHz carrier amplitude-modulated at a bin-aligned rate (bin 10 of 1024 at 12 kHz).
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
//!
//! The power spectrum with the positive frequencies of a band only, as the fault-band features read it:
//!
//! ```
//! use robodiag_dsp::envelope::{EdgeBins, EnvelopePlan};
//! // A 3 kHz carrier amplitude-modulated at 100 Hz: the envelope spectrum peaks at 100 Hz.
//! let (fs, n) = (12_000.0, 1200);
//! let x: Vec<f64> = (0..n).map(|i| {
//!     let t = i as f64 / fs;
//!     (1.0 + 0.5 * (2.0 * std::f64::consts::PI * 100.0 * t).cos()) * (2.0 * std::f64::consts::PI * 3000.0 * t).sin()
//! }).collect();
//! let plan = EnvelopePlan::new(n)?.with_edge_bins(EdgeBins::Drop).with_band(fs, 2000.0, 4000.0)?;
//! let mut power = vec![0.0; plan.spectrum_len()];
//! let mut scratch = vec![Default::default(); plan.scratch_len()];
//! plan.envelope_power_spectrum(&x, &mut power, &mut scratch)?;
//! let peak = (1..power.len()).max_by(|&a, &b| power[a].total_cmp(&power[b])).unwrap();
//! assert_eq!(plan.bin_frequency(peak, fs), 100.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::sync::Arc;

use realfft::RealToComplex;
use rustfft::Fft;
pub use rustfft::num_complex::Complex;

use crate::fft::FftPlanners;
use crate::real::{Real, first_non_finite, sum_lanes};

/// Errors from [`EnvelopePlan::new`], [`EnvelopePlan::with_planners`] and [`EnvelopePlan::with_band`].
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
    /// A valid band between two FFT bins: no positive-frequency bin would be kept.
    #[error(
        "band [{lo}, {hi}] Hz holds no positive-frequency bin of a {n}-point FFT at {sample_rate} Hz; expected a band at least one bin ({sample_rate} / {n} Hz) wide"
    )]
    NoBins {
        /// Lower edge.
        lo: f64,
        /// Upper edge.
        hi: f64,
        /// Sample rate.
        sample_rate: f64,
        /// Plan length.
        n: usize,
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

/// Whether the analytic signal keeps the DC and Nyquist bins (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EdgeBins {
    /// DC and (even `n`) Nyquist at gain 1: `scipy.signal.hilbert`.
    #[default]
    Keep,
    /// DC and Nyquist zeroed: strictly positive frequencies only.
    Drop,
}

/// The gains of the analytic spectrum: DC (gain 1) if `dc`, positive bins `lo..=hi` (gain 2; empty when
/// `lo > hi`), the Nyquist bin `n/2` of an even `n` (gain 1) if `nyquist`; every other bin 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Mask {
    dc: bool,
    lo: usize,
    hi: usize,
    nyquist: bool,
}

/// A planned envelope analysis for `n`-sample signals (see the module docs).
#[derive(Clone)]
pub struct EnvelopePlan {
    n: usize,
    edges: EdgeBins,
    /// Bins `band.0 ..= band.1` (in `0..=n/2`) lie in the band; all of them without one.
    band: (usize, usize),
    /// Real-input forward transform (`n` samples → `n / 2 + 1` bins).
    forward: Arc<dyn RealToComplex<f64>>,
    /// Complex inverse transform of the analytic spectrum.
    inverse: Arc<dyn Fft<f64>>,
    /// Scratch of the two transforms.
    fft_scratch: usize,
}

impl core::fmt::Debug for EnvelopePlan {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("EnvelopePlan")
            .field("n", &self.n)
            .field("edges", &self.edges)
            .field("band_bins", &(self.band.0..=self.band.1))
            .finish_non_exhaustive()
    }
}

/// The buffers one call works in, carved from the caller's scratch.
struct Work<'a> {
    /// `n / 2 + 1` bins of a forward transform.
    half: &'a mut [Complex<f64>],
    /// Scratch of the transforms.
    fft: &'a mut [Complex<f64>],
    /// `n` reals: the input, then the envelope (each clobbered by the forward transform).
    real: &'a mut [f64],
}

/// `c` seen as `2 · c.len()` reals (`Complex<f64>` is `#[repr(C)]` `re, im`; num-complex's `bytemuck`
/// feature makes it `Pod`, so the cast is checked and needs no `unsafe` here).
fn as_reals(c: &mut [Complex<f64>]) -> &mut [f64] {
    bytemuck::cast_slice_mut(c)
}

impl EnvelopePlan {
    /// Plans for `n` samples: every bin kept ([`EdgeBins::Keep`], no band), i.e. `scipy.signal.hilbert`.
    ///
    /// # Errors
    ///
    /// [`EnvelopePlanError::TooShort`] for `n < 2`.
    pub fn new(n: usize) -> Result<Self, EnvelopePlanError> {
        Self::with_planners(n, &mut FftPlanners::new())
    }

    /// [`EnvelopePlan::new`] taking its two FFT plans from `planners` (shared with the other stages planned
    /// there).
    ///
    /// # Errors
    ///
    /// As [`EnvelopePlan::new`].
    pub fn with_planners(n: usize, planners: &mut FftPlanners) -> Result<Self, EnvelopePlanError> {
        if n < 2 {
            return Err(EnvelopePlanError::TooShort { n });
        }
        let forward = planners.real_forward(n);
        let inverse = planners.complex_inverse(n);
        let fft_scratch = forward
            .get_scratch_len()
            .max(inverse.get_inplace_scratch_len());
        Ok(Self {
            n,
            edges: EdgeBins::Keep,
            band: (0, n / 2),
            forward,
            inverse,
            fft_scratch,
        })
    }

    /// Keeps or zeroes the DC and Nyquist bins of the analytic signal (with or without a band).
    #[must_use]
    pub fn with_edge_bins(mut self, edges: EdgeBins) -> Self {
        self.edges = edges;
        self
    }

    /// Restricts the analytic signal to the band `[lo, hi]` Hz: the bins whose centre lies in it.
    ///
    /// # Errors
    ///
    /// [`EnvelopePlanError::Band`] unless `0 <= lo < hi <= sample_rate / 2` and `sample_rate > 0`;
    /// [`EnvelopePlanError::NoBins`] when no positive-frequency bin lies in the band.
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
        let band = (
            (lo / df).ceil() as usize,
            ((hi / df).floor() as usize).min(self.n / 2),
        );
        let positive = (band.0.max(1), band.1.min(self.last_positive()));
        if positive.0 > positive.1 {
            return Err(EnvelopePlanError::NoBins {
                lo,
                hi,
                sample_rate,
                n: self.n,
            });
        }
        self.band = band;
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

    /// Length of either envelope spectrum: `n / 2 + 1`.
    pub fn spectrum_len(&self) -> usize {
        self.n / 2 + 1
    }

    /// Complex scratch length for every call.
    pub fn scratch_len(&self) -> usize {
        self.n + self.spectrum_len() + self.fft_scratch + self.n.div_ceil(2)
    }

    /// Frequency in Hz of bin `k` (of `X` or of an envelope spectrum) at `sample_rate`: `k · sample_rate / n`.
    pub fn bin_frequency(&self, k: usize, sample_rate: f64) -> f64 {
        k as f64 * sample_rate / self.n as f64
    }

    /// The highest strictly positive frequency bin, `⌈n/2⌉ − 1`.
    fn last_positive(&self) -> usize {
        self.n.div_ceil(2) - 1
    }

    fn mask(&self) -> Mask {
        let keep = self.edges == EdgeBins::Keep;
        let (lo, hi) = self.band;
        Mask {
            dc: keep && lo == 0,
            lo: lo.max(1),
            hi: hi.min(self.last_positive()),
            nyquist: keep && self.n.is_multiple_of(2) && hi == self.n / 2,
        }
    }

    fn check_in<T: Real>(&self, x: &[T]) -> Result<(), EnvelopeError> {
        Self::check("input", self.n, x.len())?;
        if let Some(index) = first_non_finite(x) {
            return Err(EnvelopeError::NonFinite { index });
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

    /// Checks the scratch and splits it into the analytic signal (`n`) and the other buffers.
    fn split<'a>(
        &self,
        scratch: &'a mut [Complex<f64>],
    ) -> Result<(&'a mut [Complex<f64>], Work<'a>), EnvelopeError> {
        let need = self.scratch_len();
        if scratch.len() < need {
            return Err(EnvelopeError::Length {
                buffer: "scratch",
                expected: need,
                actual: scratch.len(),
            });
        }
        let (z, rest) = scratch[..need].split_at_mut(self.n);
        Ok((z, self.work(rest)))
    }

    /// Splits `rest` (at least `scratch_len() − n` values) into the buffers besides the analytic signal.
    fn work<'a>(&self, rest: &'a mut [Complex<f64>]) -> Work<'a> {
        let (half, rest) = rest.split_at_mut(self.spectrum_len());
        let (fft, real) = rest.split_at_mut(self.fft_scratch);
        Work {
            half,
            fft,
            real: &mut as_reals(real)[..self.n],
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
        let (_, mut w) = self.split(scratch)?;
        self.analytic_times_n(x, out, &mut w);
        let inv_n = 1.0 / self.n as f64;
        for v in out.iter_mut() {
            *v = v.scale(inv_n);
        }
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
        let (z, mut w) = self.split(scratch)?;
        self.analytic_times_n(x, z, &mut w);
        magnitudes(z, 1.0 / self.n as f64, out);
        Ok(())
    }

    /// The single-sided amplitude spectrum of the envelope with its mean removed (`A` in the module docs) into
    /// `spectrum` (length [`spectrum_len`](Self::spectrum_len)). Does not allocate.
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
        self.check_in(x)?;
        Self::check("spectrum", self.spectrum_len(), spectrum.len())?;
        let (z, mut w) = self.split(scratch)?;
        self.centred_envelope_spectrum(x, z, &mut w);
        let scale = 2.0 / self.n as f64;
        for (s, c) in spectrum.iter_mut().zip(w.half.iter()) {
            *s = crate::real::magnitude(*c) * scale;
        }
        spectrum[0] = 0.0;
        if self.n.is_multiple_of(2) {
            spectrum[self.n / 2] *= 0.5;
        }
        Ok(())
    }

    /// The power spectrum `|FFT(e − mean e)|² / n` of the envelope (`P` in the module docs) into `power`
    /// (length [`spectrum_len`](Self::spectrum_len)). Does not allocate.
    ///
    /// # Errors
    ///
    /// As [`process_analytic`](Self::process_analytic).
    pub fn envelope_power_spectrum<T: Real>(
        &self,
        x: &[T],
        power: &mut [f64],
        scratch: &mut [Complex<f64>],
    ) -> Result<(), EnvelopeError> {
        self.check_in(x)?;
        Self::check("power spectrum", self.spectrum_len(), power.len())?;
        let (z, mut w) = self.split(scratch)?;
        self.centred_envelope_spectrum(x, z, &mut w);
        let inv_n = 1.0 / self.n as f64;
        for (p, c) in power.iter_mut().zip(w.half.iter()) {
            *p = c.norm_sqr() * inv_n;
        }
        Ok(())
    }

    /// `z = n · analytic(x)` (the inverse FFT without its `1 / n`).
    fn analytic_times_n<T: Real>(&self, x: &[T], z: &mut [Complex<f64>], w: &mut Work<'_>) {
        debug_assert_eq!(z.len(), self.n);
        for (r, &v) in w.real.iter_mut().zip(x) {
            *r = v.to_f64();
        }
        let done = self.forward.process_with_scratch(w.real, w.half, w.fft);
        // The buffers are cut to the lengths the plans report, so the transform always runs.
        debug_assert!(done.is_ok(), "{done:?}");
        let m = self.mask();
        let zero = Complex::new(0.0, 0.0);
        if m.lo <= m.hi {
            // Zeros outside the band only (the band is written next): the same values as a full fill.
            z[..m.lo].fill(zero);
            z[m.hi + 1..].fill(zero);
            for (o, &c) in z[m.lo..=m.hi].iter_mut().zip(&w.half[m.lo..=m.hi]) {
                *o = c * 2.0;
            }
        } else {
            z.fill(zero);
        }
        if m.dc {
            z[0] = w.half[0];
        }
        if m.nyquist {
            z[self.n / 2] = w.half[self.n / 2];
        }
        self.inverse.process_with_scratch(z, w.fft);
    }

    /// `w.half = FFT(e − mean e)`, `e = |analytic(x)|`.
    fn centred_envelope_spectrum<T: Real>(
        &self,
        x: &[T],
        z: &mut [Complex<f64>],
        w: &mut Work<'_>,
    ) {
        self.analytic_times_n(x, z, w);
        magnitudes(z, 1.0 / self.n as f64, w.real);
        let mean = sum_lanes(w.real) * (1.0 / self.n as f64);
        for e in w.real.iter_mut() {
            *e -= mean;
        }
        let done = self.forward.process_with_scratch(w.real, w.half, w.fft);
        debug_assert!(done.is_ok(), "{done:?}");
    }
}

/// `env[i] = |z[i]| · scale`.
///
/// `|z|` as `√(re² + im²)`, without `hypot`'s overflow care: envelope values are far from the f64 limits, and
/// this is the hot loop of the fault-band features (hypot cost 10 % of a replay). The square roots are most of
/// the cost, and they run at the same rate per value whatever the vector width, so there is no CPU dispatch
/// here.
fn magnitudes(z: &[Complex<f64>], scale: f64, env: &mut [f64]) {
    debug_assert_eq!(z.len(), env.len());
    for (e, c) in env.iter_mut().zip(z) {
        *e = (c.re * c.re + c.im * c.im).sqrt() * scale;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustfft::FftPlanner;

    /// The whole analysis with complex FFTs and in-order sums, straight from the module docs: the analytic
    /// signal from the full spectrum and the gains, `|z|`, the mean removed, the full spectrum of the
    /// envelope; returns (z, e, A, P).
    #[allow(clippy::type_complexity)]
    fn reference(
        x: &[f64],
        plan: &EnvelopePlan,
    ) -> (Vec<Complex<f64>>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let n = x.len();
        let m = plan.mask();
        let mut planner = FftPlanner::<f64>::new();
        let mut buf: Vec<Complex<f64>> = x.iter().map(|&v| Complex::new(v, 0.0)).collect();
        planner.plan_fft_forward(n).process(&mut buf);
        for (k, c) in buf.iter_mut().enumerate() {
            let gain = if k == 0 {
                if m.dc { 1.0 } else { 0.0 }
            } else if (m.lo..=m.hi).contains(&k) {
                2.0
            } else if n.is_multiple_of(2) && k == n / 2 && m.nyquist {
                1.0
            } else {
                0.0
            };
            *c *= gain;
        }
        planner.plan_fft_inverse(n).process(&mut buf);
        let z: Vec<Complex<f64>> = buf.iter().map(|c| c / n as f64).collect();
        let env: Vec<f64> = z.iter().map(|c| c.norm()).collect();
        let mean = env.iter().sum::<f64>() / n as f64;
        let mut e: Vec<Complex<f64>> = env.iter().map(|&v| Complex::new(v - mean, 0.0)).collect();
        planner.plan_fft_forward(n).process(&mut e);
        let amplitude = (0..=n / 2)
            .map(|k| match k {
                0 => 0.0,
                k if n.is_multiple_of(2) && k == n / 2 => e[k].norm() / n as f64,
                k => 2.0 * e[k].norm() / n as f64,
            })
            .collect();
        let power = e[..n / 2 + 1]
            .iter()
            .map(|c| c.norm_sqr() / n as f64)
            .collect();
        (z, env, amplitude, power)
    }

    fn close(got: &[f64], want: &[f64], what: &str) {
        let top = want.iter().fold(0.0f64, |m, &v| m.max(v.abs()));
        for (k, (g, w)) in got.iter().zip(want).enumerate() {
            assert!((g - w).abs() <= 1e-12 * top, "{what} [{k}]: {g} vs {w}");
        }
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
        let fs = 12_000.0;
        for (n, band) in [
            (2048, Some([2000.0, 4700.0])),
            (2048, None),
            (2048, Some([0.0, 6000.0])),
            (1200, Some([2000.0, 4000.0])),
            (1001, None),
            (1001, Some([0.0, 1000.0])),
            (16, Some([1000.0, 5000.0])),
            (5, None),
            (4, None),
            (2, None),
        ] {
            let x: Vec<f64> = (0..n)
                .map(|i| {
                    let t = i as f64 / fs;
                    0.2 + (1.0 + 0.5 * (2.0 * std::f64::consts::PI * 97.0 * t).cos())
                        * (2.0 * std::f64::consts::PI * 3100.0 * t).sin()
                        + 0.3 * next()
                })
                .collect();
            for edges in [EdgeBins::Keep, EdgeBins::Drop] {
                let mut plan = EnvelopePlan::new(n).unwrap().with_edge_bins(edges);
                if let Some([lo, hi]) = band {
                    plan = plan.with_band(fs, lo, hi).unwrap();
                }
                let what = format!("n {n} band {band:?} {edges:?}");
                let (z, env, amplitude, power) = reference(&x, &plan);
                // Scratch full of garbage, twice: nothing a call leaves behind may leak into the next.
                let mut scratch = vec![Complex::new(f64::NAN, f64::INFINITY); plan.scratch_len()];
                for _ in 0..2 {
                    let mut got_z = vec![Complex::new(f64::NAN, 0.0); n];
                    plan.process_analytic(&x, &mut got_z, &mut scratch).unwrap();
                    let re: Vec<f64> = got_z.iter().map(|c| c.re).collect();
                    let im: Vec<f64> = got_z.iter().map(|c| c.im).collect();
                    close(&re, &z.iter().map(|c| c.re).collect::<Vec<_>>(), &what);
                    close(&im, &z.iter().map(|c| c.im).collect::<Vec<_>>(), &what);
                    let mut got = vec![f64::NAN; n];
                    plan.process_envelope(&x, &mut got, &mut scratch).unwrap();
                    close(&got, &env, &what);
                    let mut got = vec![f64::NAN; plan.spectrum_len()];
                    plan.envelope_spectrum(&x, &mut got, &mut scratch).unwrap();
                    close(&got, &amplitude, &what);
                    plan.envelope_power_spectrum(&x, &mut got, &mut scratch)
                        .unwrap();
                    close(&got, &power, &what);
                }
            }
        }
    }

    #[test]
    fn the_band_and_the_edge_bins_pick_the_bins() {
        let fs = 8.0;
        let plan = EnvelopePlan::new(8).unwrap();
        assert_eq!(
            plan.mask(),
            Mask {
                dc: true,
                lo: 1,
                hi: 3,
                nyquist: true
            }
        );
        let dropped = plan.clone().with_edge_bins(EdgeBins::Drop);
        assert_eq!(
            dropped.mask(),
            Mask {
                dc: false,
                lo: 1,
                hi: 3,
                nyquist: false
            }
        );
        // Bin centres 0, 1, 2, 3, 4 Hz: [1.5, 3] holds bins 2 and 3; [0, 4] all of them.
        let b = plan.clone().with_band(fs, 1.5, 3.0).unwrap();
        assert_eq!(
            (b.mask().dc, b.mask().lo, b.mask().hi, b.mask().nyquist),
            (false, 2, 3, false)
        );
        let b = plan.clone().with_band(fs, 0.0, 4.0).unwrap();
        assert_eq!(b.mask(), plan.mask());
        let b = b.with_edge_bins(EdgeBins::Drop);
        assert_eq!(b.mask(), dropped.mask());
        // Odd n has no Nyquist bin.
        let odd = EnvelopePlan::new(7).unwrap();
        assert_eq!((odd.mask().hi, odd.mask().nyquist), (3, false));
        // A band between two bins, or one that holds only DC or only Nyquist.
        for (lo, hi) in [(1.2, 1.8), (0.0, 0.5), (3.5, 4.0)] {
            assert!(matches!(
                plan.clone().with_band(fs, lo, hi),
                Err(EnvelopePlanError::NoBins { .. })
            ));
        }
        for (rate, lo, hi) in [
            (fs, 3.0, 2.0),
            (fs, -1.0, 2.0),
            (fs, 1.0, 4.5),
            (0.0, 0.0, 1.0),
            (fs, f64::NAN, 2.0),
        ] {
            assert!(matches!(
                plan.clone().with_band(rate, lo, hi),
                Err(EnvelopePlanError::Band { .. })
            ));
        }
        assert_eq!(
            EnvelopePlan::new(1).unwrap_err(),
            EnvelopePlanError::TooShort { n: 1 }
        );
    }

    #[test]
    fn wrong_buffers_are_refused() {
        let plan = EnvelopePlan::new(8).unwrap();
        let x = [1.0f64; 8];
        let mut s = vec![0.0; plan.spectrum_len()];
        let mut short = vec![Complex::default(); plan.scratch_len() - 1];
        assert_eq!(
            plan.envelope_power_spectrum(&x, &mut s, &mut short),
            Err(EnvelopeError::Length {
                buffer: "scratch",
                expected: plan.scratch_len(),
                actual: plan.scratch_len() - 1
            })
        );
        let mut scratch = vec![Complex::default(); plan.scratch_len() + 3];
        assert!(matches!(
            plan.envelope_power_spectrum(&x[..7], &mut s, &mut scratch),
            Err(EnvelopeError::Length {
                buffer: "input",
                ..
            })
        ));
        assert!(matches!(
            plan.envelope_spectrum(&x, &mut s[..4], &mut scratch),
            Err(EnvelopeError::Length {
                buffer: "spectrum",
                ..
            })
        ));
        let mut bad = x;
        bad[5] = f64::INFINITY;
        assert_eq!(
            plan.envelope_power_spectrum(&bad, &mut s, &mut scratch),
            Err(EnvelopeError::NonFinite { index: 5 })
        );
    }
}
