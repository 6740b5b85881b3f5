"""Generates the models crate's golden fixtures from scikit-learn 1.9 / numpy (run from this directory
with the project venv: ../../../../.venv/bin/python gen_fixtures.py).

Writes:
- bundle/: bundle.json + random_forest.json + extra_trees.json + dbn.json (min-max scaler), a valid bundle;
- expected.json: rows of raw features (including values exactly at tree thresholds, after the scaler's
  inverse), each model's probabilities (sklearn predict_proba / numpy forward pass) and the
  confidence-weighted vote computed in numpy with the formula of src/voting.rs.
"""

import json
import sys
from pathlib import Path

import numpy as np
from sklearn.ensemble import ExtraTreesClassifier, RandomForestClassifier
from sklearn.preprocessing import MinMaxScaler

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[3] / "python"))
from robodiag_train.dbn import dbn_forward  # noqa: E402
from robodiag_train.forest import export_forest  # noqa: E402

rng = np.random.default_rng(7)
K, F, N = 3, 5, 240
y = rng.integers(0, K, N)
X = rng.normal(0, 1, (N, F)) + np.eye(K, F)[y] * 1.5
X[:, 4] = np.round(X[:, 4], 1)  # a coarse feature: many ties, thresholds between float32 values
scaler = MinMaxScaler().fit(X)
Z = scaler.transform(X)

rf = RandomForestClassifier(n_estimators=7, max_depth=6, min_samples_leaf=2, random_state=1).fit(Z, y)
et = ExtraTreesClassifier(n_estimators=5, max_depth=5, random_state=2).fit(Z, y)

# DBN 5-6-4-3 with random weights (the forward pass is what is tested).
widths = [F, 6, 4, K]
Ws = [rng.normal(0, 1.0, (a, b)) for a, b in zip(widths[:-1], widths[1:])]
bs = [rng.normal(0, 0.5, b) for b in widths[1:]]
dbn_file = {"format": "robodiag-dbn", "version": 1, "n_features": F, "n_classes": K, "layers": [
    {"n_in": W.shape[0], "n_out": W.shape[1], "activation": "softmax" if l == len(Ws) - 1 else "sigmoid",
     "weights": [float(v) for v in W.T.ravel()], "bias": [float(v) for v in b]}
    for l, (W, b) in enumerate(zip(Ws, bs))]}

# Test rows in model space: random rows, plus rows with each feature exactly at (float32 values around)
# the thresholds of the trees.
Zt = list(rng.uniform(-0.1, 1.1, (40, F)))
for m in (rf, et):
    for est in m.estimators_[:3]:
        t = est.tree_
        for node in np.flatnonzero(t.children_left >= 0)[:6]:
            f, thr = t.feature[node], t.threshold[node]
            for v in (np.float32(thr), np.nextafter(np.float32(thr), np.float32(-np.inf)),
                      np.nextafter(np.float32(thr), np.float32(np.inf)), thr):
                row = rng.uniform(0, 1, F)
                row[f] = float(v)
                Zt.append(row)
Zt = np.asarray(Zt, dtype=np.float64)
# Raw feature rows whose scaled value is the model-space row (scaling may round by an ulp; the expected
# outputs are computed from the raw rows through the scaler, exactly as the Rust bundle does).
Xt = (Zt - scaler.min_) / scaler.scale_
Zs = scaler.transform(Xt)

p_rf = rf.predict_proba(Zs)
p_et = et.predict_proba(Zs)
p_dbn = dbn_forward(Ws, bs, Zs)
# The models' own inputs for model-level tests: the model-space rows (thresholds exactly).
p_rf_direct = rf.predict_proba(Zt)
p_et_direct = et.predict_proba(Zt)
p_dbn_direct = dbn_forward(Ws, bs, Zt)

rel = np.array([0.9, 0.8, 0.7])  # random_forest, extra_trees, dbn


def vote(ps):
    c = np.clip((K * np.max(ps, axis=2) - 1) / (K - 1), 0, 1)  # rows x models
    w = c * rel
    tot = w.sum(axis=1, keepdims=True)
    w = np.where(tot > 0, w, rel)
    return (w[:, :, None] * ps).sum(axis=1) / w.sum(axis=1, keepdims=True)


ps = np.stack([p_rf, p_et, p_dbn], axis=1)
fused = vote(ps)

out = HERE / "bundle"
out.mkdir(exist_ok=True)
(out / "random_forest.json").write_text(json.dumps(export_forest(rf, "random_forest", K)))
(out / "extra_trees.json").write_text(json.dumps(export_forest(et, "extra_trees", K)))
(out / "dbn.json").write_text(json.dumps(dbn_file))
bundle = {
    "format": "robodiag-bundle", "version": 1,
    "pipeline": {"name": "fixture", "hash": "0123456789abcdef" * 4, "spec": {"fixture": True}},
    "classes": ["normal", "inner_0.007", "outer_0.007"],
    "n_features": F,
    "preprocessing": {"scaler": {"kind": "min_max", "scale": scaler.scale_.tolist(), "min": scaler.min_.tolist()}},
    "models": [
        {"name": "random_forest", "kind": "random_forest", "file": "random_forest.json", "reliability": 0.9},
        {"name": "extra_trees", "kind": "extra_trees", "file": "extra_trees.json", "reliability": 0.8},
        {"name": "dbn", "kind": "dbn", "file": "dbn.json", "reliability": 0.7},
    ],
    "fusion": {"rule": "improved", "conflict_threshold": 0.95, "temporal_window": 3, "min_belief": 0.5,
               "max_uncertainty": 0.3, "min_margin": 0.1},
    "training": {"generated_by": "crates/models/tests/data/gen_fixtures.py"},
}
(out / "bundle.json").write_text(json.dumps(bundle, indent=1))
expected = {
    "raw_rows": Xt.tolist(),
    "model_rows": Zt.tolist(),
    "random_forest": p_rf.tolist(), "extra_trees": p_et.tolist(), "dbn": p_dbn.tolist(),
    "random_forest_direct": p_rf_direct.tolist(), "extra_trees_direct": p_et_direct.tolist(),
    "dbn_direct": p_dbn_direct.tolist(),
    "fused": fused.tolist(),
}
(HERE / "expected.json").write_text(json.dumps(expected))
print(f"{len(Zt)} rows; files in {out}")
