//! The loader refuses bad bundles with an error naming the file and the field, never a panic.

mod common;

use std::path::Path;

use robodiag_models::{Bundle, BundleError, BundleProblem};

fn edit(dir: &Path, file: &str, f: impl FnOnce(&mut serde_json::Value)) {
    let path = dir.join(file);
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
}

fn replace_text(dir: &Path, file: &str, from: &str, to: &str) {
    let path = dir.join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(from), "{file} lacks {from:?}");
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
}

/// Loads, expects an error about `file` and `field`, returns it.
fn refused(dir: &Path, file: &str, field: &str) -> BundleError {
    let err = Bundle::load(dir).expect_err("the bundle must be refused");
    let msg = err.to_string();
    assert_eq!(err.path().file_name().unwrap(), file, "{msg}");
    assert!(msg.contains(file), "message lacks the file: {msg}");
    assert!(
        msg.contains(field),
        "message lacks the field {field:?}: {msg}"
    );
    assert_eq!(err.field(), Some(field), "{msg}");
    err
}

#[test]
fn the_fixture_loads() {
    let b = Bundle::load(common::data_dir().join("bundle")).unwrap();
    assert_eq!(b.n_classes(), 3);
    assert_eq!(b.reliabilities(), &[0.9, 0.8, 0.7]);
    assert_eq!(
        b.fusion().rule,
        robodiag_models::RuleChoice::Fixed(robodiag_models::Rule::Improved)
    );
    assert_eq!(b.fusion().temporal_window, 3);
}

#[test]
fn pipeline_hash_mismatch() {
    let b = Bundle::load(common::data_dir().join("bundle")).unwrap();
    assert!(b.check_pipeline(&"0123456789abcdef".repeat(4)).is_ok());
    let err = b.check_pipeline("deadbeef").unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("bundle.json") && msg.contains("pipeline.hash") && msg.contains("deadbeef"),
        "{msg}"
    );
}

#[test]
fn feature_count_mismatch() {
    let dir = common::bundle_copy("features");
    edit(&dir, "bundle.json", |v| v["n_features"] = 4.into());
    refused(&dir, "bundle.json", "preprocessing.scaler.scale");
    let dir = common::bundle_copy("features-model");
    edit(&dir, "dbn.json", |v| {
        v["n_features"] = 4.into();
        v["layers"][0]["n_in"] = 4.into();
        let w = v["layers"][0]["weights"].as_array_mut().unwrap();
        w.truncate(4 * 6);
    });
    let err = refused(&dir, "dbn.json", "n_features");
    assert!(
        matches!(err, BundleError::Invalid { invalid, .. } if invalid.problem == BundleProblem::FeatureCount { expected: 5, found: 4 })
    );
}

#[test]
fn class_count_mismatch() {
    let dir = common::bundle_copy("classes");
    edit(&dir, "bundle.json", |v| {
        v["classes"]
            .as_array_mut()
            .unwrap()
            .push("ball_0.007".into());
    });
    let err = refused(&dir, "random_forest.json", "n_classes");
    assert!(err.to_string().contains("4 classes"), "{err}");
    let dir = common::bundle_copy("classes-dup");
    edit(&dir, "bundle.json", |v| v["classes"][2] = "normal".into());
    refused(&dir, "bundle.json", "classes[2]");
}

#[test]
fn truncated_json() {
    for (file, cut) in [
        ("bundle.json", 300),
        ("random_forest.json", 5000),
        ("dbn.json", 900),
    ] {
        let dir = common::bundle_copy(&format!("trunc-{file}"));
        let path = dir.join(file);
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, &text[..cut]).unwrap();
        let err = Bundle::load(&dir).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, BundleError::Json { .. }), "{msg}");
        assert!(msg.contains(file) && msg.contains("EOF"), "{msg}");
        assert!(
            err.field().is_some_and(|f| f != "."),
            "the field where it stopped: {msg}"
        );
    }
    let dir = common::bundle_copy("empty");
    std::fs::write(dir.join("bundle.json"), "").unwrap();
    assert!(matches!(Bundle::load(&dir), Err(BundleError::Json { .. })));
}

