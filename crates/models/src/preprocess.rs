//! Feature preprocessing before the models: a scaler (min-max or z-score, as scikit-learn's `MinMaxScaler`
//! and `StandardScaler` store them) and then an optional PCA projection (scikit-learn's `PCA`): one over
//! all features (`pca`), or one per modality (`pca_groups`: each group of feature indices reduced by its
//! own PCA, the groups' outputs concatenated in group order — the second paper's "PCA alignment" of the
//! force and inductance features before they are joined).
//!
//! The arithmetic follows scikit-learn's `transform` operation by operation, so a bundle gives the same
//! numbers as the Python pipeline that trained it: min-max is `x * scale + min`, z-score `(x - mean) /
//! scale`, PCA `x · Cᵀ − mean · Cᵀ` (then `/ sqrt(explained_variance)` when whitened).
//!
//! ```
//! use robodiag_models::preprocess::{Preprocessing, PreprocessingFile, ScalerFile};
//! let file = PreprocessingFile {
//!     scaler: Some(ScalerFile::MinMax { scale: vec![0.5, 1.0], min: vec![0.0, -1.0] }),
//!     ..PreprocessingFile::default()
//! };
//! let pre = Preprocessing::from_file(file, 2).unwrap();
//! let mut out = [0.0; 2];
//! pre.process_into(&[2.0, 3.0], &mut out).unwrap();
//! assert_eq!(out, [1.0, 2.0]);
//! ```
//!
//! Per modality: features 0–1 (one sensor) to one component, feature 2 (another) kept as its own.
//!
//! ```
//! use robodiag_models::preprocess::{PcaGroupFile, Preprocessing, PreprocessingFile};
//! let group = |name: &str, features: Vec<usize>, components: Vec<Vec<f64>>| PcaGroupFile {
//!     name: name.into(),
//!     features,
//!     mean: vec![0.0; components[0].len()],
//!     components,
//!     whiten: false,
//!     explained_variance: None,
//! };
//! let file = PreprocessingFile {
//!     pca_groups: Some(vec![
//!         group("force", vec![0, 1], vec![vec![0.6, 0.8]]),
//!         group("inductance", vec![2], vec![vec![1.0]]),
//!     ]),
//!     ..PreprocessingFile::default()
//! };
//! let pre = Preprocessing::from_file(file, 3).unwrap();
//! let mut out = [0.0; 2];
//! pre.process_into(&[1.0, 2.0, 5.0], &mut out).unwrap();
//! assert!((out[0] - 2.2).abs() < 1e-12 && out[1] == 5.0);
//! ```

use serde::{Deserialize, Serialize};

use crate::error::{BundleProblem, InvalidField, PredictError, check_finite, check_io, check_len};

/// A scaler as stored in `bundle.json` (`preprocessing.scaler`), tagged by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ScalerFile {
    /// scikit-learn `MinMaxScaler`: `y = x * scale + min` (its `scale_` and `min_`).
    MinMax {
        /// `scale_`, one per feature.
        scale: Vec<f64>,
        /// `min_`, one per feature.
        min: Vec<f64>,
    },
    /// scikit-learn `StandardScaler`: `y = (x - mean) / scale` (its `mean_` and `scale_`).
    ZScore {
        /// `mean_`, one per feature.
        mean: Vec<f64>,
        /// `scale_`, one per feature (non-zero).
        scale: Vec<f64>,
    },
}

/// A PCA projection as stored in `bundle.json` (`preprocessing.pca`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PcaFile {
    /// `mean_`, one per input feature.
    pub mean: Vec<f64>,
    /// `components_`: one row of input-feature weights per output component.
    pub components: Vec<Vec<f64>>,
    /// Whether the outputs are divided by `sqrt(explained_variance)`.
    #[serde(default)]
    pub whiten: bool,
    /// `explained_variance_`, one per component; required when `whiten` is true.
    #[serde(default)]
    pub explained_variance: Option<Vec<f64>>,
}

/// One group of `preprocessing.pca_groups`: a PCA of some of the features (one modality).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PcaGroupFile {
    /// The group's name (the modality, e.g. the feature block `mpe` or `cloud`); unique, non-empty.
    pub name: String,
    /// The input feature indices the group reads, in the order of `mean` and the component columns.
    pub features: Vec<usize>,
    /// `mean_`, one per feature of the group.
    pub mean: Vec<f64>,
    /// `components_`: one row of weights (one per feature of the group) per output component.
    pub components: Vec<Vec<f64>>,
    /// Whether the outputs are divided by `sqrt(explained_variance)`.
    #[serde(default)]
    pub whiten: bool,
    /// `explained_variance_`, one per component; required when `whiten` is true.
    #[serde(default)]
    pub explained_variance: Option<Vec<f64>>,
}

