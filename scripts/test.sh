#!/usr/bin/env bash
# Installs everything the tests need (Rust crates, the Python venv with python/ and the reference
# libraries) and runs every test: Rust unit, integration and doc tests, Python tests, fmt, clippy and docs.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TERM_COLOR=${CARGO_TERM_COLOR:-never}

echo "== installing: Python venv (.venv) with robodiag-train and the reference libraries"
bash scripts/setup-python.sh
export ROBODIAG_PYTHON="$PWD/.venv/bin/python"

echo "== installing: Rust crates"
cargo fetch --locked 2>/dev/null || cargo fetch

echo "== format and lints"
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --release -- -D warnings

echo "== Rust tests"
cargo build --workspace --release --bins
cargo test --workspace --release

echo "== Python tests"
export ROBODIAG_BIN="$PWD/target/release/robodiag"
.venv/bin/python -m pytest -q python/tests

echo "== docs"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet

echo "== all tests passed"
