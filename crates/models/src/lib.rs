//! Inference-only models for robodiag: the model bundle, scaler and PCA, the deep belief network,
//! random-forest and extra-trees inference from scikit-learn's flat arrays, and confidence-weighted voting.
//!
//! Models are trained offline by the Python package `robodiag-train` and exported as a *bundle*
//! (`bundle.json` plus one JSON file per model; the schema is in [`bundle`]). [`Bundle::load`] validates
//! everything once (shapes, class counts, finite values, tree structure) into types that are valid by
//! construction; the `predict_*` calls then take input, output and scratch slices and never allocate.
//!
//! - [`Bundle`]: load, [`Bundle::check_pipeline`], [`Bundle::preprocess_into`],
//!   [`Bundle::predict_models_into`] (each model's probabilities and the vote), [`Bundle::predict_into`]
//!   and the batch forms; [`Bundle::reliabilities`], [`Bundle::fusion`], [`Bundle::classes`].
//! - [`preprocess::Preprocessing`]: min-max / z-score scaler, then PCA.
//! - [`dbn::Dbn`]: sigmoid hidden layers and a softmax output (the first paper's 128-100-36-7).
//! - [`forest::Forest`]: random forest and extra trees, bit-identical to scikit-learn's `predict_proba`.
//! - [`voting::Voting`]: dynamic confidence-weighted voting (the second paper), formula in its docs.
//!
//! ```
//! use robodiag_models::forest::{Forest, ForestFile, ForestKind, TreeFile};
//! use robodiag_models::voting::Voting;
//! let stump = |t: f64| TreeFile {
//!     children_left: vec![1, -1, -1],
//!     children_right: vec![2, -1, -1],
//!     feature: vec![0, -2, -2],
//!     threshold: vec![t, -2.0, -2.0],
//!     value: vec![0.5, 0.5, 0.9, 0.1, 0.2, 0.8],
//! };
//! let forest = Forest::from_file(ForestFile {
//!     format: "robodiag-forest".into(),
//!     version: 1,
//!     kind: ForestKind::RandomForest,
//!     n_features: 1,
//!     n_classes: 2,
//!     trees: vec![stump(0.0), stump(1.0)],
//!     feature_importances: None,
//! })?;
//! let mut p = [0.0; 2];
//! forest.predict_into(&[0.5], &mut p)?; // right in tree 0, left in tree 1
//! assert!((p[0] - 0.55).abs() < 1e-12);
//! let voting = Voting::new(vec![1.0, 1.0], 2)?;
//! let mut fused = [0.0; 2];
//! voting.process_into(&[p[0], p[1], 0.9, 0.1], &mut fused)?;
//! assert!(fused[0] > p[0]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod baseline;
pub mod bundle;
pub mod dbn;
pub mod error;
pub mod forest;
pub mod preprocess;
pub mod voting;

pub use baseline::{Baseline, BaselineFile};
pub use bundle::{
    Bundle, BundleModel, ClassTaxonomy, FusionSettings, HEALTHY_COMPONENT, Model, ModelKind,
    Taxonomy, TrainedOn, TrainedRecording,
};
pub use error::{BundleError, BundleProblem, InvalidField, PipelineMismatch, PredictError};
pub use robodiag_fusion::{Rule, RuleChoice};
