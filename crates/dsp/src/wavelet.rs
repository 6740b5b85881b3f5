//! Orthogonal wavelet filter banks: Daubechies `db1`–`db10`, symlets `sym2`–`sym10`, coiflets `coif1`–`coif5`.
//!
//! The coefficients are published facts taken from PyWavelets 1.9's tables (which follow I. Daubechies,
//! "Ten Lectures on Wavelets", SIAM 1992); `scripts/gen_filters.py` regenerates [`coeffs`](self) and checks the
//! derivation of the four filters below against PyWavelets. Filters follow PyWavelets' conventions exactly:
//!
//! - `rec_lo` is the scaling filter (sum √2),
//! - `dec_lo[k] = rec_lo[F-1-k]`,
//! - `rec_hi[k] = (-1)^k · rec_lo[F-1-k]`,
//! - `dec_hi[k] = rec_hi[F-1-k]`.
//!
//! Precision: PyWavelets' symlet tables `sym2`–`sym8` are orthonormal only to about 5e-12 (measured:
//! `|Σh² − 1|` up to 4.8e-12 for sym3), so those filter banks reconstruct to ~1e-11 rather than 1e-15; we keep the
//! published values for parity with PyWavelets. [`Wavelet::orthonormality_tolerance`] states the bound we test.
//!
//! ```
//! use robodiag_dsp::wavelet::Wavelet;
//! let w = Wavelet::from_name("db4")?;
//! assert_eq!(w.filter_len(), 8);
//! let sum: f64 = w.rec_lo().iter().sum();
//! assert!((sum - 2f64.sqrt()).abs() < 1e-12);
//! assert!(Wavelet::from_name("db42").is_err());
//! # Ok::<(), robodiag_dsp::wavelet::WaveletError>(())
//! ```

mod coeffs;

use core::fmt;

/// Errors from [`Wavelet::from_name`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WaveletError {
    /// The name is not one of the built-in wavelets.
    #[error("unknown wavelet {name:?}; expected one of {}", ValidNames)]
    UnknownName {
        /// The name that was asked for.
        name: String,
    },
}

/// Displays the list of valid wavelet names.
#[derive(Debug, Clone, Copy)]
pub struct ValidNames;

impl fmt::Display for ValidNames {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, name) in Wavelet::names().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            f.write_str(name)?;
        }
        Ok(())
    }
}

/// An orthogonal wavelet's four filters (all of length [`filter_len`](Wavelet::filter_len)).
#[derive(Debug, Clone, PartialEq)]
pub struct Wavelet {
    name: &'static str,
    dec_lo: Vec<f64>,
    dec_hi: Vec<f64>,
    rec_lo: Vec<f64>,
    rec_hi: Vec<f64>,
}

impl Wavelet {
    /// Looks a built-in wavelet up by its PyWavelets name (`"db4"`, `"sym8"`, `"coif3"`, …).
    ///
    /// # Errors
    ///
    /// [`WaveletError::UnknownName`] (its message lists the valid names).
    pub fn from_name(name: &str) -> Result<Self, WaveletError> {
        let (name, rec_lo) = coeffs::FILTERS
            .iter()
            .find(|(n, _)| *n == name)
            .ok_or_else(|| WaveletError::UnknownName {
                name: name.to_owned(),
            })?;
        let f = rec_lo.len();
        let rec_lo = rec_lo.to_vec();
        let dec_lo: Vec<f64> = rec_lo.iter().rev().copied().collect();
        let rec_hi: Vec<f64> = (0..f)
            .map(|k| {
                let v = rec_lo[f - 1 - k];
                if k % 2 == 0 { v } else { -v }
            })
            .collect();
        let dec_hi: Vec<f64> = rec_hi.iter().rev().copied().collect();
        Ok(Self {
            name,
            dec_lo,
            dec_hi,
            rec_lo,
            rec_hi,
        })
    }