#[test]
fn hand_edited_json() {
    let dir = common::bundle_copy("typo");
    replace_text(&dir, "bundle.json", "\"fusion\"", "\"fusoin\"");
    let msg = Bundle::load(&dir).unwrap_err().to_string();
    assert!(
        msg.contains("bundle.json") && msg.contains("fusoin"),
        "{msg}"
    );
    let dir = common::bundle_copy("wrongtype");
    edit(&dir, "bundle.json", |v| {
        v["models"][1]["reliability"] = "high".into()
    });
    refused(&dir, "bundle.json", "models[1].reliability");
    let dir = common::bundle_copy("range");
    edit(&dir, "bundle.json", |v| {
        v["models"][1]["reliability"] = 1.5.into()
    });
    refused(&dir, "bundle.json", "models[1].reliability");
    let dir = common::bundle_copy("rule");
    edit(&dir, "bundle.json", |v| {
        v["fusion"]["rule"] = "majority".into()
    });
    let err = refused(&dir, "bundle.json", "fusion.rule");
    assert!(
        err.to_string().contains("improved"),
        "lists the rules: {err}"
    );
    let dir = common::bundle_copy("window");
    edit(&dir, "bundle.json", |v| {
        v["fusion"]["temporal_window"] = 0.into()
    });
    refused(&dir, "bundle.json", "fusion.temporal_window");
    let dir = common::bundle_copy("format");
    edit(&dir, "bundle.json", |v| v["version"] = 2.into());
    refused(&dir, "bundle.json", "version");
    let dir = common::bundle_copy("escape");
    edit(&dir, "bundle.json", |v| {
        v["models"][0]["file"] = "../bundle/random_forest.json".into()
    });
    refused(&dir, "bundle.json", "models[0].file");
    let dir = common::bundle_copy("kind");
    edit(&dir, "bundle.json", |v| {
        v["models"][0]["kind"] = "extra_trees".into()
    });
    refused(&dir, "random_forest.json", "kind");
    let dir = common::bundle_copy("missing");
    std::fs::remove_file(dir.join("dbn.json")).unwrap();
    let err = Bundle::load(&dir).unwrap_err();
    assert!(
        matches!(err, BundleError::Io { .. }) && err.to_string().contains("dbn.json"),
        "{err}"
    );
}

#[test]
fn nan_weights() {
    // JSON has no NaN: a hand-written NaN is a parse error at the field.
    let dir = common::bundle_copy("nan-literal");
    let path = dir.join("dbn.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let at = text.find("\"weights\": [").unwrap() + "\"weights\": [".len();
    std::fs::write(&path, format!("{}NaN, {}", &text[..at], &text[at..])).unwrap();
    let err = refused(&dir, "dbn.json", "layers[0].weights[0]");
    assert!(matches!(err, BundleError::Json { .. }));
    // A number too large for f64 is refused by the parser too.
    let dir = common::bundle_copy("inf-literal");
    let path = dir.join("dbn.json");
    std::fs::write(&path, format!("{}1e999, {}", &text[..at], &text[at..])).unwrap();
    refused(&dir, "dbn.json", "layers[0].weights[0]");
    // Non-finite values that reach validation (forest leaf values) are named too.
    let dir = common::bundle_copy("nan-value");
    let err = robodiag_models::dbn::Dbn::from_file({
        let mut f: robodiag_models::dbn::DbnFile = serde_json::from_str(&text).unwrap();
        f.layers[1].bias[2] = f64::NAN;
        f
    })
    .unwrap_err();
    assert_eq!(err.field, "layers[1].bias[2]");
    drop(dir);
}

