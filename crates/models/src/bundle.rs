//! The model bundle: a directory `models/NAME/` with `bundle.json` and one file per model, written by
//! `robodiag-train` and loaded by [`Bundle::load`] into types that are valid by construction.
//!
//! # `bundle.json` (format `robodiag-bundle`, version 1)
//!
//! ```text
//! {
//!   "format": "robodiag-bundle",            required, exactly this
//!   "version": 1,                           required, exactly 1
//!   "pipeline": {                           copied from the features sidecar
//!     "name": "wpt-energy-entropy",         non-empty
//!     "hash": "<hex sha256>",               non-empty; features from another pipeline are refused
//!     "spec": { … }                         any JSON (kept, not interpreted)
//!   },
//!   "classes": ["normal", "inner_0.007", …],   ≥ 2 unique non-empty names; column k of every output
//!   "n_features": 128,                      ≥ 1: the length of a feature row (before preprocessing)
//!   "feature_names": [ … ],                 optional; if present, n_features names
//!   "preprocessing": {                      optional (absent or null: identity)
//!     "scaler": null                        optional; or
//!             | {"kind": "min_max", "scale": [n_features], "min": [n_features]}   y = x*scale + min
//!             | {"kind": "z_score", "mean": [n_features], "scale": [n_features]}  y = (x-mean)/scale
//!     "pca": null                           optional, applied after the scaler; or
//!          | {"mean": [n_features], "components": [[n_features] × n_components],
//!             "whiten": false, "explained_variance": [n_components] (required when whiten)}
//!     "pca_groups": absent                  optional, instead of `pca` (not both): PCA per modality, or
//!          | [{"name": "mpe", "features": [feature indices], "mean": [len(features)],
//!              "components": [[len(features)] × n_components], "whiten", "explained_variance"}, …]
//!                                           each feature in exactly one group; the outputs are the
//!                                           groups' components, concatenated in group order
//!   },
//!   "models": [                             ≥ 1
//!     {"name": "dbn",                       unique, non-empty
//!      "kind": "dbn" | "random_forest" | "extra_trees",
//!      "file": "dbn.json",                  a file name inside the bundle directory (no `/`, no `..`)
//!      "reliability": 0.97,                 validation accuracy in [0, 1] (D-S discounting and voting)
//!      "params": { … }}                     optional, any JSON (hyper-parameters, for reports)
//!   ],
//!   "fusion": {                             required; see FusionSettings
//!     "rule": "improved" | "dempster" | "yager" | "murphy" | "deng" | "pcr5" | "voting" | "auto",
//!                                           ("voting": the confidence-weighted vote of the models,
//!                                           robodiag_fusion::Rule::Voting on their discounted evidence)
//!     "conflict_threshold": 0.95, "temporal_window": 3,
//!     "min_belief": 0.5, "max_uncertainty": 0.3, "min_margin": 0.1
//!   },
//!   "baseline": { … }                       optional: the healthy baseline (crate::baseline) that refuses a
//!                                           healthy verdict for features far from every healthy window
//!   "training": { … }                       optional, any JSON: provenance, splits, search history
//!   "taxonomy": {"normal": {"component": "normal"},   optional: each class's component and severity
//!     "inner_0.007": {"component": "inner_race", "severity": "0.007 in"}, …},
//!   "trained_on": {"split": "time",         optional: the recordings fitted on (train + validation
//!     "recordings": [{"recording": "cwru.mcap:105_DE", "sha256": "…", "sensor": "105_DE",
//!                     "spans_ns": [[0, 7200000000]]}]}  windows), so replay can report seen windows apart
//! }
//! ```
//!
//! Unknown top-level fields are refused (a typo must not be silently ignored); `spec`, `params` and
//! `training` are free-form. Each model's `n_features` must equal the preprocessing's output count and its
//! `n_classes` the bundle's class count.
//!
//! # Model files
//!
//! - `kind: "dbn"` — [`DbnFile`]: `{"format": "robodiag-dbn", "version": 1,
//!   "n_features", "n_classes", "layers": [{"n_in", "n_out", "activation": "sigmoid"|"softmax",
//!   "weights": [n_out × n_in row-major], "bias": [n_out]}]}`.
//! - `kind: "random_forest" | "extra_trees"` — [`ForestFile`]:
//!   `{"format": "robodiag-forest", "version": 1, "kind", "n_features", "n_classes", "trees":
//!   [{"children_left", "children_right", "feature", "threshold", "value": [n_nodes × n_classes]}],
//!   "feature_importances": [n_features] (optional)}` — scikit-learn's `tree_` arrays unchanged.
//!
//! Every loading error names the file and the field ([`BundleError`]).
//!
//! ```no_run
//! use robodiag_models::Bundle;
//! let bundle = Bundle::load("models/bearing")?;
//! bundle.check_pipeline("3f2a…")?;
//! let mut scratch = vec![0.0; bundle.predict_scratch_len()];
//! let mut per_model = vec![0.0; bundle.n_models() * bundle.n_classes()];
//! let mut fused = vec![0.0; bundle.n_classes()];
//! let features = vec![0.0; bundle.n_features()];
//! bundle.predict_models_into(&features, &mut scratch, &mut per_model, &mut fused)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use robodiag_fusion::RuleChoice;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::baseline::{Baseline, BaselineFile};
use crate::dbn::{Dbn, DbnFile};
use crate::error::{
    BundleError, BundleProblem, InvalidField, PipelineMismatch, PredictError,
    check_features_finite, check_io,
};
use crate::forest::{Forest, ForestFile, ForestKind, batch_rows, check_f32_finite};
use crate::preprocess::{Preprocessing, PreprocessingFile};
use crate::voting::Voting;

