//! Sliding-window Kalman filtering for denoising (the second paper's preprocessing): each window is filtered
//! on its own by a linear Kalman filter (nalgebra, stack-allocated matrices).
//!
//! Models ([`KalmanModel`]):
//! - constant level (random walk): state `[level]`, `F = [1]`, `H = [1]`, `Q = [q]`;
//! - constant velocity: state `[level, slope]` per sample, `F = [[1, 1], [0, 1]]`, `H = [1, 0]`,
//!   `Q = q · [[1/3, 1/2], [1/2, 1]]` (white-noise acceleration, unit sample period).
//!
//! Noise ([`KalmanNoise`]): given, or estimated from each window (the default):
//! - measurement `r = σ²` with `σ = median|Δx| / (0.6745 √2)` (first differences of white noise have variance
//!   2σ², and the median is robust to the signal's own changes);
//! - process `q`: constant level `max(var(Δx) − 2r, 0.01 · r)`; constant velocity
//!   `max((var(Δ²x) − 6r) / (2/3), 0.01 · r)` (the variance a random walk/white acceleration adds to those
//!   differences). The floor `q ≥ 0.01 r` keeps a minimum bandwidth (steady-state gain ≈ 0.1) when the
//!   difference variance cannot separate signal from noise, which is common on smooth signals. A `q_scale` multiplies the estimate (smaller = smoother).
//!
//! The filter starts at the window's first sample (slope 0) with covariance `r · I` (diffuse enough for one
//! window). [`KalmanPlan::process_window`] does not allocate.
//!
//! ```
//! use robodiag_dsp::kalman::{KalmanOptions, KalmanPlan};
//! let n = 500;
//! let clean: Vec<f64> = (0..n).map(|i| (i as f64 * 0.01).sin()).collect();
//! let noisy: Vec<f64> = clean.iter().enumerate()
//!     .map(|(i, c)| c + 0.2 * (((i as f64 * 12.9898).sin() * 43758.5453).fract())).collect();
//! let plan = KalmanPlan::new(n, KalmanOptions::default())?;
//! let mut out = vec![0.0; n];
//! let mut scratch = vec![0.0; plan.scratch_len()];
//! let est = plan.process_window(&noisy, &mut out, &mut scratch)?;
//! assert!(est.r > 0.0 && est.q > 0.0);
//! let err = |y: &[f64]| y.iter().zip(&clean).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
//! assert!(err(&out) < err(&noisy));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use nalgebra::{SMatrix, SVector};

use crate::real::{Real, first_non_finite};

/// Lower bound of the estimated process variance, relative to the measurement variance.
const Q_FLOOR: f64 = 0.01;

/// State model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum KalmanModel {
    /// Random-walk level.
    #[default]
    ConstantLevel,
    /// Level and slope (white-noise acceleration).
    ConstantVelocity,
}

/// Where the noise variances come from.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum KalmanNoise {
    /// Estimated from each window (see the module docs).
    #[default]
    Estimated,
    /// Given process variance `q` and measurement variance `r`.
    Fixed {
        /// Process noise variance.
        q: f64,
        /// Measurement noise variance.
        r: f64,
    },
}

/// Options for [`KalmanPlan`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanOptions {
    /// State model (default constant level).
    pub model: KalmanModel,
    /// Noise variances (default estimated per window).
    pub noise: KalmanNoise,
    /// Multiplies the process noise (default 1).
    pub q_scale: f64,
}

impl Default for KalmanOptions {
    fn default() -> Self {
        Self {
            model: KalmanModel::ConstantLevel,
            noise: KalmanNoise::Estimated,
            q_scale: 1.0,
        }
    }
}

/// Errors from [`KalmanPlan::new`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KalmanPlanError {
    /// Window shorter than 3 samples.
    #[error("Kalman window of {len} samples is too short; expected at least 3")]
    TooShort {
        /// Window length.
        len: usize,
    },
    /// Non-positive or non-finite noise values.
    #[error(
        "Kalman noise q = {q}, r = {r}, q_scale = {q_scale} is invalid; expected finite q >= 0, r > 0, q_scale > 0"
    )]
    Noise {
        /// Process variance.
        q: f64,
        /// Measurement variance.
        r: f64,
        /// Scale.
        q_scale: f64,
    },
}

/// Errors from [`KalmanPlan::process_window`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KalmanError {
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

/// The noise variances a window was filtered with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseUsed {
    /// Process variance.
    pub q: f64,
    /// Measurement variance.
    pub r: f64,
}

/// A planned sliding-window Kalman filter.
#[derive(Debug, Clone)]
pub struct KalmanPlan {
    len: usize,
    options: KalmanOptions,
}

impl KalmanPlan {
    /// Plans filtering of `len`-sample windows.
    ///
    /// # Errors
    ///
    /// [`KalmanPlanError::TooShort`] for `len < 3`; [`KalmanPlanError::Noise`] for invalid noise values.
    pub fn new(len: usize, options: KalmanOptions) -> Result<Self, KalmanPlanError> {
        if len < 3 {
            return Err(KalmanPlanError::TooShort { len });
        }
        let (q, r) = match options.noise {
            KalmanNoise::Fixed { q, r } => (q, r),
            KalmanNoise::Estimated => (0.0, 1.0),
        };
        let ok = q.is_finite() && q >= 0.0 && r.is_finite() && r > 0.0;
        if !(ok && options.q_scale.is_finite() && options.q_scale > 0.0) {
            return Err(KalmanPlanError::Noise {
                q,
                r,
                q_scale: options.q_scale,
            });
        }
        Ok(Self { len, options })
    }

