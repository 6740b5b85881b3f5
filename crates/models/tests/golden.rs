//! Golden tests against scikit-learn / numpy outputs (tests/data/gen_fixtures.py), and the forest against
//! a slow reference walk over the original scikit-learn arrays.

mod common;

use robodiag_models::forest::{Forest, ForestFile};
use robodiag_models::{Bundle, Model};

#[test]
fn bundle_models_match_sklearn_and_numpy() {
    let bundle = Bundle::load(common::data_dir().join("bundle")).unwrap();
    let exp = common::expected();
    let raw = common::matrix(&exp, "raw_rows");
    let names: Vec<&str> = bundle.models().iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["random_forest", "extra_trees", "dbn"]);
    let want: Vec<Vec<Vec<f64>>> = names.iter().map(|n| common::matrix(&exp, n)).collect();
    let fused_want = common::matrix(&exp, "fused");
    let (k, m) = (bundle.n_classes(), bundle.n_models());
    // Dirty scratch: garbage on entry must not matter.
    let mut scratch = vec![f64::NAN; bundle.predict_scratch_len()];
    let mut per_model = vec![0.0; m * k];
    let mut fused = vec![0.0; k];
    for (r, row) in raw.iter().enumerate() {
        bundle
            .predict_models_into(row, &mut scratch, &mut per_model, &mut fused)
            .unwrap();
        for (j, w) in want.iter().enumerate() {
            for c in 0..k {
                let (g, e) = (per_model[j * k + c], w[r][c]);
                if bundle.models()[j].kind == robodiag_models::ModelKind::Dbn {
                    assert!((g - e).abs() <= 1e-12, "row {r} dbn class {c}: {g} vs {e}");
                } else {
                    // Forests are bit-identical to predict_proba.
                    assert_eq!(
                        g.to_bits(),
                        e.to_bits(),
                        "row {r} {} class {c}: {g} vs {e}",
                        names[j]
                    );
                }
            }
        }
        for c in 0..k {
            assert!(
                (fused[c] - fused_want[r][c]).abs() <= 1e-12,
                "row {r} fused {c}: {} vs {}",
                fused[c],
                fused_want[r][c]
            );
        }
    }
    // The batch form gives the same numbers.
    let flat: Vec<f64> = raw.iter().flatten().copied().collect();
    let mut batch_pm = vec![0.0; raw.len() * m * k];
    let mut batch_fused = vec![0.0; raw.len() * k];
    bundle
        .predict_models_batch_into(&flat, &mut scratch, &mut batch_pm, &mut batch_fused)
        .unwrap();
    let mut batch_only_fused = vec![0.0; raw.len() * k];
    let mut s2 = vec![f64::NAN; bundle.predict_into_scratch_len()];
    bundle
        .predict_batch_into(&flat, &mut s2, &mut batch_only_fused)
        .unwrap();
    assert_eq!(batch_fused, batch_only_fused);
    let last = raw.len() - 1;
    assert_eq!(&batch_fused[last * k..], &fused[..]);
    assert_eq!(&batch_pm[last * m * k..], &per_model[..]);
}

#[test]
fn models_on_exact_thresholds_match_directly() {
    let bundle = Bundle::load(common::data_dir().join("bundle")).unwrap();
    let exp = common::expected();
    let rows = common::matrix(&exp, "model_rows");
    for bm in bundle.models() {
        let want = common::matrix(&exp, &format!("{}_direct", bm.name));
        let mut scratch = vec![-1e300; bm.model.predict_scratch_len()];
        let mut out = vec![0.0; bundle.n_classes()];
        for (r, row) in rows.iter().enumerate() {
            bm.model.predict_into(row, &mut scratch, &mut out).unwrap();
            for (c, (g, e)) in out.iter().zip(&want[r]).enumerate() {
                match bm.model {
                    Model::Forest(_) => assert_eq!(
                        g.to_bits(),
                        e.to_bits(),
                        "{} row {r} class {c}: {g} vs {e}",
                        bm.name
                    ),
                    Model::Dbn(_) => {
                        assert!((g - e).abs() <= 1e-12, "dbn row {r} class {c}: {g} vs {e}")
                    }
                }
            }
        }
    }
}

/// The slow, obviously correct walk: scikit-learn's arrays, float32 features, float64 thresholds.
fn reference(file: &ForestFile, x: &[f64]) -> Vec<f64> {
    let k = file.n_classes;
    let mut acc = vec![0.0; k];
    for t in &file.trees {
        let mut i = 0usize;
        while t.children_left[i] != -1 {
            let xf = f64::from(x[t.feature[i] as usize] as f32);
            i = if xf <= t.threshold[i] {
                t.children_left[i]
            } else {
                t.children_right[i]
            } as usize;
        }
        for (a, v) in acc.iter_mut().zip(&t.value[i * k..(i + 1) * k]) {
            *a += v;
        }
    }
    acc.iter().map(|v| v / file.trees.len() as f64).collect()
}

#[test]
fn forest_matches_reference_walk_over_tree_counts() {
    let text =
        std::fs::read_to_string(common::data_dir().join("bundle/random_forest.json")).unwrap();
    let full: ForestFile = serde_json::from_str(&text).unwrap();
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for n_trees in 1..=full.trees.len() {
        let mut file = full.clone();
        file.trees.truncate(n_trees);
        let forest = Forest::from_file(file.clone()).unwrap();
        assert_eq!(forest.n_trees(), n_trees);
        let mut out = vec![0.0; forest.n_classes()];
        for _ in 0..200 {
            let x: Vec<f64> = (0..forest.n_features())
                .map(|_| next() * 1.4 - 0.2)
                .collect();
            forest.predict_into(&x, &mut out).unwrap();
            let want = reference(&file, &x);
            for (g, w) in out.iter().zip(&want) {
                assert_eq!(g.to_bits(), w.to_bits(), "{n_trees} trees: {g} vs {w}");
            }
        }
        // Values exactly at every threshold, and one float32 step either side.
        for t in &file.trees {
            for (i, &thr) in t.threshold.iter().enumerate() {
                if t.children_left[i] == -1 {
                    continue;
                }
                let t32 = thr as f32;
                for v in [
                    f64::from(t32),
                    f64::from(t32.next_down()),
                    f64::from(t32.next_up()),
                    thr,
                ] {
                    let mut x: Vec<f64> = (0..forest.n_features()).map(|_| next()).collect();
                    x[t.feature[i] as usize] = v;
                    forest.predict_into(&x, &mut out).unwrap();
                    assert_eq!(out, reference(&file, &x));
                }
            }
        }
    }
}
