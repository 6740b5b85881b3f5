//! Inference benchmarks: the second paper's forest (62 trees, depth ≤ 54), the first paper's DBN
//! 128-100-36-7, and the confidence-weighted voting ensemble over a forest, extra trees and the DBN — one
//! row and 1000 rows each.
//!
//! The forest is scikit-learn's when `ROBODIAG_BENCH_FOREST` names a forest file (`compare_sklearn.py`
//! trains one with the paper's hyper-parameters, exports it, runs this bench and prints the speed ratio);
//! otherwise a deterministic synthetic forest of the same shape.
//!
//! ```text
//! cargo bench --bench inference -- --warm-up-time 1 --measurement-time 3
//! ```

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use robodiag_models::Bundle;
use robodiag_models::dbn::{Activation, Dbn, DbnFile, LayerFile};
use robodiag_models::forest::{Forest, ForestFile, ForestKind, TreeFile};

/// xorshift64*: deterministic, dependency-free.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A tree in scikit-learn's depth-first numbering: splits on random features at random thresholds;
/// a node becomes a leaf more often the deeper it is, never below `max_depth`.
fn synth_tree(rng: &mut Rng, n_features: usize, n_classes: usize, max_depth: usize) -> TreeFile {
    let mut t = TreeFile {
        children_left: vec![],
        children_right: vec![],
        feature: vec![],
        threshold: vec![],
        value: vec![],
    };
    fn grow(
        t: &mut TreeFile,
        rng: &mut Rng,
        nf: usize,
        k: usize,
        depth: usize,
        max_depth: usize,
    ) -> i64 {
        let id = t.children_left.len();
        t.children_left.push(-1);
        t.children_right.push(-1);
        t.feature.push(-2);
        t.threshold.push(-2.0);
        let mut v: Vec<f64> = (0..k).map(|_| rng.uniform() + 1e-3).collect();
        let s: f64 = v.iter().sum();
        v.iter_mut().for_each(|x| *x /= s);
        t.value.extend_from_slice(&v);
        let p_leaf = 0.02 + 0.012 * depth as f64;
        let leaf = depth >= max_depth || (depth >= 4 && rng.uniform() < p_leaf) || id > 3000;
        if !leaf {
            t.feature[id] = (rng.next_u64() % nf as u64) as i64;
            t.threshold[id] = rng.uniform();
            let l = grow(t, rng, nf, k, depth + 1, max_depth);
            let r = grow(t, rng, nf, k, depth + 1, max_depth);
            t.children_left[id] = l;
            t.children_right[id] = r;
        }
        id as i64
    }
    grow(&mut t, rng, n_features, n_classes, 0, max_depth);
    t
}

fn synth_forest(
    seed: u64,
    n_trees: usize,
    n_features: usize,
    n_classes: usize,
    kind: ForestKind,
) -> ForestFile {
    let mut rng = Rng(seed);
    ForestFile {
        format: "robodiag-forest".into(),
        version: 1,
        kind,
        n_features,
        n_classes,
        trees: (0..n_trees)
            .map(|_| synth_tree(&mut rng, n_features, n_classes, 54))
            .collect(),
        feature_importances: None,
    }
}

fn synth_dbn(seed: u64, widths: &[usize]) -> DbnFile {
    let mut rng = Rng(seed);
    DbnFile {
        format: "robodiag-dbn".into(),
        version: 1,
        n_features: widths[0],
        n_classes: *widths.last().unwrap(),
        layers: widths
            .windows(2)
            .enumerate()
            .map(|(l, w)| LayerFile {
                n_in: w[0],
                n_out: w[1],
                activation: if l + 2 == widths.len() {
                    Activation::Softmax
                } else {
                    Activation::Sigmoid
                },
                weights: (0..w[0] * w[1])
                    .map(|_| rng.uniform() * 0.2 - 0.1)
                    .collect(),
                bias: (0..w[1]).map(|_| rng.uniform() * 0.2 - 0.1).collect(),
            })
            .collect(),
    }
}

fn rows(seed: u64, n: usize, nf: usize) -> Vec<f64> {
    let mut rng = Rng(seed);
    (0..n * nf).map(|_| rng.uniform()).collect()
}

fn paper_forest() -> (Forest, String) {
    match std::env::var_os("ROBODIAG_BENCH_FOREST") {
        Some(path) => {
            let text = std::fs::read_to_string(&path)
                .expect("ROBODIAG_BENCH_FOREST: readable forest file");
            let file: ForestFile =
                serde_json::from_str(&text).expect("ROBODIAG_BENCH_FOREST: a forest file");
            (
                Forest::from_file(file).expect("valid forest"),
                "sklearn".into(),
            )
        }
        None => (
            Forest::from_file(synth_forest(0x5EED, 62, 18, 4, ForestKind::RandomForest)).unwrap(),
            "synthetic".into(),
        ),
    }
}

