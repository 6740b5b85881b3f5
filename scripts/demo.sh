#!/usr/bin/env bash
# The main job on a fresh clone: build robodiag and run it on the bundled demo log.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet -p robodiag-edge-daemon
./target/release/robodiag --help
