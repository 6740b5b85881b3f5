"""PCA per modality (``GroupedPCA``, ``--pca-per-modality``): the groups, the transform against scikit-learn,
the bundle's ``preprocessing.pca_groups`` and the fusion settings written by ``train_bundle``."""

import json

import numpy as np
import pytest
from sklearn.decomposition import PCA

from conftest import write_features
from robodiag_train.cli import main
from robodiag_train.split import TrainError
from robodiag_train.train import GroupedPCA, modality_groups, train_bundle

QUIET = {"log": lambda m: None}


def test_modality_groups_follow_the_block_prefix():
    names = ["mpe_imf1_s1", "mpe_imf1_s2", "cloud_ex", "mpe_imf2_s1", "cloud_en"]
    assert modality_groups(names, 5) == [("mpe", [0, 1, 3]), ("cloud", [2, 4])]
    assert modality_groups(None, 3) == [("all", [0, 1, 2])]
    assert modality_groups(["a_x"], 2) == [("all", [0, 1])]  # names that do not fit the row


def test_grouped_pca_is_sklearn_per_group_and_its_spec_reproduces_it():
    rng = np.random.default_rng(4)
    X = rng.normal(0, 1, (120, 7)) @ rng.normal(0, 1, (7, 7))
    groups = [("a", [0, 2, 4, 6]), ("b", [1, 3, 5])]
    g = GroupedPCA(groups, 2).fit(X[:80])
    Z = g.transform(X[80:])
    want = np.hstack([PCA(2).fit(X[:80][:, idx]).transform(X[80:][:, idx]) for _, idx in groups])
    assert Z.shape == (40, 4)
    assert np.allclose(Z, want, atol=1e-12)
    # The spec, applied as the Rust loader does (x·Cᵀ − mean·Cᵀ per group), gives the same rows.
    spec = g.to_spec()
    assert [s["name"] for s in spec] == ["a", "b"]
    out = np.hstack([X[80:][:, s["features"]] @ np.asarray(s["components"]).T
                     - np.asarray(s["mean"]) @ np.asarray(s["components"]).T for s in spec])
    assert np.allclose(out, want, atol=1e-12)
    assert g.output_names() == ["a_pc0", "a_pc1", "b_pc0", "b_pc1"]
    # A group smaller than the component count keeps all its features.
    assert GroupedPCA([("a", [0]), ("b", [1, 2])], 2).fit(X[:, :3]).transform(X[:5, :3]).shape == (5, 3)


def test_grouped_pca_refuses_overlapping_or_partial_groups():
    with pytest.raises(TrainError):
        GroupedPCA([("a", [0, 1]), ("b", [1, 2])], 1)
    with pytest.raises(TrainError):
        GroupedPCA([("a", [0, 2])], 1)
    with pytest.raises(TrainError):
        GroupedPCA([("a", [0])], 0)


def _two_modality_features(path):
    X, side = write_features(path, n_sensors=6, windows=60, n_features=6, seed=11)
    side["feature_names"] = ["mpe_a", "mpe_b", "mpe_c", "mpe_d", "cloud_ex", "cloud_en"]
    path.with_suffix(".json").write_text(json.dumps(side))
    return X


def test_train_bundle_writes_pca_groups_and_the_voting_rule(tmp_path):
    X = _two_modality_features(tmp_path / "F.npy")
    res = train_bundle(tmp_path / "F.npy", tmp_path / "b", ["random_forest", "extra_trees"], trials=3, seed=0,
                       split="time", pca_per_modality=2, fusion={"rule": "voting", "temporal_window": 1}, **QUIET)
    bundle = json.loads((tmp_path / "b" / "bundle.json").read_text())
    groups = bundle["preprocessing"]["pca_groups"]
    assert [(g["name"], g["features"], len(g["components"])) for g in groups] == [
        ("mpe", [0, 1, 2, 3], 2), ("cloud", [4, 5], 2)]
    assert "pca" not in bundle["preprocessing"]
    assert bundle["fusion"]["rule"] == "voting" and bundle["fusion"]["temporal_window"] == 1
    assert bundle["fusion"]["min_belief"] == 0.5  # the other defaults stay
    assert [m["name"] for m in bundle["models"]] == ["random_forest", "extra_trees"]
    # The bundle's spec reproduces the trainer's transform (what the models were fitted on).
    fit_rows = res["split"]["train"]
    want = np.hstack([PCA(2).fit(X[fit_rows][:, g["features"]]).transform(X[:, g["features"]]) for g in groups])
    got = res["preprocess"][-1].transform(X)
    assert np.allclose(got, want, atol=1e-10)
    report = json.loads((tmp_path / "b" / "report.json").read_text())
    names = {f["feature"] for f in report["models"]["random_forest"]["feature_importances"]}
    assert names == {"mpe_pc0", "mpe_pc1", "cloud_pc0", "cloud_pc1"}


def test_cli_pca_per_modality_excludes_pca(tmp_path, capsys):
    _two_modality_features(tmp_path / "F.npy")
    rc = main(["forest", "--features", str(tmp_path / "F.npy"), "--out", str(tmp_path / "b"), "--trials", "2",
               "--pca", "2", "--pca-per-modality", "2"])
    assert rc == 2
    assert "exclude each other" in capsys.readouterr().err
