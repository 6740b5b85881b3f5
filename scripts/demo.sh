#!/usr/bin/env bash
# The main job on a fresh clone: build robodiag, start the daemon on its built-in default (the bundled
# model, every sensor that publishes), publish the bundled demo log (held-out CWRU windows) into it over
# iceoryx2 shared memory, print one verdict per window as a JSON line, and stop when the log is done
# (or on Ctrl-C).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet -p robodiag-cli
exec ./target/release/robodiag daemon --demo --print
