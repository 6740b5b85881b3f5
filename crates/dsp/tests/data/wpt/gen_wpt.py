"""Golden vectors for robodiag-dsp's wavelet packet transform, from PyWavelets 1.9 `WaveletPacket`.

Run from the repository root: .venv/bin/python crates/dsp/tests/data/wpt/gen_wpt.py   (writes wpt_golden.json beside it)

Inputs are not stored: `signal(n, seed)` below is reproduced bit-for-bit by the Rust test (an integer LCG
plus one sine), so each case is (wavelet, mode, n, level, seed).

Per case we store, for every level-L node (natural order): its energy and a weighted sum
sum_k c[k] * cos(0.7 k + 0.3) (a checksum that sees order and sign), and energy, sum and weighted sum for two
"reconstructed nodes" (the node alone, all other level-L nodes zeroed, `reconstruct(update=False)` after
`get_level`). Small cases (n <= 64) also store every node and every reconstructed node in full.
The sweep covers all 24 wavelets x 6 modes, levels 1-7, odd and even n from 16 to 4096.
"""
import os
import json
import math

import numpy as np
import pywt

WAVELETS = [f"db{i}" for i in range(1, 11)] + [f"sym{i}" for i in range(2, 11)] + [f"coif{i}" for i in range(1, 6)]
MODES = ["symmetric", "periodization", "zero", "constant", "reflect", "periodic"]
NS = [16, 17, 31, 33, 64, 97, 128, 255, 300, 512, 777, 1024, 1050, 2047, 3001, 4096]
MASK64 = (1 << 64) - 1


def signal(n, seed):
    """LCG (Knuth MMIX constants) uniform in [-0.5, 0.5) plus 0.5 sin(0.05 (seed + 1) i)."""
    state = (seed * 0x9E3779B97F4A7C15 + 1) & MASK64
    out = np.empty(n)
    for i in range(n):
        state = (state * 6364136223846793005 + 1442695040888963407) & MASK64
        u = (state >> 11) / float(1 << 53) - 0.5
        out[i] = u + 0.5 * math.sin(0.05 * (seed + 1) * i)
    return out


def weights(m):
    return np.cos(0.7 * np.arange(m) + 0.3)


def checks(v):
    v = np.asarray(v, dtype=float)
    return float(np.sum(v * v)), float(np.sum(v)), float(np.sum(v * weights(len(v))))


def max_level(n, f):
    return pywt.dwt_max_level(n, f)


def rec_node(x, w, mode, level, k):
    wp = pywt.WaveletPacket(x, w, mode=mode, maxlevel=level)
    nodes = wp.get_level(level, "natural")
    for j, node in enumerate(nodes):
        if j != k:
            node.data = np.zeros_like(node.data)
    return wp.reconstruct(update=False)


def case(w, mode, n, level, seed):
    x = signal(n, seed)
    wp = pywt.WaveletPacket(x, w, mode=mode, maxlevel=level)
    nodes = wp.get_level(level, "natural")
    paths = [node.path for node in nodes]
    c = {"wavelet": w, "mode": mode, "n": n, "level": level, "seed": seed, "node_len": len(nodes[0].data)}
    e, _, ws = zip(*(checks(node.data) for node in nodes))
    c["energy"], c["wsum"] = list(e), list(ws)
    c["freq_paths"] = [node.path for node in wp.get_level(level, "freq")]
    assert paths == ["".join("ad"[(i >> (level - 1 - b)) & 1] for b in range(level)) for i in range(len(paths))]
    ks = sorted({0, (seed * 7 + 3) % len(nodes)})
    c["rec_nodes"] = ks
    recs = {k: rec_node(x, w, mode, level, k) for k in ks}
    r = [checks(recs[k]) for k in ks]
    c["rec_energy"], c["rec_sum"], c["rec_wsum"] = [list(t) for t in zip(*r)]
    full = wp.reconstruct(update=False)
    c["full_rec_maxerr"] = float(np.max(np.abs(full - x)))
    if n <= 64:
        c["nodes"] = [list(map(float, node.data)) for node in nodes]
        c["rec_all"] = [list(map(float, rec_node(x, w, mode, level, k))) for k in range(len(nodes))]
    return c


def main():
    cases = []
    seen_levels, seen_n = set(), set()
    idx = 0
    for w in WAVELETS:
        f = pywt.Wavelet(w).dec_len
        for mode in MODES:
            want = 1 + idx % 7
            cands = [n for n in NS if max_level(n, f) >= want]
            while not cands:
                want -= 1
                cands = [n for n in NS if max_level(n, f) >= want]
            n = cands[(idx // 7 + idx) % len(cands)]
            cases.append(case(w, mode, n, want, idx))
            seen_levels.add(want)
            seen_n.add(n)
            idx += 1
    # Edges explicitly: the shortest signal (16) at its deepest level, the longest (4096) at level 7, and a
    # small odd signal with full outputs, for every mode.
    for mode in MODES:
        for w, n, level in [("db1", 16, 4), ("db2", 16, 2), ("db4", 4096, 7), ("sym5", 19, 1), ("coif1", 33, 2),
                            ("db3", 63, 3), ("db4", 1050, 3)]:
            assert level <= max_level(n, pywt.Wavelet(w).dec_len), (w, n, level)
            cases.append(case(w, mode, n, level, idx))
            seen_levels.add(level)
            seen_n.add(n)
            idx += 1
    assert seen_levels == set(range(1, 8)), seen_levels
    print("levels", sorted(seen_levels), "lengths", sorted(seen_n), "cases", len(cases))
    with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "wpt_golden.json"), "w") as fh:
        json.dump({"generator": "gen_wpt.py", "pywt": pywt.__version__, "cases": cases}, fh, separators=(",", ":"))


if __name__ == "__main__":
    main()
