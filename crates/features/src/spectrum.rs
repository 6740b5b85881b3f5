//! Relative band powers of the window's spectrum, on a log scale: the `spectral-bands` block.
//!
//! For a window `x` of `n` samples at `fs`: the mean is removed, a symmetric Hann taper
//! `w[i] = 0.5 − 0.5·cos(2πi/(n−1))` (NumPy's `np.hanning`) is applied, and the power spectrum
//! `P[k] = |FFT(w·x)[k]|²` is taken on bins `f_k = k·fs/n`, `k = 0 ..= n/2`. The range `[lo, hi)` Hz is cut
//! into `bands` equal bands; band `b` sums the bins with `edge_b <= f_k < edge_{b+1}`. The features are
//! `log10(P_b / Σ P + 1e-12)` (`scale = "log-relative"`, the default) or `P_b / Σ P` (`"relative"`).
//!
//! Why this block exists: on the CWRU recordings the structural resonances the fault impacts excite keep
//! their place in frequency when the motor load changes, while the overall level moves. Relative band powers
//! are blind to the level, and an FFT partition separates neighbouring bands far more sharply than a db4
//! wavelet packet does (whose bands overlap and alias). Trained on one load and scored on the other three,
//! 64 such bands alone classify 93–95 % of the fault windows against 78–85 % for the level-5…7 packet
//! energies (a NumPy prototype with scikit-learn classifiers; `reports/accuracy.md` has the engine's figures).
//!
//! A window with no power in the range (all samples equal) has no spectral shape: every band then gets the
//! same share `1 / bands`. The spectrum is a real-input FFT (`realfft`: half the work of a complex FFT of
//! the same length). Allocates only in [`BandSpectrumPlan::new`].
//!
//! ```
//! use robodiag_features::spectrum::{BandSpectrumPlan, SpectralScale};
//! // A 1 kHz tone at 12 kHz: nearly all the power is in the band holding 1 kHz.
//! let (fs, n) = (12_000.0, 2048);
//! let x: Vec<f64> = (0..n).map(|i| (2.0 * std::f64::consts::PI * 1000.0 * i as f64 / fs).sin()).collect();
//! let mut plan = BandSpectrumPlan::new(n, fs, 16, [0.0, 4800.0], SpectralScale::Relative).unwrap();
//! let mut out = vec![0.0; 16];
//! plan.process(&x, &mut out).unwrap();
//! assert!(out[3] > 0.99); // band 3 is [900, 1200) Hz
//! assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-12);
//! ```

use std::sync::Arc;

use realfft::RealToComplex;
use rustfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};

use crate::fft::FftPlanners;
use robodiag_dsp::real::sum_lanes;

/// The floor added before the logarithm (a band share of zero gives −12).
pub const LOG_FLOOR: f64 = 1e-12;

/// How band powers are reported.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SpectralScale {
    /// `log10(share + 1e-12)`.
    #[default]
    LogRelative,
    /// The share of the range's power, in `[0, 1]`.
    Relative,
}

/// Bad settings or buffers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpectrumError {
    /// Window too short or sample rate not positive.
    #[error(
        "spectral bands: need a window of at least 4 samples and a positive sample rate, got {n} at {fs} Hz"
    )]
    Layout {
        /// Window.
        n: usize,
        /// Sample rate.
        fs: f64,
    },
    /// A range that is not `0 <= lo < hi <= fs/2`.
    #[error(
        "spectral bands: range [{lo}, {hi}] Hz must satisfy 0 <= lo < hi <= {nyquist} (Nyquist)"
    )]
    Range {
        /// Low edge.
        lo: f64,
        /// High edge.
        hi: f64,
        /// Nyquist frequency.
        nyquist: f64,
    },
    /// More bands than the window resolves: some band would hold no FFT bin.
    #[error(
        "spectral bands: {bands} bands of {width} Hz over [{lo}, {hi}] Hz leave band {empty} without an FFT bin \
         (bins are {bin_hz} Hz apart for this window); use fewer bands or a longer window"
    )]
    EmptyBand {
        /// Bands asked for.
        bands: usize,
        /// Band width.
        width: f64,
        /// Low edge.
        lo: f64,
        /// High edge.
        hi: f64,
        /// The first empty band.
        empty: usize,
        /// Bin spacing.
        bin_hz: f64,
    },
    /// Wrong buffer length.
    #[error("spectral bands: {what} needs {expected} values, got {got}")]
    Buffer {
        /// Which buffer.
        what: &'static str,
        /// Length needed.
        expected: usize,
        /// Length given.
        got: usize,
    },
}

/// A planned band spectrum for windows of one length (see the module docs).
pub struct BandSpectrumPlan {
    n: usize,
    scale: SpectralScale,
    /// `band_start[b] .. band_start[b + 1]` are band b's bins.
    band_start: Vec<usize>,
    taper: Vec<f64>,
    fft: Arc<dyn RealToComplex<f64>>,
    /// The tapered window (the FFT's input, clobbered by it).
    tapered: Vec<f64>,
    /// Bins `0 ..= n/2`.
    spectrum: Vec<Complex64>,
    fft_scratch: Vec<Complex64>,
}

