//! Time-domain statistics of a vibration window, as condition-monitoring products report them.
//!
//! | # | name | definition |
//! |---|---|---|
//! | 0 | `mean` | `μ = Σx / n` |
//! | 1 | `rms` | `√(Σx² / n)` |
//! | 2 | `peak` | `max |x|` |
//! | 3 | `peak_to_peak` | `max x − min x` |
//! | 4 | `std` | population standard deviation `σ = √(Σ(x − μ)² / n)` |
//! | 5 | `skewness` | `m₃ / σ³` (population moments, as `scipy.stats.skew(bias=True)`) |
//! | 6 | `kurtosis` | `m₄ / σ⁴`, Pearson's (normal = 3, as `scipy.stats.kurtosis(fisher=False)`) |
//! | 7 | `crest` | `peak / rms` |
//! | 8 | `impulse` | `peak / mean|x|` |
//! | 9 | `shape` | `rms / mean|x|` |
//! | 10 | `clearance` | `peak / (mean √|x|)²` |
//!
//! A ratio whose denominator is 0 (an all-zero window, or `σ = 0` for skewness and kurtosis) is 0.
//!
//! ```
//! use robodiag_features::stats::{time_stats_into, N_TIME_STATS};
//! let mut out = [0.0; N_TIME_STATS];
//! time_stats_into(&[1.0, -1.0, 1.0, -1.0], &mut out).unwrap();
//! assert_eq!(out[1], 1.0); // rms
//! assert_eq!(out[7], 1.0); // crest
//! ```

/// Number of statistics [`time_stats_into`] writes.
pub const N_TIME_STATS: usize = 11;

/// Names of the statistics, in output order.
pub const TIME_STAT_NAMES: [&str; N_TIME_STATS] = [
    "mean",
    "rms",
    "peak",
    "peak_to_peak",
    "std",
    "skewness",
    "kurtosis",
    "crest",
    "impulse",
    "shape",
    "clearance",
];

/// Bad input for [`time_stats_into`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TimeStatsError {
    /// Empty window.
    #[error("time statistics: the window is empty")]
    Empty,
    /// A sample is NaN or infinite.
    #[error("time statistics: sample {index} is not finite ({value})")]
    NonFinite {
        /// Index of the first bad sample.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The output has the wrong length.
    #[error("time statistics: output needs {expected} values, got {got}")]
    Output {
        /// Length needed.
        expected: usize,
        /// Length given.
        got: usize,
    },
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 { a / b } else { 0.0 }
}

/// Writes the [`N_TIME_STATS`] statistics of `x` into `out` (two passes, allocates nothing).
///
/// # Errors
///
/// [`TimeStatsError::Empty`], [`TimeStatsError::NonFinite`], [`TimeStatsError::Output`].
pub fn time_stats_into(x: &[f64], out: &mut [f64]) -> Result<(), TimeStatsError> {
    if out.len() != N_TIME_STATS {
        return Err(TimeStatsError::Output {
            expected: N_TIME_STATS,
            got: out.len(),
        });
    }
    if x.is_empty() {
        return Err(TimeStatsError::Empty);
    }
    let n = x.len() as f64;
    let (mut sum, mut sq, mut abs, mut sqrt_abs) = (0.0, 0.0, 0.0, 0.0);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (index, &v) in x.iter().enumerate() {
        if !v.is_finite() {
            return Err(TimeStatsError::NonFinite { index, value: v });
        }
        sum += v;
        sq += v * v;
        abs += v.abs();
        sqrt_abs += v.abs().sqrt();
        lo = lo.min(v);
        hi = hi.max(v);
    }
    let mean = sum / n;
    let (mut m2, mut m3, mut m4) = (0.0, 0.0, 0.0);
    for &v in x {
        let d = v - mean;
        let d2 = d * d;
        m2 += d2;
        m3 += d2 * d;
        m4 += d2 * d2;
    }
    m2 /= n;
    m3 /= n;
    m4 /= n;
    let rms = (sq / n).sqrt();
    let peak = lo.abs().max(hi.abs());
    let std = m2.sqrt();
    let mean_abs = abs / n;
    let mean_sqrt = sqrt_abs / n;
    out[0] = mean;
    out[1] = rms;
    out[2] = peak;
    out[3] = hi - lo;
    out[4] = std;
    out[5] = ratio(m3, m2 * std);
    out[6] = ratio(m4, m2 * m2);
    out[7] = ratio(peak, rms);
    out[8] = ratio(peak, mean_abs);
    out[9] = ratio(rms, mean_abs);
    out[10] = ratio(peak, mean_sqrt * mean_sqrt);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        let mut o = [0.0; N_TIME_STATS];
        time_stats_into(&[1.0, 2.0, 3.0, 4.0, 10.0], &mut o).unwrap();
        // mean 4, deviations -3 -2 -1 0 6: m2 = 50/5 = 10, m3 = (-27-8-1+216)/5 = 36, m4 = (81+16+1+1296)/5 = 278.8
        assert!((o[0] - 4.0).abs() < 1e-12);
        assert!((o[1] - (130.0_f64 / 5.0).sqrt()).abs() < 1e-12);
        assert_eq!(o[2], 10.0);
        assert_eq!(o[3], 9.0);
        assert!((o[4] - 10.0_f64.sqrt()).abs() < 1e-12);
        assert!((o[5] - 36.0 / 10.0_f64.powf(1.5)).abs() < 1e-12);
        assert!((o[6] - 2.788).abs() < 1e-12);
        assert!((o[8] - 10.0 / 4.0).abs() < 1e-12);
    }

    #[test]
    fn zero_window_and_errors() {
        let mut o = [f64::NAN; N_TIME_STATS];
        time_stats_into(&[0.0; 8], &mut o).unwrap();
        assert!(o.iter().all(|&v| v == 0.0), "{o:?}");
        assert_eq!(time_stats_into(&[], &mut o), Err(TimeStatsError::Empty));
        assert!(matches!(
            time_stats_into(&[0.0, f64::NAN], &mut o),
            Err(TimeStatsError::NonFinite { index: 1, .. })
        ));
        assert!(matches!(
            time_stats_into(&[0.0], &mut [0.0; 3]),
            Err(TimeStatsError::Output { .. })
        ));
    }
}
