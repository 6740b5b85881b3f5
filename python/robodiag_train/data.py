"""Reading ``robodiag features`` output (``F.npy`` + ``F.json`` sidecar) and the time-split helpers.

Each sidecar row names its ``sensor``, ``window`` index, time span and ``label``; newer sidecars also name
the ``recording`` (``"<input file name>:<sensor>"``), its content hash ``recording_sha256``, the label's
``group`` and ``segment`` and the ``input`` (an index into ``provenance.inputs``). Old sidecars lack them:
then the recording is the row's sensor and group, segment and hash are none (``row_recording`` and friends
apply those defaults).

Windows cut from one recording overlap, so a random split leaks. The time split here works within each
*run* — a stretch of one recording with one label segment and one class — so a recording that is healthy
and then faulty gives both classes to every part; windows of a later part whose time span overlaps an
earlier part are dropped (DESIGN.md, "Honest evaluation"). ``split.py`` builds the full train /
validation / test split (group, recording or time).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# The order of the known classes (the contracts' list); unknown names follow, sorted.
CANONICAL_CLASSES = [
    "normal",
    "inner_0.007", "inner_0.014", "inner_0.021",
    "ball_0.007", "ball_0.014", "ball_0.021",
    "outer_0.007", "outer_0.014", "outer_0.021",
    "F0_normal", "F1_front_blockage", "F2_root_leakage", "F3_mid_rupture",
]


class FeatureFileError(Exception):
    """A features file or its sidecar is missing or malformed (the message names file and field)."""


@dataclass
class Features:
    """A features file: ``X`` (rows x n_features, float64), its sidecar and the rows' labels."""

    path: Path
    sidecar_path: Path
    X: np.ndarray
    sidecar: dict
    labels: list  # class name per row, or None

    @property
    def rows(self) -> list:
        return self.sidecar["rows"]

    @property
    def pipeline(self) -> dict:
        return self.sidecar["pipeline"]

    @property
    def feature_names(self) -> list:
        return list(self.sidecar.get("feature_names") or [])

    @property
    def inputs(self) -> list:
        """``provenance.inputs`` (``[{"path", "sha256"}]``), or [] for old sidecars."""
        return list((self.sidecar.get("provenance") or {}).get("inputs") or [])

    def sensors(self) -> np.ndarray:
        return np.array([r["sensor"] for r in self.rows], dtype=object)

    def recordings(self) -> np.ndarray:
        return np.array([row_recording(r) for r in self.rows], dtype=object)


def row_recording(row) -> str:
    """The row's recording id (``recording``; old sidecars: the sensor)."""
    rec = row.get("recording")
    return row["sensor"] if rec is None else rec


def row_group(row):
    """The row's group (``group``, else the label's ``group``), or None."""
    g = row.get("group")
    if g is None:
        g = (row.get("label") or {}).get("group")
    return g


def row_segment(row):
    """The labelled segment's index within the sensor, or None (a whole-recording label, old sidecars)."""
    return row.get("segment")


def row_class(row):
    """The row's class name, or None (unlabelled)."""
    return (row.get("label") or {}).get("class")


def sidecar_path(npy: Path) -> Path:
    return Path(npy).with_suffix(".json")


def load_features(path) -> Features:
    path = Path(path)
    side = sidecar_path(path)
    try:
        X = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise FeatureFileError(f"{path}: cannot read as .npy: {e}") from e
    if X.ndim != 2:
        raise FeatureFileError(f"{path}: shape {X.shape}, expected (rows, n_features)")
    X = np.ascontiguousarray(X, dtype=np.float64)
    try:
        sidecar = json.loads(side.read_text())
    except OSError as e:
        raise FeatureFileError(f"{side}: cannot read the features sidecar: {e}") from e
    except json.JSONDecodeError as e:
        raise FeatureFileError(f"{side}: invalid JSON: {e}") from e
    if sidecar.get("format") != "robodiag-features":
        raise FeatureFileError(f"{side}: `format` is {sidecar.get('format')!r}, expected 'robodiag-features'")
    for field in ("pipeline", "rows"):
        if field not in sidecar:
            raise FeatureFileError(f"{side}: `{field}` is missing")
    if "hash" not in sidecar["pipeline"]:
        raise FeatureFileError(f"{side}: `pipeline.hash` is missing")
    rows = sidecar["rows"]
    if len(rows) != X.shape[0]:
        raise FeatureFileError(f"{side}: `rows` has {len(rows)} entries, but {path} has {X.shape[0]} rows")
    names = sidecar.get("feature_names")
    if names is not None and len(names) != X.shape[1]:
        raise FeatureFileError(f"{side}: `feature_names` has {len(names)} names, but {path} has {X.shape[1]} columns")
    if not np.all(np.isfinite(X)):
        bad = np.argwhere(~np.isfinite(X))[0]
        raise FeatureFileError(f"{path}: row {bad[0]} column {bad[1]} is not finite")
    inputs = (sidecar.get("provenance") or {}).get("inputs")
    n_inputs = len(inputs) if isinstance(inputs, list) else None
    labels = []
    for i, r in enumerate(rows):
        for field in ("sensor", "window"):
            if field not in r:
                raise FeatureFileError(f"{side}: `rows[{i}].{field}` is missing")
        lab = r.get("label")
        if lab is not None and not isinstance(lab, dict):
            raise FeatureFileError(f"{side}: `rows[{i}].label` is {type(lab).__name__}, expected an object or null")
        labels.append(None if lab is None else lab.get("class"))
        _check_row_provenance(side, i, r, n_inputs)
    return Features(path, side, X, sidecar, labels)


