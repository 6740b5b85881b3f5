"""Golden vectors for the first paper's energy entropy (§3.2), computed directly on PyWavelets 1.9 nodes.

Run from the repository root: .venv/bin/python crates/features/tests/data/energy/gen_energy_entropy.py
Writes energy_golden.json next to this script.

For each case: decompose x with pywt.WaveletPacket to `level` (get_level first, see reference-values.md §10),
then for each terminal node (natural order 'a..a', 'a..d', ...) the energy of its coefficients and the energy
of its reconstructed node signal (all other leaves zeroed, `reconstruct`, trimmed to len(x) as PyWavelets
does). p_j = E_j / sum(E), e_j = -p_j log2 p_j (0 log 0 = 0), then eq. (4) min-max within the window.
Vectors are given in both natural and frequency ('freq', Gray-code) node order.
"""
import json
import os

import numpy as np
import pywt

rng = np.random.default_rng(7)


def signal(n, fs=12000.0):
    t = np.arange(n) / fs
    x = 0.5 * np.sin(2 * np.pi * 157 * t) + 0.2 * np.sin(2 * np.pi * 3100 * t)
    # impacts every 1/107 s exciting a 3 kHz resonance
    for t0 in np.arange(0, n / fs, 1 / 107.0):
        m = t >= t0
        x[m] += np.exp(-(t[m] - t0) * 800) * np.sin(2 * np.pi * 3000 * (t[m] - t0))
    return x + 0.1 * rng.standard_normal(n)


def entropy(e):
    p = e / e.sum() if e.sum() > 0 else np.zeros_like(e)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(p > 0, -p * np.log2(np.where(p > 0, p, 1.0)), 0.0)
    return h


def minmax(h):
    span = h.max() - h.min()
    return (h - h.min()) / span if span > 0 else np.zeros_like(h)


cases = []
for n, wavelet, mode, level in [
    (1024, "db4", "periodization", 3),
    (1050, "db4", "periodization", 3),
    (1050, "db4", "symmetric", 3),
    (1050, "db4", "periodization", 7),
    (1050, "db4", "symmetric", 7),
    (512, "db2", "symmetric", 4),
]:
    x = signal(n)
    wp = pywt.WaveletPacket(x, wavelet, mode=mode, maxlevel=level)
    natural = [node.path for node in wp.get_level(level, "natural")]
    freq = [node.path for node in wp.get_level(level, "freq")]
    coef_e = {p: float(np.sum(wp[p].data ** 2)) for p in natural}
    rec_e = {}
    for p in natural:
        w2 = pywt.WaveletPacket(x, wavelet, mode=mode, maxlevel=level)
        w2.get_level(level)
        for q in natural:
            if q != p:
                w2[q].data = np.zeros_like(w2[q].data)
        r = w2.reconstruct(update=False)[:n]
        rec_e[p] = float(np.sum(r ** 2))
    case = {
        "n": n, "wavelet": wavelet, "mode": mode, "level": level,
        "x": [float(v) for v in x],
        "natural_paths": natural, "freq_paths": freq,
        "coef_energy_natural": [coef_e[p] for p in natural],
        "rec_energy_natural": [rec_e[p] for p in natural],
    }
    for src, e in (("coef", coef_e), ("rec", rec_e)):
        for order, paths in (("natural", natural), ("freq", freq)):
            v = np.array([e[p] for p in paths])
            case[f"{src}_entropy_{order}"] = entropy(v).tolist()
            case[f"{src}_entropy_minmax_{order}"] = minmax(entropy(v)).tolist()
    cases.append(case)

with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "energy_golden.json"), "w") as f:
    json.dump({"source": "PyWavelets " + pywt.__version__, "cases": cases}, f)
