//! The spectral-kurtosis filter bank: a frequency-domain form of Antoni's fast kurtogram.
//!
//! Antoni's fast kurtogram (J. Antoni, "Fast computation of the kurtogram for the detection of transient
//! faults", MSSP 21 (2007) 108–124) splits `[0, fs/2]` on a 1/3-binary tree: level 0 is one band, level 1
//! two, level 1.6 three, level 2 four, level 2.6 six, … — `nb ∈ {1, 2, 3, 4, 6, 8, 12, 16, …}` bands of
//! width `fs / (2 nb)` — and takes, for each band, the kurtosis of its decimated complex envelope `c`:
//!
//! ```text
//! K = mean |c|⁴ / (mean |c|²)² − 2        (0 for complex Gaussian noise)
//! ```
//!
//! Here the filters are ideal (brick-wall) bands on the FFT grid of the whole window instead of the
//! quasi-analytic FIR tree: band `j` of a level with `nb` bands keeps the `B = ⌊(n/2) / nb⌋` positive bins
//! starting at bin `⌊j (n/2) / nb⌋`, and its complex envelope, critically decimated as in the tree, is the
//! `B`-point inverse FFT of those bins (the band shifted to baseband). One forward FFT of the window and one
//! small inverse FFT per band: planned once per level, no allocation per window. The kurtosis is invariant
//! to the FFT's scale, so no normalisation is applied. Bins outside the configured frequency range
//! `[band_lo_hz, band_hi_hz]` are zeroed before the inverse transforms (they are high- and low-passed out
//! of every band), so the very low bands where shaft and defect harmonics live are never picked.

use std::sync::Arc;

use rustfft::Fft;
use rustfft::num_complex::Complex;

use robodiag_dsp::fft::FftPlanners;

/// One level of the tree.
#[derive(Clone)]
pub(crate) struct Level {
    /// Antoni's level number: `log2 nb` for `nb = 2^k`, `k − 1 + 0.6` for `nb = 3 · 2^(k−2)`.
    pub(crate) level: f64,
    /// Bands in the level.
    pub(crate) n_bands: usize,
    /// Bins per band.
    pub(crate) bins: usize,
    /// The `bins`-point inverse transform.
    pub(crate) inverse: Arc<dyn Fft<f64>>,
    /// Offset of this level's first band in the flat kurtogram.
    pub(crate) offset: usize,
}

/// The numbers of bands per level, `1, 2, 3, 4, 6, 8, 12, …, 2^max_level`.
pub(crate) fn band_counts(max_level: usize) -> Vec<(f64, usize)> {
    let mut out = vec![(0.0, 1)];
    if max_level >= 1 {
        out.push((1.0, 2));
    }
    for k in 2..=max_level {
        out.push((k as f64 - 1.0 + 0.6, 3 << (k - 2)));
        out.push((k as f64, 1 << k));
    }
    out
}

/// Plans the levels of an `n`-point window: the levels whose bands hold at least `min_bins` bins.
pub(crate) fn plan_levels(
    n: usize,
    max_level: usize,
    min_bins: usize,
    planners: &mut FftPlanners,
) -> Vec<Level> {
    let half = n / 2;
    let mut offset = 0;
    let mut levels = Vec::new();
    for (level, n_bands) in band_counts(max_level) {
        let bins = half / n_bands;
        if bins < min_bins.max(2) {
            break;
        }
        levels.push(Level {
            level,
            n_bands,
            bins,
            inverse: planners.complex_inverse(bins),
            offset,
        });
        offset += n_bands;
    }
    levels
}

impl Level {
    /// First bin of band `j`.
    pub(crate) fn start(&self, j: usize, half: usize) -> usize {
        j * half / self.n_bands
    }
}

/// The kurtosis `mean |c|⁴ / (mean |c|²)² − 2` of the `bins` kept bins `spec[start..start + bins]`
/// (those with `keep(k)`), taken through the level's inverse FFT in `buf` (length `bins`) with `fft`
/// scratch. 0 when the band holds no energy.
pub(crate) fn band_kurtosis(
    level: &Level,
    spec: &[Complex<f64>],
    start: usize,
    keep: (usize, usize),
    buf: &mut [Complex<f64>],
    fft: &mut [Complex<f64>],
) -> f64 {
    let zero = Complex::new(0.0, 0.0);
    // Bins `start + i` for `i` in `lo..hi` are kept; the rest of the band is zeroed.
    let end = start + buf.len();
    let lo = keep.0.clamp(start, end) - start;
    let hi = (keep.1.saturating_add(1)).clamp(start + lo, end) - start;
    buf[..lo].fill(zero);
    buf[lo..hi].copy_from_slice(&spec[start + lo..start + hi]);
    buf[hi..].fill(zero);
    level.inverse.process_with_scratch(buf, fft);
    kurtosis_complex(buf)
}

/// `mean |c|⁴ / (mean |c|²)² − 2`, 0 for a zero signal (or one so large that the sums overflow). The
/// sums are kept in partial sums ([`crate::vector::kurtosis_sums`]), so they may differ from in-order sums
/// in the last bits.
pub(crate) fn kurtosis_complex(c: &[Complex<f64>]) -> f64 {
    let (s2, s4) = crate::vector::kurtosis_sums(c);
    let m = c.len() as f64;
    if s2 <= 0.0 || !s2.is_finite() {
        return 0.0;
    }
    let m2 = s2 / m;
    let k = (s4 / m) / (m2 * m2) - 2.0;
    if k.is_finite() { k } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tree_has_antonis_band_counts() {
        let counts: Vec<usize> = band_counts(4).into_iter().map(|(_, c)| c).collect();
        assert_eq!(counts, [1, 2, 3, 4, 6, 8, 12, 16]);
        let levels: Vec<f64> = band_counts(3).into_iter().map(|(l, _)| l).collect();
        assert_eq!(levels, [0.0, 1.0, 1.6, 2.0, 2.6, 3.0]);
        let mut p = FftPlanners::new();
        // 64 positive bins: bands of at least 8 bins stop at 8 bands.
        let lv = plan_levels(128, 6, 8, &mut p);
        assert_eq!(lv.last().map(|l| l.n_bands), Some(8));
        assert_eq!(lv.iter().map(|l| l.n_bands).sum::<usize>(), 24);
    }

    #[test]
    fn complex_gaussian_kurtosis_is_zero_and_a_pulse_is_large() {
        let mut c = vec![Complex::new(0.0, 0.0); 64];
        c[3] = Complex::new(1.0, 0.0);
        assert!((kurtosis_complex(&c) - 62.0).abs() < 1e-12);
        // Constant modulus: K = 1 − 2 = −1.
        let tone: Vec<Complex<f64>> = (0..64)
            .map(|i| Complex::from_polar(1.0, i as f64 * 0.3))
            .collect();
        assert!((kurtosis_complex(&tone) + 1.0).abs() < 1e-12);
        assert_eq!(kurtosis_complex(&[Complex::new(0.0, 0.0); 8]), 0.0);
    }
}
