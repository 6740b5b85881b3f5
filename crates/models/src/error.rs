//! Error types shared by the model constructors, the bundle loader and inference.

use std::path::PathBuf;

/// What is wrong with one field of a model or bundle file (the field is named by [`InvalidField`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BundleProblem {
    /// An array has the wrong length.
    #[error("has length {found}, expected {expected}")]
    Length {
        /// The length the other fields imply.
        expected: usize,
        /// The length in the file.
        found: usize,
    },
    /// A number that must be finite is NaN or infinite.
    #[error("is {value}, expected a finite number")]
    NotFinite {
        /// The value in the file.
        value: f64,
    },
    /// A size above a limit of [`BundleLimits`](crate::bundle::BundleLimits) (raise it with
    /// [`Bundle::load_with`](crate::bundle::Bundle::load_with)).
    #[error("is {value}, more than the limit of {max}")]
    TooLarge {
        /// The value in the file.
        value: u64,
        /// The limit.
        max: u64,
    },
    /// A number lies outside its allowed range.
    #[error("is {}, expected {}", compact(*value), range_text(*min, *max))]
    OutOfRange {
        /// The value in the file.
        value: f64,
        /// The smallest allowed value.
        min: f64,
        /// The largest allowed value.
        max: f64,
    },
    /// A list that must not be empty is empty.
    #[error("is empty")]
    Empty,
    /// The `format` field names another file format.
    #[error("is {found:?}, expected {expected:?}")]
    Format {
        /// The format this loader reads.
        expected: &'static str,
        /// The format in the file.
        found: String,
    },
    /// The `version` field names a version this loader does not read.
    #[error("is {found}, expected {expected}")]
    Version {
        /// The version this loader reads.
        expected: u32,
        /// The version in the file.
        found: u32,
    },
    /// A model's class count differs from the bundle's.
    #[error("is {found}, but the bundle has {expected} classes")]
    ClassCount {
        /// The bundle's class count.
        expected: usize,
        /// The model's class count.
        found: usize,
    },
    /// A model's feature count differs from what the bundle's preprocessing produces.
    #[error("is {found}, but the bundle feeds its models {expected} features")]
    FeatureCount {
        /// What the bundle's preprocessing produces.
        expected: usize,
        /// What the model takes.
        found: usize,
    },
    /// A tree node splits on a feature index that does not exist.
    #[error("is {found}, expected a feature index in 0..{n_features}")]
    FeatureIndex {
        /// The index in the file.
        found: i64,
        /// The model's feature count.
        n_features: usize,
    },
    /// A tree node's child index is out of range (children must come after their parent, as in
    /// scikit-learn's depth-first layout, which also rules out cycles).
    #[error("is {found}, expected a node index in {min}..{n_nodes} (after the parent node {node})")]
    Child {
        /// The parent node.
        node: usize,
        /// The child index in the file.
        found: i64,
        /// The smallest allowed child index (`node + 1`).
        min: usize,
        /// The tree's node count.
        n_nodes: usize,
    },
    /// One child is a leaf marker (-1) and the other is not.
    #[error(
        "is {found} while the other child is {other}: a node has two children or none (-1, -1)"
    )]
    HalfLeaf {
        /// This child index.
        found: i64,
        /// The other child index.
        other: i64,
    },
    /// A node is the child of more than one node, or of none (so the arrays are not one tree).
    #[error("makes node {node} have {parents} parents, expected exactly 1")]
    Parents {
        /// The node.
        node: usize,
        /// How many nodes name it as a child.
        parents: usize,
    },
    /// A leaf's class values are not fractions summing to 1 (scikit-learn ≥ 1.4 stores fractions).
    #[error(
        "sums to {sum}, expected class fractions summing to 1 (scikit-learn >= 1.4 `tree_.value`)"
    )]
    LeafSum {
        /// The sum of the leaf's values.
        sum: f64,
    },
    /// A name appears twice.
    #[error("repeats {name:?}")]
    Duplicate {
        /// The repeated name.
        name: String,
    },
    /// A model's kind differs between the bundle and the model file.
    #[error("is {found:?}, but the bundle says {expected:?}")]
    Kind {
        /// The kind the bundle names.
        expected: &'static str,
        /// The kind in the model file.
        found: &'static str,
    },
    /// A layer's activation is not allowed where it is (hidden layers are sigmoid, the output softmax).
    #[error("is {found:?}, expected {expected:?}")]
    Activation {
        /// The activation allowed here.
        expected: &'static str,
        /// The activation in the file.
        found: &'static str,
    },
    /// A model file name is not a plain relative path inside the bundle directory.
    #[error("is {found:?}, expected a file name inside the bundle directory")]
    FileName {
        /// The name in the file.
        found: String,
    },
    /// A string that must not be empty is empty.
    #[error("is an empty string")]
    EmptyString,
    /// A name that must be one of the bundle's classes is not.
    #[error("is {found:?}, which is not one of the bundle's classes")]
    UnknownClass {
        /// The name in the file.
        found: String,
    },
    /// PCA whitening needs `explained_variance`.
    #[error("is missing, but `whiten` is true")]
    Missing,
    /// Two fields that exclude each other are both given.
    #[error("is given together with `{other}`; give one of them")]
    Conflicting {
        /// The other field.
        other: &'static str,
    },
    /// An index past the end of what it indexes.
    #[error("is {index}, expected an index in 0..{len}")]
    Index {
        /// The index in the file.
        index: usize,
        /// The length it indexes.
        len: usize,
    },
    /// A PCA group takes a feature an earlier group already took.
    #[error(
        "takes feature {feature}, which group {group} already takes; each feature belongs to one group"
    )]
    FeatureTaken {
        /// The feature index.
        feature: usize,
        /// The earlier group.
        group: usize,
    },
    /// No PCA group takes this feature.
    #[error("leave feature {feature} out; the groups must take every feature exactly once")]
    FeatureUngrouped {
        /// The feature index.
        feature: usize,
    },
    /// A taxonomy that leaves a class without a component.
    #[error("has no entry for class {class:?} (a taxonomy names every class's component)")]
    Untaxed {
        /// The class.
        class: String,
    },
}

