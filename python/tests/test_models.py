"""Parity of `robodiag model predict` with scikit-learn and numpy, the honest splits, and an end-to-end
`robodiag-train bundle` run. Needs the robodiag binary (ROBODIAG_BIN, else target/release or debug)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, write_features
from robodiag_train.data import load_features, purged_time_folds, time_split
from robodiag_train.dbn import DbnOptions, dbn_forward
from robodiag_train.forest import forest_proba
from robodiag_train.train import baseline_distance, train_bundle

QUIET = {"log": lambda m: None}


def run_predict(binary, bundle_dir, features, out, per_model=False):
    cmd = [binary, "model", "predict", str(bundle_dir), "--features", str(features), "--out", str(out)]
    if per_model:
        cmd.append("--per-model")
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def threshold_rows(model, n_features, rng, limit=1200):
    """Rows with one feature exactly at a tree threshold (as float64, as its float32 rounding and one
    float32 step either side), the rest random."""
    rows = []
    for est in model.estimators_:
        t = est.tree_
        for node in np.flatnonzero(t.children_left >= 0):
            f, thr = int(t.feature[node]), float(t.threshold[node])
            t32 = np.float32(thr)
            for v in (thr, float(t32), float(np.nextafter(t32, np.float32(-np.inf))),
                      float(np.nextafter(t32, np.float32(np.inf)))):
                row = rng.normal(0, 1.5, n_features)
                row[f] = v
                rows.append(row)
                if len(rows) >= limit:
                    return np.asarray(rows)
    return np.asarray(rows)


def write_eval_features(path, X, pipeline_hash):
    """A features file for prediction only (no labels)."""
    np.save(path, X)
    rows = [{"sensor": "eval", "window": i, "t_start_ns": i, "t_end_ns": i + 1, "label": None} for i in range(len(X))]
    side = {"format": "robodiag-features", "version": 1,
            "pipeline": {"name": "synthetic", "hash": pipeline_hash, "spec": {"synthetic": True}},
            "feature_names": [f"f{i:02d}" for i in range(X.shape[1])], "rows": rows, "provenance": {}}
    Path(path).with_suffix(".json").write_text(json.dumps(side))


@pytest.fixture(scope="module")
def features(tmp_path_factory):
    d = tmp_path_factory.mktemp("features")
    X, side = write_features(d / "F.npy", n_sensors=6, windows=70, n_features=8, seed=3)
    return d / "F.npy", X, side


@pytest.mark.parametrize("kind", ["random_forest", "extra_trees"])
def test_forest_parity_with_predict_proba(tmp_path, features, robodiag_bin, kind):
    fpath, X, side = features
    res = train_bundle(fpath, tmp_path / "b", [kind], trials=2, seed=1, cv_folds=3, **QUIET)
    model = res["models"][kind]
    assert res["bundle"]["preprocessing"] == {}
    rng = np.random.default_rng(5)
    Xe = np.vstack([threshold_rows(model, X.shape[1], rng, 900), rng.normal(0, 1.5, (300, X.shape[1])), X[:50]])
    assert len(Xe) >= 1000
    write_eval_features(tmp_path / "E.npy", Xe, side["pipeline"]["hash"])
    r = run_predict(robodiag_bin, tmp_path / "b", tmp_path / "E.npy", tmp_path / "P.npy", per_model=True)
    assert r.returncode == 0, r.stderr
    got = np.load(tmp_path / "P.npy")
    per = np.load(tmp_path / "P.per_model.npy")
    want = forest_proba(model, Xe, len(res["bundle"]["classes"]))
    assert got.shape == want.shape and per.shape == (len(Xe), 1, want.shape[1])
    assert np.max(np.abs(per[:, 0, :] - want)) <= 1e-6
    assert np.array_equal(per[:, 0, :], want), "forest probabilities are bit-identical to predict_proba"
    assert np.max(np.abs(got - want)) <= 1e-6  # one model: the vote is its probabilities
    meta = json.loads((tmp_path / "P.json").read_text())
    assert meta["models"] == [kind] and meta["classes"] == res["bundle"]["classes"]


def test_dbn_parity_with_numpy(tmp_path, features, robodiag_bin):
    fpath, X, side = features
    opts = DbnOptions(hidden=(12, 6), pretrain_epochs=3, finetune_epochs=20, seed=2)
    res = train_bundle(fpath, tmp_path / "b", ["dbn"], seed=2, dbn_options=opts, **QUIET)
    dbn = res["models"]["dbn"]
    scaler = res["preprocess"][0]
    rng = np.random.default_rng(8)
    Xe = np.vstack([X, rng.normal(0, 3, (500, X.shape[1]))])
    write_eval_features(tmp_path / "E.npy", Xe, side["pipeline"]["hash"])
    r = run_predict(robodiag_bin, tmp_path / "b", tmp_path / "E.npy", tmp_path / "P.npy", per_model=True)
    assert r.returncode == 0, r.stderr
    per = np.load(tmp_path / "P.per_model.npy")[:, 0, :]
    want = dbn_forward(dbn.weights, dbn.biases, scaler.transform(Xe))
    assert np.max(np.abs(per - want)) <= 1e-6
    assert np.max(np.abs(np.load(tmp_path / "P.npy") - want)) <= 1e-6


def test_healthy_baseline_parity_and_calibration(tmp_path, features, robodiag_bin):
    fpath, X, side = features
    opts = DbnOptions(hidden=(12, 6), pretrain_epochs=2, finetune_epochs=5, seed=4)
    res = train_bundle(fpath, tmp_path / "b", ["dbn"], seed=4, dbn_options=opts, **QUIET)
    base = res["bundle"]["baseline"]
    assert base["class"] == "normal" and base["threshold"] > 0
    cal = base["calibration"]
    assert cal["fit_windows"] >= 10 and cal["validation_windows"] >= 3
    assert base["threshold"] == pytest.approx(2.0 * cal["validation_p99"])
    # Healthy held-out windows lie inside; the other classes (other means) lie farther; rows far from
    # every class lie outside.
    labels = np.array([r["label"]["class"] for r in side["rows"]])
    test = res["split"]["test"]
    d = baseline_distance(base, X)
    healthy = test[labels[test] == "normal"]
    faulty = test[labels[test] != "normal"]
    assert np.mean(d[healthy] <= base["threshold"]) >= 0.95
    assert np.median(d[faulty]) > 1.5 * np.median(d[healthy])
    rng = np.random.default_rng(11)
    far = rng.normal(0, 4, (300, X.shape[1]))
    assert np.mean(baseline_distance(base, far) > base["threshold"]) >= 0.9
    Xe = np.vstack([X, far])
    write_eval_features(tmp_path / "E.npy", Xe, side["pipeline"]["hash"])
    r = run_predict(robodiag_bin, tmp_path / "b", tmp_path / "E.npy", tmp_path / "P.npy")
    assert r.returncode == 0, r.stderr
    got = np.load(tmp_path / "P.baseline.npy")
    want = baseline_distance(base, Xe)
    assert got.shape == want.shape
    assert np.max(np.abs(got - want) / np.maximum(1.0, want)) <= 1e-9
    meta = json.loads((tmp_path / "P.json").read_text())
    assert meta["baseline"] == {"file": "P.baseline.npy", "class": "normal", "threshold": base["threshold"]}
    # A bundle without the healthy class has no baseline.
    keep = labels != "normal"
    np.save(tmp_path / "F2.npy", X[keep])
    side2 = dict(side, rows=[r for r, k in zip(side["rows"], keep) if k])
    (tmp_path / "F2.json").write_text(json.dumps(side2))
    res2 = train_bundle(tmp_path / "F2.npy", tmp_path / "b2", ["dbn"], seed=4, dbn_options=opts, **QUIET)
    assert "baseline" not in res2["bundle"]


def test_pipeline_and_feature_count_mismatch_refused(tmp_path, features, robodiag_bin):
    fpath, X, side = features
    train_bundle(fpath, tmp_path / "b", ["random_forest"], trials=1, seed=0, cv_folds=2, **QUIET)
    write_eval_features(tmp_path / "E.npy", X[:10], "cd" * 32)
    r = run_predict(robodiag_bin, tmp_path / "b", tmp_path / "E.npy", tmp_path / "P.npy")
    assert r.returncode != 0
    assert "E.json" in r.stderr and "pipeline.hash" in r.stderr, r.stderr
    assert not (tmp_path / "P.npy").exists()
    write_eval_features(tmp_path / "E2.npy", X[:10, :5], side["pipeline"]["hash"])
    r = run_predict(robodiag_bin, tmp_path / "b", tmp_path / "E2.npy", tmp_path / "P.npy")
    assert r.returncode != 0 and "E2.npy" in r.stderr and "n_features" in r.stderr, r.stderr


def test_end_to_end_bundle_cli(tmp_path, robodiag_bin):
    X, side = write_features(tmp_path / "F.npy", n_sensors=6, windows=50, n_features=6, seed=11)
    cmd = [sys.executable, "-m", "robodiag_train.cli", "bundle", "--features", str(tmp_path / "F.npy"),
           "--out", str(tmp_path / "b"), "--trials", "2", "--seed", "4", "--cv-folds", "3",
           "--pretrain-epochs", "3", "--finetune-epochs", "30", "--hidden", "16,8"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=REPO / "python")
    assert r.returncode == 0, r.stderr
    bundle = json.loads((tmp_path / "b" / "bundle.json").read_text())
    assert [m["kind"] for m in bundle["models"]] == ["dbn", "random_forest"]
    assert bundle["pipeline"] == side["pipeline"]
    assert bundle["fusion"]["rule"] == "improved" and bundle["fusion"]["temporal_window"] == 3
    assert bundle["preprocessing"]["scaler"]["kind"] == "min_max"
    assert len(bundle["training"]["models"]["random_forest"]["search_history"]) == 2
    assert all(0.0 <= m["reliability"] <= 1.0 for m in bundle["models"])
    report = json.loads((tmp_path / "b" / "report.json").read_text())
    for name in ("dbn", "random_forest"):
        rep = report["models"][name]
        assert {"accuracy", "kappa", "per_class", "confusion_matrix"} <= set(rep)
        assert (tmp_path / "b" / rep["confusion_png"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert report["models"]["random_forest"]["feature_importances"]
    ins = subprocess.run([robodiag_bin, "model", "inspect", str(tmp_path / "b")], capture_output=True, text=True)
    assert ins.returncode == 0 and "random_forest" in ins.stdout and "6-16-8-3" in ins.stdout, ins.stdout + ins.stderr
    r = run_predict(robodiag_bin, tmp_path / "b", tmp_path / "F.npy", tmp_path / "P.npy", per_model=True)
    assert r.returncode == 0, r.stderr
    p = np.load(tmp_path / "P.npy")
    per = np.load(tmp_path / "P.per_model.npy")
    assert p.shape == (len(X), 3) and per.shape == (len(X), 2, 3)
    assert np.allclose(p.sum(axis=1), 1.0)
    # The vote is a convex combination of the models' probabilities.
    assert np.all(p <= per.max(axis=1) + 1e-12) and np.all(p >= per.min(axis=1) - 1e-12)


def test_time_split_and_purged_folds_do_not_leak(tmp_path):
    write_features(tmp_path / "F.npy", n_sensors=3, windows=40, n_features=4, seed=1)
    f = load_features(tmp_path / "F.npy")
    rows = f.rows
    idx = np.arange(len(rows))
    train, test, dropped = time_split(rows, idx, 0.7)
    assert len(train) + len(test) + len(dropped) == len(rows)
    assert len(dropped) > 0  # the windows overlap (84 ms windows, 50 ms hop), so straddlers exist

    def overlap(i, j):
        a, b = rows[i], rows[j]
        return a["sensor"] == b["sensor"] and a["t_start_ns"] < b["t_end_ns"] and b["t_start_ns"] < a["t_end_ns"]

    assert not any(overlap(i, j) for i in train for j in test)
    for s in {r["sensor"] for r in rows}:
        w_train = [rows[i]["window"] for i in train if rows[i]["sensor"] == s]
        w_test = [rows[i]["window"] for i in test if rows[i]["sensor"] == s]
        assert max(w_train) < min(w_test) and len(w_train) == 28
    folds = purged_time_folds(rows, train, 5)
    assert len(folds) == 5
    for tr, te in folds:
        assert not any(overlap(train[i], train[j]) for i in tr for j in te)
