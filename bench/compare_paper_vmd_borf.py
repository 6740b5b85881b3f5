"""The second paper's chain per window: robodiag (the `paper_vmd_borf` bench) against the Python stack
(numpy Kalman, vmdpy 0.2, antropy 0.2.3, scikit-learn), on the same input windows, single-threaded, in one
run; prints both and the ratio.

Run from the repository root, after scripts/train-paper-vmd-borf.sh (the bundle and its features):

    OMP_NUM_THREADS=1 .venv/bin/python bench/compare_paper_vmd_borf.py \
        [--features out/paper-vmd-borf/features.npy] [--reps 5] [--rust-bench PATH]

The Rust side is `cargo bench --bench paper_vmd_borf --no-run` (the bench profile),
run with ROBODIAG_BENCH_COMPARE: it writes the 4 input windows (one per simulated condition, 2 channels ×
2500 samples), times features + models + voting for ROBODIAG_BENCH_SECONDS and prints its features and every
window's time. After the CPU-time comparison, `--reps` interleaved rounds (the Rust bench for `--seconds`,
then the Python chain on the 4 windows) give the median and p99 wall time per window of both and their
ratio. `--rust-bench` runs a bench binary built elsewhere (its profile is then the builder's, say which).

`--robodiag-bin BIN` times a robodiag binary instead of the bench: BIN simulates one 60 s log per condition
(seed 3), `BIN features --pipeline models/paper-vmd-borf.toml` makes their features (the child's CPU time
per window: MCAP decoding + features; the models' share is microseconds, see the bench), and the Python
chain runs on the same windows, decoded from the logs (robodiag.samples.v1, crates/io/src/log/mod.rs).

The Python chain does the same work per window: the same sliding-window Kalman filter on both channels
(crates/dsp/src/kalman.rs's constant-level filter and noise estimate, ported to a Python loop), vmdpy's
VMD (alpha 2000, K 8, tau 0, DC 0, init 1, tol 1e-7) of the force, antropy's permutation entropy (order 3,
delay 1, normalized) of the coarse-grained three lowest-frequency modes at scales 1..5, the backward cloud
of the inductance (numpy), the bundle's per-modality PCA (numpy, from bundle.json), then scikit-learn's
RandomForestClassifier and ExtraTreesClassifier (`n_jobs=1`, the bundle's hyper-parameters, fitted on the
training features) `predict_proba` of the row, and the confidence-weighted vote. The features are checked
against the Rust ones first (correctness before timing).
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from antropy import perm_entropy
from vmdpy import VMD

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))
from robodiag_train.data import load_features  # noqa: E402
from robodiag_train.forest import make_forest  # noqa: E402

N, CH = 2500, 2


def kalman(x):
    """crates/dsp/src/kalman.rs, constant level, noise estimated from the window."""
    d = np.diff(x)
    sigma = np.median(np.abs(d)) / (0.6745 * np.sqrt(2.0))
    r = max(sigma * sigma, 1e-30)
    q = max(np.var(d) - 2.0 * r, 0.01 * r)
    out = np.empty_like(x)
    s, p = x[0], r
    for i, z in enumerate(x):
        if i > 0:
            p = p + q
        k = p / (p + r)
        s = s + k * (z - s)
        p = (1.0 - k) * p
        out[i] = s
    return out


def coarse(x, s):
    n = len(x) // s
    return x[: n * s].reshape(n, s).mean(axis=1)


def cloud(x):
    ex = x.mean()
    en = np.sqrt(np.pi / 2.0) * np.abs(x - ex).mean()
    s2 = x.var(ddof=1)
    return [ex, en, np.sqrt(max(s2 - en * en, 0.0))]


def features(win):
    force, ind = kalman(win[0]), kalman(win[1])
    u, _, omega = VMD(force, 2000.0, 0.0, 8, 0, 1, 1e-7)
    order = np.argsort(omega[-1])[:3]
    row = [perm_entropy(coarse(u[m], s), order=3, delay=1, normalize=True) for m in order for s in range(1, 6)]
    return np.array(row + cloud(ind))


def vote(P, r):
    k = P.shape[1]
    c = np.clip((k * P.max(axis=1) - 1.0) / (k - 1.0), 0.0, 1.0)
    w = r * c
    if w.sum() <= 0:
        w = r if r.sum() > 0 else np.ones_like(r)
    return (w[:, None] * P).sum(axis=0) / w.sum()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--features", default=str(ROOT / "out/paper-vmd-borf/features.npy"))
    ap.add_argument("--bundle", default=str(ROOT / "models/paper-vmd-borf"))
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--rust-bench", default=None)
    ap.add_argument("--seconds", type=float, default=1.0, help="Rust bench time per interleaved round")
    ap.add_argument("--robodiag-bin", default=None)
    ap.add_argument("--py-windows", type=int, default=8,
                    help="--robodiag-bin: windows the Python chain runs (evenly spaced; vmdpy is slow)")
    args = ap.parse_args()
    bundle = json.loads((Path(args.bundle) / "bundle.json").read_text())
    if args.robodiag_bin:
        return via_binary(args, bundle)

    exe = args.rust_bench
    if exe is None:
        out = subprocess.run(["cargo", "bench", "--bench", "paper_vmd_borf", "--no-run",
                              "--message-format=json"], cwd=ROOT, capture_output=True, text=True, check=True)
        for line in out.stdout.splitlines():
            msg = json.loads(line)
            if msg.get("reason") == "compiler-artifact" and msg["target"]["name"] == "paper_vmd_borf" and msg.get("executable"):
                exe = msg["executable"]
    with tempfile.TemporaryDirectory() as d:
        inp = Path(d) / "windows.f64"
        rust = run_rust(exe, inp, 1.0)
        wins = np.fromfile(inp, dtype="<f8").reshape(-1, CH, N)
        chain = python_chain(args, bundle)
        report(args, chain, wins, rust["rows"], rust["cpu"], f"bench {Path(exe).name}",
               f"{1e3 * rust['wall']:.3f} ms wall; features {1e3 * rust['feat']:.3f} ms, "
               f"models + voting {1e3 * rust['models']:.4f} ms")
        interleaved(args, chain, wins, exe, inp)


def run_rust(exe, inp, seconds):
    """One run of the bench binary's comparison mode."""
    env = dict(os.environ, ROBODIAG_BENCH_COMPARE=str(inp), ROBODIAG_BENCH_SECONDS=str(seconds))
    out = subprocess.run([exe, "--bench"], env=env, capture_output=True, text=True, check=True).stdout
    m = re.search(r"PAPER_VMD_BORF_RUST windows=(\d+) seconds_per_window=(\S+) cpu_seconds_per_window=(\S+) "
                  r"features_seconds_per_window=(\S+) models_seconds_per_window=(\S+)", out)
    wall, cpu, feat, models = (float(m.group(i)) for i in range(2, 6))
    lines = out.splitlines()
    rows = np.array([[float(v) for v in l.split()[1:]] for l in lines if l.startswith("PAPER_VMD_BORF_RUST_FEATURES")])
    ns = np.array([int(v) for l in lines if l.startswith("PAPER_VMD_BORF_RUST_NS") for v in l.split()[1:]])
    return {"wall": wall, "cpu": cpu, "feat": feat, "models": models, "rows": rows, "seconds": ns * 1e-9}


