#!/usr/bin/env bash
# Soak: `robodiag daemon` (the bundled model, every sensor that publishes) fed by `robodiag publish` of
# a SOAK_SENSORS-sensor log (default 16) built from demo/demo.mcap's 10 sensors (`robodiag import
# manifest`, sensors cycled under new names), pass after pass, for MINUTES (default 10), with `robodiag
# listen` counting verdicts and their sample-to-verdict latency. Every SOAK_PERIOD seconds (default 5)
# it samples the daemon's RSS (VmRSS), open file descriptors and CPU time from /proc into
# $SOAK_DIR/samples.csv. The verdicts expected are passes x the windows `robodiag replay` makes of the
# log. After the warm-up (the first fifth of the run, at least one sample) it FAILS if
#   - RSS grows by more than SOAK_RSS_SLACK_KB (default 8192 kB) over the largest warm-up sample,
#   - open fds grow by more than SOAK_FD_SLACK (default 2) over the largest warm-up sample,
#   - the daemon dies, a publish pass fails, no verdict arrives, or the daemon's final health disagrees
#     with the publisher (blocks received + refused != blocks that reached it) or counts an overrun,
#   - the daemon made other than the verdicts expected, or the listener received fewer than the daemon made
#     minus those it counted undelivered,
#   - SOAK_P99_MS is set and the sample-to-verdict p99 (from the listener's `latency_us`) exceeds it.
# Latency p50/p99/max are reported twice: exact, from every verdict the listener printed (the
# daemon's `latency_us`: the publisher's send stamp to the verdict's publish), and the daemon's own
# histogram in its final health (`total.latency_us`).
#
#   scripts/soak.sh [MINUTES]
#   ROBODIAG_BIN=target/debug/robodiag SOAK_SPEED=2 scripts/soak.sh 10
#
# ROBODIAG_BIN: the binary (default: `cargo build --release -p robodiag-cli`, then target/release/robodiag).
# SOAK_SPEED: the publisher's multiple of real time (default 10; a debug binary keeps up with about 2).
# SOAK_SENSORS: sensors in the published log (default 16; 1..=64).
# SOAK_DIR: where the logs and samples go (default: a new temp dir, printed).
set -euo pipefail
cd "$(dirname "$0")/.."

minutes=${1:-10}
speed=${SOAK_SPEED:-10}
period=${SOAK_PERIOD:-5}
rss_slack=${SOAK_RSS_SLACK_KB:-8192}
fd_slack=${SOAK_FD_SLACK:-2}
n_sensors=${SOAK_SENSORS:-16}
p99_bound_ms=${SOAK_P99_MS:-}
[[ $n_sensors =~ ^[0-9]+$ ]] && (( n_sensors >= 1 && n_sensors <= 64 )) \
    || { echo "soak: SOAK_SENSORS must be 1..=64, not '$n_sensors'"; exit 2; }
if [[ -z ${ROBODIAG_BIN:-} ]]; then
    cargo build --release --quiet -p robodiag-cli
    ROBODIAG_BIN=target/release/robodiag
fi
bin=$(realpath "$ROBODIAG_BIN")
dir=${SOAK_DIR:-$(mktemp -d -t robodiag-soak-XXXXXX)}
mkdir -p "$dir"
export ROBODIAG_RUNTIME_DIR="$dir/run"
prefix="soak-$$/"
echo "soak: ${minutes} min at ${speed}x, ${n_sensors} sensors, logs and samples in $dir"

