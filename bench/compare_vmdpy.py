"""vmdpy 0.2 against robodiag's VMD on the same input, in one run: N = 2500, K = 8, alpha = 2000, vmdpy's usual
call (tau 0, DC 0, init 1, tol 1e-7).

Run from the repository root:  .venv/bin/python bench/compare_vmdpy.py [--reps R] [--no-build]

It writes the input (five tones plus white noise, seeded) to a temporary .npy, checks that both give the same
iteration count and centre frequencies (correctness before timing), times vmdpy (best and median of R calls)
and the Rust plan (the `vmd` bench's comparison mode: repeated `VmdPlan::process` calls on the same scratch,
for about 2 s in batches of ten), and prints the speed ratio in CPU time (the headline: the machine is
shared, and CPU time excludes time spent waiting for a core; vmdpy's median call against Rust's mean call)
and in wall-clock time of the fastest call (vmdpy) against the fastest batch (Rust), the least disturbed
measurements on a loaded machine. It also prints the f32 plan's numbers on the same input (not the headline).  The Rust bench is built with
`cargo bench --no-run` in the caller's CARGO_TARGET_DIR.
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np
from vmdpy import VMD

N, K, ALPHA = 2500, 8, 2000.0


def signal():
    rng = np.random.default_rng(2500)
    i = np.arange(N)
    tones = [(1.0, 0.011), (0.6, 0.047), (0.35, 0.093), (0.2, 0.17), (0.1, 0.31)]
    x = sum(a * np.cos(2 * np.pi * f * i) for a, f in tones)
    return x + 0.2 * rng.standard_normal(N)


def bench_binary(root, build):
    cmd = ["cargo", "bench", "--bench", "vmd", "--no-run", "--message-format=json"]
    if not build:
        cmd.append("--offline")
    out = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=True).stdout
    for line in out.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg["target"]["name"] == "vmd" and msg.get("executable"):
            return msg["executable"]
    sys.exit("could not find the vmd bench executable in cargo's output")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=5, help="vmdpy calls to time")
    ap.add_argument("--no-build", action="store_true", help="do not rebuild the bench")
    args = ap.parse_args()
    root = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
    exe = bench_binary(root, not args.no_build)
    x = signal()
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "x.npy")
        np.save(path, x)
        # vmdpy, timed.
        wall, cpu = [], []
        for _ in range(args.reps):
            w0, c0 = time.perf_counter(), time.process_time()
            u, _, omega = VMD(x, ALPHA, 0.0, K, 0, 1, 1e-7)
            wall.append(time.perf_counter() - w0)
            cpu.append(time.process_time() - c0)
        py_iters = omega.shape[0]
        py_omega = np.sort(omega[-1])
        # Rust, timed by the bench binary in comparison mode.
        env = dict(os.environ, VMD_BENCH_INPUT=path)
        res = subprocess.run([exe], env=env, capture_output=True, text=True, check=True).stdout
    line = next(l for l in res.splitlines() if l.startswith("VMD_RUST"))
    fields = dict(kv.split("=", 1) for kv in line.split()[1:])
    rs_iters = int(fields["iterations"])
    rs_omega = np.array([float(v) for v in fields["omega"].split(",")])
    rs_wall = float(fields["seconds_per_call"])
    rs_cpu = float(fields["cpu_seconds_per_call"])
    dw = float(np.max(np.abs(rs_omega - py_omega)))
    print(f"input: N={N} K={K} alpha={ALPHA}, five tones + white noise (seed 2500)")
    print(f"iterations: vmdpy {py_iters}, robodiag {rs_iters}; max |d omega| = {dw:.2e} cycles/sample")
    if rs_iters != py_iters or dw > 1e-9:
        sys.exit("MISMATCH: results differ, timing is meaningless")
    py_wall_best, py_wall_med = min(wall), float(np.median(wall))
    py_cpu_med = float(np.median(cpu))
    print(f"vmdpy    : wall best {py_wall_best*1e3:9.2f} ms, median {py_wall_med*1e3:9.2f} ms; cpu median {py_cpu_med*1e3:9.2f} ms ({args.reps} calls)")
    rs_best = float(fields["best_seconds_per_call"])
    print(f"robodiag : wall mean {rs_wall*1e3:9.3f} ms, best batch {rs_best*1e3:9.3f} ms; "
          f"cpu mean {rs_cpu*1e3:9.3f} ms ({fields['reps']} calls)")
    rs_cpu32 = float(fields["f32_cpu_seconds_per_call"])
    rs_best32 = float(fields["f32_best_seconds_per_call"])
    print(f"robodiag f32: wall best batch {rs_best32*1e3:9.3f} ms, cpu mean {rs_cpu32*1e3:9.3f} ms "
          f"({fields['f32_iterations']} iterations); {py_cpu_med/rs_cpu32:.1f}x vmdpy cpu (not the headline)")
    print(f"speed-up : cpu {py_cpu_med/rs_cpu:7.1f}x (median/mean, goal >= 100x); "
          f"wall {py_wall_best/rs_best:7.1f}x (best/best batch)")
    print(f"load average: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
