#!/usr/bin/env bash
# Installs everything the tests need (the Rust crates at the locked versions, the declared MSRV toolchain,
# the Python venv with python/ and the reference libraries) and runs every test: fmt, clippy, the Rust
# unit, integration and doc tests once with debug assertions and overflow checks on (profile `ci`), the
# benches' self-check and the per-window instruction-count gate (bench/icount), the loom models of the ring, Miri on the ring, the MSRV build, the Python tests, the README's "Your own robot" journey and the
# docs.
#
# Stage costs on the 2-core development VM (clean target dir) are in the README ("Tests").
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TERM_COLOR=${CARGO_TERM_COLOR:-never}
target_dir=${CARGO_TARGET_DIR:-$PWD/target}
stage() { echo "== $1 ($(date -u +%H:%M:%S))"; }

stage "installing: Python venv (.venv) with robodiag-train and the reference libraries"
bash scripts/setup-python.sh
export ROBODIAG_PYTHON="$PWD/.venv/bin/python"

stage "installing: Rust crates at the versions in Cargo.lock (fails when the lockfile is out of date)"
cargo fetch --locked

msrv=$(sed -n 's/^rust-version = "\(.*\)"/\1/p' Cargo.toml | head -n 1)
stage "installing: the MSRV toolchain $msrv"
rustup toolchain install "$msrv" --profile minimal --no-self-update

stage "format and lints"
cargo fmt --all -- --check
# The dev profile: the dependencies' metadata it checks is the one `cargo doc` reads below (no second pass).
cargo clippy --workspace --all-targets --locked -- -D warnings

stage "Rust tests, profile ci (opt-level 1 with debug assertions and overflow checks)"
cargo build --workspace --profile ci --bins --locked
cargo test --workspace --profile ci --locked

stage "benches: compare's self-check (every stage once; clippy --all-targets type-checks every bench) and the per-window instruction count"
# One bench binary in profile ci (the dependencies are built by now); its self-check runs every stage once.
cargo test --workspace --profile ci --locked --bench compare
if ! command -v valgrind >/dev/null; then
    echo "installing: valgrind (for bench/icount)"
    if [ "$(id -u)" = 0 ]; then as_root=(); else as_root=(sudo -n); fi
    "${as_root[@]}" apt-get update -qq
    "${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends valgrind >/dev/null
fi
# Fails when the default bundle's engine costs more than 2 % more instructions per window than bench/icount.json.
.venv/bin/python bench/icount --profile ci --check

stage "loom models of the SPSC ring (its own target dir: --cfg loom changes every crate)"
RUSTFLAGS="--cfg loom" LOOM_MAX_PREEMPTIONS=2 CARGO_TARGET_DIR="$target_dir/loom" \
    cargo test --locked --release -p robodiag-ring --test loom_ring

stage "Miri on the ring's unsafe code (the nightly toolchain with miri; its own target dir: Miri builds every crate anew)"
# Only the install may be skipped (a nightly without miri happens); a Miri finding fails the run.
if rustup toolchain install nightly --profile minimal --component miri,rust-src --no-self-update; then
    CARGO_TARGET_DIR="$target_dir/miri" cargo +nightly miri test --locked -p robodiag-ring
else
    echo "SKIPPED: the nightly toolchain with miri and rust-src did not install here"
fi

stage "MSRV: the workspace's libraries and binaries (but the zenoh bridge) build with Rust $msrv (tests and benches run on stable)"
# The network bridge is left out: its MSRV is the zenoh crate's, which it follows.
CARGO_TARGET_DIR="$target_dir/msrv" cargo "+$msrv" check --workspace --exclude robodiag-bridge --lib --bins --locked

stage "Python tests"
# The profile-ci binary: optimised (opt-level 1; the same floats as release), with the checks on.
export ROBODIAG_BIN="$target_dir/ci/robodiag"
.venv/bin/python -m pytest -q python/tests

stage "the README's \"Your own robot\" journey on ROS 2 bags it makes (scripts/own-robot/journey.sh)"
bash scripts/own-robot/journey.sh "$target_dir/own-robot-journey"

stage "docs"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet --locked

stage "all tests passed"
