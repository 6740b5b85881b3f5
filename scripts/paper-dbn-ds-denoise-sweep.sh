#!/usr/bin/env bash
# The denoising study of reports/papers.md: the paper's pipeline (models/paper-dbn-ds.toml) with each
# denoise table below instead of its own, one DBN each (seed 0, --split time), scored on the held-out test
# windows (report.json) and through `robodiag replay` (DBN + improved D-S over 3 windows). Run after
# scripts/train-paper-dbn-ds.sh (it needs out/paper-dbn-ds/cwru7.mcap and cwru7-test.mcap).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${ROBODIAG_BIN:-$PWD/target/release/robodiag}
OUT=out/paper-dbn-ds/denoise-sweep
mkdir -p "$OUT"
while IFS='|' read -r name table; do
    [ -z "$name" ] && continue
    # The paper's spec with this denoise line (none: no denoise line).
    grep -v '^denoise = ' models/paper-dbn-ds.toml | sed "s/^name = .*/name = \"sweep-$name\"/" > "$OUT/$name.toml"
    [ "$table" != none ] && sed -i "/^kind = \"wpt-energy-entropy\"/a denoise = $table" "$OUT/$name.toml"
    "$BIN" features --pipeline "$OUT/$name.toml" --input out/paper-dbn-ds/cwru7.mcap --out "$OUT/$name.npy" 2>/dev/null
    .venv/bin/robodiag-train dbn --features "$OUT/$name.npy" --out "$OUT/b-$name" --seed 0 --split time > "$OUT/$name.log" 2>&1
    "$BIN" replay out/paper-dbn-ds/cwru7-test.mcap --model "$OUT/b-$name" --summary-json "$OUT/$name.replay.json" --quiet > /dev/null
    python3 - "$name" "$table" "$OUT" <<'PY'
import json, sys
name, table, out = sys.argv[1:4]
r = json.load(open(f"{out}/b-{name}/report.json"))["models"]["dbn"]["accuracy"]
s = json.load(open(f"{out}/{name}.replay.json"))
print(f"| {name} | `{table}` | {100 * r:.1f} % | {100 * s['accuracy']:.1f} % |")
PY
done <<'EOF_TABLES'
none|none
universal|{ method = "wavelet" }
universal-hard|{ method = "wavelet", soft = false }
universal-per-node|{ method = "wavelet", noise = "per-node" }
best-shannon-universal|{ method = "wavelet", basis = "best-shannon" }
best-shannon-universal-per-node|{ method = "wavelet", basis = "best-shannon", noise = "per-node" }
minimax|{ method = "wavelet", rule = "minimax" }
dwt-sure|{ method = "wavelet", basis = "dwt", rule = "sure" }
sure-per-node|{ method = "wavelet", rule = "sure", noise = "per-node" }
best-shannon-sure-per-node|{ method = "wavelet", basis = "best-shannon", rule = "sure", noise = "per-node" }
best-shannon-sure-per-node-hard|{ method = "wavelet", basis = "best-shannon", rule = "sure", noise = "per-node", soft = false }
sure|{ method = "wavelet", rule = "sure" }
sure-level-4|{ method = "wavelet", rule = "sure", level = 4 }
best-shannon-sure-hard|{ method = "wavelet", basis = "best-shannon", rule = "sure", soft = false }
best-shannon-sure|{ method = "wavelet", basis = "best-shannon", rule = "sure" }
EOF_TABLES
