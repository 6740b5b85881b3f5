"""Golden vectors for permutation entropy: antropy 0.2.3 (`antropy.perm_entropy`).

Run from the repository root: .venv/bin/python crates/features/tests/data/permutation/gen_pe.py
Writes pe_golden.json next to this script. antropy computes PE in bits (log2) and, with
normalize=True, divides by log2(order!); ties are ranked by position (stable).
Multiscale cases coarse-grain by non-overlapping means (pyentrp's convention) and call antropy on each scale.
"""
import json
import os

import antropy
import numpy as np

rng = np.random.default_rng(20261214)
cases = []


def add(name, x, order, delay, normalize):
    cases.append({
        "name": name,
        "x": [float(v) for v in x],
        "order": order,
        "delay": delay,
        "normalize": normalize,
        "pe": float(antropy.perm_entropy(np.asarray(x, dtype=np.float64), order=order, delay=delay,
                                          normalize=normalize)),
    })


add("docstring_m2_bits", [4, 7, 9, 10, 6, 11, 3], 2, 1, False)
add("docstring_m3_norm", [4, 7, 9, 10, 6, 11, 3], 3, 1, True)
sine = np.sin(2 * np.pi * np.arange(3000) / 100)
add("sine_m3_norm", sine, 3, 1, True)
for order in (3, 4, 5, 6):
    for delay in (1, 2, 3):
        add(f"normal_m{order}_d{delay}", rng.standard_normal(300), order, delay, True)
        add(f"ties_m{order}_d{delay}_bits", rng.integers(0, 4, 200).astype(float), order, delay, False)


def coarse(x, s):
    n = len(x) // s
    return x[: n * s].reshape(n, s).mean(axis=1)


mpe = []
for seed in range(3):
    x = np.cumsum(rng.standard_normal(1001)) + rng.standard_normal(1001)
    vals = [float(antropy.perm_entropy(coarse(x, s), order=3, delay=1, normalize=True)) for s in range(1, 6)]
    mpe.append({"x": [float(v) for v in x], "order": 3, "delay": 1, "scales": 5, "mpe": vals})

out = {"source": "antropy " + antropy.__version__, "pe": cases, "mpe": mpe}
with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "pe_golden.json"), "w") as f:
    json.dump(out, f)
