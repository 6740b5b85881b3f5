"""Rust vs PyWavelets on the same work, measured in one run: a db4 level-3 wavelet packet decomposition
(symmetric mode) of a 1050-sample window plus the energies of its 8 nodes, in float64 and in float32.

Usage (from the repository root):
    .venv/bin/python bench/compare_pywt.py   (from the repository root; CARGO_TARGET_DIR as for cargo)
It runs `cargo bench --bench dsp_stages -- wpt_db4_l3/energies` (short criterion settings; that
filter runs both `wpt_db4_l3/energies` (f64) and `wpt_db4_l3/energies_f32`), reads criterion's estimates.json
(mean), times PyWavelets with timeit (best of 5 repeats) on the same signal x[i] = sin(0.37 i) + 0.1 cos(3.1 i),
once as float64 and once as float32 (PyWavelets computes in float32 for float32 input), checks the energies,
and prints both ratios: f64 vs f64 (the headline) and f32 vs f32. The load average is printed before and after,
since the machine is shared. Pass --no-cargo to reuse the last criterion results.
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

ROOT = Path(__file__).resolve().parents[1]
N = 1050


def pywt_energies(x):
    wp = pywt.WaveletPacket(x, "db4", mode="symmetric", maxlevel=3)
    return [float(np.sum(node.data * node.data)) for node in wp.get_level(3, "natural")]


def pywt_best_ns(x, reps=2000):
    return min(timeit.repeat(lambda: pywt_energies(x), number=reps, repeat=5)) / reps * 1e9


def criterion_mean_ns(target, bench):
    est = json.loads((target / "criterion" / "wpt_db4_l3" / bench / "new" / "estimates.json").read_text())
    return est["mean"]["point_estimate"]


def loadavg():
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def main():
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    print(f"load average before: {loadavg()}")
    if "--no-cargo" not in sys.argv:
        subprocess.run(
            ["cargo", "bench", "--bench", "dsp_stages", "--", "wpt_db4_l3/energies",
             "--warm-up-time", "1", "--measurement-time", "3"],
            cwd=ROOT, check=True)
    rust64 = criterion_mean_ns(target, "energies")
    rust32 = criterion_mean_ns(target, "energies_f32")
    x = np.array([math.sin(0.37 * i) + 0.1 * math.cos(3.1 * i) for i in range(N)])
    x32 = x.astype(np.float32)
    e64 = pywt_energies(x)
    assert abs(sum(e64) / float(np.sum(x * x)) - 1) < 0.05
    wp32 = pywt.WaveletPacket(x32, "db4", mode="symmetric", maxlevel=3)
    assert all(node.data.dtype == np.float32 for node in wp32.get_level(3, "natural")), "pywt left float32"
    e32 = pywt_energies(x32)
    assert all(abs(a - b) <= 1e-4 * abs(b) + 1e-3 for a, b in zip(e32, e64))
    py64 = pywt_best_ns(x)
    py32 = pywt_best_ns(x32)
    print(f"load average after:  {loadavg()}")
    print("db4 level-3 packet decomposition + 8 node energies, 1050 samples, symmetric mode")
    print(f"Rust f64 (criterion mean):        {rust64 / 1e3:8.2f} us")
    print(f"PyWavelets float64 (timeit best): {py64 / 1e3:8.2f} us")
    print(f"speed-up f64 vs f64:              {py64 / rust64:8.1f}x")
    print(f"Rust f32 (criterion mean):        {rust32 / 1e3:8.2f} us")
    print(f"PyWavelets float32 (timeit best): {py32 / 1e3:8.2f} us")
    print(f"speed-up f32 vs f32:              {py32 / rust32:8.1f}x")


if __name__ == "__main__":
    main()