/// A field of a model or bundle file that failed validation: its path (`trees[3].children_left[17]`) and
/// what is wrong with it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{field}` {problem}")]
pub struct InvalidField {
    /// The field's path inside the file, as `a.b[3].c`.
    pub field: String,
    /// What is wrong.
    pub problem: BundleProblem,
}

impl InvalidField {
    /// An error for `field`.
    pub fn new(field: impl Into<String>, problem: BundleProblem) -> Self {
        Self {
            field: field.into(),
            problem,
        }
    }

    /// The same error with `prefix.` put in front of the field path.
    #[must_use]
    pub fn within(mut self, prefix: &str) -> Self {
        self.field = format!("{prefix}.{}", self.field);
        self
    }
}

/// The precision a value must be finite in: its own (`f64`) or once cast to `f32` (what tree comparisons use).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Finite {
    /// NaN and ±∞ are refused.
    F64,
    /// Also refused: finite values beyond `f32::MAX` in magnitude (they become ±∞ in `f32`).
    F32,
}

/// Index of the first value that is not finite in `precision`: the one finite check behind
/// [`check_finite`] (model files), [`check_features_finite`] and `forest::check_f32_finite` (feature rows).
pub(crate) fn first_non_finite(values: &[f64], precision: Finite) -> Option<usize> {
    match precision {
        Finite::F64 => values.iter().position(|v| !v.is_finite()),
        Finite::F32 => values.iter().position(|&v| !(v as f32).is_finite()),
    }
}

/// Checks that every value of `values` (a field of a model file) is finite.
pub(crate) fn check_finite(field: &str, values: &[f64]) -> Result<(), InvalidField> {
    match first_non_finite(values, Finite::F64) {
        None => Ok(()),
        Some(i) => Err(InvalidField::new(
            format!("{field}[{i}]"),
            BundleProblem::NotFinite { value: values[i] },
        )),
    }
}

/// Checks the length of `values`.
pub(crate) fn check_len(field: &str, found: usize, expected: usize) -> Result<(), InvalidField> {
    if found == expected {
        Ok(())
    } else {
        Err(InvalidField::new(
            field,
            BundleProblem::Length { expected, found },
        ))
    }
}

/// What can go wrong loading a bundle or one of its model files. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    /// The file could not be read.
    #[error("{}: cannot read: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error (part of the message, so not also reported as a source).
        error: std::io::Error,
    },
    /// The file is longer than [`BundleLimits::max_file_bytes`](crate::bundle::BundleLimits::max_file_bytes)
    /// (or is endless, like `/dev/zero`): refused after reading at most the limit and one byte.
    #[error("{}: longer than the limit of {max} bytes for a bundle file", path.display())]
    FileTooLarge {
        /// The file.
        path: PathBuf,
        /// The limit.
        max: u64,
    },
    /// The file is not valid JSON, is truncated, or a field has the wrong type or is missing.
    #[error("{}: invalid JSON at `{field}`: {error}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The path of the field where parsing stopped (`.` for the top level).
        field: String,
        /// The parser's error, with line and column (part of the message, so not also a source).
        error: serde_json::Error,
    },
    /// The file parsed but a field fails validation.
    #[error("{}: {invalid}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The field and what is wrong with it.
        invalid: InvalidField,
    },
}

