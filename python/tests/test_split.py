"""The honest splits (group, recording, time per run), the every-class-in-every-part rule, the healthy class
option and the bundle's `trained_on` record. Synthetic features files only: no robodiag binary needed."""

import hashlib
import json
import sys

import numpy as np
import pytest

from conftest import write_features
from robodiag_train import cli
from robodiag_train.data import FeatureFileError, load_features, row_recording
from robodiag_train.split import TrainError, make_split, unit_folds
from robodiag_train.train import train_bundle

QUIET = {"log": lambda m: None}
FAST = {"trials": 1, "cv_folds": 2, "seed": 0}
HOP_NS = 50_000_000
WIN_NS = 84_000_000  # windows overlap their neighbours (84 ms windows, 50 ms hop)


def write_recordings(path, recordings, n_features=6, seed=0, new_fields=True):
    """A features file from ``recordings``: each ``{"file", "sensor", "group", "segments": [(class, n)]}``
    is one sensor of one input, its labelled segments back to back in time (window spans overlap across a
    segment boundary). ``new_fields`` writes the sidecar fields of newer `robodiag features` (recording,
    recording_sha256, group, segment, input, provenance.inputs)."""
    rng = np.random.default_rng(seed)
    classes = sorted({c for r in recordings for c, _ in r["segments"]})
    files = sorted({r.get("file", "log.mcap") for r in recordings})
    X, rows = [], []
    for r in recordings:
        file = r.get("file", "log.mcap")
        rec = f"{file}:{r['sensor']}"
        sha = hashlib.sha256(rec.encode()).hexdigest()
        w = 0
        for seg, (cls, n) in enumerate(r["segments"]):
            centre = np.zeros(n_features)
            centre[classes.index(cls) % n_features] = 3.0
            for _ in range(n):
                X.append(centre + rng.normal(0, 0.5, n_features))
                label = {"class": cls, "fault": cls.split("_")[0], "source": "synthetic", "extra": {}}
                row = {"sensor": r["sensor"], "window": w, "t_start_ns": w * HOP_NS, "t_end_ns": w * HOP_NS + WIN_NS,
                       "label": label}
                if new_fields:
                    label["group"] = r.get("group")
                    row.update({"recording": rec, "recording_sha256": sha, "group": r.get("group"),
                                "segment": seg if len(r["segments"]) > 1 else None, "input": files.index(file)})
                rows.append(row)
                w += 1
        for _ in range(r.get("unlabelled", 0)):
            X.append(rng.normal(0, 0.5, n_features))
            row = {"sensor": r["sensor"], "window": w, "t_start_ns": w * HOP_NS, "t_end_ns": w * HOP_NS + WIN_NS,
                   "label": None}
            if new_fields:
                row.update({"recording": rec, "recording_sha256": sha, "group": None, "segment": None,
                            "input": files.index(file)})
            rows.append(row)
            w += 1
    X = np.asarray(X)
    np.save(path, X)
    prov = {"robodiag_version": "0.1.0", "created_by": "tests"}
    if new_fields:
        prov["inputs"] = [{"path": f, "sha256": hashlib.sha256(f.encode()).hexdigest()} for f in files]
    side = {"format": "robodiag-features", "version": 1,
            "pipeline": {"name": "synthetic", "hash": "ab" * 32, "spec": {"synthetic": True}},
            "feature_names": [f"f{i:02d}" for i in range(n_features)], "rows": rows, "provenance": prov}
    path.with_suffix(".json").write_text(json.dumps(side))
    return X, side


def overlap(a, b):
    return (row_recording(a) == row_recording(b) and a["t_start_ns"] < b["t_end_ns"]
            and b["t_start_ns"] < a["t_end_ns"])


def split_of(path, method, **kw):
    f = load_features(path)
    idx = [i for i, c in enumerate(f.labels) if c is not None]
    classes = sorted({f.labels[i] for i in idx})
    return f, make_split(f.rows, f.labels, idx, classes, method, **kw)


