"""Times scikit-learn's RandomForestClassifier.predict_proba against robodiag's Rust forest on the same
forest in the same run, and prints the ratio (goal: one row >= 100x faster).

The forest has the second paper's hyper-parameters (Nest 62, depth 54, split 32, leaf 8), trained on
synthetic data shaped like its features (4 classes, 18 features: 15 MPE + 3 cloud), with overlapping
classes so the trees grow deep. It is exported to a robodiag forest file and the criterion bench
`inference` is run on it (ROBODIAG_BENCH_FOREST), then criterion's estimates are read back.

    .venv/bin/python bench/compare_sklearn.py   (from the repository root)
"""

import json
import os
import subprocess
import sys
import tempfile
import timeit
from pathlib import Path

import numpy as np
from sklearn.ensemble import RandomForestClassifier

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "python"))
from robodiag_train.forest import export_forest  # noqa: E402


def median_seconds(fn, number, repeat=7):
    return float(np.median(timeit.repeat(fn, number=number, repeat=repeat)) / number)


def main():
    rng = np.random.default_rng(0)
    n, f, k = 2900, 18, 4
    y = rng.integers(0, k, n)
    X = rng.normal(0, 1, (n, f)) + 0.8 * np.eye(k, f)[y] + 0.4 * np.roll(np.eye(k, f), 3, axis=1)[y]
    rf = RandomForestClassifier(n_estimators=62, max_depth=54, min_samples_split=32, min_samples_leaf=8,
                                random_state=0).fit(X, y)
    depth = max(e.tree_.max_depth for e in rf.estimators_)
    nodes = sum(e.tree_.node_count for e in rf.estimators_)
    row = X[:1]
    rows = rng.normal(0, 1, (1000, f))
    sk_one = median_seconds(lambda: rf.predict_proba(row), 20)
    sk_1000 = median_seconds(lambda: rf.predict_proba(rows), 5)

    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "forest.json"
        path.write_text(json.dumps(export_forest(rf, "random_forest", k)))
        env = dict(os.environ, ROBODIAG_BENCH_FOREST=str(path))
        subprocess.run(["cargo", "bench", "--bench", "inference", "--", "forest_paper",
                        "--warm-up-time", "1", "--measurement-time", "3"], cwd=REPO, env=env, check=True)

    def estimate(name):
        est = json.loads((target / "criterion" / "forest_paper" / name / "new" / "estimates.json").read_text())
        return est["median"]["point_estimate"] * 1e-9

    rs_one, rs_1000 = estimate("one_row"), estimate("1000_rows")
    print(f"forest: 62 trees, {nodes} nodes, max depth {depth}, {f} features, {k} classes")
    print(f"one row:   sklearn predict_proba {sk_one * 1e6:10.1f} us   rust {rs_one * 1e6:8.3f} us   ratio {sk_one / rs_one:8.0f}x")
    print(f"1000 rows: sklearn predict_proba {sk_1000 * 1e3:10.3f} ms   rust {rs_1000 * 1e3:8.3f} ms   ratio {sk_1000 / rs_1000:8.1f}x")


if __name__ == "__main__":
    main()
