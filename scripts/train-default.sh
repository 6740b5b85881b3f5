#!/usr/bin/env bash
# Rebuilds the bundled model (models/default/) and the demo log (demo/demo.mcap) from the CWRU recordings
# in ../shared/data/cwru, with the commands recorded in models/default/TRAINED_WITH.md. Takes a few
# minutes on 2 cores. `--evaluate` also writes reports/accuracy.md (much longer: 10 seeds + cross load).
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${CWRU_DIR:-../shared/data/cwru}
[ -f "$DATA/manifest.json" ] || { echo "train-default: no CWRU data at $DATA (set CWRU_DIR)" >&2; exit 2; }
bash scripts/setup-python.sh
cargo build --release --quiet -p robodiag-cli
BIN=$PWD/target/release/robodiag
OUT=out/train
mkdir -p "$OUT" demo
set -x
"$BIN" import cwru "$DATA" --out "$OUT/cwru.mcap" --channels DE,FE
"$BIN" features --pipeline models/cwru-bearing.toml --input "$OUT/cwru.mcap" --out "$OUT/cwru-features.npy"
# --split time: the demo log and the evaluation's test log are the last 30 % of every recording, so the bundle
# must train on the first 70 % of each (a group or recording split would train on whole recordings).
.venv/bin/robodiag-train bundle --features "$OUT/cwru-features.npy" --out models/default --trials 20 --seed 0 --split time
# The demo log: one second of the held-out last 30 % of each 0 hp recording (all ten classes), DE only.
"$BIN" import cwru "$DATA" --out demo/demo.mcap --loads 0 --channels DE --start 0.7 --duration 1
if [ "${1:-}" = "--evaluate" ]; then
    "$BIN" import cwru "$DATA" --out "$OUT/cwru-test.mcap" --channels DE,FE --start 0.7
    ROBODIAG_BIN=$BIN .venv/bin/robodiag-train evaluate --features "$OUT/cwru-features.npy" \
        --test-log "$OUT/cwru-test.mcap" --seeds 10 --trials 12 --cross-load --unseen --out reports
fi
