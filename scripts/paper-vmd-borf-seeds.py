"""The second paper's chain scored two ways on the features of scripts/train-paper-vmd-borf.sh, with the
random forest's and extra trees' hyper-parameters of the bundle's Bayesian search (models/paper-vmd-borf/
bundle.json; the search is not repeated per seed):

- honest: the time split of the bundle (`--split time`: the first 70 % of every recording trains, its last
  20 % of that gives the reliabilities, the last 30 % is held out), ten seeds of the forests;
- the paper's (§4.1, §4.2): the windows split 70 / 20 / 10 % at random, ten seeds; the random split puts
  overlapping neighbouring windows (hop 410 of 2500 samples) on both sides, so it flatters the models.

Per window, each model alone and the confidence-weighted vote (crates/models/src/voting.rs, reliabilities
= validation accuracies), PCA per modality (3 components each) fitted on the training windows.

Usage: OMP_NUM_THREADS=1 .venv/bin/python scripts/paper-vmd-borf-seeds.py out/paper-vmd-borf/features.npy
    [--bundle models/paper-vmd-borf] [--seeds 10]
"""
import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from robodiag_train.data import load_features
from robodiag_train.forest import forest_proba, make_forest
from robodiag_train.train import GroupedPCA, modality_groups, train_bundle


def vote(per_model, reliabilities):
    """The bundle's confidence-weighted vote (src/voting.rs) of ``per_model`` (models × rows × K)."""
    P = np.asarray(per_model)
    r = np.asarray(reliabilities)[:, None]
    k = P.shape[2]
    c = np.clip((k * P.max(axis=2) - 1.0) / (k - 1.0), 0.0, 1.0)
    w = r * c
    total = w.sum(axis=0)
    w = np.where(total > 0, w, np.broadcast_to(r, w.shape))
    w = np.where(w.sum(axis=0) > 0, w, 1.0)
    return (w[:, :, None] * P).sum(axis=0) / w.sum(axis=0)[:, None]


def stats(a):
    a = 100 * np.asarray(a)
    return f"{a.mean():.2f} ± {a.std():.2f} % (min {a.min():.2f}, max {a.max():.2f})"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("features")
    ap.add_argument("--bundle", default="models/paper-vmd-borf")
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    bundle = json.loads((Path(args.bundle) / "bundle.json").read_text())
    params = {m["kind"]: m["params"] for m in bundle["models"]}
    kinds = list(params)
    per_group = max(len(g["components"]) for g in bundle["preprocessing"]["pca_groups"])
    feats = load_features(args.features)
    classes = bundle["classes"]
    out = {"params": params, "honest": {k: [] for k in kinds + ["vote"]},
           "paper": {k: [] for k in kinds + ["vote"]}}

    for seed in range(args.seeds):
        with tempfile.TemporaryDirectory() as d:
            res = train_bundle(args.features, d, kinds, seed=seed, split="time", pca_per_modality=per_group,
                               forest_params=params, healthy_baseline=False, log=lambda m: None)
        y = np.array([classes.index(c) if c is not None else -1 for c in feats.labels])
        te = res["split"]["test"]
        Z = feats.X
        for st in res["preprocess"]:
            Z = st.transform(Z)
        probs = [forest_proba(res["models"][k], Z[te], len(classes)) for k in kinds]
        rel = [m["reliability"] for m in res["bundle"]["models"]]
        for k, p in zip(kinds, probs):
            out["honest"][k].append(float((p.argmax(1) == y[te]).mean()))
        out["honest"]["vote"].append(float((vote(probs, rel).argmax(1) == y[te]).mean()))
        print(f"honest seed {seed}: " + ", ".join(f"{k} {100 * v[-1]:.2f} %" for k, v in out["honest"].items())
              + f" of {len(te)}", file=sys.stderr)

    keep = np.array([c is not None for c in feats.labels])
    X = np.asarray(feats.X, dtype=np.float64)[keep]
    y = np.array([classes.index(c) for c in feats.labels if c is not None])
    groups = modality_groups(feats.feature_names, X.shape[1])
    for seed in range(args.seeds):
        order = np.random.default_rng(seed).permutation(len(y))
        n_tr, n_va = int(round(0.7 * len(y))), int(round(0.2 * len(y)))
        tr, va, te = order[:n_tr], order[n_tr:n_tr + n_va], order[n_tr + n_va:]
        g = GroupedPCA(groups, per_group).fit(X[tr])
        Ztr, Zva, Zte = g.transform(X[tr]), g.transform(X[va]), g.transform(X[te])
        probs, rel = [], []
        for k in kinds:
            m_val = make_forest(k, params[k], seed).fit(Ztr, y[tr])
            rel.append(float((forest_proba(m_val, Zva, len(classes)).argmax(1) == y[va]).mean()))
            m = make_forest(k, params[k], seed).fit(np.vstack([Ztr, Zva]), np.concatenate([y[tr], y[va]]))
            probs.append(forest_proba(m, Zte, len(classes)))
            out["paper"][k].append(float((probs[-1].argmax(1) == y[te]).mean()))
        out["paper"]["vote"].append(float((vote(probs, rel).argmax(1) == y[te]).mean()))
        print(f"paper seed {seed}: " + ", ".join(f"{k} {100 * v[-1]:.2f} %" for k, v in out["paper"].items())
              + f" of {len(te)}", file=sys.stderr)

    for proto in ("honest", "paper"):
        for k, v in out[proto].items():
            print(f"{proto} ({args.seeds} seeds) {k}: {stats(v)}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
