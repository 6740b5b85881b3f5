#!/usr/bin/env bash
# Cross-build robodiag for aarch64-unknown-linux-gnu (the controller), then run the engine's tests and one
# replay of the demo log under qemu. Debian/Ubuntu host; needs root for apt-get (or run the apt line
# yourself first). Usage: deploy/cross-aarch64.sh [--no-install] [--release]
set -euo pipefail

here="$(cd "$(dirname "$0")/.." && pwd)"
cd "$here"
install=1
profile=debug
for a in "$@"; do
  case "$a" in
    --no-install) install=0 ;;
    --release) profile=release ;;
    *) echo "unknown argument $a" >&2; exit 2 ;;
  esac
done

target=aarch64-unknown-linux-gnu
if [ "$install" = 1 ]; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq gcc-aarch64-linux-gnu libc6-dev-arm64-cross qemu-user
  rustup target add "$target"
fi

export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CC_aarch64_unknown_linux_gnu=aarch64-linux-gnu-gcc
export AR_aarch64_unknown_linux_gnu=aarch64-linux-gnu-ar
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64 -L /usr/aarch64-linux-gnu"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$here/target}"
flags=()
[ "$profile" = release ] && flags+=(--release)

start=$(date +%s)
cargo build "${flags[@]}" --target "$target" -p robodiag-edge-daemon
# The engine's tests (root package), run under qemu by the runner above.
cargo test "${flags[@]}" --target "$target" -p robodiag
bin="$CARGO_TARGET_DIR/$target/$profile/robodiag"
file "$bin" || true
log="${ROBODIAG_DEMO_LOG:-demo/demo.mcap}"
if [ -f "$log" ] && [ -f models/default/bundle.json ]; then
  qemu-aarch64 -L /usr/aarch64-linux-gnu "$bin" replay "$log" --model models/default -q
else
  echo "no $log or models/default: replaying a synthetic log instead"
  tmp="$(mktemp -d)"
  qemu-aarch64 -L /usr/aarch64-linux-gnu "$bin" simulate --kind bearing --fault inner --out "$tmp/sim.mcap"
  [ -f models/default/bundle.json ] && qemu-aarch64 -L /usr/aarch64-linux-gnu "$bin" replay "$tmp/sim.mcap" --model models/default -q
fi
echo "cross-aarch64: done in $(( $(date +%s) - start )) s"