def interleaved(args, chain, wins, exe, inp):
    """--reps rounds, each: the Rust bench for --seconds, then the Python chain on every window; median and
    p99 per window over all rounds."""
    rust_t, py_t = [], []
    for _ in range(args.reps):
        rust_t.append(run_rust(exe, inp, args.seconds)["seconds"])
        for w in wins:
            t0 = time.perf_counter()
            chain(w)
            py_t.append(time.perf_counter() - t0)
    rt, pt = np.concatenate(rust_t), np.array(py_t)
    r50, r99, p50, p99 = (float(np.percentile(a, q)) for a in (rt, pt) for q in (50, 99))
    print(f"interleaved, {args.reps} rounds: Rust {len(rt)} windows, median {1e3 * r50:.3f} ms, p99 {1e3 * r99:.3f} ms "
          f"per window; Python {len(pt)} windows, median {1e3 * p50:.1f} ms, p99 {1e3 * p99:.1f} ms per window; "
          f"ratio Python / Rust: median {p50 / r50:.1f}x, p99 {p99 / r99:.1f}x")


def python_chain(args, bundle):
    """The Python chain of one window (features, PCA, forests, vote), models fitted as the docs say."""
    feats = load_features(args.features)
    labelled = np.array([c is not None for c in feats.labels])
    X = np.asarray(feats.X, dtype=np.float64)[labelled]
    y = np.array([bundle["classes"].index(c) for c in feats.labels if c is not None])
    groups = bundle["preprocessing"]["pca_groups"]

    def pca(row):
        return np.concatenate([(row[g["features"]] - g["mean"]) @ np.asarray(g["components"]).T for g in groups])

    Z = np.vstack([pca(r) for r in X])
    models = []
    for entry in bundle["models"]:
        est = make_forest(entry["kind"], entry["params"], 0)
        est.set_params(n_jobs=1)
        models.append(est.fit(Z, y))
    rel = np.array([e["reliability"] for e in bundle["models"]])

    def chain(win):
        row = features(win)
        z = pca(row)[None, :]
        P = np.vstack([mdl.predict_proba(z)[0] for mdl in models])
        return row, vote(P, rel)

    return chain