impl std::fmt::Debug for BandSpectrumPlan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BandSpectrumPlan")
            .field("n", &self.n)
            .field("bands", &self.bands())
            .field("scale", &self.scale)
            .finish_non_exhaustive()
    }
}

impl BandSpectrumPlan {
    /// Plans the FFT, the taper and the band edges for windows of `n` samples at `fs` Hz.
    ///
    /// # Errors
    ///
    /// [`SpectrumError::Layout`], [`SpectrumError::Range`], and [`SpectrumError::EmptyBand`] when a band
    /// would hold no bin (`bands = 0` counts as a layout error).
    pub fn new(
        n: usize,
        fs: f64,
        bands: usize,
        range_hz: [f64; 2],
        scale: SpectralScale,
    ) -> Result<Self, SpectrumError> {
        Self::with_planners(n, fs, bands, range_hz, scale, &mut FftPlanners::new())
    }

    /// [`BandSpectrumPlan::new`] taking its FFT from `planners` (shared with the other stages planned there).
    ///
    /// # Errors
    ///
    /// As [`BandSpectrumPlan::new`].
    pub fn with_planners(
        n: usize,
        fs: f64,
        bands: usize,
        range_hz: [f64; 2],
        scale: SpectralScale,
        planners: &mut FftPlanners,
    ) -> Result<Self, SpectrumError> {
        if n < 4 || bands == 0 || !(fs.is_finite() && fs > 0.0) {
            return Err(SpectrumError::Layout { n, fs });
        }
        let nyquist = fs / 2.0;
        let [lo, hi] = range_hz;
        if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo < hi && hi <= nyquist) {
            return Err(SpectrumError::Range { lo, hi, nyquist });
        }
        let bin_hz = fs / n as f64;
        let n_bins = n / 2 + 1;
        let width = (hi - lo) / bands as f64;
        // First bin at or above each edge (bins are f_k = k·bin_hz; the comparison is done in Hz, as
        // NumPy's `searchsorted(rfftfreq(n, 1/fs), edges)` does).
        let first_at_or_above = |edge: f64| {
            (0..n_bins)
                .find(|&k| k as f64 * bin_hz >= edge)
                .unwrap_or(n_bins)
        };
        let band_start: Vec<usize> = (0..=bands)
            .map(|b| {
                first_at_or_above(if b == bands {
                    hi
                } else {
                    lo + b as f64 * width
                })
            })
            .collect();
        if let Some(empty) = (0..bands).find(|&b| band_start[b + 1] <= band_start[b]) {
            return Err(SpectrumError::EmptyBand {
                bands,
                width,
                lo,
                hi,
                empty,
                bin_hz,
            });
        }
        let taper = (0..n)
            .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64).cos())
            .collect();
        let fft = planners.real_forward(n);
        Ok(Self {
            n,
            scale,
            band_start,
            taper,
            fft_scratch: fft.make_scratch_vec(),
            tapered: fft.make_input_vec(),
            spectrum: fft.make_output_vec(),
            fft,
        })
    }

    /// Window length.
    pub fn window_len(&self) -> usize {
        self.n
    }

    /// Number of bands (features).
    pub fn bands(&self) -> usize {
        self.band_start.len() - 1
    }

    /// The bins `first..end` band `b` sums (`b < bands()`).
    pub fn band_bins(&self, b: usize) -> std::ops::Range<usize> {
        self.band_start[b]..self.band_start[b + 1]
    }

    /// Writes the band features of `x` into `out` (`bands()` values). Allocates nothing.
    ///
    /// # Errors
    ///
    /// [`SpectrumError::Buffer`] for wrong lengths. (Finiteness is the caller's check.)
    pub fn process(&mut self, x: &[f64], out: &mut [f64]) -> Result<(), SpectrumError> {
        if x.len() != self.n {
            return Err(SpectrumError::Buffer {
                what: "input",
                expected: self.n,
                got: x.len(),
            });
        }
        if out.len() != self.bands() {
            return Err(SpectrumError::Buffer {
                what: "output",
                expected: self.bands(),
                got: out.len(),
            });
        }
        let mean = sum_lanes(x) / self.n as f64;
        for ((b, &v), &w) in self.tapered.iter_mut().zip(x).zip(&self.taper) {
            *b = (v - mean) * w;
        }
        let done = self.fft.process_with_scratch(
            &mut self.tapered,
            &mut self.spectrum,
            &mut self.fft_scratch,
        );
        // The buffers were made by the plan itself, so the lengths always fit.
        debug_assert!(done.is_ok(), "{done:?}");
        let mut total = 0.0;
        for (o, se) in out.iter_mut().zip(self.band_start.windows(2)) {
            let p: f64 = self.spectrum[se[0]..se[1]]
                .iter()
                .map(|c| c.norm_sqr())
                .sum();
            *o = p;
            total += p;
        }
        let bands = out.len() as f64;
        for o in out.iter_mut() {
            let share = if total > 0.0 { *o / total } else { 1.0 / bands };
            *o = match self.scale {
                SpectralScale::LogRelative => (share + LOG_FLOOR).log10(),
                SpectralScale::Relative => share,
            };
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn real_input_fft_agrees_with_a_complex_fft() {
        use rustfft::FftPlanner;
        for (n, bands) in [(2048, 64), (1000, 10), (257, 8)] {
            let fs = 12_000.0;
            let x: Vec<f64> = (0..n)
                .map(|i| ((i * 7919) % 613) as f64 / 300.0 - 1.0 + (i as f64 * 0.3).sin())
                .collect();
            let mut plan =
                BandSpectrumPlan::new(n, fs, bands, [0.0, 4800.0], SpectralScale::Relative)
                    .unwrap();
            let mut got = vec![f64::NAN; bands];
            plan.process(&x, &mut got).unwrap();
            // The same shares from a complex FFT of the tapered, centred window.
            let mean = x.iter().sum::<f64>() / n as f64;
            let mut buf: Vec<Complex64> = x
                .iter()
                .zip(&plan.taper)
                .map(|(&v, &w)| Complex64::new((v - mean) * w, 0.0))
                .collect();
            FftPlanner::<f64>::new()
                .plan_fft_forward(n)
                .process(&mut buf);
            let p: Vec<f64> = (0..bands)
                .map(|b| buf[plan.band_bins(b)].iter().map(|c| c.norm_sqr()).sum())
                .collect();
            let total: f64 = p.iter().sum();
            for (b, (g, w)) in got.iter().zip(&p).enumerate() {
                assert!(
                    (g - w / total).abs() < 1e-13,
                    "n {n} band {b}: {g} vs {}",
                    w / total
                );
            }
        }
    }

    #[test]
    fn band_edges_follow_the_bins() {
        let plan = BandSpectrumPlan::new(
            2048,
            12_000.0,
            64,
            [0.0, 4800.0],
            SpectralScale::LogRelative,
        )
        .unwrap();
        // 75 Hz bands, bins 5.859375 Hz apart: band 0 is bins 0..=12 (0 … 70.3 Hz), band 1 starts at 76.2 Hz.
        assert_eq!(plan.band_bins(0), 0..13);
        assert_eq!(plan.band_bins(1), 13..26);
        // The last band ends below 4800 Hz: 819 · 5.859375 = 4798.8 Hz is its last bin.
        assert_eq!(plan.band_bins(63).end, 820);
    }

    #[test]
    fn shares_sum_to_one_and_ignore_the_level() {
        let n = 1024;
        let x: Vec<f64> = (0..n)
            .map(|i| ((i * 7919) % 101) as f64 / 50.0 - 1.0)
            .collect();
        let big: Vec<f64> = x.iter().map(|v| 1000.0 * v + 3.0).collect();
        let mut plan =
            BandSpectrumPlan::new(n, 1000.0, 20, [0.0, 500.0], SpectralScale::Relative).unwrap();
        let (mut a, mut b) = (vec![0.0; 20], vec![0.0; 20]);
        plan.process(&x, &mut a).unwrap();
        plan.process(&big, &mut b).unwrap();
        assert!((a.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        for (p, q) in a.iter().zip(&b) {
            assert!((p - q).abs() < 1e-12, "{p} vs {q}");
        }
    }

    #[test]
    fn a_flat_window_gets_equal_shares() {
        let mut plan =
            BandSpectrumPlan::new(256, 1000.0, 8, [0.0, 500.0], SpectralScale::LogRelative)
                .unwrap();
        let mut out = vec![0.0; 8];
        plan.process(&[2.5; 256], &mut out).unwrap();
        for v in out {
            assert!((v - (0.125f64 + LOG_FLOOR).log10()).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_layouts_are_refused() {
        let s = SpectralScale::LogRelative;
        assert!(matches!(
            BandSpectrumPlan::new(2, 1000.0, 4, [0.0, 500.0], s),
            Err(SpectrumError::Layout { .. })
        ));
        assert!(matches!(
            BandSpectrumPlan::new(256, 1000.0, 0, [0.0, 500.0], s),
            Err(SpectrumError::Layout { .. })
        ));
        assert!(matches!(
            BandSpectrumPlan::new(256, 1000.0, 4, [0.0, 600.0], s),
            Err(SpectrumError::Range { .. })
        ));
        assert!(matches!(
            BandSpectrumPlan::new(256, 1000.0, 4, [300.0, 200.0], s),
            Err(SpectrumError::Range { .. })
        ));
        // 256 samples at 1 kHz: bins 3.9 Hz apart; 200 bands of 2.5 Hz leave some empty.
        let e = BandSpectrumPlan::new(256, 1000.0, 200, [0.0, 500.0], s).unwrap_err();
        assert!(e.to_string().contains("without an FFT bin"), "{e}");
        let mut plan = BandSpectrumPlan::new(256, 1000.0, 4, [0.0, 500.0], s).unwrap();
        assert!(matches!(
            plan.process(&[0.0; 255], &mut [0.0; 4]),
            Err(SpectrumError::Buffer { .. })
        ));
        assert!(matches!(
            plan.process(&[0.0; 256], &mut [0.0; 3]),
            Err(SpectrumError::Buffer { .. })
        ));
    }
}
