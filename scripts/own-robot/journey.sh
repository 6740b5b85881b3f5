#!/usr/bin/env bash
# The README's "Your own robot" guide, end to end, on ROS 2 bags it makes itself: from bags to a
# trained bundle to a replay scored on a machine the training never saw. CI runs it (scripts/test.sh).
#
#   bash scripts/own-robot/journey.sh [WORK_DIR]
#
# Environment: ROBODIAG_BIN (default target/release/robodiag), ROBODIAG_PYTHON (default .venv/bin/python,
# with robodiag-train and mcap-ros2-support installed by scripts/setup-python.sh).
#
# Stand-ins for a user's recordings: three machines (m1, m2, m3, each at its own shaft speed), each
# recorded healthy and with an inner-race, an outer-race and a ball defect, by `robodiag simulate` at
# 10 kHz, rewritten as `sensor_msgs/msg/Imu` bags (the vibration in linear_acceleration.z, integer-ns
# stamps) with the official mcap_ros2 writer, as `ros2 bag record /imu/data` would give them.
set -euo pipefail
cd "$(dirname "$0")/../.."
robodiag=${ROBODIAG_BIN:-$PWD/target/release/robodiag}
py=${ROBODIAG_PYTHON:-$PWD/.venv/bin/python}
train=("$py" -m robodiag_train.cli)
work=${1:-$(mktemp -d)}
# A work dir of an earlier run (it carries the marker) starts afresh; any other must be new or empty.
if [ -f "$work/.robodiag-journey" ]; then
    rm -rf "$work"
elif [ -d "$work" ] && [ -n "$(ls -A "$work")" ]; then
    echo "journey: $work is not empty" >&2
    exit 2
fi
mkdir -p "$work/bags"
touch "$work/.robodiag-journey"
step() { echo "== $1"; }

step "1. recordings: 3 machines x {normal, inner, outer, ball}, as ROS 2 Imu bags"
seed=0
for m in 1 2 3; do
    rpm=$((1500 + 150 * m))
    for fault in normal inner outer ball; do
        seed=$((seed + 1))
        "$robodiag" simulate --kind bearing --fault "$fault" --seconds 3 --fs 10000 --rpm "$rpm" \
            --seed "$seed" --out "$work/sim-m$m-$fault.mcap" >/dev/null 2>&1
        "$py" scripts/own-robot/sim_to_ros2.py "$work/sim-m$m-$fault.mcap" "$work/bags/m$m-$fault.mcap" &
    done
done
wait

step "2. a manifest: one row per bag, its class and its machine (the group)"
{
    echo "path,sensor,source,class,group,rpm"
    for m in 1 2 3; do
        for fault in normal inner outer ball; do
            echo "bags/m$m-$fault.mcap,m$m,/imu/data:linear_acceleration.z,$fault,machine$m,$((1500 + 150 * m))"
        done
    done
} >"$work/manifest.csv"
cat "$work/manifest.csv"

step "3. robodiag import manifest: one labelled log (each machine one sensor, its bags labelled segments)"
"$robodiag" import manifest "$work/manifest.csv" --out "$work/labelled.mcap"

step "4. robodiag features: the generic-vibration pipeline, at the data's own rate"
"$robodiag" features --pipeline generic-vibration --input "$work/labelled.mcap" --out "$work/F.npy" --quiet

step "5. robodiag-train: a random forest, split by machine (train, validation and test machines apart)"
"${train[@]}" forest --features "$work/F.npy" --out "$work/bundle" --split group --trials 4 --seed 0

step "6. robodiag replay: the test machine scored, windows the forest was fitted on reported apart"
"$robodiag" replay "$work/labelled.mcap" --model "$work/bundle" --summary-json "$work/summary.json" -q \
    | tee "$work/replay.txt"

step "7. the same bundle on a raw bag of the test machine, channels mapped by name"
test_machine=$("$py" -c "import json,sys; t=json.load(open(sys.argv[1]))['split']['units']['test']; print(t[0])" \
    "$work/bundle/report.json" 2>/dev/null || echo machine3)
m=${test_machine#machine}
"$robodiag" replay "$work/bags/m$m-outer.mcap" --model "$work/bundle" \
    --channel-map vibration=linear_acceleration.z -q >"$work/raw-bag.txt"
head -n 4 "$work/raw-bag.txt"

"$py" - "$work/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
acc = s.get("accuracy")
seen = s.get("seen_in_training", {})
print(f"held-out accuracy {acc}, fitted-on windows reported apart: {seen.get('windows', 0)}")
if acc is None or acc < 0.5:  # chance is 0.25; the note reports the figure
    sys.exit(f"journey: held-out accuracy {acc} below 0.5")
if not seen.get("windows"):
    sys.exit("journey: replay did not report the windows the bundle was fitted on")
PY
echo "journey: done ($work)"