def report(args, chain, wins, rust_rows, rust_cpu, rust_name, rust_more):
    py_rows = np.array([chain(w)[0] for w in wins])
    diff = np.abs(py_rows - rust_rows)
    print(f"features, Python vs Rust on {len(wins)} windows: max |diff| MPE {diff[:, :15].max():.3e}, "
          f"cloud {diff[:, 15:].max():.3e}")
    walls, cpus = [], []
    for _ in range(args.reps):
        t0, c0 = time.perf_counter(), time.process_time()
        for w in wins:
            chain(w)
        walls.append((time.perf_counter() - t0) / len(wins))
        cpus.append((time.process_time() - c0) / len(wins))
    t0 = time.process_time()
    for w in wins:
        features(w)
    py_feat = (time.process_time() - t0) / len(wins)
    py_cpu, py_wall = float(np.median(cpus)), float(min(walls))
    print(f"Rust ({rust_name}): {1e3 * rust_cpu:.3f} ms CPU per window ({rust_more})")
    print(f"Python (numpy Kalman + vmdpy + antropy + scikit-learn, 1 thread): {1e3 * py_cpu:.3f} ms CPU per window "
          f"(median of {args.reps}; fastest wall {1e3 * py_wall:.3f} ms; features alone {1e3 * py_feat:.3f} ms)")
    print(f"ratio Python / Rust, CPU time per window: {py_cpu / rust_cpu:.1f}x")


def read_log(path):
    """The (force, inductance) samples of a one-sensor robodiag log, float64, shape (2, n)."""
    import struct

    from mcap.reader import make_reader

    chunks = []
    with open(path, "rb") as f:
        for _, channel, msg in make_reader(f).iter_messages():
            if channel.message_encoding != "robodiag.samples.v1":
                continue
            b = msg.data
            frames, nch, slen = struct.unpack_from("<IHH", b, 32)
            off = 40 + slen
            for _ in range(nch):
                (ln,) = struct.unpack_from("<H", b, off)
                off += 2 + ln
            off += (-off) % 4
            chunks.append((struct.unpack_from("<Q", b, 24)[0],
                           np.frombuffer(b, dtype="<f4", count=frames * nch, offset=off).reshape(frames, nch)))
    chunks.sort(key=lambda c: c[0])
    return np.vstack([c[1] for c in chunks]).astype(np.float64).T


def via_binary(args, bundle):
    import resource

    bin_ = args.robodiag_bin
    toml = str(ROOT / "models/paper-vmd-borf.toml")
    wins, rust_rows, cpu, n = [], [], 0.0, 0
    with tempfile.TemporaryDirectory() as d:
        for fault in ("F0", "F1", "F2", "F3"):
            log = f"{d}/{fault}.mcap"
            subprocess.run([bin_, "simulate", "--kind", "soft-actuator", "--fault", fault, "--seconds", "60",
                            "--seed", "3", "--out", log], check=True, capture_output=True)
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run([bin_, "features", "--pipeline", toml, "--input", log, "--out", f"{d}/{fault}.npy"],
                           check=True, capture_output=True)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu += (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
            F = np.load(f"{d}/{fault}.npy")
            side = json.loads(Path(f"{d}/{fault}.json").read_text())
            x = read_log(log)
            for row, r in zip(F, side["rows"]):
                start = r["window"] * 410
                wins.append(x[:, start:start + N])
                rust_rows.append(row)
            n += len(F)
    rust_cpu = cpu / n
    pick = np.linspace(0, n - 1, min(args.py_windows, n)).round().astype(int)
    chain = python_chain(args, bundle)
    report(args, chain, np.array(wins)[pick], np.array(rust_rows)[pick], rust_cpu, f"{Path(bin_).name} features, {n} windows",
           "MCAP decoding + features; process start-up included")


if __name__ == "__main__":
    main()