def test_time_split_healthy_then_faulty_recording_gives_every_class_to_every_part(tmp_path):
    # One recording: 60 healthy windows, then 60 faulty ones. Split per sensor, the test part (the last
    # 30 %) would hold only faulty windows; split per run, every part holds both.
    write_recordings(tmp_path / "F.npy", [{"sensor": "m1", "segments": [("normal", 60), ("inner", 60)]}])
    f, sp = split_of(tmp_path / "F.npy", "time")
    labels = f.labels
    for part in ("train", "validation", "test"):
        got = {labels[i] for i in sp.part(part)}
        assert got == {"normal", "inner"}, (part, got)
    assert [sum(labels[i] == "normal" for i in sp.part(p)) for p in ("train", "validation", "test")] == [34, 7, 16]
    rows = f.rows
    assert not any(overlap(rows[i], rows[j]) for i in sp.test for j in sp.fitted)
    assert not any(overlap(rows[i], rows[j]) for i in sp.validation for j in sp.train)
    # The last healthy test window overlaps the first faulty training window: purged across runs.
    assert len(sp.purged) > 0 and any(labels[i] == "normal" and rows[i]["window"] == 59 for i in sp.purged)
    res = train_bundle(tmp_path / "F.npy", tmp_path / "b", ["random_forest"], split="time", **FAST, **QUIET)
    report = json.loads((tmp_path / "b" / "report.json").read_text())
    support = {c: v["support"] for c, v in report["models"]["random_forest"]["per_class"].items()}
    assert support == {"normal": 16, "inner": 17}
    counts = report["split"]["parts"]
    assert report["split"]["method"] == "time"
    assert all(counts[p]["classes"][c] > 0 for p in counts for c in ("normal", "inner"))
    assert res["bundle"]["training"]["split"]["kind"] == "time"


def grouped_recordings(n_groups_per_class=3, per_group=2, windows=30):
    recs = []
    for c in ("normal", "inner", "outer"):
        for g in range(n_groups_per_class):
            for k in range(per_group):
                recs.append({"file": f"{c}-day{g}.mcap", "sensor": f"s{k}", "group": f"{c}-rig{g}",
                             "segments": [(c, windows)]})
    return recs


def test_group_split_keeps_groups_disjoint_and_is_deterministic(tmp_path):
    write_recordings(tmp_path / "F.npy", grouped_recordings())
    f, sp = split_of(tmp_path / "F.npy", "auto", seed=3)
    assert sp.method == "group" and sp.reason.startswith("auto: group")
    rows, labels = f.rows, f.labels
    parts = ("train", "validation", "test")
    groups = {p: {rows[i]["group"] for i in sp.part(p)} for p in parts}
    recs = {p: {row_recording(rows[i]) for i in sp.part(p)} for p in parts}
    for a in parts:
        for b in parts:
            if a < b:
                assert not groups[a] & groups[b], (a, b)
                assert not recs[a] & recs[b], (a, b)
        assert {labels[i] for i in sp.part(a)} == {"normal", "inner", "outer"}
    assert sorted(groups["test"]) == sp.units["test"]
    assert len(sp.purged) == 0  # whole recordings: nothing overlaps across parts
    # Deterministic for a seed; all 9 groups used.
    _, again = split_of(tmp_path / "F.npy", "group", seed=3)
    assert all(np.array_equal(sp.part(p), again.part(p)) for p in parts)
    assert sum(len(g) for g in groups.values()) == 9
    seeds = {tuple(split_of(tmp_path / "F.npy", "group", seed=s)[1].units["test"]) for s in range(6)}
    assert len(seeds) > 1, "the seed chooses which groups are held out"


def test_group_split_search_folds_hold_out_whole_groups(tmp_path):
    write_recordings(tmp_path / "F.npy", grouped_recordings(n_groups_per_class=4))
    f, sp = split_of(tmp_path / "F.npy", "group", seed=2)
    fitted = sp.fitted
    folds = unit_folds(f.rows, f.labels, fitted, "group", 3, seed=2)
    assert len(folds) == 3
    seen = []
    for tr, te in folds:
        g_tr = {f.rows[fitted[p]]["group"] for p in tr}
        g_te = {f.rows[fitted[p]]["group"] for p in te}
        assert g_te and not g_tr & g_te
        assert {f.labels[fitted[p]] for p in tr} == {"normal", "inner", "outer"}
        seen += list(te)
    assert sorted(seen) == list(range(len(fitted)))  # every fitted window is tested once
    res = train_bundle(tmp_path / "F.npy", tmp_path / "b", ["random_forest"], trials=1, cv_folds=3, seed=2,
                       split="group", **QUIET)
    assert res["bundle"]["training"]["models"]["random_forest"]["cv"] == "group folds"


def test_recording_split_keeps_recordings_whole(tmp_path):
    recs = [{"file": "a.mcap", "sensor": f"{c}{k}", "segments": [(c, 25)]}
            for c in ("normal", "worn") for k in range(4)]
    write_recordings(tmp_path / "F.npy", recs)
    f, sp = split_of(tmp_path / "F.npy", "auto", seed=1)
    assert sp.method == "recording" and "0 group(s)" in sp.reason
    parts = ("train", "validation", "test")
    recs_in = {p: {row_recording(f.rows[i]) for i in sp.part(p)} for p in parts}
    assert sum(len(r) for r in recs_in.values()) == 8 == len(set().union(*recs_in.values()))
    for p in parts:
        assert {f.labels[i] for i in sp.part(p)} == {"normal", "worn"}