# The published log: demo/demo.mcap's sensors cycled to n_sensors, each pass of 10 from its own copy
# of the file (a manifest row per file and stream), renamed sNN_<original>.
demo_sensors=(097_DE 105_DE 118_DE 130_DE 169_DE 185_DE 197_DE 209_DE 222_DE 234_DE)
{
    echo "path,sensor,channel,source"
    for (( i = 0; i < n_sensors; i++ )); do
        copy=$(( i / ${#demo_sensors[@]} ))
        [[ -e "$dir/demo-$copy.mcap" ]] || cp demo/demo.mcap "$dir/demo-$copy.mcap"
        s=${demo_sensors[$(( i % ${#demo_sensors[@]} ))]}
        printf 'demo-%d.mcap,s%02d_%s,DE,/robodiag/samples/%s:DE\n' "$copy" "$i" "$s" "$s"
    done
} >"$dir/manifest.csv"
"$bin" import manifest "$dir/manifest.csv" --out "$dir/soak.mcap" 2>"$dir/import.err" \
    || { cat "$dir/import.err"; echo "soak: FAIL: could not build the ${n_sensors}-sensor log"; exit 1; }
windows_per_pass=$("$bin" replay "$dir/soak.mcap" 2>&1 | sed -n 's/^replay: .* \([0-9][0-9]*\) windows in .*/\1/p')
[[ -n $windows_per_pass ]] || { echo "soak: FAIL: replay of the log gave no window count"; exit 1; }
echo "soak: the log has ${n_sensors} sensors and ${windows_per_pass} windows a pass"

pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
}
trap cleanup EXIT

"$bin" daemon --prefix "$prefix" --health-period 1 >/dev/null 2>"$dir/daemon.err" &
daemon=$!
pids+=("$daemon")
for _ in $(seq 600); do
    grep -q "listening on" "$dir/daemon.err" && break
    kill -0 "$daemon" 2>/dev/null || { cat "$dir/daemon.err"; echo "soak: FAIL: the daemon did not start"; exit 1; }
    sleep 0.1
done
grep -q "listening on" "$dir/daemon.err" || { echo "soak: FAIL: the daemon did not listen within 60 s"; exit 1; }

"$bin" listen --prefix "$prefix" >"$dir/verdicts.jsonl" 2>"$dir/listen.err" &
listener=$!
pids+=("$listener")
# One publisher process per pass of the log (each a new iceoryx2 node, so peer churn is soaked too;
# each restarts its sequences at 0, which the daemon counts as a gap and a reset), until the stop file.
(
    while [[ ! -e "$dir/stop" ]]; do
        "$bin" publish "$dir/soak.mcap" --speed "$speed" --prefix "$prefix" --wait-subscriber 30 \
            >/dev/null 2>>"$dir/publish.err" || { echo "publish failed" >>"$dir/publish.err"; exit 1; }
    done
) &
publisher=$!
pids+=("$publisher")

sample() {
    local rss fds cpu
    rss=$(awk '/^VmRSS:/ {print $2}' "/proc/$daemon/status")
    fds=$(find "/proc/$daemon/fd" -mindepth 1 -maxdepth 1 2>/dev/null | wc -l)
    # utime + stime (fields 14 and 15 of /proc/PID/stat), in clock ticks.
    cpu=$(awk '{print $14 + $15}' "/proc/$daemon/stat")
    echo "$1,$rss,$fds,$cpu"
}

echo "t_s,rss_kb,fds,cpu_ticks" >"$dir/samples.csv"
end=$(( $(date +%s) + minutes * 60 ))
start=$(date +%s)
warmup_end=$(( start + minutes * 60 / 5 ))
while (( $(date +%s) < end )); do
    kill -0 "$daemon" 2>/dev/null || { tail "$dir/daemon.err"; echo "soak: FAIL: the daemon died"; exit 1; }
    kill -0 "$publisher" 2>/dev/null || { tail "$dir/publish.err"; echo "soak: FAIL: a publish pass failed"; exit 1; }
    sample $(( $(date +%s) - start )) >>"$dir/samples.csv"
    sleep "$period"
done
sample $(( $(date +%s) - start )) >>"$dir/samples.csv"

# Let the publisher finish its pass (each pass prints what it sent), then stop the daemon (it drains
# what it received and logs its final health).
touch "$dir/stop"
wait "$publisher" || { echo "soak: FAIL: a publish pass failed"; tail "$dir/publish.err"; exit 1; }
sleep 2
kill -TERM "$daemon"
wait "$daemon" || { echo "soak: FAIL: the daemon exited non-zero"; tail "$dir/daemon.err"; exit 1; }
kill -TERM "$listener" 2>/dev/null || true
wait "$listener" 2>/dev/null || true
pids=()

warm=$(( warmup_end - start ))
read -r warm_rss warm_fds first_rss last_rss last_fds max_rss n <<<"$(awk -F, -v w="$warm" '
    NR > 1 { n++; if (n == 1) first = $2; if ($1 <= w || n == 1) { if ($2 > wr) wr = $2; if ($3 > wf) wf = $3 }
             if ($2 > mx) mx = $2; lr = $2; lf = $3 }
    END { print wr, wf, first, lr, lf, mx, n }' "$dir/samples.csv")"
max_fds=$(awk -F, 'NR > 1 && $3 > m { m = $3 } END { print m }' "$dir/samples.csv")
health=$(grep -o 'final health {.*}' "$dir/daemon.err" | sed 's/^final health //' || true)
sum() { grep -o "$1" "$dir/publish.err" | awk '{ s += $1 } END { print s + 0 }'; }
passes=$(grep -c ' blocks (' "$dir/publish.err" || true)
published=$(sum '[0-9]* blocks (')
unreached=$(sum '[0-9]* reached no subscriber')
verdicts=$(wc -l <"$dir/verdicts.jsonl")
num() { grep -o "\"$1\":[0-9]*" <<<"$health" | head -1 | cut -d: -f2; }
blocks=$(num blocks); bad_blocks=$(num bad_blocks); overruns=$(num overruns)
h_verdicts=$(num verdicts); undelivered=$(num verdicts_undelivered)
expected=$(( passes * windows_per_pass ))
# Exact quantiles over every verdict the listener printed (nearest rank), in µs.
read -r lat_n lat_p50 lat_p99 lat_max <<<"$(grep -o '"latency_us":[0-9.e+-]*' "$dir/verdicts.jsonl" \
    | cut -d: -f2 | sort -g | awk '{ v[NR] = $1 } END {
        if (NR == 0) { print 0, "-", "-", "-"; exit }
        i50 = int(NR * 0.50 + 0.999999); i99 = int(NR * 0.99 + 0.999999)
        print NR, v[i50], v[i99], v[NR] }')"
# The daemon's own histogram since start (the first `latency_us` of the health JSON is `total`'s).
h_lat=$(grep -o '"latency_us":{[^}]*}' <<<"$health" | head -1 | sed 's/"latency_us"://')

cat <<EOF | tee "$dir/result.txt"
soak: ${minutes} min at ${speed}x, ${n} samples every ${period} s, warm-up ${warm} s
  RSS kB: first ${first_rss}, warm-up max ${warm_rss}, max ${max_rss}, last ${last_rss} (bound: warm-up max + ${rss_slack})
  fds: warm-up max ${warm_fds}, max ${max_fds}, last ${last_fds} (bound: warm-up max + ${fd_slack})
  publisher: ${passes} passes, ${published} blocks sent, ${unreached} reached no subscriber
  daemon final health: ${blocks:-?} blocks, ${bad_blocks:-?} refused, ${h_verdicts:-?} verdicts, ${undelivered:-?} undelivered, ${overruns:-?} overruns
  verdicts: ${expected} expected (${passes} passes x ${windows_per_pass} windows), ${h_verdicts:-?} made, ${verdicts} received
  latency sample->verdict, us (listener, ${lat_n} verdicts): p50 ${lat_p50}, p99 ${lat_p99}, max ${lat_max}
  latency, us (daemon's histogram, final health): ${h_lat:-?}
EOF
fail=0
(( max_rss <= warm_rss + rss_slack )) || { echo "soak: FAIL: RSS grew to ${max_rss} kB after the warm-up (max ${warm_rss} kB)"; fail=1; }
(( max_fds <= warm_fds + fd_slack )) || { echo "soak: FAIL: open fds grew to ${max_fds} after the warm-up (max ${warm_fds})"; fail=1; }
(( verdicts > 0 )) || { echo "soak: FAIL: no verdict received"; fail=1; }
[[ -n $health ]] || { echo "soak: FAIL: no final health in the daemon's log"; fail=1; }
if [[ -n $published && -n $blocks ]]; then
    (( blocks + bad_blocks == published - unreached )) \
        || { echo "soak: FAIL: the daemon took $((blocks + bad_blocks)) blocks, the publisher delivered $((published - unreached))"; fail=1; }
fi
(( ${overruns:-0} == 0 )) || { echo "soak: FAIL: ${overruns} overruns (the engine fell behind: lower SOAK_SPEED)"; fail=1; }
(( verdicts + ${undelivered:-0} >= ${h_verdicts:-0} )) \
    || { echo "soak: FAIL: the listener got ${verdicts} of ${h_verdicts} verdicts and only ${undelivered} are counted undelivered"; fail=1; }
# Every block reached the daemon: exactly the expected verdicts; otherwise at most that many.
if (( unreached == 0 )); then
    (( ${h_verdicts:-0} == expected )) \
        || { echo "soak: FAIL: the daemon made ${h_verdicts:-0} verdicts, ${expected} expected"; fail=1; }
else
    (( ${h_verdicts:-0} <= expected )) \
        || { echo "soak: FAIL: the daemon made ${h_verdicts:-0} verdicts, at most ${expected} expected"; fail=1; }
fi
if [[ -n $p99_bound_ms && $lat_p99 != - ]]; then
    awk -v p="$lat_p99" -v b="$p99_bound_ms" 'BEGIN { exit !(p <= b * 1000) }' \
        || { echo "soak: FAIL: p99 latency ${lat_p99} us over SOAK_P99_MS=${p99_bound_ms}"; fail=1; }
fi
(( fail == 0 )) && echo "soak: PASS"
exit "$fail"
