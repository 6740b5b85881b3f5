"""``robodiag-train evaluate``: accuracy of bundles through the Rust inference path, honestly split.

Everything is scored by the ``robodiag`` binary: bundles are trained here, but every prediction comes from
``robodiag replay`` (the streaming engine: features, models, D-S fusion, decision) on a held-out log, so the
numbers are the ones a deployment gets. Undecided verdicts count as errors.

Protocol (DESIGN.md, "Honest evaluation"):

* **same load** — every recording is split in time: bundles train on windows that end in the first 70 %
  of each recording (``robodiag-train``'s time split, ``split="time"`` in every training here, since the
  test log holds the last 30 % of every recording) and are scored on ``--test-log``, which holds only the
  last 30 % (``robodiag import cwru --start 0.7``). Mean ± std over ``--seeds`` training seeds; the
  forest's Bayesian search runs once (seed 0) and its parameters are reused for the other seeds.
* **cross load** — train on one motor load (plus the only normal recording, 0 hp), score the nine fault
  classes of each other load (all 12 pairs); normal is reported apart.
* **unseen faults** (``--unseen``) — train without one fault type (inner, ball, outer) or one fault size
  (0.007, 0.014, 0.021 in), then replay the held-out windows of the left-out classes: how many land on
  ``normal`` (the costly miss), on the right fault type, or on ``undecided``; with the bundle's healthy
  baseline and without it.

Variants scored per bundle (each a ``robodiag replay`` with a config):
``dbn`` (DBN, one window), ``dbn+temporal`` (DBN, improved D-S over the last 3 windows),
``dbn+temporal+channels`` (also DE + FE of one recording), ``forest`` (random forest, one window),
``fused`` (both models, 3 windows, DE + FE, the bundle's own rule — the default bundle's behaviour) and
``fused (Dempster)`` (the same evidence combined by Dempster's rule).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .data import load_features
from .train import train_bundle

VARIANTS = {
    "dbn": {"models": ["dbn"], "temporal_window": 1, "across_group": False},
    "dbn+temporal": {"models": ["dbn"], "rule": "improved", "temporal_window": 3, "across_group": False},
    "dbn+temporal+channels": {"models": ["dbn"], "rule": "improved", "temporal_window": 3, "across_group": True},
    "forest": {"models": ["random_forest"], "temporal_window": 1, "across_group": False},
    "fused": {"temporal_window": 3, "across_group": True},
    "fused (Dempster)": {"rule": "dempster", "temporal_window": 3, "across_group": True},
}


def find_binary() -> str:
    env = os.environ.get("ROBODIAG_BIN")
    if env:
        return env
    root = Path(__file__).resolve().parents[2]
    for p in (root / "target/release/robodiag", root / "target/debug/robodiag"):
        if p.exists():
            return str(p)
    raise SystemExit("robodiag-train: error: no robodiag binary (set ROBODIAG_BIN or cargo build --release)")


def write_config(path: Path, bundle: Path, variant: dict):
    lines = ["[default_sensor]", f'bundle = "{bundle}"', 'group = "{prefix}"', "", "[fusion]"]
    if "models" in variant:
        lines.append("models = [" + ", ".join(f'"{m}"' for m in variant["models"]) + "]")
    if "rule" in variant:
        lines.append(f'rule = "{variant["rule"]}"')
    if "healthy_baseline" in variant:
        lines.append(f"healthy_baseline = {'true' if variant['healthy_baseline'] else 'false'}")
    lines.append(f"temporal_window = {variant['temporal_window']}")
    lines.append(f"across_group = {'true' if variant['across_group'] else 'false'}")
    path.write_text("\n".join(lines) + "\n")


def replay(binary: str, log: Path, config: Path, sensors=None) -> dict:
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
        summary_path = f.name
    cmd = [binary, "replay", str(log), "--config", str(config), "--quiet", "--summary-json", summary_path]
    if sensors:
        cmd += ["--sensors", ",".join(sensors)]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    with open(summary_path) as f:
        out = json.load(f)
    os.unlink(summary_path)
    return out


def subset_features(src_npy: Path, keep: np.ndarray, dst_npy: Path):
    """A features file with only the rows in ``keep`` (rows are copied, never recomputed)."""
    X = np.load(src_npy)
    side = json.loads(src_npy.with_suffix(".json").read_text())
    side["rows"] = [r for r, k in zip(side["rows"], keep) if k]
    np.save(dst_npy, X[keep])
    dst_npy.with_suffix(".json").write_text(json.dumps(side))


def score(binary, bundle, log, work, sensors=None) -> dict:
    out = {}
    for name, variant in VARIANTS.items():
        cfg = work / (name.replace("+", "_").replace(" ", "_").replace("(", "").replace(")", "") + ".toml")
        write_config(cfg, bundle, variant)
        s = replay(binary, log, cfg, sensors)
        out[name] = s
    return out


UNSEEN = [("type", "inner"), ("type", "ball"), ("type", "outer"),
          ("size", "0.007"), ("size", "0.014"), ("size", "0.021")]


def _left_out(cls: str, kind: str, value: str) -> bool:
    if cls == "normal":
        return False
    fault, size = cls.split("_", 1)
    return (fault if kind == "type" else size) == value


def unseen_study(binary, feats_path: Path, feats, test_log: Path, work: Path, forest_params, log) -> list:
    """Leave-one-fault-type-out and leave-one-size-out: where do the windows of a class the bundle has
    never seen land? Returns one entry per study and baseline setting."""
    out = []
    for kind, value in UNSEEN:
        labels = [(r.get("label") or {}).get("class") for r in feats.rows]
        keep = np.array([c is not None and not _left_out(c, kind, value) for c in labels])
        held = sorted({r["sensor"] for r, c in zip(feats.rows, labels) if c and _left_out(c, kind, value)})
        sub = work / f"unseen-{kind}-{value}.npy"
        subset_features(feats_path, keep, sub)
        bdir = work / f"unseen-{kind}-{value}"
        log(f"[evaluate] unseen {kind} {value}: training without it")
        train_bundle(sub, bdir, ["dbn", "random_forest"], trials=1, seed=0, forest_params=forest_params,
                     split="time", log=log)
        for baseline in (True, False):
            cfg = work / f"unseen-{'on' if baseline else 'off'}.toml"
            write_config(cfg, bdir, dict(VARIANTS["fused"], healthy_baseline=baseline))
            s = replay(binary, test_log, cfg, held)
            n = sum(c["count"] for c in s["confusion"])
            normal = sum(c["count"] for c in s["confusion"] if c["verdict"] == "normal")
            undecided = sum(c["count"] for c in s["confusion"] if c["verdict"] == "undecided")
            right_type = sum(c["count"] for c in s["confusion"]
                             if c["verdict"] not in ("normal", "undecided")
                             and c["verdict"].split("_")[0] == c["label"].split("_")[0])
            out.append({"kind": kind, "value": value, "baseline": baseline, "windows": n, "normal": normal,
                        "undecided": undecided, "right_type": right_type, "confusion": s["confusion"]})
    return out


def mean_std(xs):
    a = np.array([x for x in xs if x is not None], dtype=float)
    return (float(a.mean()), float(a.std())) if a.size else (float("nan"), float("nan"))


def run(args) -> int:
    binary = find_binary()
    feats_path = Path(args.features)
    feats = load_features(feats_path)
    test_log = Path(args.test_log)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="robodiag-eval-"))
    log = lambda m: print(m, file=sys.stderr)  # noqa: E731
    results = {"same_load": [], "cross_load": [], "commands": {}}
    t0 = time.time()
    forest_params = None
    for seed in range(args.seeds):
        bdir = work / f"same-{seed}"
        log(f"[evaluate] same load, seed {seed}: training")
        trained = train_bundle(feats_path, bdir, ["dbn", "random_forest"], trials=args.trials, seed=seed,
                               forest_params=forest_params, split="time", log=log)
        if forest_params is None:
            forest_params = {"random_forest": trained["bundle"]["models"][1]["params"]}
        results["same_load"].append({"seed": seed, "scores": score(binary, bdir, test_log, work)})
    loads = sorted({r["label"]["load_hp"] for r in feats.rows if r.get("label") and r["label"]["class"] != "normal"})
    sensors_by_load = {}
    for r in feats.rows:
        lab = r.get("label") or {}
        if lab.get("class") and lab["class"] != "normal":
            sensors_by_load.setdefault(lab["load_hp"], set()).add(r["sensor"])
    normal_sensors = sorted({r["sensor"] for r in feats.rows if (r.get("label") or {}).get("class") == "normal"})
    for L in loads if args.cross_load else []:
        keep = np.array([(r.get("label") or {}).get("class") == "normal" or (r.get("label") or {}).get("load_hp") == L
                         for r in feats.rows])
        sub = work / f"train-load{L}.npy"
        subset_features(feats_path, keep, sub)
        bdir = work / f"cross-{L}"
        log(f"[evaluate] cross load: training on load {L}")
        train_bundle(sub, bdir, ["dbn", "random_forest"], trials=args.trials, seed=0,
                     forest_params=forest_params, split="time", log=log)
        for L2 in loads:
            if L2 == L:
                continue
            sc = score(binary, bdir, test_log, work, sorted(sensors_by_load[L2]))
            results["cross_load"].append({"train": L, "test": L2, "scores": sc})
        if normal_sensors:
            results["cross_load"].append({"train": L, "test": "normal",
                                          "scores": score(binary, bdir, test_log, work, normal_sensors)})
    if getattr(args, "unseen", False):
        results["unseen"] = unseen_study(binary, feats_path, feats, test_log, work, forest_params, log)
    results["elapsed_s"] = time.time() - t0
    (out_dir / "accuracy.json").write_text(json.dumps(results, indent=1))
    write_markdown(results, out_dir / "accuracy.md", args)
    shutil.rmtree(work, ignore_errors=True)
    return 0


def pct(m, s=None):
    return f"{100 * m:.2f} %" if s is None else f"{100 * m:.2f} ± {100 * s:.2f} %"


def write_markdown(results, path: Path, args):
    lines = ["# Accuracy through the Rust inference path", "",
             "Produced by `robodiag-train evaluate` (see `python/robodiag_train/evaluate.py` for the protocol);",
             f"command: `robodiag-train evaluate --features {args.features} --test-log {args.test_log} "
             f"--seeds {args.seeds} --trials {args.trials}{' --cross-load' if args.cross_load else ''}"
             f"{' --unseen' if getattr(args, 'unseen', False) else ''} --out {args.out}`.",
             "Data: CWRU Bearing Data Center, 12 kHz drive-end faults + the 0 hp normal baseline (48 kHz, "
             "decimated by the engine). Undecided verdicts count as errors.", ""]
    if results["same_load"]:
        lines += [f"## Same load, split in time (mean ± std over {len(results['same_load'])} seeds)", "",
                  "| variant | accuracy | fault type | undecided | windows |", "|---|---|---|---|---|"]
        for v in VARIANTS:
            acc = mean_std([r["scores"][v]["accuracy"] for r in results["same_load"]])
            ft = mean_std([r["scores"][v]["fault_type_accuracy"] for r in results["same_load"]])
            und = np.mean([r["scores"][v]["undecided"] / max(1, r["scores"][v]["windows"]) for r in results["same_load"]])
            win = results["same_load"][0]["scores"][v]["windows"]
            lines.append(f"| {v} | {pct(*acc)} | {pct(*ft)} | {100 * und:.2f} % | {win} |")
        lines.append("")
    if results["cross_load"]:
        lines += ["## Cross load: train on one load, score the nine fault classes of another", "",
                  "| variant | mean of 12 pairs | worst pair | fault windows called normal | normal (0 hp) accuracy, mean over training loads |",
                  "|---|---|---|---|---|"]
        for v in VARIANTS:
            pairs = [r for r in results["cross_load"] if r["test"] != "normal"]
            accs = [r["scores"][v]["accuracy"] for r in pairs]
            missed = sum(c["count"] for r in pairs for c in r["scores"][v]["confusion"] if c["verdict"] == "normal")
            total = sum(c["count"] for r in pairs for c in r["scores"][v]["confusion"])
            norm = [r["scores"][v]["accuracy"] for r in results["cross_load"] if r["test"] == "normal"]
            lines.append(f"| {v} | {pct(np.mean(accs))} | {pct(np.min(accs))} | {missed} of {total} | "
                         f"{pct(np.mean(norm)) if norm else '-'} |")
        lines += ["", "Per pair (fused):", "", "| train load | test load | accuracy | fault type |", "|---|---|---|---|"]
        for r in results["cross_load"]:
            s = r["scores"]["fused"]
            lines.append(f"| {r['train']} | {r['test']} | {pct(s['accuracy'])} | {pct(s['fault_type_accuracy'])} |")
        lines.append("")
    if results["same_load"]:
        seven = ["normal", "inner_0.007", "inner_0.014", "inner_0.021", "outer_0.007", "outer_0.014", "outer_0.021"]
        lines += ["## The first paper's 7 classes (normal, inner and outer race at three sizes)", "",
                  "Windows of those seven classes, scored by the same 10-class bundles (mean ± std over the seeds),",
                  "beside the first paper's Table 2 (97.96 % test accuracy, its own 7-class data set):", "",
                  "| variant | accuracy on the 7 classes |", "|---|---|"]
        for v in VARIANTS:
            accs = [subset_accuracy(r["scores"][v]["confusion"], seven) for r in results["same_load"]]
            lines.append(f"| {v} | {pct(*mean_std(accs))} |")
        lines.append("")
        png = path.parent / "confusion_same_load_fused.png"
        confusion_figure(results["same_load"][0]["scores"]["fused"]["confusion"], "same load, fused (seed 0)", png)
        lines += [f"![same-load confusion]({png.name})", ""]
    if results["cross_load"]:
        pooled = [c for r in results["cross_load"] for c in r["scores"]["fused"]["confusion"]]
        png = path.parent / "confusion_cross_load_fused.png"
        confusion_figure(pooled, "cross load, fused (all pairs pooled)", png)
        lines += [f"![cross-load confusion]({png.name})", ""]
    if results.get("unseen"):
        lines += ["## Faults the bundle has never seen", "",
                  "Bundles trained without one fault type (or one fault size), fused verdicts (both models, 3",
                  "windows, DE + FE) on the held-out windows of the left-out classes, all loads. \"normal\" is the",
                  "costly miss; \"right type\" is a fault verdict of the left-out class's fault type (for a left-out",
                  "type that cannot happen: the bundle does not know it). The healthy baseline refuses a `normal`",
                  "verdict for windows far from the healthy training windows.", "",
                  "| left out | windows | baseline | called normal | undecided | right fault type |",
                  "|---|---|---|---|---|---|"]
        for r in results["unseen"]:
            n = max(1, r["windows"])
            lines.append(f"| {r['kind']} {r['value']} | {r['windows']} | {'on' if r['baseline'] else 'off'} | "
                         f"{r['normal']} ({100 * r['normal'] / n:.1f} %) | {r['undecided']} ({100 * r['undecided'] / n:.1f} %) | "
                         f"{r['right_type']} ({100 * r['right_type'] / n:.1f} %) |")
        lines.append("")
    lines += [f"Evaluation time: {results['elapsed_s']:.0f} s.", ""]
    path.write_text("\n".join(lines))


def subset_accuracy(confusion, labels):
    """Accuracy over the windows whose label is in ``labels`` (undecided and any other verdict wrong)."""
    total = sum(c["count"] for c in confusion if c["label"] in labels)
    right = sum(c["count"] for c in confusion if c["label"] in labels and c["verdict"] == c["label"])
    return right / total if total else None


def confusion_figure(confusion, title, path: Path):
    """A confusion-matrix PNG from replay summary entries (label, verdict, count)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = sorted({c["label"] for c in confusion})
    verdicts = labels + sorted({c["verdict"] for c in confusion} - set(labels))
    m = np.zeros((len(labels), len(verdicts)))
    for c in confusion:
        m[labels.index(c["label"]), verdicts.index(c["verdict"])] += c["count"]
    fig, ax = plt.subplots(figsize=(1.0 + 0.7 * len(verdicts), 1.0 + 0.6 * len(labels)))
    ax.imshow(m / np.maximum(m.sum(axis=1, keepdims=True), 1), cmap="Blues", vmin=0, vmax=1)
    for i in range(len(labels)):
        for j in range(len(verdicts)):
            if m[i, j]:
                ax.text(j, i, int(m[i, j]), ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(verdicts)), verdicts, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(labels)), labels, fontsize=7)
    ax.set_xlabel("verdict")
    ax.set_ylabel("label")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
