"""Generates pca_groups.json, the golden vectors of the per-modality PCA (``preprocessing.pca_groups``,
src/preprocess.rs). Run from this directory with the project venv:
../../../../.venv/bin/python gen_pca_groups.py

Two modalities as in the second paper's pipeline: 15 "mpe" features (correlated, three blocks of five) and
3 "cloud" features, interleaved in the row so that the groups' feature indices are not contiguous. The
preprocessing is fitted by the trainer (robodiag_train.train._fit_preprocessing: GroupedPCA, each group a
scikit-learn PCA); the expected outputs come from scikit-learn directly: each group's own ``PCA.transform``
of its (scaled) columns, concatenated in group order. Cases: no scaler, 3 components per modality; z-score
scaler, 5 per modality (the 3-feature group keeps all 3).
"""

import json
import sys
from pathlib import Path

import numpy as np
from sklearn.decomposition import PCA
from sklearn.preprocessing import StandardScaler

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[3] / "python"))
from robodiag_train.train import _fit_preprocessing, modality_groups  # noqa: E402

rng = np.random.default_rng(19)
N = 300
latent = rng.normal(0, 1, (N, 3))
mpe = np.repeat(latent, 5, axis=1) * np.linspace(0.5, 1.5, 15) + rng.normal(0, 0.1, (N, 15)) + 0.4
cloud = np.column_stack([latent[:, 0] * 3 + 50, np.abs(latent[:, 1]) + 0.2, rng.gamma(2.0, 0.05, N)])
# Interleave: cloud features at positions 2, 9 and 17.
names, cols = [], []
mi = 0
for pos in range(18):
    if pos in (2, 9, 17):
        k = (2, 9, 17).index(pos)
        names.append(["cloud_ex", "cloud_en", "cloud_he"][k])
        cols.append(cloud[:, k])
    else:
        names.append(f"mpe_imf{mi // 5 + 1}_s{mi % 5 + 1}")
        cols.append(mpe[:, mi])
        mi += 1
X = np.column_stack(cols)
fit, test = X[:200], X[200:]
groups = modality_groups(names, X.shape[1])

cases = []
for scaler, per_group in (("none", 3), ("z-score", 5)):
    steps, spec = _fit_preprocessing(fit, scaler, None, groups, per_group)
    Z_fit, Z_test = fit, test
    if scaler == "z-score":
        s = StandardScaler().fit(fit)
        Z_fit, Z_test = s.transform(fit), s.transform(test)
    expected = []
    for name, idx in groups:
        p = PCA(n_components=min(per_group, len(idx))).fit(Z_fit[:, idx])
        expected.append(p.transform(Z_test[:, idx]))
    expected = np.hstack(expected)
    # The trainer's own transform agrees with scikit-learn's.
    Zt = test
    for st in steps:
        Zt = st.transform(Zt)
    assert np.allclose(Zt, expected, rtol=0, atol=1e-12), np.abs(Zt - expected).max()
    cases.append({"scaler": scaler, "per_group": per_group, "preprocessing": spec,
                  "n_out": int(expected.shape[1]), "expected": expected.tolist()})

out = {"generator": "gen_pca_groups.py (scikit-learn PCA per group)", "feature_names": names,
       "n_features": int(X.shape[1]), "rows": test.tolist(), "cases": cases}
(HERE / "pca_groups.json").write_text(json.dumps(out))
print(f"wrote pca_groups.json: {len(test)} rows, cases {[c['n_out'] for c in cases]} outputs")
