"""Golden vectors for the pipeline spec's wavelet denoiser (`denoise = { method = "wavelet", ... }`), from
PyWavelets 1.9 `WaveletPacket` / `wavedec` plus the thresholding written out below.

Run from the repository root: .venv/bin/python crates/features/tests/data/denoise/gen_denoise.py
(writes denoise_golden.json beside it).

The denoiser (robodiag-dsp `DenoisePlan`, as the spec configures it):
1. decompose the window into a wavelet packet tree to `level` (PyWavelets `WaveletPacket`, `mode`);
2. the basis: `level` = all level-L nodes, `dwt` = d, ad, aad, ... and a...a, `best-shannon` /
   `best-log-energy` = the Coifman-Wickerhauser best basis (a node is kept when its cost is <= the sum of its
   children's best costs; Shannon -sum c^2 ln c^2, log energy sum ln c^2, zeros skipped);
3. sigma: `finest` = median|level-1 detail| / 0.6745 for every node, `per-node` = each node's own;
4. every leaf except the all-approximation one is thresholded (soft or hard) with lambda =
   `universal` sigma sqrt(2 ln n) (n = window), `minimax` sigma (0.3936 + 0.1829 log2 n) (0 for n <= 32),
   `sure` the SURE-minimising threshold of the node;
5. the tree is rebuilt from the leaves (PyWavelets `reconstruct`), cut to the window.

Inputs are not stored: `signal(n)` (an integer LCG plus a sine and decaying bursts every 97 samples) is
reproduced by the Rust test. Per case we store the spec's denoise table, and of the output its energy, sum,
weighted sum sum_k y[k] cos(0.7 k + 0.3) and the first 16 samples.
"""
import itertools
import json
import math
import os

import numpy as np
import pywt

MASK64 = (1 << 64) - 1
N = 1050


def signal(n):
    state = 1
    out = np.empty(n)
    for i in range(n):
        state = (state * 6364136223846793005 + 1442695040888963407) & MASK64
        u = (state >> 11) / float(1 << 53) - 0.5
        k = i % 97
        burst = 2.0 * math.exp(-k / 6.0) * math.sin(1.3 * k)
        out[i] = 0.6 * u + 0.5 * math.sin(0.05 * i) + burst
    return out


def mad(c):
    return float(np.median(np.abs(c))) / 0.6745


def sure(c, sigma):
    m = len(c)
    if m == 0 or sigma <= 0:
        return 0.0
    w = np.sort((np.asarray(c) / sigma) ** 2)
    best = (math.inf, 0.0)
    cum = 0.0
    for k, v in enumerate(w):
        cum += v
        risk = (m - 2.0 * (k + 1) + cum + (m - k - 1) * v) / m
        if risk < best[0]:
            best = (risk, math.sqrt(v))
    return best[1] * sigma


def cost(c, kind):
    s = np.asarray(c) ** 2
    s = s[s > 0]
    if kind == "best-shannon":
        return float(-np.sum(s * np.log(s)))
    return float(np.sum(np.log(s)))


def leaves(wp, level, basis):
    """Paths of the basis' leaves."""
    if basis == "level":
        return [n.path for n in wp.get_level(level, "natural")]
    if basis == "dwt":
        return ["a" * (l - 1) + "d" for l in range(1, level + 1)] + ["a" * level]
    best = {}
    for l in range(level, -1, -1):
        for path in ("".join(p) for p in itertools.product("ad", repeat=l)):
            node = wp[path] if path else wp
            c = cost(node.data, basis)
            if l == level:
                best[path] = (c, [path])
            else:
                ca, cd = best[path + "a"], best[path + "d"]
                children = ca[0] + cd[0]
                best[path] = (c, [path]) if c <= children else (children, ca[1] + cd[1])
    return best[""][1]


def denoise(x, wavelet="db4", level=3, mode="symmetric", soft=True, basis="level", rule="universal",
            noise="finest"):
    n = len(x)
    wp = pywt.WaveletPacket(x, wavelet, mode=mode, maxlevel=level)
    wp.get_level(level, "natural")  # decompose the whole tree
    sigma = mad(wp["d"].data)
    for path in leaves(wp, level, basis):
        node = wp[path] if path else wp
        if path and set(path) != {"a"}:
            c = np.array(node.data)
            s = sigma if noise == "finest" else mad(c)
            if rule == "universal":
                lam = s * math.sqrt(2 * math.log(n))
            elif rule == "minimax":
                lam = s * (0.3936 + 0.1829 * math.log2(n)) if n > 32 else 0.0
            else:
                lam = sure(c, s)
            # Hard keeps |c| > lambda strictly (robodiag-dsp's convention; pywt.threshold's "hard" keeps
            # |c| >= lambda, which differs for SURE, whose threshold is one of the |c|).
            node.data = pywt.threshold(c, lam, "soft") if soft else np.where(np.abs(c) > lam, c, 0.0)
        if len(path) < level:  # make the node a leaf
            del wp[path + "a"]
            del wp[path + "d"]
    y = wp.reconstruct(update=False)
    return np.asarray(y)[:n]


CASES = [
    {},
    {"basis": "dwt", "rule": "minimax", "soft": False},
    {"basis": "level", "rule": "sure", "noise": "per-node"},
    {"basis": "best-shannon", "rule": "universal", "noise": "per-node"},
    {"basis": "best-log-energy", "rule": "minimax", "soft": False},
    {"basis": "dwt", "rule": "sure", "soft": False, "noise": "per-node"},
    {"wavelet": "sym4", "level": 4, "mode": "periodization", "basis": "best-shannon"},
    {"wavelet": "db2", "level": 5, "basis": "level", "rule": "universal", "noise": "per-node", "soft": False},
]


def main():
    x = signal(N)
    out = []
    for case in CASES:
        y = denoise(x, **case)
        w = np.cos(0.7 * np.arange(N) + 0.3)
        out.append({"denoise": case, "energy": float(np.sum(y * y)), "sum": float(np.sum(y)),
                    "wsum": float(np.sum(y * w)), "head": [float(v) for v in y[:16]]})
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "denoise_golden.json")
    with open(path, "w") as f:
        json.dump({"generator": "gen_denoise.py", "pywavelets": pywt.__version__, "n": N, "cases": out}, f,
                  indent=1)


if __name__ == "__main__":
    main()