/// `preprocessing` in `bundle.json`: the scaler, then PCA (over all features, or per group), all
/// optional.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PreprocessingFile {
    /// The scaler, applied first.
    #[serde(default)]
    pub scaler: Option<ScalerFile>,
    /// The PCA projection, applied after the scaler.
    #[serde(default)]
    pub pca: Option<PcaFile>,
    /// PCA per feature group, applied after the scaler instead of `pca` (not both): the groups must
    /// take every feature exactly once; the outputs are the groups' components in group order.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pca_groups: Option<Vec<PcaGroupFile>>,
}

/// A validated scaler.
#[derive(Debug, Clone, PartialEq)]
pub enum Scaler {
    /// `y = x * scale + min`.
    MinMax {
        /// Per-feature factors.
        scale: Vec<f64>,
        /// Per-feature offsets.
        min: Vec<f64>,
    },
    /// `y = (x - mean) / scale`.
    ZScore {
        /// Per-feature means.
        mean: Vec<f64>,
        /// Per-feature standard deviations (non-zero).
        scale: Vec<f64>,
    },
}

/// A validated PCA projection.
#[derive(Debug, Clone, PartialEq)]
pub struct Pca {
    n_in: usize,
    n_out: usize,
    /// Row-major `n_out × n_in`.
    components: Vec<f64>,
    /// `mean · Cᵀ`, one per component (scikit-learn centres after projecting).
    mean_projected: Vec<f64>,
    /// `sqrt(explained_variance)` when whitening.
    whiten_sd: Option<Vec<f64>>,
}

impl Pca {
    /// Output dimension.
    pub fn n_components(&self) -> usize {
        self.n_out
    }

    /// Input dimension.
    pub fn n_inputs(&self) -> usize {
        self.n_in
    }
}

/// A validated PCA of one feature group.
#[derive(Debug, Clone, PartialEq)]
pub struct PcaGroup {
    name: String,
    features: Vec<usize>,
    pca: Pca,
}

impl PcaGroup {
    /// The group's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The input feature indices it reads.
    pub fn features(&self) -> &[usize] {
        &self.features
    }

    /// Its projection (over the group's features).
    pub fn pca(&self) -> &Pca {
        &self.pca
    }
}

/// Validated preprocessing: maps `n_in` features to [`Preprocessing::n_out`] model inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Preprocessing {
    n_in: usize,
    scaler: Option<Scaler>,
    pca: Option<Pca>,
    groups: Vec<PcaGroup>,
    n_out: usize,
}

impl Preprocessing {
    /// No scaler and no PCA: the identity on `n_in` features.
    pub fn identity(n_in: usize) -> Self {
        Self {
            n_in,
            scaler: None,
            pca: None,
            groups: Vec::new(),
            n_out: n_in,
        }
    }

    /// Validates the file form for `n_in` input features.
    ///
    /// # Errors
    ///
    /// [`InvalidField`] naming the field (relative to `preprocessing`): wrong lengths, non-finite values,
    /// a zero z-score scale, PCA without components, whitening without (positive) variances; `pca` and
    /// `pca_groups` both given, an empty or unnamed group list, or groups that do not take every feature
    /// exactly once.
    pub fn from_file(file: PreprocessingFile, n_in: usize) -> Result<Self, InvalidField> {
        let scaler = match file.scaler {
            None => None,
            Some(ScalerFile::MinMax { scale, min }) => {
                check_len("scaler.scale", scale.len(), n_in)?;
                check_len("scaler.min", min.len(), n_in)?;
                check_finite("scaler.scale", &scale)?;
                check_finite("scaler.min", &min)?;
                Some(Scaler::MinMax { scale, min })
            }
            Some(ScalerFile::ZScore { mean, scale }) => {
                check_len("scaler.mean", mean.len(), n_in)?;
                check_len("scaler.scale", scale.len(), n_in)?;
                check_finite("scaler.mean", &mean)?;
                check_finite("scaler.scale", &scale)?;
                if let Some(i) = scale.iter().position(|&s| s == 0.0) {
                    return Err(InvalidField::new(
                        format!("scaler.scale[{i}]"),
                        BundleProblem::OutOfRange {
                            value: 0.0,
                            min: f64::MIN_POSITIVE,
                            max: f64::MAX,
                        },
                    ));
                }
                Some(Scaler::ZScore { mean, scale })
            }
        };
        let pca = match file.pca {
            None => None,
            Some(p) => Some(Self::pca_from_file(p, n_in, "pca")?),
        };
        let groups = match file.pca_groups {
            None => Vec::new(),
            Some(_) if pca.is_some() => {
                return Err(InvalidField::new(
                    "pca_groups",
                    BundleProblem::Conflicting { other: "pca" },
                ));
            }
            Some(g) => Self::groups_from_file(g, n_in)?,
        };
        let n_out = match (&pca, groups.is_empty()) {
            (Some(p), _) => p.n_out,
            (None, false) => groups.iter().map(|g| g.pca.n_out).sum(),
            (None, true) => n_in,
        };
        Ok(Self {
            n_in,
            scaler,
            pca,
            groups,
            n_out,
        })
    }

