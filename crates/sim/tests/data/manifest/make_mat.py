"""Writes signals.mat and signals_z.mat (the same variables, zlib-compressed) for the MAT-file reader's
tests (`crates/sim/src/import/mat.rs`) and the manifest importer's CLI test.

Run from this directory: /work/main/.venv/bin/python make_mat.py
"""
import numpy as np
import scipy.io

i = np.arange(64)
variables = {
    # int16 column vector: -3000, -2900, ..., 3300.
    "cur": (i * 100 - 3000).astype(np.int16).reshape(64, 1),
    # The sample rate, a 1x1 double.
    "fs": np.float64(1000.0),
    # A 2x3 matrix whose column-major order is 0..5.
    "grid": np.arange(6, dtype=np.float64).reshape(3, 2).T,
    # Skipped by the reader: a char array and a complex matrix.
    "label": "healthy then faulty",
    # float64 row vector sin(0.1 i).
    "vib": np.sin(i * 0.1),
    "z": np.array([1 + 2j, 3 - 1j]),
}
scipy.io.savemat("signals.mat", variables, do_compression=False)
scipy.io.savemat("signals_z.mat", variables, do_compression=True)
