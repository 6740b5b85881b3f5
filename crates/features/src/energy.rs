//! Node energies and the normalized energy-entropy vector of the first paper (§3.2).
//!
//! After a wavelet-packet decomposition to level `K` there are `2^K` terminal nodes. Node `j` has energy
//! `E_j = Σ c²` — over its coefficients, or over its reconstructed node signal (the paper reconstructs every
//! node; both are offered, see [`EnergySource`]). With `p_j = E_j / Σ E`, the entropy vector is
//! `e_j = −p_j log₂ p_j` (eq. 3; `0 · log 0 = 0`, and an all-zero window gives all zeros). The paper's
//! eq. (4) then min–max normalizes the vector to `[0, 1]` *within the window*:
//! `e*_j = (e_j − min e) / (max e − min e)` ([`EntropyNormalization::WindowMinMax`]; a constant vector
//! becomes all zeros). Because of that step the log base does not change the result; without it the values
//! are in bits. [`EntropyNormalization::Dataset`] instead scales each feature with a min/max found on
//! training data (clamped to `[0, 1]`), and [`EntropyNormalization::None`] keeps bits.
//!
//! ```
//! use robodiag_features::energy::{energy_entropy_into, normalize_in_place, EntropyNormalization};
//! let energies = [1.0, 1.0, 2.0, 0.0];
//! let mut e = [0.0; 4];
//! energy_entropy_into(&energies, &mut e);
//! assert_eq!(e, [0.5, 0.5, 0.5, 0.0]); // p = ¼, ¼, ½, 0
//! normalize_in_place(&mut e, &EntropyNormalization::WindowMinMax).unwrap();
//! assert_eq!(e, [1.0, 1.0, 1.0, 0.0]);
//! ```

use serde::{Deserialize, Serialize};

/// Where node energies come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EnergySource {
    /// `Σ c²` over each node's reconstructed signal (the first paper: "2^K nodes are reconstructed").
    #[default]
    Reconstructed,
    /// `Σ c²` over each node's coefficients (cheaper; equal to the above for an orthogonal wavelet in
    /// periodization mode up to rounding).
    Coefficients,
}

/// How the entropy vector is scaled.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "method", deny_unknown_fields)]
pub enum EntropyNormalization {
    /// Keep `−p log₂ p` in bits.
    None,
    /// Min–max within the window (the paper's eq. 4).
    #[default]
    WindowMinMax,
    /// Per-feature min–max from training data, clamped to `[0, 1]`.
    Dataset {
        /// Per-feature minimum.
        min: Vec<f64>,
        /// Per-feature maximum.
        max: Vec<f64>,
    },
}

/// Bad normalization parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NormalizationError {
    /// `min` / `max` lengths differ from the feature count.
    #[error("dataset normalization: expected {expected} min and max values, got {min} and {max}")]
    Length {
        /// Features.
        expected: usize,
        /// `min` length.
        min: usize,
        /// `max` length.
        max: usize,
    },
    /// A bound is not finite or `min > max`.
    #[error(
        "dataset normalization: feature {index} has min {min} and max {max} (need finite, min <= max)"
    )]
    Bounds {
        /// Feature index.
        index: usize,
        /// Its min.
        min: f64,
        /// Its max.
        max: f64,
    },
}

impl EntropyNormalization {
    /// Checks dataset bounds against `n` features.
    ///
    /// # Errors
    ///
    /// [`NormalizationError`] for wrong lengths or bad bounds.
    pub fn validate(&self, n: usize) -> Result<(), NormalizationError> {
        if let Self::Dataset { min, max } = self {
            if min.len() != n || max.len() != n {
                return Err(NormalizationError::Length {
                    expected: n,
                    min: min.len(),
                    max: max.len(),
                });
            }
            for (index, (&lo, &hi)) in min.iter().zip(max).enumerate() {
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return Err(NormalizationError::Bounds {
                        index,
                        min: lo,
                        max: hi,
                    });
                }
            }
        }
        Ok(())
    }
}

