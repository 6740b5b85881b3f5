#!/usr/bin/env bash
# Cross-build robodiag for aarch64-unknown-linux-gnu (the controller), run the engine's tests
# (`cargo test -p robodiag`) and one replay of the demo log under qemu, and check that the aarch64
# replay's verdicts equal the x86_64 replay's (apart from the measured latency field): a cross-platform
# determinism check — bit-identical lines, or else identical sensors/windows/times/classes/rules and
# every float within a relative 1e-9 (the difference is printed).
#
# Usage: deploy/cross-aarch64.sh [--no-install] [--release | --debug]
#   --no-install  never install anything (fail if the toolchain is missing)
#   --debug       build and test the debug profile (the default: the cheapest check for CI)
#   --release     build and test the release profile (the controller build)
# Measured on the 2-core VM (deploy/README.md, "Cross-building for aarch64"): debug compiles in ~45 %
# less time and its qemu runs take 35 s instead of 25 s, so debug is the cheaper CI check.
#
# Install step (Debian/Ubuntu): apt-get installs gcc-aarch64-linux-gnu, libc6-dev-arm64-cross and
# qemu-user when they are missing, as root or through `sudo -n`; `rustup target add` adds the Rust
# target. Nothing is installed when everything is already there.
#
# Environment: CARGO_TARGET_DIR (default target/) — the cross build uses its own directory
# $CARGO_TARGET_DIR/cross-aarch64, so it never clobbers the host build; ROBODIAG_BIN — the x86_64
# binary to compare against (default: built here, release, in $CARGO_TARGET_DIR);
# ROBODIAG_DEMO_LOG (default demo/demo.mcap).
set -euo pipefail

here="$(cd "$(dirname "$0")/.." && pwd)"
cd "$here"
install=1
profile=debug
for a in "$@"; do
  case "$a" in
    --no-install) install=0 ;;
    --release) profile=release ;;
    --debug) profile=debug ;;
    *) echo "cross-aarch64: unknown argument $a (usage: $0 [--no-install] [--release|--debug])" >&2; exit 2 ;;
  esac
done

target=aarch64-unknown-linux-gnu
sysroot=/usr/aarch64-linux-gnu
apt_pkgs=(gcc-aarch64-linux-gnu libc6-dev-arm64-cross qemu-user)
die() { echo "cross-aarch64: error: $*" >&2; exit 1; }
t0=$(date +%s)
phase_start=$t0
phase() { local now; now=$(date +%s); echo "cross-aarch64: $1 took $((now - phase_start)) s"; phase_start=$now; }

have_tools() {
  command -v aarch64-linux-gnu-gcc >/dev/null && command -v qemu-aarch64 >/dev/null \
    && [ -e "$sysroot/lib/ld-linux-aarch64.so.1" ]
}
have_rust_target() {
  [ -d "$(rustc --print sysroot)/lib/rustlib/$target/lib" ]
}

if ! have_tools; then
  [ "$install" = 1 ] || die "the aarch64 toolchain is missing and --no-install was given; install: apt-get install ${apt_pkgs[*]}"
  command -v apt-get >/dev/null || die "the aarch64 toolchain is missing and this is not a Debian/Ubuntu machine (no apt-get); install a cross gcc for aarch64-linux-gnu, its libc and qemu-user by hand"
  if [ "$(id -u)" = 0 ]; then
    as_root=()
  elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
    as_root=(sudo -n)
  else
    die "the aarch64 toolchain is missing and installing it needs root: run this as root or with passwordless sudo, or install it first: sudo apt-get install ${apt_pkgs[*]}"
  fi
  echo "cross-aarch64: installing ${apt_pkgs[*]}"
  "${as_root[@]}" apt-get update -qq
  "${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${apt_pkgs[@]}" >/dev/null
  have_tools || die "apt-get ran but aarch64-linux-gnu-gcc, qemu-aarch64 or $sysroot is still missing"
fi
if ! have_rust_target; then
  [ "$install" = 1 ] || die "the Rust target $target is missing and --no-install was given; run: rustup target add $target"
  command -v rustup >/dev/null || die "the Rust target $target is missing and there is no rustup to add it"
  rustup target add "$target" >/dev/null || die "rustup target add $target failed"
fi
phase "the toolchain check/install"

export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CC_aarch64_unknown_linux_gnu=aarch64-linux-gnu-gcc   # zstd-sys and lz4-sys (mcap) build C code
export AR_aarch64_unknown_linux_gnu=aarch64-linux-gnu-ar
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64 -L $sysroot"
export IOX2_LOG_LEVEL=${IOX2_LOG_LEVEL:-Error}
host_target_dir="${CARGO_TARGET_DIR:-$here/target}"
cross_target_dir="$host_target_dir/cross-aarch64"
flags=()
[ "$profile" = release ] && flags+=(--release)

