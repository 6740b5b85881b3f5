#!/usr/bin/env bash
# The demo log's HTML report, screenshotted in headless Chromium: builds the release binary, runs
# `robodiag report demo/demo.mcap` (the bundled model), and writes a full-page PNG of its index.html
# to reports/demo-report.png (the committed screenshot the README links).
#
# Usage: scripts/report-screenshot.sh [--no-install] [OUT.png]
#   --no-install  never install anything (fail if chromium is missing)
# Install step (Debian/Ubuntu): apt-get installs Debian's `chromium` when it is missing, as root or
# through `sudo -n` (as deploy/cross-aarch64.sh does). The page references nothing outside itself, so
# Chromium runs with the network off.
#
# Environment: ROBODIAG_BIN — the binary (default: built here, release); ROBODIAG_DEMO_LOG (default
# demo/demo.mcap); REPORT_WIDTH (default 1400).
set -euo pipefail

here="$(cd "$(dirname "$0")/.." && pwd)"
cd "$here"
install=1
png=reports/demo-report.png
for a in "$@"; do
  case "$a" in
    --no-install) install=0 ;;
    -*) echo "report-screenshot: unknown option $a (usage: $0 [--no-install] [OUT.png])" >&2; exit 2 ;;
    *) png=$a ;;
  esac
done
die() { echo "report-screenshot: error: $*" >&2; exit 1; }

browser=""
find_browser() {
  for b in chromium chromium-browser; do
    if command -v "$b" >/dev/null; then browser=$b; return 0; fi
  done
  return 1
}
if ! find_browser; then
  [ "$install" = 1 ] || die "chromium is missing and --no-install was given; install: apt-get install chromium"
  command -v apt-get >/dev/null || die "chromium is missing and this is not a Debian/Ubuntu machine (no apt-get); install Chromium by hand"
  if [ "$(id -u)" = 0 ]; then
    as_root=()
  elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
    as_root=(sudo -n)
  else
    die "chromium is missing and installing it needs root: run this as root or with passwordless sudo, or install it first: sudo apt-get install chromium"
  fi
  echo "report-screenshot: installing chromium"
  "${as_root[@]}" apt-get update -qq
  "${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium >/dev/null
  find_browser || die "apt-get ran but chromium is still missing"
fi

bin=${ROBODIAG_BIN:-}
if [ -z "$bin" ]; then
  cargo build --release --quiet -p robodiag-cli
  bin="${CARGO_TARGET_DIR:-target}/release/robodiag"
fi
log=${ROBODIAG_DEMO_LOG:-demo/demo.mcap}
[ -f "$log" ] || die "$log: no demo log (scripts/train-default.sh makes it)"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$bin" report "$log" --out "$work/report" --quiet
page="$work/report/index.html"

# Tall enough for the whole page: its height measured by the same browser at the same width, on a
# copy of the page with one line of script that writes document.documentElement.scrollHeight into the
# title (the report itself has no script).
width=${REPORT_WIDTH:-1400}
sed 's|</body>|<script>document.title = String(document.documentElement.scrollHeight);</script></body>|' \
  "$page" > "$work/report/measure.html"
measured=$("$browser" --headless --no-sandbox --disable-gpu --hide-scrollbars --no-first-run \
  --proxy-server='127.0.0.1:9' --window-size="$width,1000" --dump-dom "file://$work/report/measure.html" 2>/dev/null \
  | grep -o '<title>[0-9]*</title>' | grep -o '[0-9]*' || true)
[ -n "$measured" ] || die "$browser could not measure the page's height"
height=$(( measured + 40 ))
case "$png" in /*) ;; *) png="$here/$png" ;; esac
mkdir -p "$(dirname "$png")"
"$browser" --headless --no-sandbox --disable-gpu --hide-scrollbars --no-first-run \
  --disable-extensions --proxy-server='127.0.0.1:9' --proxy-bypass-list='<-loopback>' \
  --window-size="$width,$height" --screenshot="$png" "file://$page" >/dev/null 2>&1 \
  || die "$browser failed to screenshot $page"
[ -s "$png" ] || die "$browser wrote no $png"
echo "report-screenshot: wrote $png (${width}x${height}) of $log's report"
