//! Thresholds on the detection statistics with a stated false-alarm rate.
//!
//! [`Calibration::fit`] takes the statistics of healthy windows (one `[f64; 4]` per window, in
//! [`Defect::ALL`] order, as [`crate::PhysicsResult::statistics`] gives them) and sets each defect's
//! threshold to the empirical `(1 − α)` quantile of its healthy statistics — the smallest value that at
//! least `⌈(1 − α) m⌉` of the `m` windows do not exceed (the "inverted CDF" quantile, numpy's
//! `method="inverted_cdf"`) — plus a guard margin in dB (default 1 dB) for the healthy set being finite.
//! The default `α` is 1 %: on a stream of healthy windows like the calibration set, about one window in a
//! hundred trips a defect. With fewer than `1 / α` windows the quantile is the largest statistic seen, and
//! the false-alarm rate is not known to be as low as `α`; [`Calibration::n_windows`] says how many there
//! were.
//!
//! Without healthy data, [`Calibration::white_noise_default`] uses thresholds measured on the stage's null
//! distribution: the stage's statistics on Gaussian white noise windows (4096 windows of 8192 samples at
//! 12 kHz and 4096 of 2048 samples, default options; the test `white_noise_default_thresholds` in
//! `tests/stage.rs` re-measures them). The default is the larger of the two 99 % quantiles, rounded up to
//! 0.5 dB, plus the same 1 dB guard. Measured (SKF 6205 at 1797 rpm, `examples/null.rs 4096`):
//!
//! | window | median (in, out, ball, cage) dB | 99 % quantile dB |
//! |---|---|---|
//! | 8192 | 1.00, 1.30, 1.09, 1.60 | 2.15, 3.68, 2.36, 4.89 |
//! | 2048 | 1.40, 1.60, 1.48, 1.55 | 2.93, 4.60, 3.21, 4.87 |
//!
//! so [`WHITE_NOISE_Q99_DB`] = 3.0, 5.0, 3.5, 5.0 dB (with the whole range's SES searched beside the
//! kurtogram band, [`crate::KurtogramOptions::broadband`], the default; without it the quantiles were
//! 0.1–0.4 dB lower). The outer race's and the cage's nulls are the widest because their
//! families have 3 lines to average against the inner race's and the ball's 9 (and the cage's lines sit
//! within a few bins of DC, where the floor has few bins). Real healthy machines are not
//! white noise (their SES holds shaft-rate and electrical lines that the whitening does not fully remove),
//! so fit on healthy data when there is some.
//!
//! A calibration is serde-serialisable to keep in a model bundle or a config.

use serde::{Deserialize, Serialize};

use crate::PhysicsResult;
use crate::detect::Defect;

/// Default false-alarm rate per window and defect.
pub const DEFAULT_ALPHA: f64 = 0.01;
/// Default guard added to a fitted quantile (dB).
pub const DEFAULT_GUARD_DB: f64 = 1.0;
/// The 99 % quantiles of the statistics on white noise (dB), [`Defect::ALL`] order, before the guard
/// (module docs).
pub const WHITE_NOISE_Q99_DB: [f64; 4] = [3.0, 5.0, 3.5, 5.0];

/// Where a calibration's thresholds came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationSource {
    /// Fitted on healthy windows.
    Healthy,
    /// The white-noise default.
    WhiteNoise,
}

/// Bad calibration input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// No healthy windows.
    #[error("calibration: no healthy windows given; expected at least one")]
    Empty,
    /// `alpha` outside `(0, 0.5)` or a guard that is not finite and non-negative.
    #[error("calibration: {field} = {value} is invalid; expected {expected}")]
    Option {
        /// Which parameter.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// A statistic is NaN or infinite.
    #[error(
        "calibration: statistic {defect} of window {window} is not finite; expected finite values"
    )]
    NonFinite {
        /// Window index.
        window: usize,
        /// Defect index in [`Defect::ALL`].
        defect: usize,
    },
}

/// Per-defect thresholds on the detection statistic (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// False-alarm rate the thresholds aim at.
    pub alpha: f64,
    /// Thresholds in dB, [`Defect::ALL`] order.
    pub thresholds_db: [f64; 4],
    /// Healthy windows fitted (0 for the default).
    pub n_windows: usize,
    /// Where the thresholds came from.
    pub source: CalibrationSource,
}

impl Default for Calibration {
    fn default() -> Self {
        Self::white_noise_default()
    }
}

impl Calibration {
    /// The white-noise default: [`WHITE_NOISE_Q99_DB`] plus [`DEFAULT_GUARD_DB`], `α` = 1 %.
    pub fn white_noise_default() -> Self {
        Self {
            alpha: DEFAULT_ALPHA,
            thresholds_db: WHITE_NOISE_Q99_DB.map(|q| q + DEFAULT_GUARD_DB),
            n_windows: 0,
            source: CalibrationSource::WhiteNoise,
        }
    }

