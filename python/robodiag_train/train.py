"""Training and export of a robodiag bundle (schema: ``crates/models/src/bundle.rs``)."""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from sklearn.decomposition import PCA
from sklearn.preprocessing import MinMaxScaler, StandardScaler

from . import __version__
from .data import class_order, load_features, purged_time_folds
from .split import TrainError, make_split, split_summary, trained_on, unit_folds
from .taxonomy import taxonomy
from .dbn import DbnOptions, train_dbn
from .forest import export_forest, forest_proba, make_forest, optimize
from .report import confusion_png, metrics

# Fusion defaults written into bundles (the engine maps them to the fusion crate):
# - rule "improved": the first paper's distance-weighted D-S combination, robust to one conflicting model.
# - temporal_window 3: a verdict fuses the evidence of three consecutive windows (the first paper fuses
#   several windows; three cuts single-window errors without delaying a verdict by more than 2 hops).
# - conflict_threshold 0.95: above K = 0.95 Dempster's normalisation amplifies noise (Zadeh's paradox);
#   the engine then reports "undecided" rather than a confident wrong class.
# - min_belief 0.5: the chosen class must hold the majority of the mass, so no other class can tie it.
# - max_uncertainty 0.3: mass on Θ comes from discounting by reliability (1 - r per model, shrinking with
#   each combined evidence); more than 0.3 left means the evidence is too weak to act on.
# - min_margin 0.1: best and second-best beliefs must differ by 0.1, refusing near ties between adjacent
#   fault sizes.
DEFAULT_FUSION = {
    "rule": "improved",
    "conflict_threshold": 0.95,
    "temporal_window": 3,
    "min_belief": 0.5,
    "max_uncertainty": 0.3,
    "min_margin": 0.1,
}


# The healthy baseline (crates/models/src/baseline.rs): a window whose raw features lie farther than
# BASELINE_FACTOR x the 99th percentile of the healthy validation windows' Mahalanobis distances from the
# healthy training windows is "novel": the engine refuses to call it healthy (undecided instead). On the
# CWRU recordings healthy held-out windows lie at 16-20 and every fault class at a median of 100-500, so a
# factor of 2 keeps healthy windows healthy with room for drift and still catches unseen faults.
# The healthy class is named by `--healthy-class` (default "normal", the CWRU and contracts' name).
HEALTHY_CLASS = "normal"
BASELINE_FACTOR = 2.0


def fit_baseline(X, y, classes, fit_idx, val_idx, healthy=HEALTHY_CLASS, factor=BASELINE_FACTOR):
    """The bundle's ``baseline`` entry from the healthy windows (fit on ``fit_idx``, threshold from
    ``val_idx``), or None when the healthy class is absent or has too few windows."""
    from sklearn.covariance import LedoitWolf

    if healthy not in classes:
        return None
    k = classes.index(healthy)
    fit = np.asarray([i for i in fit_idx if y[i] == k], dtype=int)
    val = np.asarray([i for i in val_idx if y[i] == k], dtype=int)
    if len(fit) < 10 or len(val) < 3:
        return None
    mean = X[fit].mean(axis=0)
    std = X[fit].std(axis=0)
    scale = np.where(std > 0, std, 1.0)
    lw = LedoitWolf().fit((X[fit] - mean) / scale)
    precision = 0.5 * (lw.precision_ + lw.precision_.T)
    d_val = baseline_distance({"mean": mean, "scale": scale, "precision": precision}, X[val])
    threshold = float(factor * np.quantile(d_val, 0.99))
    return {
        "class": healthy,
        "mean": mean.tolist(),
        "scale": scale.tolist(),
        "precision": precision.ravel().tolist(),
        "threshold": threshold,
        "calibration": {
            "method": f"Ledoit-Wolf precision of z-scored healthy windows; threshold = {factor} x p99 of the "
                      "healthy validation windows' distances",
            "fit_windows": int(len(fit)), "validation_windows": int(len(val)),
            "shrinkage": float(lw.shrinkage_), "factor": factor,
            "validation_p50": float(np.quantile(d_val, 0.5)), "validation_p99": float(np.quantile(d_val, 0.99)),
            "validation_max": float(d_val.max()),
        },
    }


def baseline_distance(baseline, X):
    """Mahalanobis distances of raw feature rows to a baseline entry (what the Rust baseline computes)."""
    mean = np.asarray(baseline["mean"], dtype=np.float64)
    scale = np.asarray(baseline["scale"], dtype=np.float64)
    n = len(mean)
    P = np.asarray(baseline["precision"], dtype=np.float64).reshape(n, n)
    Z = (np.asarray(X, dtype=np.float64) - mean) / scale
    return np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", Z, P, Z), 0.0))