impl BundleError {
    /// The file this error is about.
    pub fn path(&self) -> &std::path::Path {
        match self {
            Self::Io { path, .. }
            | Self::FileTooLarge { path, .. }
            | Self::Json { path, .. }
            | Self::Invalid { path, .. } => path,
        }
    }

    /// The field this error is about, if it is about one.
    pub fn field(&self) -> Option<&str> {
        match self {
            Self::Io { .. } | Self::FileTooLarge { .. } => None,
            Self::Json { field, .. } => Some(field),
            Self::Invalid { invalid, .. } => Some(&invalid.field),
        }
    }
}

/// A bundle refused features made by another feature pipeline.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: `pipeline.hash` is {expected}, but the features come from pipeline hash {found}", path.display())]
pub struct PipelineMismatch {
    /// The bundle's `bundle.json`.
    pub path: PathBuf,
    /// The bundle's pipeline hash.
    pub expected: String,
    /// The hash the caller gave.
    pub found: String,
}

/// What can go wrong in a `predict_*` call: the caller's slices do not fit the model, or the features are
/// not finite. Nothing is written to the output when this is returned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PredictError {
    /// The features slice has the wrong length.
    #[error("features have length {found}, expected {expected}")]
    FeatureLen {
        /// What the model takes (times the row count in batch calls).
        expected: usize,
        /// The slice's length.
        found: usize,
    },
    /// The output slice has the wrong length.
    #[error("output has length {found}, expected {expected}")]
    OutputLen {
        /// Classes (times models, times rows, where the call says so).
        expected: usize,
        /// The slice's length.
        found: usize,
    },
    /// The scratch slice is too short.
    #[error("scratch has length {found}, expected at least {expected}")]
    ScratchLen {
        /// The `*_scratch_len` of the model or bundle.
        expected: usize,
        /// The slice's length.
        found: usize,
    },
    /// A feature is NaN or infinite, or too large for the float32 that tree comparisons use.
    #[error(
        "feature {index} is {value}, expected a finite number (within float32 range for trees)"
    )]
    NotFinite {
        /// Its index in the row (in the batch, for batch calls).
        index: usize,
        /// Its value.
        value: f64,
    },
}

/// Checks the lengths every `predict_into` shares.
pub(crate) fn check_io(
    features: usize,
    n_in: usize,
    out: usize,
    n_out: usize,
) -> Result<(), PredictError> {
    if features != n_in {
        return Err(PredictError::FeatureLen {
            expected: n_in,
            found: features,
        });
    }
    if out != n_out {
        return Err(PredictError::OutputLen {
            expected: n_out,
            found: out,
        });
    }
    Ok(())
}

/// Checks that every feature is finite in `precision`; the error's index is `offset` plus the position in
/// `features`.
pub(crate) fn check_row_finite(
    features: &[f64],
    precision: Finite,
    offset: usize,
) -> Result<(), PredictError> {
    match first_non_finite(features, precision) {
        None => Ok(()),
        Some(i) => Err(PredictError::NotFinite {
            index: offset + i,
            value: features[i],
        }),
    }
}

/// Checks that every feature is finite.
pub(crate) fn check_features_finite(features: &[f64]) -> Result<(), PredictError> {
    check_row_finite(features, Finite::F64, 0)
}

/// A number as messages print it: plainly at ordinary sizes, else in scientific notation with 6
/// significant digits (so `f64::MAX` is `1.797693e308`, not 309 digits).
pub(crate) fn compact(x: f64) -> String {
    let a = x.abs();
    if x.is_finite() && (a == 0.0 || (1e-4..1e15).contains(&a)) {
        format!("{x}")
    } else {
        format!("{x:.6e}")
    }
}

/// `a value in [min, max]`, or `at least min` when there is no upper bound (`max` is `f64::MAX`).
fn range_text(min: f64, max: f64) -> String {
    if max >= f64::MAX {
        format!("at least {}", compact(min))
    } else {
        format!("a value in [{}, {}]", compact(min), compact(max))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_bounds_are_printed_compactly() {
        let p = BundleProblem::OutOfRange {
            value: 0.0,
            min: 1.0,
            max: f64::MAX,
        };
        assert_eq!(p.to_string(), "is 0, expected at least 1");
        let p = BundleProblem::OutOfRange {
            value: 1e300,
            min: 0.0,
            max: 1.0,
        };
        assert_eq!(p.to_string(), "is 1.000000e300, expected a value in [0, 1]");
        let p = BundleProblem::OutOfRange {
            value: 3.0,
            min: 1.0,
            max: 1.8446744073709552e19,
        };
        assert_eq!(p.to_string(), "is 3, expected a value in [1, 1.844674e19]");
    }
}