log="${ROBODIAG_DEMO_LOG:-demo/demo.mcap}"
bundle=models/default
[ -f "$log" ] || die "no demo log $log"
[ -f "$bundle/bundle.json" ] || die "no model bundle $bundle/bundle.json"

# The x86_64 reference replay.
host_bin="${ROBODIAG_BIN:-}"
if [ -z "$host_bin" ]; then
  CARGO_TARGET_DIR="$host_target_dir" cargo build --release -p robodiag-cli
  host_bin="$host_target_dir/release/robodiag"
  phase "the x86_64 build"
fi
[ -x "$host_bin" ] || die "no x86_64 binary at $host_bin"

CARGO_TARGET_DIR="$cross_target_dir" cargo build "${flags[@]}" --target "$target" -p robodiag-cli
phase "the aarch64 build of robodiag ($profile)"
CARGO_TARGET_DIR="$cross_target_dir" cargo test "${flags[@]}" --target "$target" -p robodiag --no-run
phase "the aarch64 build of the engine's tests ($profile)"
# The engine's tests (root package), run under qemu by the runner above.
CARGO_TARGET_DIR="$cross_target_dir" cargo test "${flags[@]}" --target "$target" -p robodiag
phase "the engine's tests under qemu ($profile)"

bin="$cross_target_dir/$target/$profile/robodiag"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
qemu-aarch64 -L "$sysroot" "$bin" replay "$log" --model "$bundle" -q --out "$tmp/aarch64.jsonl" >/dev/null
phase "one replay of $log under qemu"
"$host_bin" replay "$log" --model "$bundle" -q --out "$tmp/x86_64.jsonl" >/dev/null
strip_latency() { sed -E 's/"latency_us":[^,}]*,?//' "$1"; }
n=$(wc -l <"$tmp/x86_64.jsonl")
[ "$n" -gt 0 ] || die "the x86_64 replay of $log wrote no verdicts"
if diff -q <(strip_latency "$tmp/x86_64.jsonl") <(strip_latency "$tmp/aarch64.jsonl") >/dev/null; then
  echo "cross-aarch64: the $n verdicts of $log are bit-identical on aarch64 (qemu) and x86_64 (apart from latency_us)"
else
  # Not bit-identical (libm and SIMD paths differ between the architectures in the last bits): the
  # structure (sensors, windows, times, classes, rules) must be identical and every float within a
  # relative 1e-9.
  py="${ROBODIAG_PYTHON:-python3}"
  command -v "$py" >/dev/null || die "the verdicts are not bit-identical and there is no $py to compare them field by field"
  "$py" - "$tmp/x86_64.jsonl" "$tmp/aarch64.jsonl" <<'PY' || die "the aarch64 verdicts of $log differ from the x86_64 ones (above)"
import json, sys
def load(p):
    return [json.loads(line) for line in open(p) if line.strip()]
a, b = load(sys.argv[1]), load(sys.argv[2])
rel_tol, abs_tol = 1e-9, 1e-15
if len(a) != len(b):
    sys.exit(f"{len(a)} verdicts on x86_64, {len(b)} on aarch64")
worst, n_floats, bad = 0.0, 0, []
def walk(x, y, path):
    global worst, n_floats
    if isinstance(x, dict) and isinstance(y, dict):
        if set(x) != set(y):
            bad.append(f"{path}: keys {sorted(x)} vs {sorted(y)}")
            return
        for k in x:
            if k != "latency_us":
                walk(x[k], y[k], f"{path}.{k}")
    elif isinstance(x, float) or isinstance(y, float):
        d = abs(x - y)
        if d:
            n_floats += 1
            worst = max(worst, d / max(abs(x), abs(y)))
        if d > rel_tol * max(abs(x), abs(y)) + abs_tol:
            bad.append(f"{path}: x86_64 {x!r}, aarch64 {y!r}")
    elif x != y:
        bad.append(f"{path}: x86_64 {x!r}, aarch64 {y!r}")
for i, (x, y) in enumerate(zip(a, b)):
    walk(x, y, f"verdict {i}")
if bad:
    print("\n".join(bad[:8]), file=sys.stderr)
    sys.exit(f"{len(bad)} fields differ beyond a relative {rel_tol:g}")
print(f"cross-aarch64: the {len(a)} verdicts agree: sensors, windows, times, classes and rules identical; "
      f"{n_floats} floats differ in the last bits (largest relative difference {worst:.1e}, tolerance {rel_tol:g})")
PY
fi
echo "cross-aarch64: done in $(( $(date +%s) - t0 )) s ($profile)"