    fn groups_from_file(
        file: Vec<PcaGroupFile>,
        n_in: usize,
    ) -> Result<Vec<PcaGroup>, InvalidField> {
        if file.is_empty() {
            return Err(InvalidField::new("pca_groups", BundleProblem::Empty));
        }
        let mut owner: Vec<Option<usize>> = vec![None; n_in];
        let mut groups: Vec<PcaGroup> = Vec::with_capacity(file.len());
        for (g, gf) in file.into_iter().enumerate() {
            let at = |f: &str| format!("pca_groups[{g}].{f}");
            if gf.name.is_empty() {
                return Err(InvalidField::new(at("name"), BundleProblem::EmptyString));
            }
            if groups.iter().any(|o| o.name == gf.name) {
                return Err(InvalidField::new(
                    at("name"),
                    BundleProblem::Duplicate { name: gf.name },
                ));
            }
            if gf.features.is_empty() {
                return Err(InvalidField::new(at("features"), BundleProblem::Empty));
            }
            for (j, &f) in gf.features.iter().enumerate() {
                let field = format!("pca_groups[{g}].features[{j}]");
                let Some(slot) = owner.get_mut(f) else {
                    return Err(InvalidField::new(
                        field,
                        BundleProblem::Index {
                            index: f,
                            len: n_in,
                        },
                    ));
                };
                if let Some(first) = *slot {
                    return Err(InvalidField::new(
                        field,
                        BundleProblem::FeatureTaken {
                            feature: f,
                            group: first,
                        },
                    ));
                }
                *slot = Some(g);
            }
            let n = gf.features.len();
            let pca = Self::pca_from_file(
                PcaFile {
                    mean: gf.mean,
                    components: gf.components,
                    whiten: gf.whiten,
                    explained_variance: gf.explained_variance,
                },
                n,
                &format!("pca_groups[{g}]"),
            )?;
            groups.push(PcaGroup {
                name: gf.name,
                features: gf.features,
                pca,
            });
        }
        if let Some(f) = owner.iter().position(Option::is_none) {
            return Err(InvalidField::new(
                "pca_groups",
                BundleProblem::FeatureUngrouped { feature: f },
            ));
        }
        Ok(groups)
    }

    fn pca_from_file(p: PcaFile, n_in: usize, at: &str) -> Result<Pca, InvalidField> {
        check_len(&format!("{at}.mean"), p.mean.len(), n_in)?;
        check_finite(&format!("{at}.mean"), &p.mean)?;
        if p.components.is_empty() {
            return Err(InvalidField::new(
                format!("{at}.components"),
                BundleProblem::Empty,
            ));
        }
        let n_out = p.components.len();
        let mut components = Vec::with_capacity(n_out * n_in);
        for (c, row) in p.components.iter().enumerate() {
            check_len(&format!("{at}.components[{c}]"), row.len(), n_in)?;
            check_finite(&format!("{at}.components[{c}]"), row)?;
            components.extend_from_slice(row);
        }
        let mean_projected = (0..n_out)
            .map(|c| dot(&p.mean, &components[c * n_in..(c + 1) * n_in]))
            .collect();
        let whiten_sd = if p.whiten {
            let var = p.explained_variance.ok_or_else(|| {
                InvalidField::new(format!("{at}.explained_variance"), BundleProblem::Missing)
            })?;
            check_len(&format!("{at}.explained_variance"), var.len(), n_out)?;
            check_finite(&format!("{at}.explained_variance"), &var)?;
            if let Some(i) = var.iter().position(|&v| v <= 0.0) {
                return Err(InvalidField::new(
                    format!("{at}.explained_variance[{i}]"),
                    BundleProblem::OutOfRange {
                        value: var[i],
                        min: f64::MIN_POSITIVE,
                        max: f64::MAX,
                    },
                ));
            }
            Some(var.iter().map(|v| v.sqrt()).collect())
        } else {
            None
        };
        Ok(Pca {
            n_in,
            n_out,
            components,
            mean_projected,
            whiten_sd,
        })
    }