/// The `format` value of `bundle.json`.
pub const BUNDLE_FORMAT: &str = "robodiag-bundle";
/// The bundle version this crate reads.
pub const BUNDLE_VERSION: u32 = 1;
/// The bundle's main file.
pub const BUNDLE_FILE: &str = "bundle.json";

/// `pipeline` in `bundle.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BundlePipeline {
    /// The pipeline's name.
    pub name: String,
    /// Hex SHA-256 of the canonical pipeline spec.
    pub hash: String,
    /// The spec itself.
    #[serde(default)]
    pub spec: serde_json::Value,
}

/// The kind of a model entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// A deep belief network ([`Dbn`]).
    Dbn,
    /// A random forest ([`Forest`]).
    RandomForest,
    /// Extra trees ([`Forest`]).
    ExtraTrees,
}

impl ModelKind {
    /// `dbn`, `random_forest` or `extra_trees`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Dbn => "dbn",
            Self::RandomForest => "random_forest",
            Self::ExtraTrees => "extra_trees",
        }
    }
}

/// One entry of `models` in `bundle.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelEntryFile {
    /// Unique name.
    pub name: String,
    /// What the file holds.
    pub kind: ModelKind,
    /// The model file, inside the bundle directory.
    pub file: String,
    /// Validation accuracy in [0, 1].
    pub reliability: f64,
    /// Hyper-parameters, free-form.
    #[serde(default)]
    pub params: serde_json::Value,
}

/// `fusion` in `bundle.json`: plain settings for the engine's evidence fusion and decision rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FusionSettings {
    /// The combination rule: a rule's name, or `auto` (the fusion crate's [`RuleChoice`]).
    pub rule: RuleChoice,
    /// Conflict K in [0, 1] above which Dempster's normalisation is not trusted (the engine falls back or
    /// decides "undecided").
    pub conflict_threshold: f64,
    /// Consecutive windows fused per verdict (≥ 1).
    pub temporal_window: usize,
    /// Smallest belief of the chosen class for a decision, in [0, 1].
    pub min_belief: f64,
    /// Largest mass left on Θ for a decision, in [0, 1].
    pub max_uncertainty: f64,
    /// Smallest gap between the best and second-best class belief, in [0, 1].
    pub min_margin: f64,
}

impl FusionSettings {
    /// Checks the ranges.
    ///
    /// # Errors
    ///
    /// [`InvalidField`] (`fusion.*`) for a value outside its range or a zero `temporal_window`.
    pub fn validate(&self) -> Result<(), InvalidField> {
        for (name, v) in [
            ("conflict_threshold", self.conflict_threshold),
            ("min_belief", self.min_belief),
            ("max_uncertainty", self.max_uncertainty),
            ("min_margin", self.min_margin),
        ] {
            if !(0.0..=1.0).contains(&v) {
                let problem = if v.is_finite() {
                    BundleProblem::OutOfRange {
                        value: v,
                        min: 0.0,
                        max: 1.0,
                    }
                } else {
                    BundleProblem::NotFinite { value: v }
                };
                return Err(InvalidField::new(format!("fusion.{name}"), problem));
            }
        }
        if self.temporal_window == 0 {
            return Err(InvalidField::new(
                "fusion.temporal_window",
                BundleProblem::OutOfRange {
                    value: 0.0,
                    min: 1.0,
                    max: f64::MAX,
                },
            ));
        }
        Ok(())
    }
}

/// `bundle.json` as parsed, before validation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BundleFile {
    /// Must be `"robodiag-bundle"`.
    pub format: String,
    /// Must be 1.
    pub version: u32,
    /// The feature pipeline.
    pub pipeline: BundlePipeline,
    /// Class names.
    pub classes: Vec<String>,
    /// Feature row length.
    pub n_features: usize,
    /// Feature names (optional).
    #[serde(default)]
    pub feature_names: Option<Vec<String>>,
    /// Scaler and PCA.
    #[serde(default)]
    pub preprocessing: Option<PreprocessingFile>,
    /// The models.
    pub models: Vec<ModelEntryFile>,
    /// Fusion settings.
    pub fusion: FusionSettings,
    /// The healthy baseline (optional).
    #[serde(default)]
    pub baseline: Option<BaselineFile>,
    /// Training provenance, free-form.
    #[serde(default)]
    pub training: serde_json::Value,
    /// The recordings the models were fitted on (optional; written by `robodiag-train`).
    #[serde(default)]
    pub trained_on: Option<TrainedOn>,
    /// Each class's component and severity (optional): what the verdict's component level and the
    /// physics evidence work with, instead of anything parsing class names.
    #[serde(default)]
    pub taxonomy: Option<BTreeMap<String, ClassTaxonomy>>,
}