fn bench_forest(c: &mut Criterion) {
    let (forest, origin) = paper_forest();
    let st = forest.tree_stats();
    let depth = st.iter().map(|t| t.depth).max().unwrap_or(0);
    let nodes: usize = st.iter().map(|t| t.nodes).sum();
    eprintln!(
        "forest ({origin}): {} trees, {nodes} nodes, max depth {depth}",
        forest.n_trees()
    );
    let (nf, k) = (forest.n_features(), forest.n_classes());
    let x = rows(1, 1000, nf);
    let mut out = vec![0.0; 1000 * k];
    // Correct before timed: probabilities sum to 1.
    forest.predict_batch_into(&x, &mut out).unwrap();
    assert!(
        out.chunks(k)
            .all(|p| (p.iter().sum::<f64>() - 1.0).abs() < 1e-9)
    );
    let mut g = c.benchmark_group("forest_paper");
    g.throughput(Throughput::Elements(1));
    g.bench_function("one_row", |b| {
        b.iter(|| {
            forest
                .predict_into(black_box(&x[..nf]), black_box(&mut out[..k]))
                .unwrap()
        })
    });
    g.throughput(Throughput::Elements(1000));
    g.bench_function("1000_rows", |b| {
        b.iter(|| {
            forest
                .predict_batch_into(black_box(&x), black_box(&mut out))
                .unwrap()
        })
    });
    g.finish();
}

fn bench_dbn(c: &mut Criterion) {
    let dbn = Dbn::from_file(synth_dbn(2, &[128, 100, 36, 7])).unwrap();
    let x = rows(3, 1000, 128);
    let mut scratch = vec![0.0; dbn.predict_scratch_len()];
    let mut out = vec![0.0; 7];
    dbn.predict_into(&x[..128], &mut scratch, &mut out).unwrap();
    assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    let mut g = c.benchmark_group("dbn_128_100_36_7");
    g.throughput(Throughput::Elements(1));
    g.bench_function("one_row", |b| {
        b.iter(|| {
            dbn.predict_into(black_box(&x[..128]), &mut scratch, black_box(&mut out))
                .unwrap()
        })
    });
    g.throughput(Throughput::Elements(1000));
    g.bench_function("1000_rows", |b| {
        b.iter(|| {
            for row in x.chunks_exact(128) {
                dbn.predict_into(black_box(row), &mut scratch, &mut out)
                    .unwrap();
            }
            black_box(&out);
        })
    });
    g.finish();
}

/// A bundle on disk (the real loading path): min-max scaler, random forest, extra trees, DBN, 7 classes.
fn ensemble_bundle() -> Bundle {
    let dir = std::env::temp_dir().join(format!("robodiag-bench-bundle-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (nf, k) = (128, 7);
    let write =
        |name: &str, v: &dyn erased::Json| std::fs::write(dir.join(name), v.json()).unwrap();
    write(
        "random_forest.json",
        &synth_forest(11, 62, nf, k, ForestKind::RandomForest),
    );
    write(
        "extra_trees.json",
        &synth_forest(12, 62, nf, k, ForestKind::ExtraTrees),
    );
    write("dbn.json", &synth_dbn(13, &[nf, 100, 36, k]));
    let classes: Vec<String> = (0..k).map(|i| format!("c{i}")).collect();
    let bundle = serde_json::json!({
        "format": "robodiag-bundle", "version": 1,
        "pipeline": {"name": "bench", "hash": "00", "spec": null},
        "classes": classes, "n_features": nf,
        "preprocessing": {"scaler": {"kind": "min_max", "scale": vec![0.9; nf], "min": vec![0.05; nf]}},
        "models": [
            {"name": "random_forest", "kind": "random_forest", "file": "random_forest.json", "reliability": 0.95},
            {"name": "extra_trees", "kind": "extra_trees", "file": "extra_trees.json", "reliability": 0.9},
            {"name": "dbn", "kind": "dbn", "file": "dbn.json", "reliability": 0.97}
        ],
        "fusion": {"rule": "improved", "conflict_threshold": 0.95, "temporal_window": 3, "min_belief": 0.5,
                   "max_uncertainty": 0.3, "min_margin": 0.1}
    });
    std::fs::write(dir.join("bundle.json"), bundle.to_string()).unwrap();
    let b = Bundle::load(&dir).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    b
}

mod erased {
    pub trait Json {
        fn json(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn json(&self) -> String {
            serde_json::to_string(self).unwrap()
        }
    }
}

fn bench_ensemble(c: &mut Criterion) {
    let bundle = ensemble_bundle();
    let (nf, k, m) = (bundle.n_features(), bundle.n_classes(), bundle.n_models());
    let x = rows(4, 1000, nf);
    let mut scratch = vec![0.0; bundle.predict_into_scratch_len()];
    let mut per_model = vec![0.0; 1000 * m * k];
    let mut fused = vec![0.0; 1000 * k];
    bundle
        .predict_models_batch_into(&x, &mut scratch, &mut per_model, &mut fused)
        .unwrap();
    assert!(
        fused
            .chunks(k)
            .all(|p| (p.iter().sum::<f64>() - 1.0).abs() < 1e-9)
    );
    let mut g = c.benchmark_group("voting_ensemble_rf62_et62_dbn");
    for &n in &[1usize, 1000] {
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::new("rows", n), &n, |b, &n| {
            b.iter(|| {
                bundle
                    .predict_models_batch_into(
                        black_box(&x[..n * nf]),
                        &mut scratch,
                        &mut per_model[..n * m * k],
                        black_box(&mut fused[..n * k]),
                    )
                    .unwrap()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_forest, bench_dbn, bench_ensemble);
criterion_main!(benches);
