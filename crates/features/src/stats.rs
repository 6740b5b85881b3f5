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

use robodiag_dsp::real::{SUM_LANES, lane_map_sum};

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

/// Minimum and maximum (plain comparisons: one vector min / max each; `f64::min`'s NaN rule would need
/// blends, and a NaN sample is an error found by the caller anyway).
#[inline(always)]
fn min_max(x: &[f64]) -> (f64, f64) {
    let mut lo = [f64::INFINITY; SUM_LANES];
    let mut hi = [f64::NEG_INFINITY; SUM_LANES];
    let chunks = x.chunks_exact(SUM_LANES);
    let rest = chunks.remainder();
    for c in chunks {
        let c: &[f64; SUM_LANES] = c.try_into().expect("chunks of SUM_LANES");
        for j in 0..SUM_LANES {
            let v = c[j];
            lo[j] = if v < lo[j] { v } else { lo[j] };
            hi[j] = if v > hi[j] { v } else { hi[j] };
        }
    }
    let lo = lo.iter().chain(rest).copied().fold(f64::INFINITY, f64::min);
    let hi = hi
        .iter()
        .chain(rest)
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    (lo, hi)
}

/// Sums of the first pass.
struct FirstPass {
    sum: f64,
    sq: f64,
    abs: f64,
    sqrt_abs: f64,
    lo: f64,
    hi: f64,
}

/// Sum, sum of squares, of `|x|`, of `√|x|`, minimum and maximum.
///
/// Each sum is a fixed-lane sum ([`lane_map_sum`]: vectorised, the same bits on every CPU) with its own pass
/// over the window (it stays in the L1 cache): one quantity per loop is what the compiler vectorizes well.
#[multiversion::multiversion(targets("x86_64+avx512f+avx2", "x86_64+avx2", "x86_64+avx"))]
fn first_pass(x: &[f64]) -> FirstPass {
    let (lo, hi) = min_max(x);
    FirstPass {
        sum: lane_map_sum(x, |v| v),
        sq: lane_map_sum(x, |v| v * v),
        abs: lane_map_sum(x, f64::abs),
        sqrt_abs: lane_map_sum(x, |v| v.abs().sqrt()),
        lo,
        hi,
    }
}

/// Central moments `Σ(x − μ)²`, `Σ(x − μ)³`, `Σ(x − μ)⁴`.
#[multiversion::multiversion(targets("x86_64+avx512f+avx2", "x86_64+avx2", "x86_64+avx"))]
fn central_moments(x: &[f64], mean: f64) -> (f64, f64, f64) {
    (
        lane_map_sum(x, |v| (v - mean) * (v - mean)),
        lane_map_sum(x, |v| {
            let d = v - mean;
            d * d * d
        }),
        lane_map_sum(x, |v| {
            let d = v - mean;
            let d2 = d * d;
            d2 * d2
        }),
    )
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
    let p = first_pass(x);
    // A NaN or infinite sample makes the sum NaN or infinite; only then look for it (a sum that overflowed
    // from finite samples is not an input error and goes on, as before).
    if !p.sum.is_finite()
        && let Some((index, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite())
    {
        return Err(TimeStatsError::NonFinite { index, value });
    }
    let mean = p.sum / n;
    let (m2, m3, m4) = central_moments(x, mean);
    let (m2, m3, m4) = (m2 / n, m3 / n, m4 / n);
    let rms = (p.sq / n).sqrt();
    let peak = p.lo.abs().max(p.hi.abs());
    let std = m2.sqrt();
    let mean_abs = p.abs / n;
    let mean_sqrt = p.sqrt_abs / n;
    out[0] = mean;
    out[1] = rms;
    out[2] = peak;
    out[3] = p.hi - p.lo;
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

    /// The statistics as written before the lane sums: one running sum per quantity, in sample order.
    fn reference(x: &[f64]) -> [f64; N_TIME_STATS] {
        let n = x.len() as f64;
        let mean = x.iter().sum::<f64>() / n;
        let rms = (x.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
        let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let lo = x.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let m = |k: i32| x.iter().map(|v| (v - mean).powi(k)).sum::<f64>() / n;
        let (m2, m3, m4) = (m(2), m(3), m(4));
        let std = m2.sqrt();
        let mean_abs = x.iter().map(|v| v.abs()).sum::<f64>() / n;
        let mean_sqrt = x.iter().map(|v| v.abs().sqrt()).sum::<f64>() / n;
        [
            mean,
            rms,
            peak,
            hi - lo,
            std,
            ratio(m3, m2 * std),
            ratio(m4, m2 * m2),
            ratio(peak, rms),
            ratio(peak, mean_abs),
            ratio(rms, mean_abs),
            ratio(peak, mean_sqrt * mean_sqrt),
        ]
    }

    #[test]
    fn lane_sums_agree_with_the_in_order_sums() {
        let mut s = 12345u64;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.3
        };
        for len in [1, 2, 7, 8, 9, 15, 16, 17, 100, 1023, 2048, 2049] {
            let x: Vec<f64> = (0..len).map(|_| 3.0 * next() + 0.5).collect();
            let mut got = [f64::NAN; N_TIME_STATS];
            time_stats_into(&x, &mut got).unwrap();
            let want = reference(&x);
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert!(
                    (g - w).abs() <= 1e-12 * w.abs().max(1.0),
                    "len {len}, {}: {g} vs {w}",
                    TIME_STAT_NAMES[i]
                );
            }
        }
    }

    #[test]
    fn the_first_bad_sample_is_named_wherever_it_is() {
        let mut o = [0.0; N_TIME_STATS];
        for len in [1, 9, 64, 67] {
            for at in [0, len / 2, len - 1] {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let mut x = vec![0.5; len];
                    x[at] = bad;
                    if at + 1 < len {
                        x[len - 1] = f64::NAN; // a later one is not reported
                    }
                    match time_stats_into(&x, &mut o) {
                        Err(TimeStatsError::NonFinite { index, .. }) => assert_eq!(index, at),
                        other => panic!("len {len}, bad at {at}: {other:?}"),
                    }
                }
            }
        }
        // Finite samples whose squares overflow are not an input error.
        assert!(time_stats_into(&[1e308, 1e308, -1.0], &mut o).is_ok());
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