#[test]
fn out_of_range_children() {
    let dir = common::bundle_copy("child-range");
    edit(&dir, "random_forest.json", |v| {
        v["trees"][2]["children_left"][0] = 100_000.into()
    });
    let err = refused(&dir, "random_forest.json", "trees[2].children_left[0]");
    assert!(
        matches!(err, BundleError::Invalid { invalid, .. } if matches!(invalid.problem, BundleProblem::Child { .. }))
    );
    let dir = common::bundle_copy("child-cycle");
    edit(&dir, "random_forest.json", |v| {
        v["trees"][0]["children_right"][0] = 0.into()
    });
    refused(&dir, "random_forest.json", "trees[0].children_right[0]");
    let dir = common::bundle_copy("child-len");
    edit(&dir, "extra_trees.json", |v| {
        v["trees"][1]["threshold"].as_array_mut().unwrap().pop();
    });
    refused(&dir, "extra_trees.json", "trees[1].threshold");
    let dir = common::bundle_copy("feature-range");
    edit(&dir, "extra_trees.json", |v| {
        v["trees"][0]["feature"][0] = 9.into()
    });
    refused(&dir, "extra_trees.json", "trees[0].feature[0]");
}

/// Issue #20: a number that sizes the engine's state is refused by the loader's limits (so `model
/// inspect` refuses too), naming the field, the value and the limit.
#[test]
fn sizes_above_the_limits_are_refused() {
    use robodiag_models::bundle::{DEFAULT_MAX_TEMPORAL_WINDOW, DEFAULT_MAX_TREES};
    let dir = common::bundle_copy("limit-temporal");
    edit(&dir, "bundle.json", |v| {
        v["fusion"]["temporal_window"] = serde_json::json!(1u64 << 31);
    });
    let err = refused(&dir, "bundle.json", "fusion.temporal_window");
    assert!(
        matches!(
            err,
            BundleError::Invalid {
                invalid: robodiag_models::InvalidField {
                    problem: BundleProblem::TooLarge { value: 2147483648, max },
                    ..
                },
                ..
            } if max == DEFAULT_MAX_TEMPORAL_WINDOW as u64
        ),
        "{err}"
    );
    assert!(
        err.to_string()
            .contains("is 2147483648, more than the limit of 1024"),
        "{err}"
    );

    let dir = common::bundle_copy("limit-features");
    edit(&dir, "bundle.json", |v| {
        v["n_features"] = serde_json::json!(1u64 << 40)
    });
    refused(&dir, "bundle.json", "n_features");

    let dir = common::bundle_copy("limit-layer");
    edit(&dir, "dbn.json", |v| {
        v["layers"][0]["n_out"] = serde_json::json!(1u64 << 31);
    });
    refused(&dir, "dbn.json", "layers[0].n_out");

    // The limits are options: a smaller tree limit refuses the fixture's forest.
    let dir = common::bundle_copy("limit-trees");
    let tight = robodiag_models::bundle::BundleLimits {
        max_trees: 1,
        ..Default::default()
    };
    let err = Bundle::load_with(&dir, &tight).unwrap_err();
    assert_eq!(err.field(), Some("trees"), "{err}");
    assert!(
        err.to_string().contains("more than the limit of 1"),
        "{err}"
    );
    // With the default limit the same forest loads.
    let ok = robodiag_models::bundle::BundleLimits {
        max_trees: DEFAULT_MAX_TREES,
        ..Default::default()
    };
    Bundle::load_with(&dir, &ok).unwrap();
}

/// Issue #20: an endless file (`/dev/zero`) as a model file ends with an error after reading at most the
/// byte limit plus one, and never allocates more.
#[cfg(unix)]
#[test]
fn an_endless_model_file_is_refused_at_the_byte_limit() {
    let dir = common::bundle_copy("limit-endless");
    std::fs::remove_file(dir.join("dbn.json")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", dir.join("dbn.json")).unwrap();
    let small = robodiag_models::bundle::BundleLimits {
        max_file_bytes: 1 << 20,
        ..Default::default()
    };
    match Bundle::load_with(&dir, &small) {
        Err(BundleError::FileTooLarge { path, max }) => {
            assert_eq!(max, 1 << 20);
            assert_eq!(path.file_name().unwrap(), "dbn.json");
        }
        other => panic!("expected FileTooLarge, got {other:?}"),
    }
}
