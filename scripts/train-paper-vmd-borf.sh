#!/usr/bin/env bash
# Rebuilds models/paper-vmd-borf/ (the second paper's chain: sliding-window Kalman -> VMD a2000 K8 -> MPE
# m3 scales 1-5 of IMF 1-3 on the force channel, backward cloud of the inductance channel -> PCA per
# modality -> random forest and extra trees, each Bayesian-optimized over the paper's ranges -> dynamic
# confidence-weighted voting) from simulated soft-actuator logs: the data are SYNTHETIC (`robodiag
# simulate --kind soft-actuator`, crates/sim/src/soft_actuator.rs; what it models of the paper's rig and
# what not is in models/paper-vmd-borf/TRAINED_WITH.md). The steps are those in TRAINED_WITH.md.
# `--evaluate` also scores the chain the honest way (time split, 10 seeds) and the paper's way (random
# 70/20/10 split, 10 seeds) into out/paper-vmd-borf/seeds.txt (the figures in reports/papers.md).
# ROBODIAG_BIN names a robodiag binary to use instead of building the release one.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-python.sh
if [ -z "${ROBODIAG_BIN:-}" ]; then
    cargo build --release --quiet -p robodiag-cli
    ROBODIAG_BIN=$PWD/target/release/robodiag
fi
BIN=$ROBODIAG_BIN
OUT=out/paper-vmd-borf
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}  # numpy / scikit-learn with one BLAS thread
mkdir -p "$OUT"
set -x
# The paper's four conditions (§4.1): F0 normal, F1 front-end blockage, F2 root-bonding leakage, F3
# middle-bellows rupture. 838 s each gives the paper's 1041 windows per condition (2500 samples, hop 0.8 s
# at 512 Hz). Seed 0 for training; seed 1, another realisation of the same rig, for the replay below.
for f in F0 F1 F2 F3; do
    "$BIN" simulate --kind soft-actuator --fault "$f" --seconds 838 --seed 0 --out "$OUT/train-$f.mcap"
    "$BIN" simulate --kind soft-actuator --fault "$f" --seconds 30 --seed 1 --out "$OUT/test-$f.mcap"
done
"$BIN" features --pipeline models/paper-vmd-borf.toml --input "$OUT/train-F*.mcap" --out "$OUT/features.npy"
# --split time: the first 70 % of every recording trains (its last 20 % gives the reliabilities), the last
# 30 % is held out. PCA per modality (mpe 15 -> 3, cloud 3 -> 3, joined); random forest and extra trees,
# each Bayesian-optimized (30 evaluations, 5 purged time-block folds) over the paper's Table 2 ranges;
# the bundle's fusion is the confidence-weighted vote over one window.
.venv/bin/robodiag-train forest --features "$OUT/features.npy" --out models/paper-vmd-borf --seed 0 \
    --split time --trials 30 --with-extra-trees --pca-per-modality 3 \
    --fusion-rule voting --temporal-window 1 --healthy-class F0_normal
# Replay: the fresh seed-1 logs (no window of them was trained on), one summary per condition.
for f in F0 F1 F2 F3; do
    "$BIN" replay "$OUT/test-$f.mcap" --model models/paper-vmd-borf --summary-json "$OUT/replay-$f.json" --quiet
done
if [ "${1:-}" = "--evaluate" ]; then
    .venv/bin/python scripts/paper-vmd-borf-seeds.py "$OUT/features.npy" --seeds 10 | tee "$OUT/seeds.txt"
fi