/// One class in the bundle's `taxonomy`: the component it is a condition of (`normal`, `inner_race`,
/// `outer_race`, `ball`, `cage`, or a user's own) and its severity (free text, e.g. `0.007 in`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassTaxonomy {
    /// The component.
    pub component: String,
    /// The severity, if the class has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub severity: Option<String>,
}

/// The component name of healthy classes.
pub const HEALTHY_COMPONENT: &str = "normal";

/// A bundle's classes grouped by component: every class's component index, and the components in order
/// of their first class.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Taxonomy {
    components: Vec<String>,
    of_class: Vec<usize>,
    severities: Vec<Option<String>>,
}

impl Taxonomy {
    /// The taxonomy of `classes` from the bundle's `taxonomy` block.
    ///
    /// # Errors
    ///
    /// [`InvalidField`] naming the first class the block leaves out, an entry for a class the bundle
    /// does not have, or an empty component name.
    pub fn new(
        classes: &[String],
        block: &BTreeMap<String, ClassTaxonomy>,
    ) -> Result<Self, InvalidField> {
        if let Some(unknown) = block.keys().find(|k| !classes.contains(k)) {
            return Err(InvalidField::new(
                format!("taxonomy.{unknown}"),
                BundleProblem::UnknownClass {
                    found: unknown.clone(),
                },
            ));
        }
        let mut components: Vec<String> = Vec::new();
        let mut of_class = Vec::with_capacity(classes.len());
        let mut severities = Vec::with_capacity(classes.len());
        for class in classes {
            let entry = block.get(class).ok_or_else(|| {
                InvalidField::new(
                    "taxonomy",
                    BundleProblem::Untaxed {
                        class: class.clone(),
                    },
                )
            })?;
            if entry.component.is_empty() {
                return Err(InvalidField::new(
                    format!("taxonomy.{class}.component"),
                    BundleProblem::EmptyString,
                ));
            }
            let c = match components.iter().position(|c| *c == entry.component) {
                Some(c) => c,
                None => {
                    components.push(entry.component.clone());
                    components.len() - 1
                }
            };
            of_class.push(c);
            severities.push(entry.severity.clone());
        }
        Ok(Self {
            components,
            of_class,
            severities,
        })
    }

    /// The components, in order of their first class.
    pub fn components(&self) -> &[String] {
        &self.components
    }

    /// The component index of class `class`.
    pub fn component_of(&self, class: usize) -> Option<usize> {
        self.of_class.get(class).copied()
    }

    /// The classes of component `component`, in class order.
    pub fn classes_of(&self, component: usize) -> impl Iterator<Item = usize> + '_ {
        self.of_class
            .iter()
            .enumerate()
            .filter(move |&(_, &c)| c == component)
            .map(|(i, _)| i)
    }

    /// The severity of class `class`, if it has one.
    pub fn severity_of(&self, class: usize) -> Option<&str> {
        self.severities.get(class).and_then(|s| s.as_deref())
    }
}

/// The `trained_on` block: which recordings (and which time spans of them) the models were fitted on
/// (training and validation windows, not test), so a replay can tell seen windows from held-out ones.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainedOn {
    /// The split method (`group`, `recording` or `time`).
    #[serde(default)]
    pub split: String,
    /// The recordings.
    #[serde(default)]
    pub recordings: Vec<TrainedRecording>,
}

/// One recording in [`TrainedOn`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainedRecording {
    /// The recording's id (`<input file name>:<sensor>`).
    pub recording: String,
    /// SHA-256 (hex) of the sensor's samples in that input (f32 little-endian, interleaved, in block
    /// order), or null for feature files that did not record it.
    #[serde(default)]
    pub sha256: Option<String>,
    /// The sensor.
    pub sensor: String,
    /// Merged `[start, end)` time spans (ns) of the windows fitted on.
    #[serde(default)]
    pub spans_ns: Vec<[u64; 2]>,
}

impl TrainedOn {
    /// The recording with this content hash, if the models were fitted on it.
    pub fn by_sha256(&self, sha256: &str) -> Option<&TrainedRecording> {
        self.recordings
            .iter()
            .find(|r| r.sha256.as_deref() == Some(sha256))
    }
}

impl TrainedRecording {
    /// Whether the window `[start, end)` overlaps a span fitted on.
    pub fn overlaps(&self, start_ns: u64, end_ns: u64) -> bool {
        self.spans_ns
            .iter()
            .any(|&[s, e]| start_ns < e && s < end_ns)
    }
}

/// A validated model.
#[derive(Debug, Clone, PartialEq)]
pub enum Model {
    /// A deep belief network.
    Dbn(Dbn),
    /// A random forest or extra trees.
    Forest(Forest),
}

impl Model {
    /// Input feature count.
    pub fn n_features(&self) -> usize {
        match self {
            Self::Dbn(m) => m.n_features(),
            Self::Forest(m) => m.n_features(),
        }
    }

    /// Class count.
    pub fn n_classes(&self) -> usize {
        match self {
            Self::Dbn(m) => m.n_classes(),
            Self::Forest(m) => m.n_classes(),
        }
    }