    /// Fits thresholds on healthy windows' statistics: per defect the `(1 − alpha)` inverted-CDF quantile
    /// plus `guard_db`. Allocates a copy of one column.
    ///
    /// # Errors
    ///
    /// [`CalibrationError::Empty`], [`CalibrationError::Option`] for `alpha` outside `(0, 0.5)` or a
    /// negative guard, [`CalibrationError::NonFinite`].
    pub fn fit(healthy: &[[f64; 4]], alpha: f64, guard_db: f64) -> Result<Self, CalibrationError> {
        if healthy.is_empty() {
            return Err(CalibrationError::Empty);
        }
        if !(alpha > 0.0 && alpha < 0.5) {
            return Err(CalibrationError::Option {
                field: "alpha",
                value: alpha,
                expected: "in (0, 0.5)",
            });
        }
        if !(guard_db.is_finite() && guard_db >= 0.0) {
            return Err(CalibrationError::Option {
                field: "guard_db",
                value: guard_db,
                expected: "finite and >= 0",
            });
        }
        for (w, row) in healthy.iter().enumerate() {
            if let Some(d) = row.iter().position(|v| !v.is_finite()) {
                return Err(CalibrationError::NonFinite {
                    window: w,
                    defect: d,
                });
            }
        }
        let mut thresholds = [0.0; 4];
        let mut col = Vec::with_capacity(healthy.len());
        for (d, t) in thresholds.iter_mut().enumerate() {
            col.clear();
            col.extend(healthy.iter().map(|r| r[d]));
            *t = quantile_inverted_cdf(&mut col, 1.0 - alpha) + guard_db;
        }
        Ok(Self {
            alpha,
            thresholds_db: thresholds,
            n_windows: healthy.len(),
            source: CalibrationSource::Healthy,
        })
    }

    /// The threshold of `defect`.
    pub fn threshold(&self, defect: Defect) -> f64 {
        self.thresholds_db[defect.index()]
    }

    /// Statistic minus threshold per defect (dB; positive = detected), [`Defect::ALL`] order.
    pub fn exceedances(&self, result: &PhysicsResult) -> [f64; 4] {
        let s = result.statistics();
        std::array::from_fn(|i| s[i] - self.thresholds_db[i])
    }

    /// The defects whose statistic exceeds its threshold.
    pub fn detected(&self, result: &PhysicsResult) -> [bool; 4] {
        self.exceedances(result).map(|e| e > 0.0)
    }
}

/// The inverted-CDF quantile `q` of `v` (sorts `v`): the smallest `v[i]` with `(i + 1) / m >= q`.
pub fn quantile_inverted_cdf(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let m = v.len();
    let rank = ((q * m as f64).ceil() as usize).clamp(1, m);
    v[rank - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quantile_matches_numpy_inverted_cdf() {
        // numpy.quantile(np.arange(1, 101), 0.99, method="inverted_cdf") = 99; 0.995 → 100.
        let mut v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile_inverted_cdf(&mut v, 0.99), 99.0);
        assert_eq!(quantile_inverted_cdf(&mut v, 0.995), 100.0);
        let mut one = vec![3.0];
        assert_eq!(quantile_inverted_cdf(&mut one, 0.99), 3.0);
    }

    #[test]
    fn fit_sets_one_percent_false_alarms_and_round_trips() {
        let healthy: Vec<[f64; 4]> = (0..1000)
            .map(|i| {
                let v = f64::from(i) / 100.0;
                [v, 2.0 * v, v + 1.0, 0.0]
            })
            .collect();
        let c = Calibration::fit(&healthy, 0.01, 0.0).unwrap();
        assert_eq!(c.thresholds_db, [9.89, 19.78, 10.89, 0.0]);
        let over = healthy.iter().filter(|r| r[0] > c.thresholds_db[0]).count();
        assert_eq!(over, 10);
        let json = serde_json::to_string(&c).unwrap();
        let back: Calibration = serde_json::from_str(&json).unwrap();
        assert_eq!(back, c);
        assert!(matches!(
            Calibration::fit(&[], 0.01, 0.0),
            Err(CalibrationError::Empty)
        ));
        assert!(matches!(
            Calibration::fit(&healthy, 0.0, 0.0),
            Err(CalibrationError::Option { field: "alpha", .. })
        ));
        assert!(matches!(
            Calibration::fit(&[[0.0, f64::NAN, 0.0, 0.0]], 0.01, 0.0),
            Err(CalibrationError::NonFinite {
                window: 0,
                defect: 1
            })
        ));
    }
}
