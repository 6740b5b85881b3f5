"""The first paper's chain per window: robodiag (the `paper_dbn_ds` bench) against the Python stack
(PyWavelets + numpy), on the same input windows, single-threaded, interleaved in one run; prints both,
median and p99 per window, and the ratio.

Run from the repository root:

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 \
        .venv/bin/python bench/compare_paper_dbn_ds.py [--rounds 5] [--seconds 1] [--rust-bench PATH]

The Rust side is `cargo bench --bench paper_dbn_ds --no-run` (the bench profile), run with
ROBODIAG_BENCH_COMPARE: it writes its 21 input windows (3 consecutive 1050-sample windows of each of the
bundle's 7 CWRU 12 kHz drive-end recordings, or robodiag-sim's when ../shared/data/cwru is absent), times
features + scaler + DBN + evidence + improved D-S over 3 windows + decision for ROBODIAG_BENCH_SECONDS, and
prints every window's time, its features and fused masses. `--rust-bench` runs a bench binary built elsewhere
(its profile is then the builder's, say which).

The Python chain does the same work per window:
- the pipeline's denoiser (`models/paper-dbn-ds.toml`: db4, level 3, symmetric, best Shannon basis, SURE,
  soft, sigma from the finest detail) is `denoise()` of the golden-vector generator
  crates/features/tests/data/denoise/gen_denoise.py (PyWavelets `WaveletPacket`, the reference the Rust
  denoiser is tested against), imported, not copied;
- the energy entropy of the 128 db4 level-7 nodes (crates/features/tests/data/energy/gen_energy_entropy.py's
  definition): a PyWavelets `WaveletPacket` of the denoised window, each node reconstructed alone (its
  coefficients up the tree by `pywt.idwt` with the sibling absent, cut to each parent's length as
  `WaveletPacket.reconstruct` does — the same numbers as zeroing the other 127 leaves and reconstructing the
  whole tree, 128 times cheaper), p_j = E_j / sum E, e_j = -p_j log2 p_j, frequency order, min-max;
- the bundle's min-max scaler and DBN forward pass in numpy from bundle.json and dbn.json (sigmoid hidden
  layers, max-shifted softmax);
- the evidence m({i}) = r p_i, m(Θ) = 1 - r (r the DBN's reliability), and the improved D-S rule of
  crates/fusion (src/plan.rs `combine_checked`, the paper's eq. 5-7) in numpy over the recording's last 3
  evidences, oldest first: Jousselme distance of each to the mean, support 1 - d, credibility weights, the
  weighted average combined with itself n - 1 times by Dempster's rule; then the bundle's decision rule.

Features and fused masses are checked against the Rust ones first (correctness before timing; the largest
difference is printed). Then, for `--rounds` rounds, the Rust bench binary runs for `--seconds` and the
Python chain for about as long, alternately; medians and p99 are over every timed window of all rounds.
"""

import argparse
import collections
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
import pywt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "crates/features/tests/data/denoise"))
from gen_denoise import denoise as golden_denoise  # noqa: E402

N, PER_RECORDING = 1050, 3
WAVELET, LEVEL, MODE = "db4", 7, "symmetric"


def denoise(x):
    """models/paper-dbn-ds.toml's `denoise` table through the golden generator."""
    return golden_denoise(x, wavelet="db4", level=3, mode="symmetric", soft=True, basis="best-shannon",
                          rule="sure", noise="finest")


def node_energies(y, order="freq"):
    """The energy of each db4 level-7 node reconstructed alone, in `order` ("freq" or "natural")."""
    wp = pywt.WaveletPacket(y, WAVELET, mode=MODE, maxlevel=LEVEL)
    leaves = wp.get_level(LEVEL, order)
    # each level's coefficient length (the parent lengths reconstruct() cuts to); index 0 = the signal
    lengths = [len(y)] + [len(wp["a" * l].data) for l in range(1, LEVEL + 1)]
    e = np.empty(len(leaves))
    for j, node in enumerate(leaves):
        rec, path = node.data, node.path
        for l in range(LEVEL, 0, -1):
            if path[l - 1] == "a":
                rec = pywt.idwt(rec, None, WAVELET, MODE)
            else:
                rec = pywt.idwt(None, rec, WAVELET, MODE)
            rec = rec[: lengths[l - 1]]
        e[j] = float(np.dot(rec, rec))
    return e


def energy_entropy(y):
    e = node_energies(y)
    total = e.sum()
    p = e / total if total > 0 else np.zeros_like(e)
    h = np.zeros_like(p)
    nz = p > 0
    h[nz] = -p[nz] * np.log2(p[nz])
    span = h.max() - h.min()
    return (h - h.min()) / span if span > 0 else np.zeros_like(h)


