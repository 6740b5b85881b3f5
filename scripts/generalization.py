#!/usr/bin/env python3
"""Leave-one-condition-out evaluation on the shared CWRU data: writes reports/generalization.md.

Each row trains its own bundle (the default pipeline, models/cwru-bearing.toml, and the default trainer)
on every condition but one and scores the left-out condition's windows through `robodiag replay`, three
ways: the bundle alone, the bundle with the physics evidence (the bearing's geometry and the recording's
rpm in the config), and the physics evidence alone (no training at all). Rows:

- each fault size left out (0.007, 0.014, 0.021 in): its recordings at every load;
- each motor load left out (0-3 hp): its recordings;
- a sensor position never trained: train on the drive end (DE), score the fan end (FE) and the base (BA).

The healthy class has one recording (097, 0 hp): every row trains on its first 70 % and scores its last
30 %, so "normals called faulty" is measured on held-out healthy windows. Then the physics evidence alone
per recording (DE), beside what Smith & Randall (MSSP 64-65, 2015) report for the same records, and on
the HIT-SM recordings of a second laboratory (51.2 kHz, other rigs and speeds).

Usage: scripts/generalization.py [--trials N] [--rows size,load,position,physics,hit-sm] [--only NAME,...]
       [--pipeline FILE.toml] [--report FILE.md] [--keep]
(`--only size-0.014,position` runs just those rows; `--pipeline` trains every row's bundle on another pipeline,
and `--report` writes elsewhere than reports/generalization.md, for experiments)
(run from the repository root; needs the release binary and the venv: `scripts/generalization.sh`).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(os.environ.get("ROBODIAG_BIN", ROOT / "target/release/robodiag"))
TRAIN = ROOT / ".venv/bin/robodiag-train"
DATA = Path(os.environ.get("CWRU_DIR", ROOT.parent / "shared/data/cwru"))
OUT = Path(os.environ.get("GENERALIZATION_OUT", ROOT / "out/generalization"))
PIPELINE = ROOT / "models/cwru-bearing.toml"
# SKF 6205-2RS JEM, the CWRU drive-end bearing (the data's README); the fan end's 6203 is not the damaged one.
BEARING = "{ balls = 9, ball_diameter = 0.3126, pitch_diameter = 1.537, contact_angle_deg = 0.0 }"


def run(*args: object) -> None:
    cmd = [str(a) for a in args]
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def manifest() -> list[dict]:
    return json.loads((DATA / "manifest.json").read_text())["recordings"]


def import_ids(ids: list[str], out: Path, channels: str, start: float = 0.0, duration: float | None = None) -> None:
    args = [BIN, "import", "cwru", DATA, "--out", out, "--ids", ",".join(ids), "--channels", channels]
    args += ["--start", start] + (["--duration", duration] if duration is not None else [])
    args += ["--normal-12k"]
    run(*args)


def replay(log: Path, summary: Path, model: Path | None, physics: bool, sensors: str | None = None) -> dict:
    args: list[object] = [BIN, "replay", log, "-q", "--summary-json", summary]
    if physics:
        cfg = summary.with_suffix(".toml")
        cfg.write_text(f"[default_sensor]\nbearing = {BEARING}\nrpm = 1772\n")
        args += ["--config", cfg]
        if model is not None:
            args += ["--model", model]
    elif model is not None:
        # The bundle alone: its own bearing (the fault-bands block's) would turn the physics on by default.
        cfg = summary.with_suffix(".toml")
        cfg.write_text(f"[default_sensor]\nbundle = \"{model.resolve()}\"\nphysics = false\n")
        args += ["--config", cfg]
    if sensors:
        args += ["--sensors", sensors]
    run(*args)
    return json.loads(summary.read_text())


def figures(s: dict) -> dict:
    """Component accuracy, class accuracy, faults called normal, normals called faulty (summary JSON)."""
    return dict(
        windows=s.get("component_labelled") or s.get("labelled") or 0,
        component=s.get("component_accuracy"),
        accuracy=s.get("accuracy"),
        faults_normal=s.get("faults_called_normal"),
        normals_faulty=s.get("normals_called_faulty"),
    )


def train(name: str, train_ids: list[str], channels: str, trials: int, pipeline: Path = PIPELINE) -> Path:
    d = OUT / name
    d.mkdir(parents=True, exist_ok=True)
    bundle = d / "bundle"
    if (bundle / "bundle.json").exists() and os.environ.get("GENERALIZATION_REUSE") == "1":
        return bundle  # a rerun of the scoring only (the bundles of a kept earlier run)
    faults = [i for i in train_ids if i != "097"]
    import_ids(faults, d / "train.mcap", channels)
    import_ids(["097"], d / "train-normal.mcap", channels, 0.0, 3.5)
    run(BIN, "features", "--pipeline", pipeline, "--input", d / "train.mcap", "--input", d / "train-normal.mcap",
        "--out", d / "features.npy")
    run(TRAIN, "bundle", "--features", d / "features.npy", "--out", bundle, "--trials", trials, "--seed", "0",
        "--split", "time")
    return bundle


def row(name: str, what: str, train_ids: list[str], test_ids: list[str], trials: int, train_channels: str = "DE,FE",
        test_channels: str = "DE,FE", pipeline: Path = PIPELINE) -> dict:
    t0 = time.time()
    bundle = train(name, train_ids, train_channels, trials, pipeline)
    d = OUT / name
    import_ids(test_ids, d / "test.mcap", test_channels)
    import_ids(["097"], d / "test-normal.mcap", test_channels, 0.7)
    result = dict(name=name, what=what, train=len(train_ids), test=len(test_ids))
    for log in ("test", "test-normal"):
        for mode, model, physics in (("bundle", bundle, False), ("bundle+physics", bundle, True),
                                     ("physics", None, True)):
            if mode == "physics":
                s = replay(d / f"{log}.mcap", d / f"{log}-{mode}.json", None, True)
            else:
                s = replay(d / f"{log}.mcap", d / f"{log}-{mode}.json", model, physics)
            result.setdefault(mode, {})[log] = figures(s)
    result["seconds"] = round(time.time() - t0)
    print(json.dumps(result), flush=True)
    return result


def physics_per_recording(recs: list[dict]) -> list[dict]:
    """Physics alone on every DE recording (the last 30 %): the share of windows with the right component."""
    d = OUT / "physics"
    d.mkdir(parents=True, exist_ok=True)
    ids = [r["id"] for r in recs]
    import_ids(ids, d / "all.mcap", "DE", 0.7)
    cfg = d / "physics.toml"
    cfg.write_text(f"[default_sensor]\nbearing = {BEARING}\nrpm = 1772\n")
    out = d / "verdicts.jsonl"
    run(BIN, "replay", d / "all.mcap", "-q", "--config", cfg, "--out", out)
    want = {"inner": "inner_race", "outer": "outer_race", "ball": "ball", "normal": "normal"}
    per: dict[str, list[int]] = {}
    for line in out.read_text().splitlines():
        v = json.loads(line)
        rec = v["sensor_name"].split("_")[0] if "sensor_name" in v else str(v["sensor"]).split("_")[0]
        label = next(r["label"] for r in recs if r["id"] == rec)
        hit = per.setdefault(rec, [0, 0, 0])
        hit[0] += 1
        hit[1] += int(v.get("component") == want[label])
        hit[2] += int(label != "normal" and v.get("component") == "normal")
    rows = []
    for r in recs:
        n, right, normal = per.get(r["id"], [0, 0, 0])
        rows.append(dict(id=r["id"], label=r["label"], size=r["fault_diameter_in"], load=r["load_hp"], windows=n,
                         right=right, called_normal=normal))
    return rows


def hit_sm() -> list[dict]:
    """The physics evidence alone on the HIT-SM recordings (another laboratory, 51.2 kHz, 600-1200 rpm):
    per rig, the 6205 geometry (stated for the SpectraQuest rig, assumed for the self-built one), each
    recording's nominal rpm, the white-noise calibration."""
    root = DATA.parent / "hit-sm"
    if not (root / "manifest.json").exists():
        return []
    d = OUT / "hit-sm"
    d.mkdir(parents=True, exist_ok=True)
    recs = json.loads((root / "manifest.json").read_text())["recordings"]
    rows = ["path,sensor,sample_rate_hz,class,group,rpm"]
    for r in recs:
        rows.append(f"{root / r['channels']['ACC']['file']},{r['rig']},{r['sample_rate_hz']},{r['label']},"
                    f"{r['rig']},{r['rpm_nominal']}")
    (d / "manifest.csv").write_text("\n".join(rows) + "\n")
    run(BIN, "import", "manifest", d / "manifest.csv", "--out", d / "hit.mcap")
    out = []
    for rig in sorted({r["rig"] for r in recs}):
        s = replay(d / "hit.mcap", d / f"{rig}.json", None, True, sensors=rig)
        f = figures(s)
        faults = sum(c["count"] for c in s["confusion"] if c["label"] != "normal")
        right = sum(c["count"] for c in s["confusion"]
                    if c["label"] != "normal" and c["verdict"] == f"{c['label']}_race")
        f.update(rig=rig, fault_windows=faults, fault_component=right / faults if faults else None,
                 confusion=s["confusion"])
        out.append(f)
    return out


