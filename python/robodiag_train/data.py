"""Reading ``robodiag features`` output (``F.npy`` + ``F.json`` sidecar) and the honest splits.

Windows cut from one recording overlap, so a random split leaks. Every split here is in time within each
recording (``sensor``): the first part of its windows for training, the rest for testing, and windows of
the later part whose time span overlaps the earlier part are dropped (DESIGN.md, "Honest evaluation").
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

    def sensors(self) -> np.ndarray:
        return np.array([r["sensor"] for r in self.rows], dtype=object)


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
    labels = []
    for i, r in enumerate(rows):
        for field in ("sensor", "window"):
            if field not in r:
                raise FeatureFileError(f"{side}: `rows[{i}].{field}` is missing")
        lab = r.get("label")
        labels.append(None if lab is None else lab.get("class"))
    return Features(path, side, X, sidecar, labels)


def class_order(names) -> list:
    """The bundle's class list: known classes in the contracts' order, then others sorted."""
    present = set(n for n in names if n is not None)
    known = [c for c in CANONICAL_CLASSES if c in present]
    return known + sorted(present - set(known))


def _by_sensor(rows, idx):
    groups = {}
    for i in idx:
        groups.setdefault(rows[i]["sensor"], []).append(i)
    for s in groups:
        groups[s].sort(key=lambda i: rows[i]["window"])
    return groups


def _span(row):
    t0 = row.get("t_start_ns")
    t1 = row.get("t_end_ns")
    if t0 is None or t1 is None:
        return float(row["window"]), float(row["window"]) + 1.0
    return float(t0), float(t1)


def time_split(rows, idx, fraction: float):
    """Splits ``idx`` in time within each sensor: the first ``fraction`` of each sensor's windows (by
    rank) go to the first part; of the rest, only windows that start at or after the end of the first
    part's last window go to the second (the straddling ones are dropped). Returns (first, second, dropped)
    as sorted index arrays."""
    first, second, dropped = [], [], []
    for _, ids in _by_sensor(rows, idx).items():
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
    """k folds over ``idx``: each sensor's windows are cut into k contiguous blocks in time; fold b tests
    block b of every sensor and trains on the other blocks minus the windows that overlap the test block
    in time (so no window is in train and overlapping a test window). Returns [(train, test)] of positions
    into ``idx``."""
    idx = np.asarray(idx)
    pos = {int(i): p for p, i in enumerate(idx)}
    groups = _by_sensor(rows, [int(i) for i in idx])
    folds = []
    for b in range(k):
        train, test = [], []
        for _, ids in groups.items():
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