def modality_groups(feature_names, n_features):
    """The modalities of a feature row: features grouped by their block prefix (the name up to the first
    ``_``: ``mpe_imf1_s1`` -> ``mpe``, ``cloud_ex`` -> ``cloud``), in order of first appearance. One block
    reads one channel, so for the second paper's pipeline the groups are its two sensors (force: ``mpe``,
    inductance: ``cloud``). Without names, one group ``all``. Returns ``[(name, [indices])]``."""
    if not feature_names or len(feature_names) != n_features:
        return [("all", list(range(n_features)))]
    groups = {}
    for i, name in enumerate(feature_names):
        groups.setdefault(name.split("_", 1)[0], []).append(i)
    return list(groups.items())


class GroupedPCA:
    """PCA per feature group ("PCA alignment per modality", the second paper §4.2): each group's columns
    are reduced by their own scikit-learn ``PCA`` to ``min(n_components, group size)`` components and the
    groups' outputs are concatenated in group order. ``groups`` is ``[(name, [feature indices])]`` and must
    take every feature exactly once. ``to_spec()`` is the bundle's ``preprocessing.pca_groups``
    (``crates/models/src/preprocess.rs``)."""

    def __init__(self, groups, n_components: int):
        if int(n_components) < 1:
            raise TrainError(f"--pca-per-modality {n_components}: expected at least 1 component per modality")
        seen = sorted(i for _, idx in groups for i in idx)
        if seen != list(range(len(seen))):
            raise TrainError("PCA groups must take every feature exactly once")
        self.groups = [(name, list(idx)) for name, idx in groups]
        self.n_components = int(n_components)
        self.pcas = []

    def fit(self, X):
        X = np.asarray(X, dtype=np.float64)
        self.pcas = [PCA(n_components=min(self.n_components, len(idx), len(X))).fit(X[:, idx])
                     for _, idx in self.groups]
        return self

    def transform(self, X):
        X = np.asarray(X, dtype=np.float64)
        return np.hstack([p.transform(X[:, idx]) for p, (_, idx) in zip(self.pcas, self.groups)])

    def output_names(self):
        return [f"{name}_pc{c}" for p, (name, _) in zip(self.pcas, self.groups) for c in range(p.n_components_)]

    def to_spec(self):
        return [{"name": name, "features": [int(i) for i in idx], "mean": p.mean_.tolist(),
                 "components": p.components_.tolist(), "whiten": False,
                 "explained_variance": p.explained_variance_.tolist()}
                for p, (name, idx) in zip(self.pcas, self.groups)]


def _fit_preprocessing(X, scaler: str, pca: int | None, pca_groups=None, pca_per_group: int | None = None):
    """Fits the scaler, then PCA over all features (``pca`` components) or per group (``pca_groups``, each
    to ``pca_per_group`` components); not both. Returns (steps, the bundle's ``preprocessing``)."""
    if pca and pca_per_group:
        raise TrainError("--pca and --pca-per-modality exclude each other")
    steps, spec = [], {}
    if scaler == "min-max":
        s = MinMaxScaler().fit(X)
        steps.append(s)
        spec["scaler"] = {"kind": "min_max", "scale": s.scale_.tolist(), "min": s.min_.tolist()}
    elif scaler == "z-score":
        s = StandardScaler().fit(X)
        steps.append(s)
        spec["scaler"] = {"kind": "z_score", "mean": s.mean_.tolist(), "scale": s.scale_.tolist()}
    elif scaler != "none":
        raise TrainError(f"--scaler {scaler}: expected none, min-max or z-score")
    if pca:
        Z = X
        for s in steps:
            Z = s.transform(Z)
        p = PCA(n_components=int(pca)).fit(Z)
        steps.append(p)
        spec["pca"] = {"mean": p.mean_.tolist(), "components": p.components_.tolist(), "whiten": False,
                       "explained_variance": p.explained_variance_.tolist()}
    if pca_per_group:
        Z = X
        for s in steps:
            Z = s.transform(Z)
        g = GroupedPCA(pca_groups, pca_per_group).fit(Z)
        steps.append(g)
        spec["pca_groups"] = g.to_spec()
    return steps, spec


def _apply(steps, X):
    for s in steps:
        X = s.transform(X)
    return X


