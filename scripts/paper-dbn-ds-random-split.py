"""The first paper's own protocol (§5.2, Figure 8): the windows of its 7 classes split 7:3 at random, the
DBN 128-100-36-7 (learning rate 0.05, momentum 0.6, batch 100) trained ten times on ten random splits;
per-window test accuracy, mean ± std. A random window split puts neighbouring windows of one recording on
both sides, so it flatters the model: reports/papers.md gives it beside the honest time split.

Usage (after scripts/train-paper-dbn-ds.sh): .venv/bin/python scripts/paper-dbn-ds-random-split.py
    out/paper-dbn-ds/features.npy [--seeds 10]
"""
import argparse
import sys

import numpy as np
from sklearn.preprocessing import MinMaxScaler

from robodiag_train.data import load_features
from robodiag_train.dbn import DbnOptions, train_dbn


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("features")
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    feats = load_features(args.features)
    keep = np.array([c is not None for c in feats.labels])
    X = np.asarray(feats.X, dtype=np.float64)[keep]
    names = sorted({c for c in feats.labels if c is not None})
    y = np.array([names.index(c) for c in feats.labels if c is not None])
    accs = []
    for seed in range(args.seeds):
        rng = np.random.default_rng(seed)
        order = rng.permutation(len(y))
        n_train = int(round(0.7 * len(y)))
        tr, te = order[:n_train], order[n_train:]
        sc = MinMaxScaler().fit(X[tr])
        model = train_dbn(sc.transform(X[tr]), y[tr], len(names), DbnOptions(hidden=(100, 36), seed=seed))
        p = model.forward(sc.transform(X[te])).argmax(axis=1)
        accs.append(float((p == y[te]).mean()))
        print(f"seed {seed}: train {len(tr)}, test {len(te)}, accuracy {100 * accs[-1]:.2f} %", file=sys.stderr)
    a = np.array(accs)
    print(f"random 7:3 window split, {args.seeds} seeds: {100 * a.mean():.2f} ± {100 * a.std():.2f} % "
          f"(min {100 * a.min():.2f} %, max {100 * a.max():.2f} %)")


if __name__ == "__main__":
    main()