def test_class_missing_from_a_part_stops_training_naming_it(tmp_path, capsys):
    # "ball" has two recordings only: a recording split cannot give it train, validation and test.
    recs = [{"sensor": f"{c}{k}", "segments": [(c, 25)]} for c in ("normal", "inner") for k in range(3)]
    recs += [{"sensor": f"ball{k}", "segments": [("ball", 25)]} for k in range(2)]
    write_recordings(tmp_path / "F.npy", recs)
    with pytest.raises(TrainError) as e:
        train_bundle(tmp_path / "F.npy", tmp_path / "b", ["random_forest"], split="recording", **FAST, **QUIET)
    msg = str(e.value)
    assert "'ball'" in msg and "recording split" in msg and "--split time" in msg, msg
    assert "2 recordings" in msg, msg
    assert not (tmp_path / "b" / "bundle.json").exists()
    # The console script exits non-zero with the same message.
    code = cli.main(["forest", "--features", str(tmp_path / "F.npy"), "--out", str(tmp_path / "b2"),
                     "--split", "recording", "--trials", "1", "--cv-folds", "2"])
    err = capsys.readouterr().err
    assert code != 0 and "'ball'" in err and "recording split" in err, err
    # The time split also refuses a class whose only run is too short for three parts.
    write_recordings(tmp_path / "G.npy", [{"sensor": "m", "segments": [("normal", 40)]},
                                          {"sensor": "n", "segments": [("ball", 3)]}])
    with pytest.raises(TrainError) as e:
        train_bundle(tmp_path / "G.npy", tmp_path / "c", ["random_forest"], split="time", **FAST, **QUIET)
    assert "'ball'" in str(e.value) and "time split" in str(e.value), str(e.value)
    # auto falls back to time when the recording split would leave a class out.
    f, sp = split_of(tmp_path / "F.npy", "auto")
    assert sp.method == "time" and "'ball'" in sp.reason


def test_group_split_without_groups_is_refused(tmp_path):
    write_recordings(tmp_path / "F.npy", [{"sensor": f"s{k}", "segments": [("a", 20)]} for k in range(3)]
                     + [{"sensor": f"t{k}", "segments": [("b", 20)]} for k in range(3)])
    with pytest.raises(TrainError, match="no row names a `group`"):
        split_of(tmp_path / "F.npy", "group")


def test_healthy_class_option_builds_the_baseline(tmp_path, capsys):
    recs = [{"sensor": f"{c}{k}", "segments": [(c, 60)]} for c in ("healthy", "worn") for k in range(2)]
    write_recordings(tmp_path / "F.npy", recs)
    logged = []
    res = train_bundle(tmp_path / "F.npy", tmp_path / "b0", ["random_forest"], **FAST, log=logged.append)
    assert "baseline" not in res["bundle"]  # the default healthy class is "normal"
    assert any("'normal' not among the classes" in m for m in logged), logged
    code = cli.main(["forest", "--features", str(tmp_path / "F.npy"), "--out", str(tmp_path / "b"),
                     "--healthy-class", "healthy", "--trials", "1", "--cv-folds", "2"])
    assert code == 0, capsys.readouterr().err
    bundle = json.loads((tmp_path / "b" / "bundle.json").read_text())
    base = bundle["baseline"]
    assert base["class"] == "healthy" and base["threshold"] > 0
    split = bundle["training"]["split"]
    want_fit = split["fit_rows"] * bundle["classes"].count("healthy") // len(bundle["classes"])
    assert base["calibration"]["fit_windows"] == want_fit  # only the healthy train windows
    # A name given that is not a class stops training (no silent bundle without a baseline).
    code = cli.main(["forest", "--features", str(tmp_path / "F.npy"), "--out", str(tmp_path / "b2"),
                     "--healthy-class", "Healthy", "--trials", "1", "--cv-folds", "2"])
    err = capsys.readouterr().err
    assert code != 0 and "--healthy-class Healthy: no such class" in err and "healthy, worn" in err, err


