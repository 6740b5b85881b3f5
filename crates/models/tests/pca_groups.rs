//! Per-modality PCA (`preprocessing.pca_groups`) against scikit-learn: tests/data/pca_groups.json, made by
//! tests/data/gen_pca_groups.py (the trainer's GroupedPCA fits it; scikit-learn's own `PCA.transform` of
//! each group gives the expected rows). Also the refusals of malformed groups, and that the bundles made
//! before `pca_groups` existed still load.

mod common;

use robodiag_models::preprocess::{PcaGroupFile, Preprocessing, PreprocessingFile};
use robodiag_models::{BundleProblem, InvalidField};
use serde_json::Value;

fn fixture() -> Value {
    let path = common::data_dir().join("pca_groups.json");
    serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap()
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    serde_json::from_value(v.clone()).unwrap()
}

#[test]
fn per_modality_pca_matches_sklearn() {
    let fx = fixture();
    let n_features = fx["n_features"].as_u64().unwrap() as usize;
    let raw = rows(&fx["rows"]);
    let cases = fx["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 2);
    for case in cases {
        let file: PreprocessingFile =
            serde_json::from_value(case["preprocessing"].clone()).unwrap();
        let groups = file.pca_groups.as_ref().unwrap();
        assert_eq!(groups.len(), 2, "two modalities");
        // The cloud features are interleaved: the groups' indices are not contiguous.
        assert_eq!(groups[1].name, "cloud");
        assert_eq!(groups[1].features, [2, 9, 17]);
        let pre = Preprocessing::from_file(file, n_features).unwrap();
        let n_out = case["n_out"].as_u64().unwrap() as usize;
        assert_eq!(pre.n_out(), n_out);
        let want = rows(&case["expected"]);
        let mut scratch = vec![f64::NAN; pre.process_scratch_len()];
        let (mut a, mut b) = (vec![0.0; n_out], vec![0.0; n_out]);
        let mut worst: f64 = 0.0;
        for (x, w) in raw.iter().zip(&want) {
            pre.process_into(x, &mut a).unwrap();
            pre.process_with_scratch(x, &mut scratch, &mut b).unwrap();
            assert_eq!(a, b, "with and without scratch");
            for (g, e) in a.iter().zip(w) {
                worst = worst.max((g - e).abs() / e.abs().max(1.0));
            }
        }
        assert!(
            worst < 1e-12,
            "scaler {}: worst relative error {worst:e}",
            case["scaler"]
        );
    }
}

fn group(name: &str, features: Vec<usize>) -> PcaGroupFile {
    let n = features.len();
    PcaGroupFile {
        name: name.into(),
        features,
        mean: vec![0.0; n],
        components: vec![vec![1.0; n]],
        whiten: false,
        explained_variance: None,
    }
}

fn load(groups: Vec<PcaGroupFile>, n: usize) -> Result<Preprocessing, InvalidField> {
    Preprocessing::from_file(
        PreprocessingFile {
            pca_groups: Some(groups),
            ..PreprocessingFile::default()
        },
        n,
    )
}

#[test]
fn malformed_groups_are_refused_naming_the_field() {
    let e = load(vec![group("a", vec![0, 1]), group("b", vec![1, 2])], 3).unwrap_err();
    assert_eq!(e.field, "pca_groups[1].features[0]");
    assert_eq!(
        e.problem,
        BundleProblem::FeatureTaken {
            feature: 1,
            group: 0
        }
    );
    let e = load(vec![group("a", vec![0, 1])], 3).unwrap_err();
    assert_eq!(
        e,
        InvalidField::new("pca_groups", BundleProblem::FeatureUngrouped { feature: 2 })
    );
    let e = load(vec![group("a", vec![0, 5])], 3).unwrap_err();
    assert_eq!(e.problem, BundleProblem::Index { index: 5, len: 3 });
    let e = load(vec![group("a", vec![0]), group("a", vec![1])], 2).unwrap_err();
    assert_eq!(e.field, "pca_groups[1].name");
    let e = load(vec![], 2).unwrap_err();
    assert_eq!(e.problem, BundleProblem::Empty);
    let mut short = group("a", vec![0, 1]);
    short.components = vec![vec![1.0]];
    let e = load(vec![short], 2).unwrap_err();
    assert_eq!(e.field, "pca_groups[0].components[0]");
    let both = PreprocessingFile {
        pca: Some(robodiag_models::preprocess::PcaFile {
            mean: vec![0.0],
            components: vec![vec![1.0]],
            whiten: false,
            explained_variance: None,
        }),
        pca_groups: Some(vec![group("a", vec![0])]),
        ..PreprocessingFile::default()
    };
    let e = Preprocessing::from_file(both, 1).unwrap_err();
    assert_eq!(e.problem, BundleProblem::Conflicting { other: "pca" });
}

/// The bundles shipped before `pca_groups` load unchanged (their files are not rewritten by this crate).
#[test]
fn shipped_bundles_without_groups_still_load() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
    for name in ["default", "paper-dbn-ds"] {
        let b = robodiag_models::Bundle::load(root.join(name)).unwrap();
        assert!(b.preprocessing().pca_groups().is_empty(), "{name}");
    }
}
