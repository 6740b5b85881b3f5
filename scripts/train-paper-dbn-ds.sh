#!/usr/bin/env bash
# Rebuilds models/paper-dbn-ds/ (the first paper's chain: wavelet-packet denoising -> level-7 energy entropy
# -> DBN 128-100-36-7 -> improved D-S over consecutive windows) from the CWRU recordings in
# ../shared/data/cwru, framed the paper's way: its 7 classes (normal, inner and outer race at three fault
# sizes), one motor load (0 hp, the only load with a normal recording), windows of 1050 samples with hop
# 1050, DE accelerometer only. The steps are those in models/paper-dbn-ds/TRAINED_WITH.md. `--evaluate`
# also scores the chain the honest way (time split, 10 seeds; cross load on all four loads) into
# out/paper-dbn-ds/ (the figures in reports/papers.md).
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${CWRU_DIR:-../shared/data/cwru}
[ -f "$DATA/manifest.json" ] || { echo "train-paper-dbn-ds: no CWRU data at $DATA (set CWRU_DIR)" >&2; exit 2; }
bash scripts/setup-python.sh
cargo build --release --quiet -p robodiag-cli
BIN=$PWD/target/release/robodiag
OUT=out/paper-dbn-ds
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}  # numpy with one BLAS thread: much faster on busy cores
mkdir -p "$OUT"
set -x
"$BIN" import cwru "$DATA" --out "$OUT/cwru7.mcap" --labels normal,inner,outer --loads 0 --channels DE
"$BIN" features --pipeline models/paper-dbn-ds.toml --input "$OUT/cwru7.mcap" --out "$OUT/features.npy"
# --split time: the first 70 % of every recording trains (its last 20 % gives the reliabilities), the last
# 30 % is held out, as the test log below. DBN 128-100-36-7, learning rate 0.05, momentum 0.6, batch 100
# (robodiag-train's defaults are the paper's), improved D-S over 3 windows (the bundle's fusion defaults).
.venv/bin/robodiag-train dbn --features "$OUT/features.npy" --out models/paper-dbn-ds --seed 0 --split time \
    --hidden 100,36 --learning-rate 0.05 --momentum 0.6 --batch-size 100
# The held-out log: the last 30 % of every recording (no window of it was trained on).
"$BIN" import cwru "$DATA" --out "$OUT/cwru7-test.mcap" --labels normal,inner,outer --loads 0 --channels DE --start 0.7
"$BIN" replay "$OUT/cwru7-test.mcap" --model models/paper-dbn-ds --summary-json "$OUT/replay.json" --quiet
if [ "${1:-}" = "--evaluate" ]; then
    # Same load, 10 seeds, through `robodiag replay` (variants dbn, dbn+temporal = the paper's chain, ...).
    ROBODIAG_BIN=$BIN .venv/bin/robodiag-train evaluate --features "$OUT/features.npy" \
        --test-log "$OUT/cwru7-test.mcap" --seeds 10 --trials 4 --out "$OUT/same-load"
    # Cross load: the 7 classes at all four loads (normal exists at 0 hp only); train on one load, test the others.
    "$BIN" import cwru "$DATA" --out "$OUT/cwru7-all.mcap" --labels normal,inner,outer --channels DE
    "$BIN" features --pipeline models/paper-dbn-ds.toml --input "$OUT/cwru7-all.mcap" --out "$OUT/features-all.npy"
    "$BIN" import cwru "$DATA" --out "$OUT/cwru7-all-test.mcap" --labels normal,inner,outer --channels DE --start 0.7
    ROBODIAG_BIN=$BIN .venv/bin/robodiag-train evaluate --features "$OUT/features-all.npy" \
        --test-log "$OUT/cwru7-all-test.mcap" --seeds 1 --trials 4 --cross-load --out "$OUT/cross-load"
    # The paper's own protocol: random 7:3 splits of the windows, ten seeds, DBN alone.
    .venv/bin/python scripts/paper-dbn-ds-random-split.py "$OUT/features.npy" --seeds 10
    # The default bundle on the same held-out recordings (its own 2048-sample windows and 10-class frame).
    "$BIN" replay "$OUT/cwru7-test.mcap" --model models/default --summary-json "$OUT/default-replay.json" --quiet
fi