    /// Window length.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false (length ≥ 3).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Scratch length (for the noise estimate).
    pub fn scratch_len(&self) -> usize {
        self.len
    }

    /// Filters one window `x` into `out` (both window length); returns the noise used. Does not allocate.
    ///
    /// # Errors
    ///
    /// [`KalmanError`] for wrong lengths or NaN/infinite samples.
    pub fn process_window<T: Real>(
        &self,
        x: &[T],
        out: &mut [T],
        scratch: &mut [T],
    ) -> Result<NoiseUsed, KalmanError> {
        let check = |buffer, expected: usize, actual: usize, at_least: bool| {
            if actual == expected || (at_least && actual > expected) {
                Ok(())
            } else {
                Err(KalmanError::Length {
                    buffer,
                    expected,
                    actual,
                })
            }
        };
        check("input", self.len, x.len(), false)?;
        check("output", self.len, out.len(), false)?;
        check("scratch", self.len, scratch.len(), true)?;
        if let Some(index) = first_non_finite(x) {
            return Err(KalmanError::NonFinite { index });
        }
        let noise = match self.options.noise {
            KalmanNoise::Fixed { q, r } => NoiseUsed {
                q: q * self.options.q_scale,
                r,
            },
            KalmanNoise::Estimated => {
                let mut e = estimate(x, self.options.model, scratch);
                e.q *= self.options.q_scale;
                e
            }
        };
        match self.options.model {
            KalmanModel::ConstantLevel => {
                let f = SMatrix::<f64, 1, 1>::new(1.0);
                let h = SMatrix::<f64, 1, 1>::new(1.0);
                let q = SMatrix::<f64, 1, 1>::new(noise.q);
                let x0 = SVector::<f64, 1>::new(x[0].to_f64());
                run(x, out, f, h, q, noise.r, x0);
            }
            KalmanModel::ConstantVelocity => {
                let f = SMatrix::<f64, 2, 2>::new(1.0, 1.0, 0.0, 1.0);
                let h = SMatrix::<f64, 1, 2>::new(1.0, 0.0);
                let q = SMatrix::<f64, 2, 2>::new(1.0 / 3.0, 0.5, 0.5, 1.0) * noise.q;
                let x0 = SVector::<f64, 2>::new(x[0].to_f64(), 0.0);
                run(x, out, f, h, q, noise.r, x0);
            }
        }
        Ok(noise)
    }
}

fn run<T: Real, const D: usize>(
    x: &[T],
    out: &mut [T],
    f: SMatrix<f64, D, D>,
    h: SMatrix<f64, 1, D>,
    q: SMatrix<f64, D, D>,
    r: f64,
    x0: SVector<f64, D>,
) {
    let mut s = x0;
    let mut p = SMatrix::<f64, D, D>::identity() * r;
    for (i, (o, &z)) in out.iter_mut().zip(x).enumerate() {
        if i > 0 {
            s = f * s;
            p = f * p * f.transpose() + q;
        }
        let innov = z.to_f64() - (h * s)[0];
        let sv = (h * p * h.transpose())[0] + r;
        let k = p * h.transpose() / sv;
        s += k * innov;
        p = (SMatrix::<f64, D, D>::identity() - k * h) * p;
        *o = T::from_f64(s[0]);
    }
}

/// The per-window noise estimate of the module docs (`work` ≥ `x.len()`).
pub fn estimate<T: Real>(x: &[T], model: KalmanModel, work: &mut [T]) -> NoiseUsed {
    let n = x.len();
    let w = &mut work[..n - 1];
    for (d, p) in w.iter_mut().zip(x.windows(2)) {
        *d = (p[1] - p[0]).abs();
    }
    let cmp = |a: &T, b: &T| a.partial_cmp(b).unwrap_or(core::cmp::Ordering::Equal);
    let mid = w.len() / 2;
    let (_, med, _) = w.select_nth_unstable_by(mid, cmp);
    let sigma = med.to_f64() / (0.6745 * core::f64::consts::SQRT_2);
    let r = (sigma * sigma).max(1e-30);
    let var = |it: &mut dyn Iterator<Item = f64>, m: usize| -> f64 {
        let mut s = 0.0;
        let mut s2 = 0.0;
        for v in it {
            s += v;
            s2 += v * v;
        }
        let mean = s / m as f64;
        (s2 / m as f64 - mean * mean).max(0.0)
    };
    let q = match model {
        KalmanModel::ConstantLevel => {
            let v = var(&mut x.windows(2).map(|p| (p[1] - p[0]).to_f64()), n - 1);
            (v - 2.0 * r).max(Q_FLOOR * r)
        }
        KalmanModel::ConstantVelocity => {
            let v = var(
                &mut x.windows(3).map(|p| (p[2] - p[1] - p[1] + p[0]).to_f64()),
                n - 2,
            );
            ((v - 6.0 * r) * 1.5).max(Q_FLOOR * r)
        }
    };
    NoiseUsed { q, r }
}
