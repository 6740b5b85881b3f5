//! The healthy baseline: a guard that refuses a "healthy" verdict for a window whose features lie far
//! from every healthy window the bundle was trained on.
//!
//! A classifier trained on a few fault types answers one of them, or "normal", for anything it is
//! shown. For a fault it has never seen (another size, another position, another machine) "normal" is
//! the costly answer: the fault goes unreported. Healthy vibration, on the other hand, is a narrow
//! family. The baseline describes it by the mean and shrunk covariance of the healthy training
//! windows' raw features (z-scored, then a Ledoit–Wolf precision matrix), and a window is *novel* when
//! its Mahalanobis distance to that family exceeds `threshold`. The engine then reports `undecided`
//! instead of the healthy class, and says so in the verdict (`"novel": true`). Fault verdicts are never
//! changed by the baseline.
//!
//! `bundle.json`'s optional `baseline`:
//!
//! ```text
//! "baseline": {
//!   "class": "normal",                 a class of the bundle: the healthy class
//!   "mean": [n_features],              z-score of the raw feature row: z = (x - mean) / scale
//!   "scale": [n_features],             > 0
//!   "precision": [n_features²],        row-major, symmetric: d² = zᵀ P z
//!   "threshold": 37.0,                 > 0: distances above it are novel
//!   "calibration": { … }               optional, free-form (how the threshold was chosen)
//! }
//! ```
//!
//! ```
//! use robodiag_models::baseline::{Baseline, BaselineFile};
//! let file = BaselineFile {
//!     class: "normal".into(),
//!     mean: vec![0.0, 10.0],
//!     scale: vec![1.0, 2.0],
//!     precision: vec![1.0, 0.0, 0.0, 1.0],
//!     threshold: 3.0,
//!     calibration: serde_json::Value::Null,
//! };
//! let classes = ["normal".to_string(), "fault".to_string()];
//! let baseline = Baseline::from_file(file, &classes, 2).unwrap();
//! let mut scratch = vec![0.0; baseline.scratch_len()];
//! // z = (3, 4): distance 5, beyond the threshold.
//! let d = baseline.distance(&[3.0, 18.0], &mut scratch);
//! assert!((d - 5.0).abs() < 1e-12);
//! assert!(baseline.is_novel(d));
//! ```

use serde::{Deserialize, Serialize};

use crate::error::{BundleProblem, InvalidField, check_finite, check_len};

/// `baseline` in `bundle.json`, as parsed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineFile {
    /// The healthy class (one of the bundle's classes).
    pub class: String,
    /// Per-feature mean of the healthy training windows.
    pub mean: Vec<f64>,
    /// Per-feature standard deviation of the healthy training windows (> 0).
    pub scale: Vec<f64>,
    /// Precision matrix of the z-scored features, `n_features × n_features` row-major.
    pub precision: Vec<f64>,
    /// Mahalanobis distance above which a window is novel.
    pub threshold: f64,
    /// How the threshold was calibrated, free-form.
    #[serde(default)]
    pub calibration: serde_json::Value,
}

/// A validated healthy baseline.
#[derive(Debug, Clone, PartialEq)]
pub struct Baseline {
    class: usize,
    mean: Vec<f64>,
    inv_scale: Vec<f64>,
    precision: Vec<f64>,
    threshold: f64,
    calibration: serde_json::Value,
}

impl Baseline {
    /// Validates `file` against the bundle's classes and raw feature count.
    ///
    /// # Errors
    ///
    /// [`InvalidField`] (`class`, `mean`, `scale`, `precision`, `threshold`): an unknown class, wrong
    /// lengths, non-finite values, a scale that is not positive, a precision matrix that is not symmetric
    /// or has a non-positive diagonal, a threshold that is not positive.
    pub fn from_file(
        file: BaselineFile,
        classes: &[String],
        n_features: usize,
    ) -> Result<Self, InvalidField> {
        let class = classes
            .iter()
            .position(|c| *c == file.class)
            .ok_or_else(|| {
                InvalidField::new(
                    "class",
                    BundleProblem::UnknownClass {
                        found: file.class.clone(),
                    },
                )
            })?;
        check_len("mean", file.mean.len(), n_features)?;
        check_len("scale", file.scale.len(), n_features)?;
        check_len("precision", file.precision.len(), n_features * n_features)?;
        check_finite("mean", &file.mean)?;
        check_finite("scale", &file.scale)?;
        check_finite("precision", &file.precision)?;
        if let Some(i) = file.scale.iter().position(|&s| s <= 0.0) {
            return Err(InvalidField::new(
                format!("scale[{i}]"),
                BundleProblem::OutOfRange {
                    value: file.scale[i],
                    min: f64::MIN_POSITIVE,
                    max: f64::MAX,
                },
            ));
        }
        let n = n_features;
        for i in 0..n {
            let d = file.precision[i * n + i];
            if d <= 0.0 {
                return Err(InvalidField::new(
                    format!("precision[{}]", i * n + i),
                    BundleProblem::OutOfRange {
                        value: d,
                        min: f64::MIN_POSITIVE,
                        max: f64::MAX,
                    },
                ));
            }
            for j in 0..i {
                let (a, b) = (file.precision[i * n + j], file.precision[j * n + i]);
                if (a - b).abs() > 1e-9 * (1.0 + a.abs().max(b.abs())) {
                    return Err(InvalidField::new(
                        format!("precision[{}]", i * n + j),
                        BundleProblem::OutOfRange {
                            value: a,
                            min: b,
                            max: b,
                        },
                    ));
                }
            }
        }
        if !(file.threshold.is_finite() && file.threshold > 0.0) {
            let problem = if file.threshold.is_finite() {
                BundleProblem::OutOfRange {
                    value: file.threshold,
                    min: f64::MIN_POSITIVE,
                    max: f64::MAX,
                }
            } else {
                BundleProblem::NotFinite {
                    value: file.threshold,
                }
            };
            return Err(InvalidField::new("threshold", problem));
        }
        Ok(Self {
            class,
            inv_scale: file.scale.iter().map(|s| 1.0 / s).collect(),
            mean: file.mean,
            precision: file.precision,
            threshold: file.threshold,
            calibration: file.calibration,
        })
    }

