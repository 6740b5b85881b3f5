#!/usr/bin/env bash
# Regenerates reports/generalization.md (leave one condition out on the shared CWRU data; see
# scripts/generalization.py). About 20-40 min on 2 cores with the default 20 optimization trials.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-python.sh
cargo build --release --quiet -p robodiag-cli
exec .venv/bin/python scripts/generalization.py "$@"
