//! Dynamic confidence-weighted voting over heterogeneous models.
//!
//! The second paper (Deng et al., VMD-MPE-cloud BO-RF, abstract and §2) trains "a heterogeneous decision
//! tree model" and combines it by "a dynamic weighted voting mechanism based on confidence levels"; it
//! gives no formula. robodiag uses this one, with `M` models, `K` classes, `p_m` model `m`'s class
//! probabilities for the window and `r_m ∈ [0, 1]` its reliability (validation accuracy, from the bundle):
//!
//! ```text
//! c_m = (K · max_k p_m[k] − 1) / (K − 1)          confidence in this window, 0 (uniform) … 1 (one-hot)
//! w_m = r_m · c_m                                 static reliability × dynamic confidence
//! p[k] = Σ_m w_m · p_m[k] / Σ_m w_m
//! ```
//!
//! If every `w_m` is 0 (all models undecided, or all reliabilities 0) the weights fall back to `r_m`, and
//! if those sum to 0 too, to equal weights — the output is always a probability vector. A model that is
//! unsure in this window thus loses its say for this window only, and a model that validated poorly has
//! less say in every window.
//!
//! ```
//! use robodiag_models::voting::Voting;
//! let voting = Voting::new(vec![0.9, 0.5], 2).unwrap();
//! // Model 0 is sure of class 1, model 1 leans to class 0.
//! let per_model = [0.0, 1.0, 0.7, 0.3];
//! let mut fused = [0.0; 2];
//! voting.process_into(&per_model, &mut fused).unwrap();
//! // w = [0.9 * 1.0, 0.5 * 0.4] = [0.9, 0.2]
//! assert!((fused[1] - (0.9 * 1.0 + 0.2 * 0.3) / 1.1).abs() < 1e-12);
//! ```

use crate::error::{BundleProblem, InvalidField, PredictError, check_io};

/// Confidence-weighted voting for a fixed set of models.
#[derive(Debug, Clone, PartialEq)]
pub struct Voting {
    reliabilities: Vec<f64>,
    n_classes: usize,
}

impl Voting {
    /// Voting over `reliabilities.len()` models of `n_classes` classes.
    ///
    /// # Errors
    ///
    /// [`InvalidField`] (`reliabilities[i]`) when there are no models, a reliability is outside [0, 1]
    /// or not finite, or `n_classes < 2` (`n_classes`).
    pub fn new(reliabilities: Vec<f64>, n_classes: usize) -> Result<Self, InvalidField> {
        if reliabilities.is_empty() {
            return Err(InvalidField::new("reliabilities", BundleProblem::Empty));
        }
        if n_classes < 2 {
            let value = n_classes as f64;
            return Err(InvalidField::new(
                "n_classes",
                BundleProblem::OutOfRange {
                    value,
                    min: 2.0,
                    max: f64::MAX,
                },
            ));
        }
        for (i, &r) in reliabilities.iter().enumerate() {
            if !(0.0..=1.0).contains(&r) {
                let field = format!("reliabilities[{i}]");
                let problem = if r.is_finite() {
                    BundleProblem::OutOfRange {
                        value: r,
                        min: 0.0,
                        max: 1.0,
                    }
                } else {
                    BundleProblem::NotFinite { value: r }
                };
                return Err(InvalidField::new(field, problem));
            }
        }
        Ok(Self {
            reliabilities,
            n_classes,
        })
    }

    /// Model count.
    pub fn n_models(&self) -> usize {
        self.reliabilities.len()
    }

    /// The models' reliabilities.
    pub fn reliabilities(&self) -> &[f64] {
        &self.reliabilities
    }

    /// The confidence `c_m` of one model's probabilities (see the module docs).
    pub fn confidence(&self, p: &[f64]) -> f64 {
        let k = self.n_classes as f64;
        let max = p.iter().copied().fold(0.0, f64::max);
        ((k * max - 1.0) / (k - 1.0)).clamp(0.0, 1.0)
    }

    /// Fuses `per_model` (`n_models × n_classes`, row per model) into `out` (`n_classes`). Allocates
    /// nothing.
    ///
    /// # Errors
    ///
    /// [`PredictError`] on wrong lengths (`FeatureLen` for `per_model`).
    pub fn process_into(&self, per_model: &[f64], out: &mut [f64]) -> Result<(), PredictError> {
        check_io(
            per_model.len(),
            self.n_models() * self.n_classes,
            out.len(),
            self.n_classes,
        )?;
        self.fuse_checked(per_model, out);
        Ok(())
    }

    pub(crate) fn fuse_checked(&self, per_model: &[f64], out: &mut [f64]) {
        let k = self.n_classes;
        let mut total = 0.0;
        for (p, r) in per_model.chunks_exact(k).zip(&self.reliabilities) {
            total += r * self.confidence(p);
        }
        // Weight of model m: w_m = r_m c_m, else r_m, else 1.
        let mode = if total > 0.0 {
            0
        } else {
            total = self.reliabilities.iter().sum();
            if total > 0.0 {
                1
            } else {
                total = self.n_models() as f64;
                2
            }
        };
        out.fill(0.0);
        for (p, &r) in per_model.chunks_exact(k).zip(&self.reliabilities) {
            let w = match mode {
                0 => r * self.confidence(p),
                1 => r,
                _ => 1.0,
            };
            for (o, v) in out.iter_mut().zip(p) {
                *o += w * v;
            }
        }
        for o in out.iter_mut() {
            *o /= total;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_follow_the_formula() {
        let v = Voting::new(vec![1.0, 0.5, 0.8], 3).unwrap();
        let pm = [
            0.2,
            0.3,
            0.5,
            1.0,
            0.0,
            0.0,
            1.0 / 3.0,
            1.0 / 3.0,
            1.0 / 3.0,
        ];
        let mut out = [0.0; 3];
        v.process_into(&pm, &mut out).unwrap();
        let c0 = (3.0 * 0.5 - 1.0) / 2.0;
        let w = [c0, 0.5, 0.0];
        let want: Vec<f64> = (0..3)
            .map(|k| (w[0] * pm[k] + w[1] * pm[3 + k]) / (w[0] + w[1]))
            .collect();
        for (g, w) in out.iter().zip(want) {
            assert!((g - w).abs() < 1e-12);
        }
        assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn all_uniform_falls_back_to_reliability_then_equal() {
        let v = Voting::new(vec![0.0, 0.0], 2).unwrap();
        let mut out = [0.0; 2];
        v.process_into(&[0.5, 0.5, 0.5, 0.5], &mut out).unwrap();
        assert_eq!(out, [0.5, 0.5]);
        v.process_into(&[1.0, 0.0, 0.0, 1.0], &mut out).unwrap();
        assert_eq!(out, [0.5, 0.5]);
        assert!(Voting::new(vec![1.5], 2).is_err());
        assert!(Voting::new(vec![f64::NAN], 2).is_err());
    }
}