    /// The healthy class's index in the bundle's classes.
    pub fn class(&self) -> usize {
        self.class
    }

    /// The distance above which a window is novel.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    /// The calibration notes from the file.
    pub fn calibration(&self) -> &serde_json::Value {
        &self.calibration
    }

    /// The raw feature count.
    pub fn n_features(&self) -> usize {
        self.mean.len()
    }

    /// Scratch [`Baseline::distance`] needs.
    pub fn scratch_len(&self) -> usize {
        self.mean.len()
    }

    /// Mahalanobis distance of a raw feature row to the healthy windows. Allocates nothing. A row of the
    /// wrong length or with non-finite values gives `f64::INFINITY` (novel), never a panic.
    pub fn distance(&self, features: &[f64], scratch: &mut [f64]) -> f64 {
        let n = self.mean.len();
        if features.len() != n || scratch.len() < n {
            return f64::INFINITY;
        }
        let z = &mut scratch[..n];
        for ((z, x), (m, s)) in z
            .iter_mut()
            .zip(features)
            .zip(self.mean.iter().zip(&self.inv_scale))
        {
            *z = (x - m) * s;
        }
        let mut d2 = 0.0;
        for (row, zi) in self.precision.chunks_exact(n).zip(z.iter()) {
            let dot: f64 = row.iter().zip(z.iter()).map(|(p, zj)| p * zj).sum();
            d2 += zi * dot;
        }
        if d2.is_nan() {
            f64::INFINITY
        } else {
            d2.max(0.0).sqrt()
        }
    }

    /// Whether a distance from [`Baseline::distance`] is beyond the threshold.
    pub fn is_novel(&self, distance: f64) -> bool {
        distance.is_nan() || distance > self.threshold
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(n: usize) -> BaselineFile {
        let mut precision = vec![0.0; n * n];
        for i in 0..n {
            precision[i * n + i] = 1.0;
        }
        BaselineFile {
            class: "normal".into(),
            mean: vec![1.0; n],
            scale: vec![2.0; n],
            precision,
            threshold: 2.0,
            calibration: serde_json::Value::Null,
        }
    }

    fn classes() -> Vec<String> {
        vec!["normal".into(), "inner_0.007".into()]
    }

    /// The quadratic form written out with explicit indices, against the fast loop.
    #[test]
    fn distance_matches_the_written_out_quadratic_form() {
        let n = 7;
        let mut f = file(n);
        // A symmetric, diagonally dominant precision with off-diagonal terms.
        for i in 0..n {
            for j in 0..n {
                f.precision[i * n + j] = if i == j {
                    3.0 + i as f64
                } else {
                    0.1 * ((i + j) as f64).sin()
                };
            }
        }
        f.mean = (0..n).map(|i| i as f64 * 0.5).collect();
        f.scale = (0..n).map(|i| 1.0 + i as f64 * 0.25).collect();
        let b = Baseline::from_file(f.clone(), &classes(), n).unwrap();
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 1.7).cos() * 4.0).collect();
        let mut scratch = vec![f64::NAN; n];
        let d = b.distance(&x, &mut scratch);
        let z: Vec<f64> = (0..n).map(|i| (x[i] - f.mean[i]) / f.scale[i]).collect();
        let mut d2 = 0.0;
        for i in 0..n {
            for j in 0..n {
                d2 += z[i] * f.precision[i * n + j] * z[j];
            }
        }
        assert!(
            (d - d2.sqrt()).abs() < 1e-12 * d2.sqrt(),
            "{d} vs {}",
            d2.sqrt()
        );
        assert_eq!(b.class(), 0);
    }

    #[test]
    fn novelty_follows_the_threshold_and_bad_rows_are_novel() {
        let b = Baseline::from_file(file(2), &classes(), 2).unwrap();
        let mut s = vec![0.0; 2];
        // z = (1, 0) → distance 1 ≤ 2.
        assert!(!b.is_novel(b.distance(&[3.0, 1.0], &mut s)));
        // z = (3, 0) → 3 > 2.
        assert!(b.is_novel(b.distance(&[7.0, 1.0], &mut s)));
        assert!(b.is_novel(b.distance(&[f64::NAN, 1.0], &mut s)));
        assert!(b.is_novel(b.distance(&[1.0], &mut s)));
        assert!(b.is_novel(f64::NAN));
    }

    #[test]
    fn invalid_files_name_the_field() {
        let check = |f: BaselineFile, field: &str| {
            let e = Baseline::from_file(f, &classes(), 2).unwrap_err();
            assert!(e.to_string().contains(field), "{e} should name {field}");
        };
        let mut f = file(2);
        f.class = "healthy".into();
        check(f, "class");
        let mut f = file(2);
        f.mean.pop();
        check(f, "mean");
        let mut f = file(2);
        f.scale[1] = 0.0;
        check(f, "scale[1]");
        let mut f = file(2);
        f.precision[1] = 0.5;
        check(f, "precision[");
        let mut f = file(2);
        f.precision[3] = -1.0;
        check(f, "precision[3]");
        let mut f = file(2);
        f.precision[0] = f64::INFINITY;
        check(f, "precision[0]");
        let mut f = file(2);
        f.threshold = 0.0;
        check(f, "threshold");
        let mut f = file(2);
        f.threshold = f64::NAN;
        check(f, "threshold");
    }
}