def _check_row_provenance(side, i, r, n_inputs):
    """The optional per-row recording fields have the documented types (absent is fine: old sidecars)."""
    for field, types, expected in (("recording", (str,), "a string"),
                                   ("recording_sha256", (str, type(None)), "a hex string or null"),
                                   ("group", (str, type(None)), "a string or null"),
                                   ("segment", (int, type(None)), "an integer or null"),
                                   ("input", (int,), "an integer")):
        if field in r and (not isinstance(r[field], types) or isinstance(r[field], bool)):
            raise FeatureFileError(f"{side}: `rows[{i}].{field}` is {r[field]!r}, expected {expected}")
    if "input" in r and n_inputs is not None and not 0 <= r["input"] < n_inputs:
        raise FeatureFileError(f"{side}: `rows[{i}].input` is {r['input']}, but `provenance.inputs` has "
                               f"{n_inputs} entries")


def class_order(names) -> list:
    """The bundle's class list: known classes in the contracts' order, then others sorted."""
    present = set(n for n in names if n is not None)
    known = [c for c in CANONICAL_CLASSES if c in present]
    return known + sorted(present - set(known))


def _span(row):
    t0 = row.get("t_start_ns")
    t1 = row.get("t_end_ns")
    if t0 is None or t1 is None:
        return float(row["window"]), float(row["window"]) + 1.0
    return float(t0), float(t1)


def _time_key(rows, i):
    return (_span(rows[i])[0], rows[i]["window"])


def by_recording(rows, idx) -> dict:
    """``idx`` grouped by recording, each list in time order."""
    groups = {}
    for i in idx:
        groups.setdefault(row_recording(rows[i]), []).append(int(i))
    for ids in groups.values():
        ids.sort(key=lambda i: _time_key(rows, i))
    return groups


def runs(rows, idx) -> list:
    """``idx`` cut into runs: maximal stretches of one recording (in time order) with one label segment and
    one class. Returns a list of ``(recording, segment, class, [row indices in time order])``."""
    out = []
    for rec, ids in by_recording(rows, idx).items():
        cur = None
        for i in ids:
            key = (row_segment(rows[i]), row_class(rows[i]))
            if cur is None or key != (cur[1], cur[2]):
                cur = (rec, key[0], key[1], [])
                out.append(cur)
            cur[3].append(i)
    return out


def time_split(rows, idx, fraction: float):
    """Splits ``idx`` in time within each run (see ``runs``): the first ``fraction`` of each run's windows
    (by rank) go to the first part; of the rest, only windows that start at or after the end of the first
    part's last window go to the second (the straddling ones are dropped). Returns (first, second, dropped)
    as sorted index arrays."""
    first, second, dropped = [], [], []
    for *_, ids in runs(rows, idx):
        n = len(ids)
        n_first = int(math.ceil(fraction * n - 1e-9))
        n_first = min(max(n_first, 1 if n > 1 else n), n - 1 if n > 1 else n)
        head, tail = ids[:n_first], ids[n_first:]
        first += head
        cut = max(_span(rows[i])[1] for i in head) if head else -math.inf
        for i in tail:
            (second if _span(rows[i])[0] >= cut else dropped).append(i)
    return np.array(sorted(first), dtype=int), np.array(sorted(second), dtype=int), np.array(sorted(dropped), dtype=int)


def purged_time_folds(rows, idx, k: int):
    """k folds over ``idx``: each run's windows (see ``runs``) are cut into k contiguous blocks in time; fold
    b tests block b of every run and trains on the other blocks minus the windows that overlap the test block
    in time (so no window is in train and overlapping a test window). Returns [(train, test)] of positions
    into ``idx``."""
    idx = np.asarray(idx)
    pos = {int(i): p for p, i in enumerate(idx)}
    groups = [ids for *_, ids in runs(rows, [int(i) for i in idx])]
    folds = []
    for b in range(k):
        train, test = [], []
        for ids in groups:
            n = len(ids)
            blk = [ids[j] for j in range(n) if (j * k) // n == b]
            if not blk:
                train += ids
                continue
            lo = min(_span(rows[i])[0] for i in blk)
            hi = max(_span(rows[i])[1] for i in blk)
            bset = set(blk)
            test += blk
            for i in ids:
                if i in bset:
                    continue
                s0, s1 = _span(rows[i])
                if s0 < hi and s1 > lo:
                    continue  # overlaps the test block
                train.append(i)
        if test and train:
            folds.append((np.array([pos[i] for i in train]), np.array([pos[i] for i in test])))
    return folds