class Dbn:
    def __init__(self, bundle_dir):
        b = json.loads((bundle_dir / "bundle.json").read_text())
        sc = b["preprocessing"]["scaler"]
        assert sc["kind"] == "min_max" and b["preprocessing"].get("pca_groups") is None
        self.scale, self.min = np.array(sc["scale"]), np.array(sc["min"])
        (entry,) = b["models"]
        self.reliability = float(entry["reliability"])
        d = json.loads((bundle_dir / entry["file"]).read_text())
        self.layers = [(np.array(l["weights"]).reshape(l["n_out"], l["n_in"]), np.array(l["bias"]), l["activation"])
                       for l in d["layers"]]
        self.fusion = b["fusion"]
        assert self.fusion["rule"] == "improved"

    def __call__(self, row):
        h = row * self.scale + self.min
        for w, b, act in self.layers:
            z = w @ h + b
            if act == "sigmoid":
                h = 1.0 / (1.0 + np.exp(-z))
            else:
                z = np.exp(z - z.max())
                h = z / z.sum()
        return h


def jousselme(diff, k):
    """sqrt(0.5 diff' D diff) on [singletons, Θ]: D = I on singletons, 1/k between a singleton and Θ."""
    s, t = diff[:k], diff[k]
    q = np.dot(s, s) + t * t + 2.0 * t * s.sum() / k
    return min(math.sqrt(max(0.5 * q, 0.0)), 1.0)


def dempster(a, b, k):
    out = np.empty(k + 1)
    out[:k] = a[:k] * b[:k] + a[:k] * b[k] + a[k] * b[:k]
    out[k] = a[k] * b[k]
    total = out.sum()
    if total <= 1e-12:
        raise ValueError("total conflict")
    return out / total


def improved(E):
    """crates/fusion's improved rule on dense [singletons, Θ] rows (n x (k + 1))."""
    n, k = E.shape[0], E.shape[1] - 1
    if n == 1:
        return E[0].copy()
    mean = E.mean(axis=0)
    support = np.array([1.0 - jousselme(E[i] - mean, k) for i in range(n)])
    w = support / support.sum() if support.sum() > 0 else np.full(n, 1.0 / n)
    avg = w @ E
    out = avg
    for _ in range(n - 1):
        out = dempster(out, avg, k)
    return out


def decide(m, f):
    k = len(m) - 1
    order = np.argsort(m[:k])
    best, second = m[order[-1]], m[order[-2]]
    return best >= f["min_belief"] and m[k] <= f["max_uncertainty"] and best - second >= f["min_margin"]


class Chain:
    def __init__(self, bundle_dir, n_recordings):
        self.dbn = Dbn(bundle_dir)
        self.histories = [collections.deque(maxlen=self.dbn.fusion["temporal_window"]) for _ in range(n_recordings)]
        self.stages = np.zeros(4)

    def window(self, x, r, split=False):
        t0 = time.perf_counter()
        y = denoise(x)
        t1 = time.perf_counter()
        row = energy_entropy(y)
        t2 = time.perf_counter()
        p = self.dbn(row)
        ev = np.append(self.dbn.reliability * p / p.sum(), 1.0 - self.dbn.reliability)
        self.histories[r].append(ev)
        t3 = time.perf_counter()
        fused = improved(np.array(self.histories[r]))
        decide(fused, self.dbn.fusion)
        if split:
            self.stages += [t1 - t0, t2 - t1, t3 - t2, time.perf_counter() - t3]
        return row, fused


def bench_exe(args):
    if args.rust_bench:
        return args.rust_bench
    out = subprocess.run(["cargo", "bench", "--bench", "paper_dbn_ds", "--no-run",
                          "--message-format=json"], cwd=ROOT, capture_output=True, text=True, check=True)
    for line in out.stdout.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg["target"]["name"] == "paper_dbn_ds" and msg.get("executable"):
            return msg["executable"]
    raise SystemExit("no paper_dbn_ds bench executable")


def run_rust(exe, seconds, inp):
    env = dict(os.environ, ROBODIAG_BENCH_COMPARE=str(inp), ROBODIAG_BENCH_SECONDS=str(seconds))
    out = subprocess.run([exe, "--bench"], env=env, capture_output=True, text=True, check=True).stdout
    m = re.search(r"PAPER_DBN_DS_RUST windows=(\d+) source=(\S+) seconds_per_window=(\S+) cpu_seconds_per_window=(\S+) "
                  r"features=(\S+) denoise=(\S+) models=(\S+) fusion=(\S+)", out)
    if m is None:
        raise SystemExit(f"unexpected bench output:\n{out[:2000]}")
    info = {"windows": int(m.group(1)), "source": m.group(2)}
    for i, key in enumerate(("wall", "cpu", "features", "denoise", "models", "fusion")):
        info[key] = float(m.group(3 + i))
    lines = out.splitlines()
    ns = np.array([int(v) for l in lines if l.startswith("PAPER_DBN_DS_RUST_NS") for v in l.split()[1:]])
    rows = np.array([[float(v) for v in l.split()[1:]] for l in lines if l.startswith("PAPER_DBN_DS_RUST_FEATURES")])
    fused = np.array([[float(v) for v in l.split()[1:]] for l in lines if l.startswith("PAPER_DBN_DS_RUST_FUSED")])
    skip = [l for l in lines if l.startswith("SKIP")]
    return info, ns * 1e-9, rows, fused, skip