    /// Input feature count.
    pub fn n_in(&self) -> usize {
        self.n_in
    }

    /// Output count: the models' input feature count.
    pub fn n_out(&self) -> usize {
        self.n_out
    }

    /// The scaler, if any.
    pub fn scaler(&self) -> Option<&Scaler> {
        self.scaler.as_ref()
    }

    /// The PCA projection over all features, if any.
    pub fn pca(&self) -> Option<&Pca> {
        self.pca.as_ref()
    }

    /// The per-group PCAs (empty without `pca_groups`).
    pub fn pca_groups(&self) -> &[PcaGroup] {
        &self.groups
    }

    /// Whether this is the identity (no scaler, no PCA).
    pub fn is_identity(&self) -> bool {
        self.scaler.is_none() && !self.projects()
    }

    fn projects(&self) -> bool {
        self.pca.is_some() || !self.groups.is_empty()
    }

    /// Scratch [`Preprocessing::process_with_scratch`] uses: `n_in` when a scaler and a projection are
    /// both present.
    pub fn process_scratch_len(&self) -> usize {
        if self.scaler.is_some() && self.projects() {
            self.n_in
        } else {
            0
        }
    }

    /// Maps `features` (`n_in`) to `out` (`n_out`). Needs no scratch when there is no scaler or no PCA;
    /// otherwise see [`Preprocessing::process_with_scratch`]. This form allocates nothing and, when both
    /// are present, computes the scaled value of each feature on the fly.
    ///
    /// # Errors
    ///
    /// [`PredictError`] on wrong lengths; features are not checked for finiteness here.
    pub fn process_into(&self, features: &[f64], out: &mut [f64]) -> Result<(), PredictError> {
        check_io(features.len(), self.n_in, out.len(), self.n_out())?;
        if !self.groups.is_empty() {
            let scaler = self.scaler.as_ref();
            project_groups_into(&self.groups, |i| scale_opt(scaler, i, features[i]), out);
            return Ok(());
        }
        match (&self.scaler, &self.pca) {
            (None, None) => out.copy_from_slice(features),
            (Some(s), None) => scale_into(s, features, out),
            (None, Some(p)) => project_into(p, features, out),
            (Some(s), Some(p)) => {
                // Scale each feature as it is used; the same operations in the same order as with a
                // scaled copy, so the result equals `process_with_scratch`.
                for (c, o) in out.iter_mut().enumerate() {
                    let row = &p.components[c * p.n_in..(c + 1) * p.n_in];
                    let mut acc = 0.0;
                    for (i, (&x, &w)) in features.iter().zip(row).enumerate() {
                        acc += scale_one(s, i, x) * w;
                    }
                    *o = acc;
                }
                finish_projection(p, out);
            }
        }
        Ok(())
    }

    /// As [`Preprocessing::process_into`], scaling once into `scratch` (at least
    /// [`Preprocessing::process_scratch_len`] values; contents on entry do not matter).
    ///
    /// # Errors
    ///
    /// [`PredictError`] on wrong lengths.
    pub fn process_with_scratch(
        &self,
        features: &[f64],
        scratch: &mut [f64],
        out: &mut [f64],
    ) -> Result<(), PredictError> {
        check_io(features.len(), self.n_in, out.len(), self.n_out())?;
        let Some(s) = &self.scaler else {
            return self.process_into(features, out);
        };
        if !self.projects() {
            return self.process_into(features, out);
        }
        let need = self.process_scratch_len();
        let Some(scaled) = scratch.get_mut(..need) else {
            return Err(PredictError::ScratchLen {
                expected: need,
                found: scratch.len(),
            });
        };
        scale_into(s, features, scaled);
        match &self.pca {
            Some(p) => project_into(p, scaled, out),
            None => {
                let scaled = &*scaled;
                project_groups_into(&self.groups, |i| scaled[i], out);
            }
        }
        Ok(())
    }
}

#[inline]
fn scale_one(s: &Scaler, i: usize, x: f64) -> f64 {
    match s {
        Scaler::MinMax { scale, min } => x * scale[i] + min[i],
        Scaler::ZScore { mean, scale } => (x - mean[i]) / scale[i],
    }
}

