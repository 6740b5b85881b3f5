"""`robodiag replay`'s per-class precision, recall and F1 equal scikit-learn's classification_report on the
same verdicts (the demo log: held-out windows of all ten CWRU classes)."""

import json
import subprocess
from pathlib import Path

from sklearn.metrics import classification_report

from conftest import REPO


def test_replay_class_report_equals_scikit_learns(robodiag_bin, tmp_path: Path) -> None:
    verdicts, summary = tmp_path / "v.jsonl", tmp_path / "s.json"
    subprocess.run([robodiag_bin, "replay", str(REPO / "demo" / "demo.mcap"), "-q", "--out", str(verdicts),
                    "--summary-json", str(summary)], check=True, stdout=subprocess.DEVNULL)
    rows = [json.loads(line) for line in verdicts.read_text().splitlines()]
    rows = [r for r in rows if r.get("label")]
    y_true = [r["label"] for r in rows]
    y_pred = [r["class"] for r in rows]
    assert len(rows) > 50
    report = json.loads(summary.read_text())["class_report"]
    # robodiag's classes: the labels and the decided verdicts (`undecided` is a miss, not a class).
    labels = sorted(set(y_true) | (set(y_pred) - {"undecided"}))
    want = classification_report(y_true, y_pred, labels=labels, zero_division=0, output_dict=True)
    assert sorted(report["classes"]) == labels
    for c in labels:
        for k in ("precision", "recall", "f1"):
            assert abs(report["classes"][c][k] - want[c][k if k != "f1" else "f1-score"]) < 1e-12, (c, k)
        assert report["classes"][c]["support"] == want[c]["support"]
    for ours, theirs in (("macro_avg", "macro avg"), ("weighted_avg", "weighted avg")):
        for k in ("precision", "recall", "f1"):
            assert abs(report[ours][k] - want[theirs][k if k != "f1" else "f1-score"]) < 1e-12, (ours, k)