    /// Scratch [`Model::predict_into`] needs.
    pub fn predict_scratch_len(&self) -> usize {
        match self {
            Self::Dbn(m) => m.predict_scratch_len(),
            Self::Forest(_) => 0,
        }
    }

    /// Class probabilities for one row of (preprocessed) features. Allocates nothing.
    ///
    /// # Errors
    ///
    /// [`PredictError`] on wrong lengths or non-finite features.
    pub fn predict_into(
        &self,
        features: &[f64],
        scratch: &mut [f64],
        out: &mut [f64],
    ) -> Result<(), PredictError> {
        match self {
            Self::Dbn(m) => m.predict_into(features, scratch, out),
            Self::Forest(m) => m.predict_into(features, out),
        }
    }

    fn predict_checked(&self, features: &[f64], scratch: &mut [f64], out: &mut [f64]) {
        match self {
            Self::Dbn(m) => m.forward(features, &mut scratch[..m.predict_scratch_len()], out),
            Self::Forest(m) => m.predict_checked(features, out),
        }
    }
}

/// A model of a bundle with its entry's metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct BundleModel {
    /// The entry's name.
    pub name: String,
    /// The entry's kind.
    pub kind: ModelKind,
    /// The model file's name inside the bundle.
    pub file: String,
    /// The model file's size in bytes.
    pub file_bytes: u64,
    /// Validation accuracy in [0, 1].
    pub reliability: f64,
    /// Hyper-parameters from the entry.
    pub params: serde_json::Value,
    /// The model.
    pub model: Model,
}

/// A loaded, validated bundle.
#[derive(Debug, Clone, PartialEq)]
pub struct Bundle {
    dir: PathBuf,
    pipeline: BundlePipeline,
    classes: Vec<String>,
    n_features: usize,
    feature_names: Option<Vec<String>>,
    preprocessing: Preprocessing,
    models: Vec<BundleModel>,
    voting: Voting,
    fusion: FusionSettings,
    baseline: Option<Baseline>,
    training: serde_json::Value,
    trained_on: Option<TrainedOn>,
    taxonomy: Option<Taxonomy>,
    has_forest: bool,
}

/// Parses `bytes` of `path` as `T`, naming the field where parsing stopped.
fn parse_json<T: DeserializeOwned>(path: &Path, bytes: &[u8]) -> Result<T, BundleError> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    let value = serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        BundleError::Json {
            path: path.to_path_buf(),
            field,
            error: e.into_inner(),
        }
    })?;
    Ok(value)
}

/// Default of [`BundleLimits::max_file_bytes`]: 256 MiB per file (the shipped bundles' largest file is
/// 2.2 MB).
pub const DEFAULT_MAX_BUNDLE_FILE_BYTES: u64 = 256 << 20;
/// Default of [`BundleLimits::max_classes`]: 64 classes, the widest frame the fusion takes
/// ([`robodiag_fusion::MAX_HYPOTHESES`]).
pub const DEFAULT_MAX_CLASSES: usize = robodiag_fusion::MAX_HYPOTHESES;
/// Default of [`BundleLimits::max_features`]: 16,384 features (the pipeline spec's default limit).
pub const DEFAULT_MAX_BUNDLE_FEATURES: usize = 16_384;
/// Default of [`BundleLimits::max_temporal_window`]: 1024 windows fused per verdict.
pub const DEFAULT_MAX_TEMPORAL_WINDOW: usize = 1024;
/// Default of [`BundleLimits::max_models`]: 64 models.
pub const DEFAULT_MAX_MODELS: usize = 64;
/// Default of [`BundleLimits::max_layer_width`]: 16,384 inputs or outputs of a DBN layer.
pub const DEFAULT_MAX_LAYER_WIDTH: usize = 16_384;
/// Default of [`BundleLimits::max_layers`]: 64 DBN layers.
pub const DEFAULT_MAX_LAYERS: usize = 64;
/// Default of [`BundleLimits::max_trees`]: 10,000 trees per forest.
pub const DEFAULT_MAX_TREES: usize = 10_000;
/// Default of [`BundleLimits::max_tree_nodes`]: 2^22 nodes per tree.
pub const DEFAULT_MAX_TREE_NODES: usize = 1 << 22;

