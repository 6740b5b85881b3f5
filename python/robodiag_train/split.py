"""The honest train / validation / test split of a features file, and what a bundle records of it.

Three methods (``--split``):

* ``group`` — whole groups (the label's ``group``: a machine, a day, a rig run) go to one part each; a row
  without a group counts as a group of its own recording.
* ``recording`` — whole recordings (``recording``, ``"<input file name>:<sensor>"``; old sidecars: the
  sensor) go to one part each.
* ``time`` — within each run (one class in one labelled segment of one recording, see ``data.runs``) the
  first ``train_fraction`` of the windows train (its last ``val_fraction`` validates), the rest test. A
  recording that is healthy and then faulty thus gives healthy and faulty windows to every part.

Group and recording splits are stratified and deterministic for a seed: the units (groups, recordings) are
shuffled by the seed; the classes found in the fewest units are placed first, one unit per part that still
lacks them (test, then validation, then train); the remaining units go, one by one, to the part furthest
below its share of the units' classes. Shares: train ``train_fraction × (1 − val_fraction)``, validation
``train_fraction × val_fraction``, test ``1 − train_fraction``.

Every method then purges within each recording: a validation window whose time span overlaps a train window,
and a test window overlapping a train or validation window, is dropped (a gap of one window length between
parts, since windows overlap only within one window length). The final models fit train + validation; the
reliabilities come from models fit on train and scored on validation; the report scores the test part.

``auto`` (the default) picks ``group`` when the rows name at least 3 distinct groups and the group split
gives every class windows in every part, else ``recording`` when that does (at least 3 recordings per
class), else ``time``. Any method that leaves a class without windows in a part stops training with a
``TrainError`` naming the class, the part and what to do.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from .data import _span, by_recording, row_group, row_recording, runs, time_split

SPLIT_METHODS = ("auto", "group", "recording", "time")
PARTS = ("train", "validation", "test")


class TrainError(Exception):
    """Training cannot proceed (message names the file and what is wrong)."""


@dataclass
class Split:
    """Row indices of each part (sorted int arrays) and how they were chosen."""

    method: str  # "group" | "recording" | "time"
    reason: str  # why this method (the auto rule's outcome, or "--split <method>")
    train: np.ndarray
    validation: np.ndarray
    test: np.ndarray
    purged: np.ndarray  # labelled rows in no part (they overlap an earlier part in time)
    units: dict = field(default_factory=dict)  # part -> sorted unit ids (groups or recordings)

    @property
    def fitted(self) -> np.ndarray:
        """The rows the final models fit: train and validation."""
        return np.sort(np.concatenate([self.train, self.validation])).astype(int)

    def part(self, name: str) -> np.ndarray:
        return {"train": self.train, "validation": self.validation, "test": self.test}[name]


def _unit_of(method, row):
    if method == "recording":
        return row_recording(row)
    g = row_group(row)
    return f"group:{g}" if g is not None else f"recording:{row_recording(row)}"


def _unit_label(unit: str) -> str:
    return unit.split(":", 1)[1] if unit.startswith("group:") else unit


def _fractions(train_fraction, val_fraction):
    return {"train": train_fraction * (1.0 - val_fraction), "validation": train_fraction * val_fraction,
            "test": 1.0 - train_fraction}


def _unit_split(rows, labels, idx, method, seed, train_fraction, val_fraction):
    unit_rows = {}
    for i in idx:
        unit_rows.setdefault(_unit_of(method, rows[i]), []).append(int(i))
    units = sorted(unit_rows)
    rng = np.random.default_rng(seed)
    order = [units[j] for j in rng.permutation(len(units))]
    unit_counts = {u: Counter(labels[i] for i in unit_rows[u]) for u in units}
    class_total = Counter(labels[i] for i in idx)
    classes = sorted(class_total, key=lambda c: (sum(c in unit_counts[u] for u in units), c))
    share = _fractions(train_fraction, val_fraction)
    where, counts = {}, {p: Counter() for p in PARTS}

    def put(u, p):
        where[u] = p
        counts[p].update(unit_counts[u])

    for c in classes:
        for p in ("test", "validation", "train"):
            if counts[p][c]:
                continue
            free = [u for u in order if u not in where and c in unit_counts[u]]
            if free:
                put(free[0], p)
    for u in order:
        if u in where:
            continue
        n = sum(unit_counts[u].values())
        put(u, max(PARTS, key=lambda p: sum(k * (share[p] * class_total[c] - counts[p][c]) / class_total[c]
                                            for c, k in unit_counts[u].items()) / n))
    parts = {p: sorted(i for u in units if where[u] == p for i in unit_rows[u]) for p in PARTS}
    names = {p: sorted(_unit_label(u) for u in units if where[u] == p) for p in PARTS}
    return parts, names


def _time_parts(rows, idx, train_fraction, val_fraction):
    """Parts of the time split, and the windows straddling two parts of one run (in no part: they overlap
    both)."""
    head, test, d_test = time_split(rows, idx, train_fraction)
    fit, val, d_val = time_split(rows, head, 1.0 - val_fraction)
    parts = {"train": sorted(fit.tolist()), "validation": sorted(val.tolist()), "test": sorted(test.tolist())}
    return parts, d_test.tolist() + d_val.tolist()


def _merged(spans):
    out = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return out


def _overlaps(merged, span):
    a, b = span
    return any(s < b and a < e for s, e in merged)


def _purge(rows, parts):
    """Drops validation windows overlapping train windows, and test windows overlapping train or validation
    windows, of the same recording. Returns (parts, purged rows)."""
    purged = []
    earlier = {}
    for p in PARTS:
        keep = []
        for i in parts[p]:
            rec = row_recording(rows[i])
            if rec in earlier and _overlaps(earlier[rec], _span(rows[i])):
                purged.append(i)
            else:
                keep.append(i)
        parts[p] = keep
        for rec, ids in by_recording(rows, keep).items():
            earlier[rec] = _merged(earlier.get(rec, []) + [list(_span(rows[i])) for i in ids])
    return parts, sorted(purged)


def _missing(labels, parts, classes):
    """(class, part) pairs with no window, in class order."""
    have = {p: set(labels[i] for i in parts[p]) for p in PARTS}
    return [(c, p) for c in classes for p in PARTS if c not in have[p]]


def _units_of_class(rows, labels, idx, method, c):
    return sorted({_unit_label(_unit_of(method, rows[i])) for i in idx if labels[i] == c})


def _advice(rows, labels, idx, method, c, part, source):
    if method == "time":
        n_runs = sum(1 for r in runs(rows, [i for i in idx if labels[i] == c]))
        n = sum(1 for i in idx if labels[i] == c)
        return (f"{source}: class {c!r} has no windows in the {part} part of the time split ({n} windows in "
                f"{n_runs} run(s); each run gives its first windows to train, then validation, then test, "
                f"minus the windows overlapping the part before): record longer runs of {c!r}, or lower "
                f"--train-fraction / raise --val-fraction so every part gets some")
    what = "groups" if method == "group" else "recordings"
    units = _units_of_class(rows, labels, idx, method, c)
    shown = ", ".join(units[:6]) + (", …" if len(units) > 6 else "")
    return (f"{source}: class {c!r} has no windows in the {part} part of the {method} split (it occurs in "
            f"{len(units)} {what}: {shown}; each of the {what} goes whole to one part, so every class needs "
            f"at least 3): add {what} of {c!r}, or use --split time (splits each recording in time)")


def make_split(rows, labels, idx, classes, method="auto", *, seed=0, train_fraction=0.7, val_fraction=0.2,
               source="features"):
    """The split of the labelled rows ``idx`` (``labels[i]`` is row i's class name) by ``method`` (one of
    ``SPLIT_METHODS``). Raises ``TrainError`` when a class of ``classes`` has no window in a part (the
    message names the class, the part, the split and what to do), or when ``method`` is unknown or
    ``group`` is asked for and no row names a group."""
    if method not in SPLIT_METHODS:
        raise TrainError(f"--split {method}: expected one of {', '.join(SPLIT_METHODS)}")
    if not 0.0 < train_fraction < 1.0 or not 0.0 < val_fraction < 1.0:
        raise TrainError(f"--train-fraction {train_fraction} and --val-fraction {val_fraction}: each must lie "
                         "strictly between 0 and 1")
    idx = [int(i) for i in idx]
    groups = sorted({g for g in (row_group(rows[i]) for i in idx) if g is not None})
    recordings = sorted({row_recording(rows[i]) for i in idx})
    if method == "group" and not groups:
        raise TrainError(f"{source}: --split group, but no row names a `group` (the label's group); use "
                         "--split recording or --split time")

    def build(m):
        straddling = []
        if m == "time":
            (parts, straddling), names = _time_parts(rows, idx, train_fraction, val_fraction), None
        else:
            parts, names = _unit_split(rows, labels, idx, m, seed, train_fraction, val_fraction)
        parts, purged = _purge(rows, parts)
        purged = sorted(purged + straddling)
        if names is None:
            names = {p: sorted({row_recording(rows[i]) for i in parts[p]}) for p in PARTS}
        return parts, purged, names

    if method == "auto":
        tried = []
        candidates = []
        if len(groups) >= 3:
            candidates.append("group")
        else:
            tried.append(f"{len(groups)} group(s), group split needs 3")
        if len(recordings) >= 3:
            candidates.append("recording")
        else:
            tried.append(f"{len(recordings)} recording(s), recording split needs 3")
        candidates.append("time")
        for m in candidates:
            parts, purged, names = build(m)
            miss = _missing(labels, parts, classes)
            if not miss or m == "time":
                break
            c, p = miss[0]
            tried.append(f"{m} split leaves class {c!r} without {p} windows")
        reason = f"auto: {m}" + (f" ({'; '.join(tried)})" if tried else "")
    else:
        m = method
        parts, purged, names = build(m)
        reason = f"--split {m}"
    miss = _missing(labels, parts, classes)
    if miss:
        c, p = miss[0]
        more = f" (also: {', '.join(f'{c2!r} in {p2}' for c2, p2 in miss[1:6])})" if len(miss) > 1 else ""
        msg = _advice(rows, labels, idx, m, c, p, source) + more
        if method == "auto":
            msg += f"; the auto rule tried: {reason}"
        raise TrainError(msg)
    as_arr = {p: np.asarray(parts[p], dtype=int) for p in PARTS}
    return Split(method=m, reason=reason, train=as_arr["train"], validation=as_arr["validation"],
                 test=as_arr["test"], purged=np.asarray(purged, dtype=int), units=names)


def unit_folds(rows, labels, idx, method, k, seed=0):
    """k cross-validation folds over ``idx`` for a group or recording split: whole units (groups or
    recordings, as ``method`` says) are held out together, spread over the folds class by class (units
    ordered by their main class, shuffled by ``seed`` within it, dealt round-robin). Returns [(train, test)]
    of positions into ``idx``; fewer than 2 folds ([]) when ``idx`` has fewer than 2 units."""
    idx = [int(i) for i in idx]
    unit_pos = {}
    for p, i in enumerate(idx):
        unit_pos.setdefault(_unit_of(method, rows[i]), []).append(p)
    units = sorted(unit_pos)
    k = min(int(k), len(units))
    if k < 2:
        return []
    rng = np.random.default_rng(seed)
    shuffled = [units[j] for j in rng.permutation(len(units))]
    main = {u: Counter(labels[idx[p]] for p in unit_pos[u]).most_common(1)[0][0] for u in units}
    fold_of = {u: j % k for j, u in enumerate(sorted(shuffled, key=lambda u: main[u]))}
    folds = []
    for b in range(k):
        test = [p for u in units if fold_of[u] == b for p in unit_pos[u]]
        train = [p for u in units if fold_of[u] != b for p in unit_pos[u]]
        folds.append((np.array(sorted(train), dtype=int), np.array(sorted(test), dtype=int)))
    return folds


def trained_on(rows, split: Split) -> dict:
    """The bundle's ``trained_on`` entry: per recording the merged time spans of the windows the models fit
    (train and validation; never test). A row without ``t_start_ns`` / ``t_end_ns`` has no span (old
    sidecars always have them)."""
    recs = []
    for rec, ids in sorted(by_recording(rows, split.fitted).items()):
        spans = [[int(rows[i]["t_start_ns"]), int(rows[i]["t_end_ns"])] for i in ids
                 if rows[i].get("t_start_ns") is not None and rows[i].get("t_end_ns") is not None]
        sha = next((rows[i]["recording_sha256"] for i in ids if rows[i].get("recording_sha256")), None)
        recs.append({"recording": rec, "sha256": sha, "sensor": rows[ids[0]]["sensor"],
                     "spans_ns": _merged(spans)})
    return {"split": split.method, "recordings": recs}


def split_summary(rows, labels, split: Split, classes) -> dict:
    """What ``report.json`` says of the split: method, reason, class counts per part and the groups /
    recordings per part."""
    parts = {}
    for p in PARTS:
        ids = split.part(p)
        cnt = Counter(labels[i] for i in ids)
        parts[p] = {"rows": int(len(ids)), "classes": {c: int(cnt.get(c, 0)) for c in classes},
                    "recordings": sorted({row_recording(rows[i]) for i in ids}),
                    "groups": sorted({g for g in (row_group(rows[i]) for i in ids) if g is not None})}
        if split.method != "time":
            parts[p]["units"] = list(split.units.get(p, []))
    return {"method": split.method, "reason": split.reason, "parts": parts,
            "purged_rows": int(len(split.purged))}