def q(a, p):
    return float(np.percentile(a, p))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bundle", default=str(ROOT / "models/paper-dbn-ds"))
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=1.0, help="per round and side")
    ap.add_argument("--rust-bench", default=None)
    args = ap.parse_args()
    exe = bench_exe(args)
    print(f"Rust bench: {exe}")
    with tempfile.TemporaryDirectory() as d:
        inp = Path(d) / "windows.f64"
        info, _, rust_rows, rust_fused, skip = run_rust(exe, 0.2, inp)
        wins = np.fromfile(inp, dtype="<f8").reshape(-1, N)
        for s in skip:
            print(s)
        n_rec = len(wins) // PER_RECORDING
        rec_of = [i // PER_RECORDING for i in range(len(wins))]

        # correctness first: the same features and fused masses from a fresh start
        chain = Chain(Path(args.bundle), n_rec)
        py = [chain.window(w, r) for w, r in zip(wins, rec_of)]
        py_rows, py_fused = np.array([p[0] for p in py]), np.array([p[1] for p in py])
        df, dm = np.abs(py_rows - rust_rows).max(), np.abs(py_fused - rust_fused).max()
        print(f"{len(wins)} windows ({info['source']}, {n_rec} recordings x {PER_RECORDING}): Python vs Rust, "
              f"largest |difference|: features {df:.3e}, fused masses {dm:.3e}")
        if not (df < 1e-9 and dm < 1e-9):
            raise SystemExit("the two chains disagree; not timing")

        # timing, interleaved
        rust_t, py_t, rust_cpu, py_cpu, rust_infos = [], [], [], [], []
        chain.stages[:] = 0.0
        py_n = 0
        for _ in range(args.rounds):
            info, ns, _, _, _ = run_rust(exe, args.seconds, inp)
            rust_t.append(ns)
            rust_cpu.append(info["cpu"])
            rust_infos.append(info)
            t_end = time.perf_counter() + args.seconds
            c0, times = time.process_time(), []
            while time.perf_counter() < t_end:
                for w, r in zip(wins, rec_of):
                    a = time.perf_counter()
                    chain.window(w, r, split=True)
                    times.append(time.perf_counter() - a)
            py_cpu.append((time.process_time() - c0) / len(times))
            py_t.append(np.array(times))
            py_n += len(times)
    rt, pt = np.concatenate(rust_t), np.concatenate(py_t)
    r50, r99, p50, p99 = q(rt, 50), q(rt, 99), q(pt, 50), q(pt, 99)
    rc, pc = float(np.median(rust_cpu)), float(np.median(py_cpu))
    st = {k: float(np.median([i[k] for i in rust_infos])) for k in ("features", "denoise", "models", "fusion")}
    ps = chain.stages / py_n
    print(f"Rust ({Path(exe).name}): {len(rt)} windows, median {1e6 * r50:.1f} us, p99 {1e6 * r99:.1f} us per window "
          f"({N / r50 / 1e6:.2f} M samples/s at the median); CPU {1e6 * rc:.1f} us per window; "
          f"mean split: features {1e6 * st['features']:.1f} us (of which denoise {1e6 * st['denoise']:.1f} us), "
          f"scaler + DBN + evidence {1e6 * st['models']:.2f} us, improved D-S + decision {1e6 * st['fusion']:.2f} us")
    print(f"Python (PyWavelets {pywt.__version__} + numpy {np.__version__}, 1 thread): {len(pt)} windows, "
          f"median {1e3 * p50:.3f} ms, p99 {1e3 * p99:.3f} ms per window; CPU {1e3 * pc:.3f} ms per window; "
          f"mean split: denoise {1e3 * ps[0]:.3f} ms, energy entropy {1e3 * ps[1]:.3f} ms, "
          f"scaler + DBN + evidence {1e3 * ps[2]:.3f} ms, improved D-S + decision {1e3 * ps[3]:.3f} ms")
    print(f"ratio Python / Rust per window: median {p50 / r50:.1f}x, p99 {p99 / r99:.1f}x, CPU {pc / rc:.1f}x "
          f"({args.rounds} interleaved rounds of {args.seconds} s a side)")
    print(f"ratio per stage, means (Python / Rust): denoise {ps[0] / st['denoise']:.1f}x, "
          f"energy entropy {ps[1] / (st['features'] - st['denoise']):.1f}x, "
          f"scaler + DBN + evidence {ps[2] / st['models']:.1f}x, improved D-S + decision {ps[3] / st['fusion']:.1f}x")


if __name__ == "__main__":
    main()
