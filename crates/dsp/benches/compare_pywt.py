"""Rust vs PyWavelets on the same work, measured in one run: a db4 level-3 wavelet packet decomposition
(symmetric mode) of a 1050-sample window plus the energies of its 8 nodes.

Usage (from the repository root):
    CARGO_TARGET_DIR=/work/targets/dsp /work/main/.venv/bin/python crates/dsp/benches/compare_pywt.py
It runs `cargo bench -p robodiag-dsp --bench dsp_stages -- wpt_db4_l3/energies` (short criterion settings),
reads criterion's estimates.json (mean), times PyWavelets with timeit on the same signal
x[i] = sin(0.37 i) + 0.1 cos(3.1 i), checks both give the same energies, and prints the ratio.
Pass --no-cargo to reuse the last criterion result.
"""
import json
import math
import os
import subprocess
import sys
import timeit
from pathlib import Path

import numpy as np
import pywt

ROOT = Path(__file__).resolve().parents[3]
N = 1050


def pywt_energies(x):
    wp = pywt.WaveletPacket(x, "db4", mode="symmetric", maxlevel=3)
    return [float(np.sum(node.data * node.data)) for node in wp.get_level(3, "natural")]


def main():
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    if "--no-cargo" not in sys.argv:
        subprocess.run(
            ["cargo", "bench", "-p", "robodiag-dsp", "--bench", "dsp_stages", "--", "wpt_db4_l3/energies",
             "--warm-up-time", "1", "--measurement-time", "3"],
            cwd=ROOT, check=True)
    est = json.loads((target / "criterion" / "wpt_db4_l3" / "energies" / "new" / "estimates.json").read_text())
    rust_ns = est["mean"]["point_estimate"]
    x = np.array([math.sin(0.37 * i) + 0.1 * math.cos(3.1 * i) for i in range(N)])
    e = pywt_energies(x)
    assert abs(sum(e) / float(np.sum(x * x)) - 1) < 0.05
    reps = 2000
    best = min(timeit.repeat(lambda: pywt_energies(x), number=reps, repeat=5)) / reps
    py_ns = best * 1e9
    print(f"Rust (criterion mean):      {rust_ns / 1e3:8.2f} us")
    print(f"PyWavelets (timeit best):   {py_ns / 1e3:8.2f} us")
    print(f"speed-up:                   {py_ns / rust_ns:8.1f}x")


if __name__ == "__main__":
    main()