def train_bundle(features_path, out_dir, models, *, trials=30, seed=0, scaler=None, pca=None, cv_folds=5,
                 train_fraction=0.7, val_fraction=0.2, dbn_options: DbnOptions | None = None, log=print,
                 forest_params: dict | None = None, healthy_baseline: bool = True, split: str = "auto",
                 healthy_class: str | None = None, pca_per_modality: int | None = None,
                 fusion: dict | None = None):
    """Trains ``models`` (a list of "dbn", "random_forest", "extra_trees") on a features file and writes
    a bundle to ``out_dir`` with ``report.json``, ``TRAINED_WITH.md`` (its split section) and
    confusion-matrix PNGs. Returns a dict: ``bundle`` (what bundle.json holds), ``models`` (name -> fitted
    model: scikit-learn estimator or ``Dbn``), ``preprocess`` (the fitted scaler / PCA steps, in order),
    ``split`` (``train`` = the rows the final models fit, i.e. train + validation; ``fit``, ``validation``,
    ``test`` and ``purged`` row indices; ``method``) and ``split_info`` (the ``split.Split``).
    ``split`` is one of ``split.SPLIT_METHODS`` (see ``split.py`` for the methods and the auto rule); every
    class must get windows in train, validation and test, else ``TrainError``. Unlabelled rows are ignored
    (their count is logged). ``forest_params`` (kind -> parameters) skips the Bayesian search for those
    kinds and uses them as given (the evaluation reuses one search across seeds). ``healthy_baseline`` adds
    the ``baseline`` entry (see ``fit_baseline``) for the class named ``healthy_class``: None means
    ``HEALTHY_CLASS`` ("normal") when present; a name given must be one of the classes (else
    ``TrainError``). ``pca_per_modality`` reduces each modality (``modality_groups``) by its own PCA to that
    many components (``preprocessing.pca_groups``). ``fusion`` overrides entries of the bundle's fusion
    settings (``DEFAULT_FUSION``), e.g. ``{"rule": "voting", "temporal_window": 1}``."""
    t_start = time.time()
    feats = load_features(features_path)
    rows = feats.rows
    labelled = np.array([i for i, c in enumerate(feats.labels) if c is not None], dtype=int)
    if len(labelled) == 0:
        raise TrainError(f"{feats.sidecar_path}: no row has a `label` (rows[i].label.class)")
    n_unlabelled = len(rows) - len(labelled)
    if n_unlabelled:
        log(f"[split] ignoring {n_unlabelled} unlabelled row(s) of {len(rows)}")
    classes = class_order(feats.labels[i] for i in labelled)
    if len(classes) < 2:
        raise TrainError(f"{feats.sidecar_path}: labels name {len(classes)} class(es), need at least 2")
    if healthy_class is not None and healthy_baseline and healthy_class not in classes:
        raise TrainError(f"{feats.sidecar_path}: --healthy-class {healthy_class}: no such class; the labels name "
                         f"{', '.join(classes)}")
    healthy_class = HEALTHY_CLASS if healthy_class is None else healthy_class
    cid = {c: k for k, c in enumerate(classes)}
    y_all = np.full(len(rows), -1, dtype=int)
    for i in labelled:
        y_all[i] = cid[feats.labels[i]]

    sp = make_split(rows, feats.labels, labelled, classes, split, seed=seed, train_fraction=train_fraction,
                    val_fraction=val_fraction, source=str(feats.sidecar_path))
    fit_idx, val_idx, test_idx = sp.train, sp.validation, sp.test
    train_idx = sp.fitted
    summary = split_summary(rows, feats.labels, sp, classes)
    log(f"[split] {sp.method} ({sp.reason}): train {len(fit_idx)}, validation {len(val_idx)}, "
        f"test {len(test_idx)} windows, {len(sp.purged)} purged")
    if scaler is None:
        scaler = "min-max" if "dbn" in models else "none"
    if "dbn" in models and (scaler != "min-max" or pca or pca_per_modality):
        raise TrainError("the DBN needs inputs in [0, 1]: use --scaler min-max and no --pca")

    X_all = feats.X
    groups = modality_groups(feats.feature_names, X_all.shape[1]) if pca_per_modality else None
    steps, pre_spec = _fit_preprocessing(X_all[train_idx], scaler, pca, groups, pca_per_modality)
    if pca_per_modality:
        log(f"[pca] per modality, up to {pca_per_modality} components each: "
            + ", ".join(f"{g['name']} {len(g['features'])} -> {len(g['components'])}" for g in pre_spec["pca_groups"]))
    Z_all = _apply(steps, X_all)
    n_model_in = Z_all.shape[1]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    opts = dbn_options or DbnOptions(seed=seed)

    entries, report_models, training_models, fitted = [], {}, {}, {}
    for kind in models:
        t0 = time.time()
        info = {}
        if kind == "dbn":
            def fit(idx, opts=opts):
                return train_dbn(Z_all[idx], y_all[idx], len(classes), opts)

            def proba(m, idx):
                return m.predict_proba(Z_all[idx])

            params = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(opts).items()}
            params["layers"] = [n_model_in, *opts.hidden, len(classes)]
            name, fname = "dbn", "dbn.json"
        else:
            # The search's folds hold out what the split holds out: whole groups / recordings (when the
            # training part has at least 2), else purged time blocks of each run.
            folds, cv = [], "purged time-block folds"
            if sp.method != "time":
                folds = unit_folds(rows, feats.labels, train_idx, sp.method, cv_folds, seed)
                cv = f"{sp.method} folds"
            if len(folds) < 2:
                folds, cv = purged_time_folds(rows, train_idx, cv_folds), "purged time-block folds"
            if len(folds) < 2:
                raise TrainError(f"{feats.sidecar_path}: too few training windows for {cv_folds}-fold CV")
            if forest_params and kind in forest_params:
                params, hist = dict(forest_params[kind]), []
                log(f"[{kind}] given parameters {params} (no search)")
            else:
                log(f"[{kind}] Bayesian optimization: {trials} trials, {len(folds)} {cv}")
                params, hist = optimize(kind, Z_all[train_idx], y_all[train_idx], folds, trials, seed)
            info["search_history"] = hist
            info["search_space"] = {"n_estimators": [10, 100], "max_depth": [10, 200],
                                    "min_samples_split": [2, 50], "min_samples_leaf": [1, 20]}
            info["cv_folds"] = len(folds)
            info["cv"] = cv

            def fit(idx, kind=kind, params=params):
                return make_forest(kind, params, seed).fit(Z_all[idx], y_all[idx])

            def proba(m, idx):
                return forest_proba(m, Z_all[idx], len(classes))

            name, fname = kind, f"{kind}.json"
        # Reliability: validation accuracy of the model fitted on the earlier part of the training windows.
        if len(val_idx):
            m_val = fit(fit_idx)
            reliability = float((proba(m_val, val_idx).argmax(axis=1) == y_all[val_idx]).mean())
        else:
            reliability = 0.5
        model = fit(train_idx)
        file = model.to_file(len(classes)) if kind == "dbn" else export_forest(model, kind, len(classes))
        (out_dir / fname).write_text(json.dumps(file))
        test_pred = proba(model, test_idx).argmax(axis=1) if len(test_idx) else np.array([], dtype=int)
        rep = metrics(y_all[test_idx], test_pred, classes)
        rep["train_accuracy"] = float((proba(model, train_idx).argmax(axis=1) == y_all[train_idx]).mean())
        rep["validation_accuracy"] = reliability
        if kind != "dbn":
            imp = file["feature_importances"]
            if pca_per_modality:
                names = steps[-1].output_names()
            elif not pca and len(feats.feature_names) == n_model_in:
                names = feats.feature_names
            else:
                names = [f"pc{i}" for i in range(n_model_in)]
            order = np.argsort(imp)[::-1]
            rep["feature_importances"] = [{"feature": names[i] if i < len(names) else str(i), "importance": float(imp[i])} for i in order]
        if rep.get("n"):
            png = out_dir / f"confusion_{name}.png"
            confusion_png(rep["confusion_matrix"], classes, f"{name}: test accuracy {rep['accuracy']:.3f}", png)
            rep["confusion_png"] = png.name
        info["train_seconds"] = round(time.time() - t0, 3)
        if kind == "dbn":
            info["history"] = model.history
        report_models[name] = rep
        fitted[name] = model
        training_models[name] = info
        entries.append({"name": name, "kind": kind, "file": fname, "reliability": reliability, "params": params})
        log(f"[{name}] reliability (validation accuracy) {reliability:.4f}, test accuracy {rep.get('accuracy', float('nan')):.4f}")

    bundle = {
        "format": "robodiag-bundle",
        "version": 1,
        "pipeline": feats.pipeline,
        "classes": classes,
        "n_features": int(X_all.shape[1]),
        "preprocessing": pre_spec,
        "models": entries,
        "fusion": {**DEFAULT_FUSION, **(fusion or {})},
        "training": {
            "created_by": f"robodiag-train {__version__}",
            "features": os.fspath(feats.path),
            "features_provenance": feats.sidecar.get("provenance"),
            "seed": seed,
            "split": {"method": SPLIT_DESCRIPTIONS[sp.method], "kind": sp.method, "reason": sp.reason,
                      "train_fraction": train_fraction, "validation_fraction_of_train": val_fraction,
                      "train_rows": int(len(train_idx)), "test_rows": int(len(test_idx)),
                      "fit_rows": int(len(fit_idx)), "validation_rows": int(len(val_idx)),
                      "dropped_rows": int(len(sp.purged)), "unlabelled_rows": int(n_unlabelled)},
            "models": training_models,
            "seconds": round(time.time() - t_start, 3),
        },
    }
    baseline = None
    if healthy_baseline:
        baseline = fit_baseline(X_all, y_all, classes, fit_idx, val_idx, healthy=healthy_class)
        if baseline is None:
            why = ("not among the classes" if healthy_class not in classes
                   else "has too few windows (needs 10 train, 3 validation)")
            log(f"[baseline] none: healthy class {healthy_class!r} {why}")
    if baseline is not None:
        bundle["baseline"] = baseline
        log(f"[baseline] healthy class {baseline['class']!r}: threshold {baseline['threshold']:.2f} "
            f"(validation p99 {baseline['calibration']['validation_p99']:.2f})")
    if feats.feature_names:
        bundle["feature_names"] = feats.feature_names
    bundle["trained_on"] = trained_on(rows, sp)
    tax = taxonomy(rows, classes)
    if tax is not None:
        bundle["taxonomy"] = tax
    (out_dir / "bundle.json").write_text(json.dumps(bundle, indent=1))
    (out_dir / "report.json").write_text(json.dumps({"classes": classes, "models": report_models,
                                                     "split": summary}, indent=1))
    write_trained_with(out_dir / "TRAINED_WITH.md", summary, classes, report_models)
    return {"bundle": bundle, "models": fitted, "preprocess": steps,
            "split": {"train": train_idx, "fit": fit_idx, "validation": val_idx, "test": test_idx,
                      "purged": sp.purged, "method": sp.method},
            "split_info": sp}


