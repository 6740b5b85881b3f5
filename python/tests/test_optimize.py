"""The forest's Bayesian search (bayesian-optimization 3.x, GP surrogate): history, bounds, the best point."""

import numpy as np

from robodiag_train.forest import SPACE, optimize


def _data(seed=0):
    rng = np.random.default_rng(seed)
    X = np.vstack([rng.normal(0, 1, (60, 4)), rng.normal(1.5, 1, (60, 4))])
    y = np.repeat([0, 1], 60)
    idx = np.arange(len(y))
    folds = [(idx[idx % 3 != k], idx[idx % 3 == k]) for k in range(3)]
    return X, y, folds


def test_search_keeps_every_evaluation_and_returns_the_best_one():
    X, y, folds = _data()
    best, history = optimize("random_forest", X, y, folds, trials=12, seed=3)
    assert len(history) == 12  # 10 random points, then 2 from the GP's acquisition
    for h in history:
        assert set(h["params"]) == {name for name, _, _ in SPACE}
        for name, lo, hi in SPACE:
            v = h["params"][name]
            assert isinstance(v, int) and lo <= v <= hi, (name, v)
        assert abs(h["cv_accuracy"] + h["cv_error"] - 1.0) < 1e-12
    top = max(h["cv_accuracy"] for h in history)
    assert best in [h["params"] for h in history if h["cv_accuracy"] == top]
    assert top > 0.7  # the two classes are separable enough


def test_search_is_reproducible_for_a_seed():
    X, y, folds = _data()
    a = optimize("extra_trees", X, y, folds, trials=11, seed=5)
    b = optimize("extra_trees", X, y, folds, trials=11, seed=5)
    assert a == b
    c = optimize("extra_trees", X, y, folds, trials=11, seed=6)
    assert [h["params"] for h in a[1]] != [h["params"] for h in c[1]]
