"""Golden vectors for robodiag-dsp's VMD (tests/vmd_golden.rs), made by vmdpy 0.2.

Run from the repository root:  .venv/bin/python crates/dsp/tests/data/vmd/gen_vmd.py

Signals are deterministic sums of cosines, stored as generator parameters (amplitude, cycles per window,
phase):  x[i] = sum_j a_j * cos(2*pi*f_j*i/N + phi_j),  i = 0..N-1.  For every case the JSON keeps the
iteration count (rows of vmdpy's `omega`) and the final centre frequencies (cycles per sample); modes (K x N,
float64) are stored as .npy for a subset, and the full omega history for a few.  vmdpy returns modes in its
own order; they are sorted here by final centre frequency (stable), as robodiag does.

"given" init: vmdpy has no such option, so the case runs vmdpy's init=2 under a fixed NumPy seed and stores
the initial frequencies it drew (omega[0], exact) as the given ones.

Robustness of the iteration count: each converged case is re-run with tol*(1-1e-6) and tol*(1+1e-6); a case
whose count changes would sit on the convergence boundary and is rejected.
"""

import json
import os
import sys
import time

import numpy as np
import vmdpy
from vmdpy import VMD

HERE = os.path.dirname(os.path.abspath(__file__))
assert vmdpy.__version__ if hasattr(vmdpy, "__version__") else True


def signal(n, tones):
    i = np.arange(n)
    x = np.zeros(n)
    for a, f, phi in tones:
        x = x + a * np.cos(2 * np.pi * f * i / n + phi)
    return x


def tones_for(rng, n, count):
    """`count` tones at distinct frequencies (cycles per window), decreasing amplitudes, random phases."""
    fmax = n * 0.45
    fs = np.sort(rng.uniform(1.0, fmax, size=count))
    fs = np.round(fs, 3)
    amps = np.round(1.0 / (1.0 + np.arange(count)) * rng.uniform(0.5, 1.0, size=count), 4)
    phis = np.round(rng.uniform(0, 2 * np.pi, size=count), 4)
    return [[float(a), float(f), float(p)] for a, f, p in zip(amps, fs, phis)]


def run(x, alpha, tau, k, dc, init, tol, seed=None):
    if seed is not None:
        np.random.seed(seed)
    return VMD(x, alpha, tau, k, dc, init, tol)


def main():
    rng = np.random.default_rng(20140204)
    cases = []
    # (n, k, init, dc, tau, tol, store_modes, store_history)
    plan = [
        (256, 1, "uniform", 0, 0.0, 1e-7, True, True),
        (256, 2, "zero", 0, 0.0, 1e-7, True, False),
        (256, 3, "given", 0, 0.0, 1e-7, True, False),
        (256, 3, "uniform", 0, 0.0, 1e-30, True, True),  # never converges: hits vmdpy's cap
        (256, 4, "uniform", 1, 0.0, 1e-7, True, False),  # DC mode
        (500, 5, "uniform", 0, 0.1, 1e-7, True, False),  # dual ascent
        (512, 2, "given", 0, 0.0, 1e-6, True, False),
        (512, 5, "zero", 0, 0.0, 1e-7, False, False),
        (512, 8, "uniform", 0, 0.0, 1e-7, True, True),
        (1000, 3, "uniform", 0, 0.0, 1e-7, True, False),
        (1024, 4, "given", 0, 0.0, 1e-7, True, False),
        (1024, 6, "uniform", 1, 0.0, 1e-7, False, False),
        (1024, 7, "zero", 0, 0.0, 1e-7, False, False),
        (1024, 8, "given", 0, 0.0, 1e-7, False, False),
        (1050, 8, "uniform", 0, 0.0, 1e-7, False, False),
        (2048, 1, "zero", 0, 0.0, 1e-7, False, False),
        (2048, 5, "uniform", 0, 0.0, 1e-7, False, False),
        (2048, 8, "uniform", 0, 0.0, 1e-7, True, False),
        (2500, 3, "given", 0, 0.0, 1e-7, False, False),
        (2500, 8, "uniform", 0, 0.0, 1e-7, False, False),
        (2500, 8, "zero", 0, 0.2, 1e-7, False, False),
        (4096, 2, "uniform", 0, 0.0, 1e-7, False, False),
        (4096, 6, "given", 0, 0.0, 1e-7, False, False),
        (4096, 8, "uniform", 0, 0.0, 1e-7, False, False),
        (8192, 4, "zero", 0, 0.0, 1e-7, False, False),
        (8192, 8, "uniform", 0, 0.0, 1e-7, False, False),
    ]
    alpha = 2000.0
    total_t = 0.0
    for idx, (n, k, init, dc, tau, tol, store_modes, store_hist) in enumerate(plan):
        tones = tones_for(rng, n, min(max(k, 1), 5))
        x = signal(n, tones)
        seed = 1000 + idx if init == "given" else None
        code = {"zero": 0, "uniform": 1, "given": 2}[init]
        t0 = time.perf_counter()
        u, _, omega = run(x, alpha, tau, k, dc, code, tol, seed)
        dt = time.perf_counter() - t0
        total_t += dt
        iters = omega.shape[0]
        converged = iters < 499
        robust = True
        if converged:
            for f in (1 - 1e-6, 1 + 1e-6):
                _, _, om2 = run(x, alpha, tau, k, dc, code, tol * f, seed)
                robust &= om2.shape[0] == iters
        if not robust:
            print(f"case {idx}: iteration count on the convergence boundary, skipped", file=sys.stderr)
            continue
        order = np.argsort(omega[-1], kind="stable")
        case = {
            "id": idx,
            "n": n,
            "k": k,
            "alpha": alpha,
            "tau": tau,
            "dc": bool(dc),
            "init": init,
            "tol": tol,
            "tones": tones,
            "iterations": int(iters),
            "converged": bool(converged),
            "omega": [float(w) for w in omega[-1][order]],
        }
        if init == "given":
            case["init_omega"] = [float(w) for w in omega[0]]
        if store_modes:
            name = f"modes_{idx:02d}.npy"
            np.save(os.path.join(HERE, name), np.ascontiguousarray(u[order]))
            case["modes_file"] = name
        if store_hist:
            name = f"history_{idx:02d}.npy"
            np.save(os.path.join(HERE, name), np.ascontiguousarray(omega[:, order]))
            case["history_file"] = name
        cases.append(case)
        print(f"case {idx}: N={n} K={k} init={init} dc={dc} tau={tau} -> {iters} iterations, {dt:.2f} s",
              file=sys.stderr)
    out = {
        "generator": "crates/dsp/tests/data/vmd/gen_vmd.py",
        "reference": "vmdpy 0.2 (vrcarva/vmdpy), numpy " + np.__version__,
        "signal": "x[i] = sum_j a_j cos(2 pi f_j i / N + phi_j), tones = [a_j, f_j, phi_j]",
        "cases": cases,
    }
    with open(os.path.join(HERE, "vmd_golden.json"), "w") as fh:
        json.dump(out, fh, indent=1)
        fh.write("\n")
    print(f"{len(cases)} cases, vmdpy time {total_t:.1f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