SPLIT_DESCRIPTIONS = {
    "time": "in time within each recording; straddling windows dropped",
    "recording": "whole recordings to train, validation and test; stratified by class",
    "group": "whole groups (the label's group) to train, validation and test; stratified by class",
}

SECTION_BEGIN = "<!-- robodiag-train: split (generated; edits between these markers are replaced) -->"
SECTION_END = "<!-- robodiag-train: end of split -->"


def split_markdown(summary, classes, report_models) -> str:
    """The generated split section of ``TRAINED_WITH.md``: the split, the class counts per part, which
    recordings / groups went where, and the test accuracies."""
    lines = [SECTION_BEGIN, "## Split", "",
             f"Method: `{summary['method']}` ({summary['reason']}); {summary['purged_rows']} window(s) purged "
             "for overlapping an earlier part in time. The models fit train + validation; the reliabilities "
             "are validation accuracies of models fit on train alone; the test part is scored only.", "",
             "| class | train | validation | test |", "|---|---|---|---|"]
    parts = summary["parts"]
    for c in classes:
        cells = " | ".join(str(parts[p]["classes"][c]) for p in ("train", "validation", "test"))
        lines.append(f"| {c} | {cells} |")
    lines.append("")
    for p in ("train", "validation", "test"):
        recs = parts[p]["recordings"]
        groups = parts[p]["groups"]
        shown = ", ".join(f"`{r}`" for r in recs[:40]) + (f", … ({len(recs)} in all)" if len(recs) > 40 else "")
        line = f"- {p}: {len(recs)} recording(s): {shown}"
        if groups:
            line += "; groups: " + ", ".join(f"`{g}`" for g in groups)
        lines.append(line)
    lines.append("")
    for name, rep in report_models.items():
        if rep.get("n"):
            lines.append(f"- {name}: test accuracy {rep['accuracy']:.4f} on {rep['n']} windows, validation "
                         f"accuracy {rep['validation_accuracy']:.4f}")
    lines.append(SECTION_END)
    return "\n".join(lines) + "\n"


def write_trained_with(path: Path, summary, classes, report_models):
    """Writes the split section into ``TRAINED_WITH.md``: replaces the generated section of an existing
    file (keeping the hand-written rest), appends it to a file without one, or creates the file."""
    section = split_markdown(summary, classes, report_models)
    if path.exists():
        text = path.read_text()
        a, b = text.find(SECTION_BEGIN), text.find(SECTION_END)
        if a >= 0 and b > a:
            text = text[:a] + section + text[b + len(SECTION_END):].lstrip("\n")
        else:
            text = text.rstrip("\n") + "\n\n" + section
    else:
        text = "# How this bundle was made\n\nWritten by `robodiag-train`.\n\n" + section
    path.write_text(text)
