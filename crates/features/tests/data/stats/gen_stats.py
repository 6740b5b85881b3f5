"""Golden vectors for the time-domain statistics (numpy 2 / scipy.stats).

Run from the repository root: .venv/bin/python crates/features/tests/data/stats/gen_stats.py
skewness = scipy.stats.skew(bias=True); kurtosis = scipy.stats.kurtosis(fisher=False, bias=True) (normal = 3);
std is the population std (ddof=0).
"""
import json
import os

import numpy as np
from scipy import stats

rng = np.random.default_rng(3)
cases = []
for name, x in [
    ("normal", rng.standard_normal(500)),
    ("impulsive", rng.standard_normal(400) * 0.1 + (np.arange(400) % 50 == 0) * 5.0),
    ("offset_uniform", rng.uniform(1.0, 3.0, 257)),
]:
    a = np.abs(x)
    rms = np.sqrt(np.mean(x ** 2))
    peak = a.max()
    v = [x.mean(), rms, peak, x.max() - x.min(), x.std(), stats.skew(x), stats.kurtosis(x, fisher=False),
         peak / rms, peak / a.mean(), rms / a.mean(), peak / np.mean(np.sqrt(a)) ** 2]
    cases.append({"name": name, "x": x.tolist(), "stats": [float(s) for s in v]})
with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "stats_golden.json"), "w") as f:
    json.dump({"source": "scipy", "cases": cases}, f)
