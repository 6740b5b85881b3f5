"""Random forest and extra trees with Bayesian optimization of the second paper's four hyper-parameters
(§3.5, §4.2): a Gaussian-process surrogate (``bayesian-optimization`` 3.x, the GP of scikit-learn; it replaced
the archived scikit-optimize) over Nest [10, 100], depth
[10, 200], min samples split [2, 50], min samples leaf [1, 20], minimising the 5-fold cross-validation error
on time-blocked, purged folds (no fold mixes overlapping windows of one recording)."""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.ensemble import ExtraTreesClassifier, RandomForestClassifier

SPACE = [
    ("n_estimators", 10, 100),
    ("max_depth", 10, 200),
    ("min_samples_split", 2, 50),
    ("min_samples_leaf", 1, 20),
]

KINDS = {"random_forest": RandomForestClassifier, "extra_trees": ExtraTreesClassifier}


def make_forest(kind: str, params: dict, seed: int):
    return KINDS[kind](random_state=seed, **params)


def cv_accuracy(kind, params, X, y, folds, seed):
    scores = []
    for tr, te in folds:
        m = make_forest(kind, params, seed).fit(X[tr], y[tr])
        scores.append(float((m.predict(X[te]) == y[te]).mean()))
    return float(np.mean(scores))


def optimize(kind: str, X, y, folds, trials: int, seed: int):
    """Bayesian optimization (``bayes_opt.BayesianOptimization``, a Gaussian-process surrogate with its default
    acquisition) maximising the cross-validation accuracy; ``trials`` evaluations in all, the first
    ``min(10, trials)`` random. Returns (best params, history list: every evaluation in order)."""
    from bayes_opt import BayesianOptimization

    history = []

    def objective(**values):
        params = {name: int(values[name]) for name, _, _ in SPACE}
        acc = cv_accuracy(kind, params, X, y, folds, seed)
        history.append({"params": params, "cv_accuracy": acc, "cv_error": 1.0 - acc})
        return acc

    trials = max(int(trials), 1)
    n_initial = min(10, trials)
    bounds = {name: (lo, hi, int) for name, lo, hi in SPACE}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # bayes_opt calls integer parameters experimental; GP fit warnings
        opt = BayesianOptimization(objective, bounds, random_state=seed, verbose=0, allow_duplicate_points=True)
        opt.maximize(init_points=n_initial, n_iter=trials - n_initial)
    best = max(history, key=lambda h: h["cv_accuracy"])["params"]
    return dict(best), history


def export_forest(model, kind: str, n_classes: int) -> dict:
    """scikit-learn's per-tree arrays as a robodiag forest file; value columns follow ``model.classes_``
    (integer class ids) expanded to ``n_classes``."""
    cls = np.asarray(model.classes_, dtype=int)
    trees = []
    for est in model.estimators_:
        t = est.tree_
        v = t.value[:, 0, :]
        full = np.zeros((t.node_count, n_classes))
        full[:, cls] = v
        trees.append({
            "children_left": [int(c) for c in t.children_left],
            "children_right": [int(c) for c in t.children_right],
            "feature": [int(f) for f in t.feature],
            "threshold": [float(x) for x in t.threshold],
            "value": [float(x) for x in full.ravel()],
        })
    return {"format": "robodiag-forest", "version": 1, "kind": kind, "n_features": int(model.n_features_in_),
            "n_classes": int(n_classes), "trees": trees,
            "feature_importances": [float(x) for x in model.feature_importances_]}


def forest_proba(model, X, n_classes: int):
    """``predict_proba`` with columns expanded to ``n_classes``."""
    p = model.predict_proba(X)
    out = np.zeros((len(X), n_classes))
    out[:, np.asarray(model.classes_, dtype=int)] = p
    return out
