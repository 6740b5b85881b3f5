#!/usr/bin/env bash
# The main job on a fresh clone: build robodiag and run the bundled model over the bundled demo log
# (held-out CWRU windows), printing one verdict per window as a JSON line, then the summary.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet -p robodiag-edge-daemon
exec ./target/release/robodiag replay demo/demo.mcap --model models/default --print
