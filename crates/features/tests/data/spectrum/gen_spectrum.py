"""Golden vectors for the spectral-bands block (NumPy 2).

Run from the repository root: .venv/bin/python crates/features/tests/data/spectrum/gen_spectrum.py
Mean removed, np.hanning taper (symmetric), |np.fft.rfft|^2, bins grouped with
np.searchsorted(np.fft.rfftfreq(n, 1/fs), edges) (bin f_k in band b when edge_b <= f_k < edge_b+1),
then log10(P_b / sum P + 1e-12) ("log-relative") or P_b / sum P ("relative").
"""
import json
import os

import numpy as np


def bands(x, fs, nb, lo, hi, scale):
    n = len(x)
    w = (x - x.mean()) * np.hanning(n)
    p = np.abs(np.fft.rfft(w)) ** 2
    idx = np.searchsorted(np.fft.rfftfreq(n, 1 / fs), np.linspace(lo, hi, nb + 1))
    bp = np.add.reduceat(p[: idx[-1]], idx[:-1])
    share = bp / bp.sum()
    return np.log10(share + 1e-12) if scale == "log-relative" else share


rng = np.random.default_rng(64)
cases = []
t = np.arange(2048) / 12000.0
specs = [
    ("tones_noise", 12000.0, 64, 0.0, 4800.0, "log-relative",
     np.sin(2 * np.pi * 1000 * t) + 0.3 * np.sin(2 * np.pi * 3120 * t) + 0.05 * rng.standard_normal(2048) + 2.0),
    ("impulses", 12000.0, 32, 0.0, 6000.0, "relative",
     0.1 * rng.standard_normal(2048) + (np.arange(2048) % 97 == 0) * 3.0),
    ("odd_length_band", 1000.0, 10, 50.0, 400.0, "log-relative", rng.standard_normal(1001)),
]
for name, fs, nb, lo, hi, scale, x in specs:
    cases.append({"name": name, "fs": fs, "bands": nb, "range_hz": [lo, hi], "scale": scale,
                  "x": x.tolist(), "out": bands(x, fs, nb, lo, hi, scale).tolist()})
with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "spectrum_golden.json"), "w") as f:
    json.dump({"source": "numpy " + np.__version__, "cases": cases}, f)
