"""Golden vectors for robodiag_dsp::resample: scipy.signal's decimation FIR (firwin(20q+1, 1/q, 'hamming'),
as scipy.signal.decimate(ftype='fir') designs it) applied causally: lfilter(b, 1, x)[::q].

Run from the repository root: .venv/bin/python crates/dsp/tests/data/resample/gen_resample.py  (writes resample_golden.json and lowpass_golden.json beside it)
"""
import os
import json

import numpy as np
from scipy import signal

rng = np.random.default_rng(20261214)
cases = []
for q in (2, 3, 4):
    n = 20 * q + 1
    b = signal.firwin(n, 1.0 / q, window="hamming")
    x = rng.standard_normal(331)
    y = signal.lfilter(b, 1.0, x)[::q]
    cases.append({"factor": q, "taps": b.tolist(), "x": x.tolist(), "y": y.tolist()})
with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "resample_golden.json"), "w") as f:
    json.dump({"source": "scipy " + __import__("scipy").__version__, "cases": cases}, f)

# Plain low-pass filters (factor 1), as the engine's conditioning stage designs them.
lowpass = []
for cutoff, n in ((0.8, 101), (0.5, 61)):
    b = signal.firwin(n, cutoff, window="hamming")
    x = rng.standard_normal(257)
    lowpass.append({"cutoff": cutoff, "numtaps": n, "taps": b.tolist(), "x": x.tolist(),
                    "y": signal.lfilter(b, 1.0, x).tolist()})
with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "lowpass_golden.json"), "w") as f:
    json.dump({"source": "scipy " + __import__("scipy").__version__, "cases": lowpass}, f)