/// `Σ x²`, summed in order.
///
/// Not [`robodiag_dsp::wpt::energy`] (the same sum in 32 partial sums, with fused multiply-adds where the CPU
/// has them): the reconstructed-node energies and the VMD mode ranking were trained and pinned with this one,
/// and the other changes the last bits of about 90 % of the `wpt-energy-entropy` features on CWRU 105_DE.
#[inline]
pub fn energy(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum()
}

/// Energy ratios `p_j = E_j / Σ E` into `out` (all zeros when the total is 0).
pub fn energy_ratios_into(energies: &[f64], out: &mut [f64]) {
    debug_assert_eq!(energies.len(), out.len());
    let total: f64 = energies.iter().sum();
    for (o, &e) in out.iter_mut().zip(energies) {
        *o = if total > 0.0 { e / total } else { 0.0 };
    }
}

/// The entropy vector `−p_j log₂ p_j` of the energies into `out` (`0 · log 0 = 0`).
pub fn energy_entropy_into(energies: &[f64], out: &mut [f64]) {
    energy_ratios_into(energies, out);
    for o in out.iter_mut() {
        let p = *o;
        *o = if p > 0.0 { -p * p.log2() } else { 0.0 };
    }
}

/// Applies `norm` to the entropy vector in place.
///
/// # Errors
///
/// [`NormalizationError`] for dataset bounds that do not fit `v`.
pub fn normalize_in_place(
    v: &mut [f64],
    norm: &EntropyNormalization,
) -> Result<(), NormalizationError> {
    match norm {
        EntropyNormalization::None => {}
        EntropyNormalization::WindowMinMax => {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let span = hi - lo;
            for x in v.iter_mut() {
                *x = if span > 0.0 { (*x - lo) / span } else { 0.0 };
            }
        }
        EntropyNormalization::Dataset { min, max } => {
            norm.validate(v.len())?;
            for ((x, &lo), &hi) in v.iter_mut().zip(min).zip(max) {
                let span = hi - lo;
                *x = if span > 0.0 {
                    ((*x - lo) / span).clamp(0.0, 1.0)
                } else {
                    0.0
                };
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_energy_is_zero_not_nan() {
        let mut e = [f64::NAN; 4];
        energy_entropy_into(&[0.0; 4], &mut e);
        assert_eq!(e, [0.0; 4]);
        normalize_in_place(&mut e, &EntropyNormalization::WindowMinMax).unwrap();
        assert_eq!(e, [0.0; 4]);
    }

    #[test]
    fn entropy_sums_to_shannon() {
        let en = [3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0];
        let mut e = [0.0; 8];
        energy_entropy_into(&en, &mut e);
        let total: f64 = en.iter().sum();
        let h: f64 = en.iter().map(|&x| -(x / total) * (x / total).log2()).sum();
        assert!((e.iter().sum::<f64>() - h).abs() < 1e-12);
        normalize_in_place(&mut e, &EntropyNormalization::WindowMinMax).unwrap();
        assert!(e.contains(&0.0) && e.contains(&1.0));
    }

    #[test]
    fn dataset_bounds() {
        let n = EntropyNormalization::Dataset {
            min: vec![0.0, 1.0],
            max: vec![2.0, 1.0],
        };
        let mut v = [1.0, 5.0];
        normalize_in_place(&mut v, &n).unwrap();
        assert_eq!(v, [0.5, 0.0]);
        let mut v3 = [0.0; 3];
        assert!(matches!(
            normalize_in_place(&mut v3, &n),
            Err(NormalizationError::Length { .. })
        ));
        let bad = EntropyNormalization::Dataset {
            min: vec![1.0],
            max: vec![0.0],
        };
        assert!(matches!(
            bad.validate(1),
            Err(NormalizationError::Bounds { index: 0, .. })
        ));
    }
}