#[inline]
fn scale_opt(s: Option<&Scaler>, i: usize, x: f64) -> f64 {
    match s {
        Some(s) => scale_one(s, i, x),
        None => x,
    }
}

/// Each group's projection of `value(feature)` into its slice of `out`, in group order; the same
/// operations in the same order as scikit-learn's `PCA.transform` of the group's columns
/// (`x · Cᵀ − mean · Cᵀ`, then whitening).
fn project_groups_into(groups: &[PcaGroup], value: impl Fn(usize) -> f64, out: &mut [f64]) {
    let mut at = 0;
    for g in groups {
        let p = &g.pca;
        let o = &mut out[at..at + p.n_out];
        for (c, oc) in o.iter_mut().enumerate() {
            let row = &p.components[c * p.n_in..(c + 1) * p.n_in];
            *oc = g
                .features
                .iter()
                .zip(row)
                .fold(0.0, |acc, (&f, &w)| acc + value(f) * w);
        }
        finish_projection(p, o);
        at += p.n_out;
    }
}

fn scale_into(s: &Scaler, x: &[f64], out: &mut [f64]) {
    for (i, (o, &v)) in out.iter_mut().zip(x).enumerate() {
        *o = scale_one(s, i, v);
    }
}

fn project_into(p: &Pca, x: &[f64], out: &mut [f64]) {
    for (c, o) in out.iter_mut().enumerate() {
        *o = dot(x, &p.components[c * p.n_in..(c + 1) * p.n_in]);
    }
    finish_projection(p, out);
}

fn finish_projection(p: &Pca, out: &mut [f64]) {
    for (o, m) in out.iter_mut().zip(&p.mean_projected) {
        *o -= m;
    }
    if let Some(sd) = &p.whiten_sd {
        for (o, s) in out.iter_mut().zip(sd) {
            *o /= s;
        }
    }
}

#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    a.iter().zip(b).fold(0.0, |acc, (x, y)| acc + x * y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn z_score_then_pca_with_and_without_scratch_agree() {
        let file = PreprocessingFile {
            scaler: Some(ScalerFile::ZScore {
                mean: vec![1.0, 2.0, 3.0],
                scale: vec![2.0, 0.5, 1.0],
            }),
            pca: Some(PcaFile {
                mean: vec![0.1, -0.2, 0.3],
                components: vec![vec![0.6, 0.8, 0.0], vec![0.0, 0.6, -0.8]],
                whiten: true,
                explained_variance: Some(vec![4.0, 0.25]),
            }),
            pca_groups: None,
        };
        let pre = Preprocessing::from_file(file, 3).unwrap();
        assert_eq!(pre.n_out(), 2);
        let x = [3.0, 1.0, -2.0];
        let mut a = [0.0; 2];
        let mut b = [0.0; 2];
        let mut scratch = vec![f64::NAN; pre.process_scratch_len()];
        pre.process_into(&x, &mut a).unwrap();
        pre.process_with_scratch(&x, &mut scratch, &mut b).unwrap();
        assert_eq!(a, b);
        // Slow reference: scale, centre, project, whiten.
        let z = [(3.0 - 1.0) / 2.0, (1.0 - 2.0) / 0.5, -5.0];
        let c = [z[0] - 0.1, z[1] + 0.2, z[2] - 0.3];
        let want = [
            (0.6 * c[0] + 0.8 * c[1]) / 2.0,
            (0.6 * c[1] - 0.8 * c[2]) / 0.5,
        ];
        for (g, w) in a.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{g} vs {w}");
        }
    }

    #[test]
    fn refusals_name_the_field() {
        let bad = PreprocessingFile {
            scaler: Some(ScalerFile::MinMax {
                scale: vec![1.0, f64::NAN],
                min: vec![0.0, 0.0],
            }),
            pca: None,
            pca_groups: None,
        };
        let e = Preprocessing::from_file(bad, 2).unwrap_err();
        assert_eq!(e.field, "scaler.scale[1]");
        let short = PreprocessingFile {
            scaler: Some(ScalerFile::MinMax {
                scale: vec![1.0],
                min: vec![0.0],
            }),
            pca: None,
            pca_groups: None,
        };
        let e = Preprocessing::from_file(short, 2).unwrap_err();
        assert_eq!(
            e,
            InvalidField::new(
                "scaler.scale",
                BundleProblem::Length {
                    expected: 2,
                    found: 1
                }
            )
        );
    }
}