def test_trained_on_spans_exclude_test_windows(tmp_path):
    recs = [{"file": "run1.mcap", "sensor": "DE", "segments": [("normal", 50), ("inner", 50)], "unlabelled": 5},
            {"file": "run2.mcap", "sensor": "DE", "segments": [("inner", 40), ("normal", 40)]}]
    X, side = write_recordings(tmp_path / "F.npy", recs)
    logged = []
    res = train_bundle(tmp_path / "F.npy", tmp_path / "b", ["random_forest"], **FAST, log=logged.append)
    assert any("ignoring 5 unlabelled row(s)" in m for m in logged), logged
    bundle = json.loads((tmp_path / "b" / "bundle.json").read_text())
    to = bundle["trained_on"]
    assert to["split"] == "time" == res["split"]["method"]
    rows = side["rows"]
    assert [r["recording"] for r in to["recordings"]] == ["run1.mcap:DE", "run2.mcap:DE"]
    for entry in to["recordings"]:
        assert set(entry) == {"recording", "sha256", "sensor", "spans_ns"}
        assert entry["sensor"] == "DE"
        assert entry["sha256"] == next(r["recording_sha256"] for r in rows if r["recording"] == entry["recording"])
        spans = entry["spans_ns"]
        assert spans and all(a < b for a, b in spans)
        assert all(spans[k][1] < spans[k + 1][0] for k in range(len(spans) - 1)), "merged and sorted"

    def in_spans(r):
        e = next(e for e in to["recordings"] if e["recording"] == r["recording"])
        return any(a < r["t_end_ns"] and r["t_start_ns"] < b for a, b in e["spans_ns"])

    test, fitted = res["split"]["test"], res["split"]["train"]
    assert len(test) > 0 and not any(in_spans(rows[i]) for i in test)
    for i in fitted:
        e = next(e for e in to["recordings"] if e["recording"] == rows[i]["recording"])
        assert any(a <= rows[i]["t_start_ns"] and rows[i]["t_end_ns"] <= b for a, b in e["spans_ns"])
    # A recording split holds out whole recordings: they are not in trained_on at all.
    recs = [{"file": f"{c}{k}.mcap", "sensor": "DE", "segments": [(c, 20)]} for c in ("a", "b") for k in range(3)]
    write_recordings(tmp_path / "G.npy", recs)
    res = train_bundle(tmp_path / "G.npy", tmp_path / "g", ["random_forest"], split="recording", **FAST, **QUIET)
    to = res["bundle"]["trained_on"]
    side = json.loads((tmp_path / "G.json").read_text())
    test_recs = {side["rows"][i]["recording"] for i in res["split"]["test"]}
    assert to["split"] == "recording" and len(to["recordings"]) == 4 and len(test_recs) == 2
    assert not test_recs & {e["recording"] for e in to["recordings"]}
    report = json.loads((tmp_path / "g" / "report.json").read_text())
    assert sorted(report["split"]["parts"]["test"]["recordings"]) == sorted(test_recs)
    md = (tmp_path / "g" / "TRAINED_WITH.md").read_text()
    assert "Method: `recording`" in md and all(r in md for r in test_recs)


def test_old_sidecar_without_the_new_fields_still_trains(tmp_path):
    write_features(tmp_path / "F.npy", n_sensors=6, windows=50, n_features=6, seed=2)
    res = train_bundle(tmp_path / "F.npy", tmp_path / "b", ["random_forest"], **FAST, **QUIET)
    b = res["bundle"]
    old_keys = {"format", "version", "pipeline", "classes", "n_features", "preprocessing", "models", "fusion",
                "training", "baseline", "feature_names"}
    assert old_keys <= set(b)
    assert {"method", "train_fraction", "validation_fraction_of_train", "train_rows", "test_rows", "fit_rows",
            "validation_rows", "dropped_rows"} <= set(b["training"]["split"])
    assert b["training"]["split"]["method"] == "in time within each recording; straddling windows dropped"
    # Recording = sensor, no hash, no groups: two sensors per class, so auto falls back to time.
    assert b["trained_on"]["split"] == "time"
    assert [e["recording"] for e in b["trained_on"]["recordings"]] == [f"{100 + s}_DE" for s in range(6)]
    assert all(e["sha256"] is None and e["sensor"] == e["recording"] for e in b["trained_on"]["recordings"])
    assert b["baseline"]["class"] == "normal"


def test_trained_with_md_keeps_the_hand_written_part(tmp_path):
    write_features(tmp_path / "F.npy", n_sensors=6, windows=40, n_features=6, seed=2)
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "TRAINED_WITH.md").write_text("# Hand-written\n\nKeep me.\n")
    for _ in range(2):
        train_bundle(tmp_path / "F.npy", tmp_path / "b", ["random_forest"], **FAST, **QUIET)
    md = (tmp_path / "b" / "TRAINED_WITH.md").read_text()
    assert md.startswith("# Hand-written\n\nKeep me.\n")
    assert md.count("## Split") == 1 and "| normal |" in md


@pytest.mark.parametrize("field,value", [("recording", 3), ("segment", "one"), ("group", 7), ("input", 4)])
def test_bad_provenance_field_is_refused(tmp_path, field, value):
    _, side = write_recordings(tmp_path / "F.npy", [{"sensor": "s", "segments": [("a", 5)]}])
    side["rows"][2][field] = value
    (tmp_path / "F.json").write_text(json.dumps(side))
    with pytest.raises(FeatureFileError, match=rf"rows\[2\]\.{field}"):
        load_features(tmp_path / "F.npy")


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