/// The largest sizes [`Bundle::load_with`] accepts, checked as each file is read and parsed, before any
/// model is built from its numbers ([`Bundle::load`] uses the defaults, the `DEFAULT_MAX_*` constants).
/// A file is read through a bound of `max_file_bytes + 1` bytes, so an endless input (`/dev/zero`) ends
/// with [`BundleError::FileTooLarge`]; the numbers that size the engine's state (`fusion.temporal_window`,
/// the class and feature counts) are refused with [`BundleProblem::TooLarge`] naming the field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BundleLimits {
    /// Bytes of `bundle.json` and of each model file ([`DEFAULT_MAX_BUNDLE_FILE_BYTES`]).
    pub max_file_bytes: u64,
    /// Classes ([`DEFAULT_MAX_CLASSES`]).
    pub max_classes: usize,
    /// `n_features` ([`DEFAULT_MAX_BUNDLE_FEATURES`]).
    pub max_features: usize,
    /// `fusion.temporal_window` ([`DEFAULT_MAX_TEMPORAL_WINDOW`]).
    pub max_temporal_window: usize,
    /// Models ([`DEFAULT_MAX_MODELS`]).
    pub max_models: usize,
    /// `n_in` and `n_out` of a DBN layer ([`DEFAULT_MAX_LAYER_WIDTH`]).
    pub max_layer_width: usize,
    /// Layers of a DBN ([`DEFAULT_MAX_LAYERS`]).
    pub max_layers: usize,
    /// Trees of a forest ([`DEFAULT_MAX_TREES`]).
    pub max_trees: usize,
    /// Nodes of one tree ([`DEFAULT_MAX_TREE_NODES`]).
    pub max_tree_nodes: usize,
}

impl Default for BundleLimits {
    fn default() -> Self {
        Self {
            max_file_bytes: DEFAULT_MAX_BUNDLE_FILE_BYTES,
            max_classes: DEFAULT_MAX_CLASSES,
            max_features: DEFAULT_MAX_BUNDLE_FEATURES,
            max_temporal_window: DEFAULT_MAX_TEMPORAL_WINDOW,
            max_models: DEFAULT_MAX_MODELS,
            max_layer_width: DEFAULT_MAX_LAYER_WIDTH,
            max_layers: DEFAULT_MAX_LAYERS,
            max_trees: DEFAULT_MAX_TREES,
            max_tree_nodes: DEFAULT_MAX_TREE_NODES,
        }
    }
}

/// `Err(TooLarge)` naming `field` when `value > max`.
fn at_most(field: impl Into<String>, value: usize, max: usize) -> Result<(), InvalidField> {
    if value > max {
        Err(InvalidField::new(
            field,
            BundleProblem::TooLarge {
                value: value as u64,
                max: max as u64,
            },
        ))
    } else {
        Ok(())
    }
}