    /// The names of all built-in wavelets, in the order db1..db10, sym2..sym10, coif1..coif5.
    pub fn names() -> impl Iterator<Item = &'static str> {
        coeffs::FILTERS.iter().map(|(n, _)| *n)
    }

    /// The wavelet's name.
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// Filter length F (2·p for db p and sym p, 6·p for coif p).
    pub fn filter_len(&self) -> usize {
        self.rec_lo.len()
    }

    /// Decomposition low-pass filter.
    pub fn dec_lo(&self) -> &[f64] {
        &self.dec_lo
    }

    /// Decomposition high-pass filter.
    pub fn dec_hi(&self) -> &[f64] {
        &self.dec_hi
    }

    /// Reconstruction low-pass filter (the scaling filter).
    pub fn rec_lo(&self) -> &[f64] {
        &self.rec_lo
    }

    /// Reconstruction high-pass filter.
    pub fn rec_hi(&self) -> &[f64] {
        &self.rec_hi
    }

    /// The orthonormality error bound the published table meets (1e-11 for `sym2`–`sym8`, 1e-13 otherwise);
    /// perfect reconstruction is accurate to a small multiple of it.
    pub fn orthonormality_tolerance(&self) -> f64 {
        match self.name {
            "sym2" | "sym3" | "sym4" | "sym5" | "sym6" | "sym7" | "sym8" => 1e-11,
            _ => 1e-13,
        }
    }

    /// PyWavelets' `dwt_max_level`: the deepest level L with `(F - 1) · 2^L ≤ n` (0 when `n < F - 1`).
    pub fn max_level(&self, n: usize) -> usize {
        let f1 = self.filter_len() - 1;
        if f1 == 0 || n < f1 {
            return 0;
        }
        let mut level = 0;
        while f1.checked_shl(level as u32 + 1).is_some_and(|v| v <= n) {
            level += 1;
        }
        level
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_filter_bank_is_orthonormal() {
        assert_eq!(Wavelet::names().count(), 24);
        for name in Wavelet::names() {
            let w = Wavelet::from_name(name).unwrap();
            let f = w.filter_len() as isize;
            let tol = w.orthonormality_tolerance();
            // <h, h shifted by 2k> = δ_k, <g, g shifted by 2k> = δ_k, <h, g shifted by 2k> = 0.
            let corr = |a: &[f64], b: &[f64], s: isize| -> f64 {
                (0..f)
                    .filter(|&i| (0..f).contains(&(i + s)))
                    .map(|i| a[i as usize] * b[(i + s) as usize])
                    .sum()
            };
            for k in -(f / 2)..=(f / 2) {
                let d = if k == 0 { 1.0 } else { 0.0 };
                let (lo, hi) = (w.dec_lo(), w.dec_hi());
                assert!((corr(lo, lo, 2 * k) - d).abs() < tol, "{name} lo k={k}");
                assert!((corr(hi, hi, 2 * k) - d).abs() < tol, "{name} hi k={k}");
                assert!(corr(lo, hi, 2 * k).abs() < tol, "{name} lo/hi k={k}");
            }
            let s: f64 = w.dec_lo().iter().sum();
            assert!((s - 2f64.sqrt()).abs() < 1e-12, "{name} sum");
            let s: f64 = w.dec_hi().iter().sum();
            assert!(s.abs() < tol, "{name} hi sum");
        }
    }

    #[test]
    fn perfect_reconstruction_condition() {
        // Two-channel PR: the alias term cancels and the distortion term is a pure delay:
        // H0(z)G0(z) + H1(z)G1(z) = 2 z^-(F-1),  H0(-z)G0(z) + H1(-z)G1(z) = 0.
        for name in Wavelet::names() {
            let w = Wavelet::from_name(name).unwrap();
            let f = w.filter_len();
            let tol = 2.0 * w.orthonormality_tolerance();
            let conv = |a: &[f64], b: &[f64], alt: bool| -> Vec<f64> {
                let mut y = vec![0.0; 2 * f - 1];
                for (i, &ai) in a.iter().enumerate() {
                    let ai = if alt && i % 2 == 1 { -ai } else { ai };
                    for (j, &bj) in b.iter().enumerate() {
                        y[i + j] += ai * bj;
                    }
                }
                y
            };
            let d0 = conv(w.dec_lo(), w.rec_lo(), false);
            let d1 = conv(w.dec_hi(), w.rec_hi(), false);
            let a0 = conv(w.dec_lo(), w.rec_lo(), true);
            let a1 = conv(w.dec_hi(), w.rec_hi(), true);
            for k in 0..2 * f - 1 {
                let want = if k == f - 1 { 2.0 } else { 0.0 };
                assert!(
                    (d0[k] + d1[k] - want).abs() < tol,
                    "{name} distortion k={k}"
                );
                assert!((a0[k] + a1[k]).abs() < tol, "{name} alias k={k}");
            }
        }
    }

    #[test]
    fn unknown_name_lists_valid_ones() {
        let err = Wavelet::from_name("haar2").unwrap_err().to_string();
        assert!(
            err.contains("haar2") && err.contains("db1") && err.contains("coif5"),
            "{err}"
        );
    }

    #[test]
    fn max_level_matches_pywavelets_rule() {
        let w = Wavelet::from_name("db4").unwrap(); // F = 8
        assert_eq!(w.max_level(1050), 7);
        assert_eq!(w.max_level(7), 0);
        assert_eq!(w.max_level(14), 1);
        assert_eq!(w.max_level(6), 0);
        let w = Wavelet::from_name("db1").unwrap();
        assert_eq!(w.max_level(16), 4);
    }
}