def pct(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def write_report(rows: list[dict], per: list[dict], trials: int, hit: list[dict],
                 report: Path = ROOT / "reports/generalization.md", pipeline: Path = PIPELINE) -> None:
    lines = [
        "# Generalization: leave one condition out (CWRU)",
        "",
        "Regenerated by `scripts/generalization.sh` (see `scripts/generalization.py` for what each row does; "
        f"this run: `--trials {trials}`). Each row trains its own bundle with the pipeline "
        f"`{pipeline.resolve().relative_to(ROOT) if pipeline.resolve().is_relative_to(ROOT) else pipeline}` and the default trainer on every condition but the row's, then replays the left-out "
        "windows three ways: the bundle alone, the bundle fused with the physics evidence (SKF 6205 geometry and "
        "the recording's rpm, no training), and the physics evidence alone. Healthy windows: the last 30 % of "
        "097 (the only healthy recording; its first 70 % trains every row). `component` counts undecided "
        "windows as wrong.",
        "",
    ]
    notes = ROOT / "reports/generalization-notes.md"
    if report.resolve() == (ROOT / "reports/generalization.md").resolve() and notes.exists():
        # Measurements made beside this script's rows (the default replay, experiments), kept by hand.
        lines += [notes.read_text().strip(), ""]
    lines += [
        "| row | left out | mode | fault windows | component | class | faults called normal | healthy windows | normals called faulty |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        for mode in ("bundle", "bundle+physics", "physics"):
            f = r[mode]["test"]
            h = r[mode]["test-normal"]
            cls = pct(f["accuracy"]) if mode != "physics" else "–"
            lines.append(
                f"| {r['name']} | {r['what']} | {mode} | {f['windows']} | {pct(f['component'])} | {cls} | "
                f"{f['faults_normal']} | {h['windows']} | {h['normals_faulty']} |")
    worst = {m: min((r[m]["test"]["component"] or 0.0) for r in rows) for m in ("bundle", "bundle+physics")}
    called = {m: sum(r[m]["test"]["faults_normal"] or 0 for r in rows) for m in ("bundle", "bundle+physics")}
    lines += [
        "",
        "Class accuracy is that of a class the bundle never saw when a size is left out (0 by construction); "
        "the component is what carries.",
        "",
        f"Reading it: the worst row's component accuracy is {pct(worst['bundle'])} for the bundle alone and "
        f"{pct(worst['bundle+physics'])} with the physics evidence; faults called normal over all rows: "
        f"{called['bundle']} and {called['bundle+physics']}. A defect the physics stage detects decides the "
        "component (README, \"A new machine, no training\"), so the faults whose defect family the envelope shows "
        "(the inner race; the outer race at 0.007 and 0.021 in) carry to any size, load and position; the ball "
        "faults and the 0.014 in outer-race records show no clear family at the drive end (as Smith & Randall "
        "found, below), and for them the component is the models', which carry across loads but not across fault "
        "sizes or sensor positions.",
        "",
    ]
    if per:
        lines += [
            "## The physics evidence alone, per recording (drive end, last 30 %)",
            "",
            "No training: the SKF 6205's defect frequencies at the recording's rpm, the white-noise calibration. "
            "Smith & Randall (\"Rolling element bearing diagnostics using the Case Western Reserve University data: "
            "a benchmark study\", MSSP 64-65, 2015) classify each CWRU record by whether envelope analysis "
            "diagnoses it; their table was not available offline here, so the comparison is with their stated "
            "conclusions: the inner-race records and most outer-race records at the drive end are diagnosable; "
            "most ball-fault records are not (ball faults rarely show a clear 2×BSF family), and some "
            "records of each kind show no bearing signature at all.",
            "",
            "| record | label | size (in) | load (hp) | windows | right component | called normal |",
            "|---|---|---|---|---|---|---|",
        ]
        for p in per:
            lines.append(f"| {p['id']} | {p['label']} | {p['size']} | {p['load']} | {p['windows']} | "
                         f"{p['right']} | {p['called_normal']} |")
        by = {}
        for p in per:
            b = by.setdefault(p["label"], [0, 0, 0])
            b[0] += 1
            b[1] += int(p["windows"] > 0 and 2 * p["right"] > p["windows"])
            b[2] += p["called_normal"]
        lines += ["", "Records with the right component on most windows: " + ", ".join(
            f"{k} {v[1]} of {v[0]}" for k, v in sorted(by.items())) + "."]
    if hit:
        lines += [
            "",
            "## The physics evidence alone on another laboratory's machines (HIT-SM, 51.2 kHz)",
            "",
            "`../shared/data/hit-sm` (read its README): two rigs, normal / inner race / outer race at 600, 900 and "
            "1200 rpm, sampled at 51.2 kHz; no training, the 6205 geometry (the SpectraQuest rig's bearing; the "
            "self-built rig's is not stated, so the same geometry is assumed there), each recording's nominal rpm "
            "and the white-noise calibration. The physics window is 32768 samples (0.64 s) at this rate.",
            "",
            "| rig | windows | component (all windows) | fault windows | fault component right | faults called normal | normals called faulty |",
            "|---|---|---|---|---|---|---|",
        ]
        for h in hit:
            lines.append(f"| {h['rig']} | {h['windows']} | {pct(h['component'])} | {h['fault_windows']} | "
                         f"{pct(h['fault_component'])} | {h['faults_normal']} | {h['normals_faulty']} |")
        lines += ["", "Healthy windows are mostly `undecided` (no lines, but a band with impulsive content, which the "
                  "evidence does not take as proof of health); calibrating the thresholds on the rig's healthy "
                  "recordings (`robodiag replay --calibrate-physics`) is the documented next step for a real machine."]
    report.write_text("\n".join(lines) + "\n")
    report.with_suffix(".json").write_text(json.dumps(dict(trials=trials, rows=rows, physics=per, hit_sm=hit), indent=1) + "\n")
    print(f"wrote {report}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--rows", default="size,load,position,physics,hit-sm")
    ap.add_argument("--keep", action="store_true", help="keep out/generalization")
    ap.add_argument("--only", default="", help="comma-separated row names (size-0.014, load-2, position)")
    ap.add_argument("--pipeline", type=Path, default=PIPELINE, help="the pipeline every row's bundle trains on")
    ap.add_argument("--report", type=Path, default=ROOT / "reports/generalization.md")
    ap.add_argument("--from-json", type=Path, help="re-render the report from a kept generalization.json")
    a = ap.parse_args()
    if a.from_json:
        d = json.loads(a.from_json.read_text())
        write_report(d["rows"], d["physics"], d.get("trials", a.trials), d["hit_sm"], a.report, a.pipeline)
        return 0
    if not (DATA / "manifest.json").exists():
        print(f"generalization: no CWRU data at {DATA} (set CWRU_DIR)", file=sys.stderr)
        return 2
    recs = manifest()
    faults = [r for r in recs if r["label"] != "normal"]
    want = a.rows.split(",")
    only = {n for n in a.only.split(",") if n}
    rows = []

    def row(name: str, *args, **kw) -> dict | None:
        return None if only and name not in only else globals()["row"](name, *args, pipeline=a.pipeline, **kw)
    if "size" in want:
        for size in (0.007, 0.014, 0.021):
            test = [r["id"] for r in faults if r["fault_diameter_in"] == size]
            train_ids = [r["id"] for r in faults if r["fault_diameter_in"] != size] + ["097"]
            rows.append(row(f"size-{size}", f"fault size {size} in", train_ids, test, a.trials))
    if "load" in want:
        for load in (0, 1, 2, 3):
            test = [r["id"] for r in faults if r["load_hp"] == load]
            train_ids = [r["id"] for r in faults if r["load_hp"] != load] + ["097"]
            rows.append(row(f"load-{load}", f"motor load {load} hp", train_ids, test, a.trials))
    if "position" in want:
        ids = [r["id"] for r in faults]
        rows.append(row("position", "sensor position (train DE, score FE and BA)", ids + ["097"], ids, a.trials,
                        train_channels="DE", test_channels="FE,BA"))
    per = physics_per_recording(recs) if "physics" in want else []
    hit = hit_sm() if "hit-sm" in want else []
    write_report([r for r in rows if r is not None], per, a.trials, hit, a.report, a.pipeline)
    if not a.keep:
        shutil.rmtree(OUT, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