/// Reads `path` whole, but never more than `max` bytes (plus one, to tell a longer file).
fn read(path: &Path, max: u64) -> Result<Vec<u8>, BundleError> {
    use std::io::Read as _;
    let io = |error| BundleError::Io {
        path: path.to_path_buf(),
        error,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let hint = file
        .metadata()
        .ok()
        .filter(std::fs::Metadata::is_file)
        .map_or(0, |m| m.len().min(max));
    let mut bytes = Vec::with_capacity(usize::try_from(hint).unwrap_or(0));
    file.take(max.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > max {
        return Err(BundleError::FileTooLarge {
            path: path.to_path_buf(),
            max,
        });
    }
    Ok(bytes)
}

impl Bundle {
    /// Loads and validates the bundle in `dir` (`dir/bundle.json` and the model files it names).
    /// Allocates (it is the planning step).
    ///
    /// # Errors
    ///
    /// [`BundleError`] naming the file and the field: unreadable files, invalid or truncated JSON,
    /// unknown fields, a wrong format or version, duplicate or empty names, wrong lengths, non-finite
    /// values, tree arrays that are not a tree, a model whose kind, feature count or class count does not
    /// match the bundle, fusion settings out of range.
    pub fn load(dir: impl AsRef<Path>) -> Result<Self, BundleError> {
        Self::load_with(dir, &BundleLimits::default())
    }

    /// [`Bundle::load`] within `limits`.
    ///
    /// # Errors
    ///
    /// As [`Bundle::load`]; [`BundleError::FileTooLarge`] for a file over the byte limit and
    /// [`BundleProblem::TooLarge`] (in [`BundleError::Invalid`]) naming a field over its limit.
    pub fn load_with(dir: impl AsRef<Path>, limits: &BundleLimits) -> Result<Self, BundleError> {
        let dir = dir.as_ref();
        let path = dir.join(BUNDLE_FILE);
        let file: BundleFile = parse_json(&path, &read(&path, limits.max_file_bytes)?)?;
        let invalid = |invalid: InvalidField| BundleError::Invalid {
            path: path.clone(),
            invalid,
        };
        at_most("classes", file.classes.len(), limits.max_classes).map_err(invalid)?;
        at_most("n_features", file.n_features, limits.max_features).map_err(invalid)?;
        at_most(
            "fusion.temporal_window",
            file.fusion.temporal_window,
            limits.max_temporal_window,
        )
        .map_err(invalid)?;
        at_most("models", file.models.len(), limits.max_models).map_err(invalid)?;
        if file.format != BUNDLE_FORMAT {
            return Err(invalid(InvalidField::new(
                "format",
                BundleProblem::Format {
                    expected: BUNDLE_FORMAT,
                    found: file.format,
                },
            )));
        }
        if file.version != BUNDLE_VERSION {
            return Err(invalid(InvalidField::new(
                "version",
                BundleProblem::Version {
                    expected: BUNDLE_VERSION,
                    found: file.version,
                },
            )));
        }
        if file.pipeline.name.is_empty() {
            return Err(invalid(InvalidField::new(
                "pipeline.name",
                BundleProblem::EmptyString,
            )));
        }
        if file.pipeline.hash.is_empty() {
            return Err(invalid(InvalidField::new(
                "pipeline.hash",
                BundleProblem::EmptyString,
            )));
        }
        if file.classes.len() < 2 {
            let value = file.classes.len() as f64;
            return Err(invalid(InvalidField::new(
                "classes",
                BundleProblem::OutOfRange {
                    value,
                    min: 2.0,
                    max: f64::MAX,
                },
            )));
        }
        unique_names(|i| format!("classes[{i}]"), file.classes.iter()).map_err(invalid)?;
        if file.n_features == 0 {
            return Err(invalid(InvalidField::new(
                "n_features",
                BundleProblem::OutOfRange {
                    value: 0.0,
                    min: 1.0,
                    max: f64::MAX,
                },
            )));
        }
        if let Some(names) = &file.feature_names {
            crate::error::check_len("feature_names", names.len(), file.n_features)
                .map_err(invalid)?;
        }
        let preprocessing =
            Preprocessing::from_file(file.preprocessing.unwrap_or_default(), file.n_features)
                .map_err(|e| invalid(e.within("preprocessing")))?;
        file.fusion.validate().map_err(invalid)?;
        let baseline = match file.baseline {
            None => None,
            Some(b) => Some(
                Baseline::from_file(b, &file.classes, file.n_features)
                    .map_err(|e| invalid(e.within("baseline")))?,
            ),
        };
        if file.models.is_empty() {
            return Err(invalid(InvalidField::new("models", BundleProblem::Empty)));
        }
        unique_names(
            |i| format!("models[{i}].name"),
            file.models.iter().map(|m| &m.name),
        )
        .map_err(invalid)?;
        let n_classes = file.classes.len();
        let n_model_in = preprocessing.n_out();
        let mut models = Vec::with_capacity(file.models.len());
        for (i, entry) in file.models.into_iter().enumerate() {
            let field = |name: &str| format!("models[{i}].{name}");
            if !(0.0..=1.0).contains(&entry.reliability) {
                let v = entry.reliability;
                let problem = if v.is_finite() {
                    BundleProblem::OutOfRange {
                        value: v,
                        min: 0.0,
                        max: 1.0,
                    }
                } else {
                    BundleProblem::NotFinite { value: v }
                };
                return Err(invalid(InvalidField::new(field("reliability"), problem)));
            }
            let plain = Path::new(&entry.file)
                .file_name()
                .is_some_and(|n| n == entry.file.as_str());
            if !plain || entry.file == ".." || entry.file.contains(['/', '\\']) {
                return Err(invalid(InvalidField::new(
                    field("file"),
                    BundleProblem::FileName { found: entry.file },
                )));
            }
            let model_path = dir.join(&entry.file);
            let bytes = read(&model_path, limits.max_file_bytes)?;
            let file_bytes = bytes.len() as u64;
            let model_invalid = |invalid: InvalidField| BundleError::Invalid {
                path: model_path.clone(),
                invalid,
            };
            let model = match entry.kind {
                ModelKind::Dbn => {
                    let f: DbnFile = parse_json(&model_path, &bytes)?;
                    at_most("n_features", f.n_features, limits.max_features)
                        .and_then(|()| at_most("n_classes", f.n_classes, limits.max_classes))
                        .and_then(|()| at_most("layers", f.layers.len(), limits.max_layers))
                        .map_err(model_invalid)?;
                    for (j, layer) in f.layers.iter().enumerate() {
                        at_most(
                            format!("layers[{j}].n_in"),
                            layer.n_in,
                            limits.max_layer_width,
                        )
                        .and_then(|()| {
                            at_most(
                                format!("layers[{j}].n_out"),
                                layer.n_out,
                                limits.max_layer_width,
                            )
                        })
                        .map_err(model_invalid)?;
                    }
                    Model::Dbn(Dbn::from_file(f).map_err(model_invalid)?)
                }
                ModelKind::RandomForest | ModelKind::ExtraTrees => {
                    let f: ForestFile = parse_json(&model_path, &bytes)?;
                    at_most("n_features", f.n_features, limits.max_features)
                        .and_then(|()| at_most("n_classes", f.n_classes, limits.max_classes))
                        .and_then(|()| at_most("trees", f.trees.len(), limits.max_trees))
                        .map_err(model_invalid)?;
                    for (j, tree) in f.trees.iter().enumerate() {
                        at_most(
                            format!("trees[{j}].children_left"),
                            tree.children_left.len(),
                            limits.max_tree_nodes,
                        )
                        .map_err(model_invalid)?;
                    }
                    let want = if entry.kind == ModelKind::RandomForest {
                        ForestKind::RandomForest
                    } else {
                        ForestKind::ExtraTrees
                    };
                    if f.kind != want {
                        return Err(model_invalid(InvalidField::new(
                            "kind",
                            BundleProblem::Kind {
                                expected: want.name(),
                                found: f.kind.name(),
                            },
                        )));
                    }
                    Model::Forest(Forest::from_file(f).map_err(model_invalid)?)
                }
            };
            if model.n_features() != n_model_in {
                return Err(model_invalid(InvalidField::new(
                    "n_features",
                    BundleProblem::FeatureCount {
                        expected: n_model_in,
                        found: model.n_features(),
                    },
                )));
            }
            if model.n_classes() != n_classes {
                return Err(model_invalid(InvalidField::new(
                    "n_classes",
                    BundleProblem::ClassCount {
                        expected: n_classes,
                        found: model.n_classes(),
                    },
                )));
            }
            models.push(BundleModel {
                name: entry.name,
                kind: entry.kind,
                file: entry.file,
                file_bytes,
                reliability: entry.reliability,
                params: entry.params,
                model,
            });
        }
        let taxonomy = match &file.taxonomy {
            None => None,
            Some(block) => Some(Taxonomy::new(&file.classes, block).map_err(invalid)?),
        };
        let has_forest = models.iter().any(|m| matches!(m.model, Model::Forest(_)));
        let voting = Voting::new(models.iter().map(|m| m.reliability).collect(), n_classes)
            .map_err(|e| invalid(e.within("models")))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            pipeline: file.pipeline,
            classes: file.classes,
            n_features: file.n_features,
            feature_names: file.feature_names,
            preprocessing,
            models,
            voting,
            fusion: file.fusion,
            baseline,
            training: file.training,
            trained_on: file.trained_on,
            taxonomy,
            has_forest,
        })
    }

    /// Refuses features made by another pipeline: `hash` must equal `pipeline.hash`.
    ///
    /// # Errors
    ///
    /// [`PipelineMismatch`] naming `bundle.json` and both hashes.
    pub fn check_pipeline(&self, hash: &str) -> Result<(), PipelineMismatch> {
        if hash == self.pipeline.hash {
            Ok(())
        } else {
            Err(PipelineMismatch {
                path: self.dir.join(BUNDLE_FILE),
                expected: self.pipeline.hash.clone(),
                found: hash.to_owned(),
            })
        }
    }

    /// The healthy baseline, when the bundle has one.
    pub fn baseline(&self) -> Option<&Baseline> {
        self.baseline.as_ref()
    }

    /// The bundle directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The feature pipeline (name, hash, spec).
    pub fn pipeline(&self) -> &BundlePipeline {
        &self.pipeline
    }

    /// Class names; class id `k` is column `k` of every output.
    pub fn classes(&self) -> &[String] {
        &self.classes
    }

    /// Class count.
    pub fn n_classes(&self) -> usize {
        self.classes.len()
    }

    /// Feature row length (before preprocessing).
    pub fn n_features(&self) -> usize {
        self.n_features
    }

    /// Feature names, if the bundle has them.
    pub fn feature_names(&self) -> Option<&[String]> {
        self.feature_names.as_deref()
    }

    /// Scaler and PCA.
    pub fn preprocessing(&self) -> &Preprocessing {
        &self.preprocessing
    }

    /// The models, in the bundle's order (the row order of `per_model` outputs).
    pub fn models(&self) -> &[BundleModel] {
        &self.models
    }

    /// Model count.
    pub fn n_models(&self) -> usize {
        self.models.len()
    }

    /// Each model's reliability, in model order.
    pub fn reliabilities(&self) -> &[f64] {
        self.voting.reliabilities()
    }

    /// The voting ensemble.
    pub fn voting(&self) -> &Voting {
        &self.voting
    }

    /// Fusion settings.
    pub fn fusion(&self) -> &FusionSettings {
        &self.fusion
    }

    /// Training provenance (free-form JSON).
    pub fn training(&self) -> &serde_json::Value {
        &self.training
    }

    /// The classes' components, when the bundle declares a taxonomy.
    pub fn taxonomy(&self) -> Option<&Taxonomy> {
        self.taxonomy.as_ref()
    }

    /// The recordings the models were fitted on, when the bundle says.
    pub fn trained_on(&self) -> Option<&TrainedOn> {
        self.trained_on.as_ref()
    }

    /// Scratch the `predict_*` calls need: the preprocessed row, the preprocessing's own scratch, the
    /// largest model scratch.
    pub fn predict_scratch_len(&self) -> usize {
        let model = self
            .models
            .iter()
            .map(|m| m.model.predict_scratch_len())
            .max()
            .unwrap_or(0);
        self.preprocessing.n_out() + self.preprocessing.process_scratch_len().max(model)
    }

    /// Applies the preprocessing (scaler, PCA) to one row: `out` has the models' input length
    /// ([`Preprocessing::n_out`]).
    ///
    /// # Errors
    ///
    /// [`PredictError`] on wrong lengths or non-finite features.
    pub fn preprocess_into(&self, features: &[f64], out: &mut [f64]) -> Result<(), PredictError> {
        check_features_finite(features)?;
        self.preprocessing.process_into(features, out)
    }

    /// Each model's class probabilities (`per_model`, `n_models × n_classes`, row per model in
    /// [`Bundle::models`] order) and the confidence-weighted vote (`fused`, `n_classes`) for one raw
    /// feature row. Allocates nothing; `scratch` has at least [`Bundle::predict_scratch_len`] values, any
    /// contents.
    ///
    /// # Errors
    ///
    /// [`PredictError`] on wrong lengths or non-finite features (before or after preprocessing);
    /// nothing is written then.
    pub fn predict_models_into(
        &self,
        features: &[f64],
        scratch: &mut [f64],
        per_model: &mut [f64],
        fused: &mut [f64],
    ) -> Result<(), PredictError> {
        let k = self.n_classes();
        check_io(features.len(), self.n_features, fused.len(), k)?;
        if per_model.len() != self.n_models() * k {
            return Err(PredictError::OutputLen {
                expected: self.n_models() * k,
                found: per_model.len(),
            });
        }
        let need = self.predict_scratch_len();
        if scratch.len() < need {
            return Err(PredictError::ScratchLen {
                expected: need,
                found: scratch.len(),
            });
        }
        check_features_finite(features)?;
        let (x, rest) = scratch.split_at_mut(self.preprocessing.n_out());
        self.preprocessing.process_with_scratch(features, rest, x)?;
        if self.has_forest {
            // Trees compare in float32: refuse what float32 cannot hold (after preprocessing).
            check_f32_finite(x, 0)?;
        }
        for (m, out) in self.models.iter().zip(per_model.chunks_exact_mut(k)) {
            m.model.predict_checked(x, rest, out);
        }
        self.voting.fuse_checked(per_model, fused);
        Ok(())
    }

    /// The confidence-weighted vote for one raw feature row, with `per_model` kept in the tail of
    /// `scratch` (at least [`Bundle::predict_into_scratch_len`]).
    ///
    /// # Errors
    ///
    /// As [`Bundle::predict_models_into`].
    pub fn predict_into(
        &self,
        features: &[f64],
        scratch: &mut [f64],
        out: &mut [f64],
    ) -> Result<(), PredictError> {
        let need = self.predict_into_scratch_len();
        if scratch.len() < need {
            return Err(PredictError::ScratchLen {
                expected: need,
                found: scratch.len(),
            });
        }
        let (s, per_model) = scratch[..need].split_at_mut(self.predict_scratch_len());
        self.predict_models_into(features, s, per_model, out)
    }

    /// Scratch [`Bundle::predict_into`] and [`Bundle::predict_batch_into`] need:
    /// [`Bundle::predict_scratch_len`] plus room for the per-model probabilities.
    pub fn predict_into_scratch_len(&self) -> usize {
        self.predict_scratch_len() + self.n_models() * self.n_classes()
    }

    /// [`Bundle::predict_models_into`] on many rows: `features` `rows × n_features`, `per_model`
    /// `rows × n_models × n_classes` (row-major: row, then model, then class), `fused` `rows × n_classes`.
    ///
    /// # Errors
    ///
    /// As [`Bundle::predict_models_into`]; rows before a bad row have been written.
    pub fn predict_models_batch_into(
        &self,
        features: &[f64],
        scratch: &mut [f64],
        per_model: &mut [f64],
        fused: &mut [f64],
    ) -> Result<(), PredictError> {
        let k = self.n_classes();
        let rows = batch_rows(features.len(), self.n_features, fused.len(), k)?;
        let mk = self.n_models() * k;
        if per_model.len() != rows * mk {
            return Err(PredictError::OutputLen {
                expected: rows * mk,
                found: per_model.len(),
            });
        }
        for r in 0..rows {
            self.predict_models_into(
                &features[r * self.n_features..(r + 1) * self.n_features],
                scratch,
                &mut per_model[r * mk..(r + 1) * mk],
                &mut fused[r * k..(r + 1) * k],
            )
            .map_err(|e| match e {
                PredictError::NotFinite { index, value } => PredictError::NotFinite {
                    index: r * self.n_features + index,
                    value,
                },
                e => e,
            })?;
        }
        Ok(())
    }

    /// [`Bundle::predict_into`] on many rows: `features` `rows × n_features`, `out` `rows × n_classes`.
    ///
    /// # Errors
    ///
    /// As [`Bundle::predict_models_batch_into`].
    pub fn predict_batch_into(
        &self,
        features: &[f64],
        scratch: &mut [f64],
        out: &mut [f64],
    ) -> Result<(), PredictError> {
        let k = self.n_classes();
        let rows = batch_rows(features.len(), self.n_features, out.len(), k)?;
        for r in 0..rows {
            self.predict_into(
                &features[r * self.n_features..(r + 1) * self.n_features],
                scratch,
                &mut out[r * k..(r + 1) * k],
            )
            .map_err(|e| match e {
                PredictError::NotFinite { index, value } => PredictError::NotFinite {
                    index: r * self.n_features + index,
                    value,
                },
                e => e,
            })?;
        }
        Ok(())
    }
}

fn unique_names<'a>(
    field: impl Fn(usize) -> String,
    names: impl Iterator<Item = &'a String>,
) -> Result<(), InvalidField> {
    let mut seen = BTreeSet::new();
    for (i, name) in names.enumerate() {
        if name.is_empty() {
            return Err(InvalidField::new(field(i), BundleProblem::EmptyString));
        }
        if !seen.insert(name.as_str()) {
            return Err(InvalidField::new(
                field(i),
                BundleProblem::Duplicate { name: name.clone() },
            ));
        }
    }
    Ok(())
}
