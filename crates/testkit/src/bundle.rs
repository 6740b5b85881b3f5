//! A small, deterministic model bundle written to a temp directory, and seeded test signals.
//!
//! The bundle is valid in every way the loader checks (its pipeline hash is the spec's), so the engine
//! treats it like a trained one; its weights are pseudo-random, which is all these tests need (they test
//! the plumbing: windows, resets, fusion, determinism, allocation — accuracy is tested on the real bundle).

use std::path::PathBuf;

/// The spec of the test bundle: 256-sample windows, hop 128, 12 kHz, time-domain statistics.
pub const TEST_SPEC: &str = r#"
name = "test-statistics"
sample_rate_hz = 12000.0
window = 256
hop = 128
channels = ["vibration"]

[[blocks]]
kind = "statistics"
channel = "vibration"
"#;

/// A two-channel variant of [`TEST_SPEC`] (channels `x` and `y`, statistics of each), for tests of
/// channel matching: `test_bundle!(tag, TEST_SPEC_XY)`.
pub const TEST_SPEC_XY: &str = r#"
name = "test-statistics-xy"
sample_rate_hz = 12000.0
window = 256
hop = 128
channels = ["x", "y"]

[[blocks]]
kind = "statistics"
channel = "x"
prefix = "x_"

[[blocks]]
kind = "statistics"
channel = "y"
prefix = "y_"
"#;

/// Class names of the test bundle.
pub const CLASSES: [&str; 3] = ["normal", "inner_0.007", "outer_0.007"];

/// A tiny xorshift generator: reproducible weights without a dependency.
#[derive(Debug, Clone)]
pub struct XorShift(pub u64);

impl XorShift {
    /// The next value, uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn layer(
    rng: &mut XorShift,
    n_in: usize,
    n_out: usize,
    activation: &str,
    scale: f64,
) -> serde_json::Value {
    let weights: Vec<f64> = (0..n_in * n_out)
        .map(|_| (rng.next_f64() - 0.5) * scale)
        .collect();
    let bias: Vec<f64> = (0..n_out).map(|_| (rng.next_f64() - 0.5) * 0.1).collect();
    serde_json::json!({"n_in": n_in, "n_out": n_out, "activation": activation, "weights": weights, "bias": bias})
}

/// What the bundle's `pipeline` block says of [`TEST_SPEC`]; the caller parses the spec with the
/// features crate (testkit depends on no robodiag crate, so that every crate can use it in its tests).
#[derive(Debug, Clone)]
pub struct TestPipeline {
    /// The spec's name.
    pub name: String,
    /// The spec's hash.
    pub hash: String,
    /// The spec as JSON.
    pub spec: serde_json::Value,
    /// Its number of features.
    pub n_features: usize,
}

impl TestPipeline {
    /// The four facts, from `PipelineSpec::from_toml_str(TEST_SPEC)`'s name, hash, JSON and feature count.
    pub fn new(name: &str, hash: String, spec: serde_json::Value, n_features: usize) -> Self {
        Self {
            name: name.to_owned(),
            hash,
            spec,
            n_features,
        }
    }
}

/// Writes a bundle with two small DBNs over [`TEST_SPEC`] into a fresh directory under the system temp
/// dir and returns it. `tag` keeps parallel tests apart.
///
/// # Panics
///
/// When the temp directory cannot be written (a test helper).
pub fn write_test_bundle(tag: &str, pipeline: &TestPipeline) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("robodiag-test-bundle-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let n_features = pipeline.n_features;
    let mut rng = XorShift(0x9E37_79B9_7F4A_7C15);
    // Statistics span very different scales; a z-score scaler brings them near 1.
    let scaler = serde_json::json!({"kind": "z_score", "mean": vec![0.0; n_features], "scale": vec![1.0; n_features]});
    for (name, seed) in [("dbn_a.json", 1u64), ("dbn_b.json", 2)] {
        rng.0 ^= seed.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        let dbn = serde_json::json!({
            "format": "robodiag-dbn", "version": 1, "n_features": n_features, "n_classes": CLASSES.len(),
            "layers": [layer(&mut rng, n_features, 6, "sigmoid", 2.0), layer(&mut rng, 6, CLASSES.len(), "softmax", 4.0)],
        });
        std::fs::write(dir.join(name), serde_json::to_vec(&dbn).unwrap()).unwrap();
    }
    let bundle = serde_json::json!({
        "format": "robodiag-bundle", "version": 1,
        "pipeline": {"name": pipeline.name, "hash": pipeline.hash, "spec": pipeline.spec},
        "classes": CLASSES, "n_features": n_features,
        "preprocessing": {"scaler": scaler},
        "models": [
            {"name": "dbn_a", "kind": "dbn", "file": "dbn_a.json", "reliability": 0.9},
            {"name": "dbn_b", "kind": "dbn", "file": "dbn_b.json", "reliability": 0.8},
        ],
        "fusion": {"rule": "improved", "conflict_threshold": 0.9, "temporal_window": 3,
                   "min_belief": 0.0, "max_uncertainty": 1.0, "min_margin": 0.0},
    });
    std::fs::write(
        dir.join("bundle.json"),
        serde_json::to_vec_pretty(&bundle).unwrap(),
    )
    .unwrap();
    dir
}

/// A deterministic test signal: two tones and noise, `n` samples.
pub fn signal(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = XorShift(seed | 1);
    (0..n)
        .map(|i| {
            let t = i as f64 / 12000.0;
            ((2.0 * std::f64::consts::PI * 157.0 * t).sin()
                + 0.3 * (2.0 * std::f64::consts::PI * 3100.0 * t).sin()
                + 0.2 * (rng.next_f64() - 0.5)) as f32
        })
        .collect()
}

/// [`write_test_bundle`] over [`TEST_SPEC`] parsed by the caller's `robodiag` crate (the macro names
/// `::robodiag`, which every crate that runs an engine depends on; testkit itself depends on none).
///
/// ```ignore
/// let dir = robodiag_testkit::test_bundle!("my-test");
/// ```
#[macro_export]
macro_rules! test_bundle {
    ($tag:expr) => {
        $crate::test_bundle!($tag, $crate::TEST_SPEC)
    };
    ($tag:expr, $spec:expr) => {{
        let spec = ::robodiag::features::spec::PipelineSpec::from_toml_str($spec)
            .expect("the test spec parses");
        let pipeline =
            $crate::TestPipeline::new(&spec.name, spec.hash(), spec.to_json(), spec.n_features());
        $crate::write_test_bundle($tag, &pipeline)
    }};
}
