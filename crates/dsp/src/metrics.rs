//! Quality of a denoised signal against a clean reference: SNR and RMSE.
//!
//! ```
//! use robodiag_dsp::metrics::{rmse, snr_db};
//! let clean = [1.0, -1.0, 1.0, -1.0];
//! let est = [0.9, -1.1, 1.0, -1.0];
//! assert!((rmse(&clean, &est)? - (0.02f64 / 4.0).sqrt()).abs() < 1e-12);
//! assert!((snr_db(&clean, &est)? - 10.0 * (4.0f64 / 0.02).log10()).abs() < 1e-9);
//! # Ok::<(), robodiag_dsp::metrics::MetricsError>(())
//! ```

use crate::real::Real;

/// Errors from the metrics.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MetricsError {
    /// The two signals differ in length or are empty.
    #[error(
        "reference has {reference} samples and estimate {estimate}; expected the same non-zero length"
    )]
    Length {
        /// Reference length.
        reference: usize,
        /// Estimate length.
        estimate: usize,
    },
}

fn check<T>(a: &[T], b: &[T]) -> Result<(), MetricsError> {
    if a.len() != b.len() || a.is_empty() {
        Err(MetricsError::Length {
            reference: a.len(),
            estimate: b.len(),
        })
    } else {
        Ok(())
    }
}

/// `10 log10(Σ clean² / Σ (clean − estimate)²)` in dB (infinite when they are equal).
///
/// # Errors
///
/// [`MetricsError::Length`].
pub fn snr_db<T: Real>(clean: &[T], estimate: &[T]) -> Result<f64, MetricsError> {
    check(clean, estimate)?;
    let (mut s, mut e) = (0.0, 0.0);
    for (&c, &x) in clean.iter().zip(estimate) {
        let (c, x) = (c.to_f64(), x.to_f64());
        s += c * c;
        e += (c - x) * (c - x);
    }
    Ok(10.0 * (s / e).log10())
}

/// Root-mean-square error `sqrt(mean((clean − estimate)²))`.
///
/// # Errors
///
/// [`MetricsError::Length`].
pub fn rmse<T: Real>(clean: &[T], estimate: &[T]) -> Result<f64, MetricsError> {
    check(clean, estimate)?;
    let e: f64 = clean
        .iter()
        .zip(estimate)
        .map(|(&c, &x)| (c.to_f64() - x.to_f64()).powi(2))
        .sum();
    Ok((e / clean.len() as f64).sqrt())
}
