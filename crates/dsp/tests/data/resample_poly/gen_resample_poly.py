"""Golden vectors for robodiag_dsp::resample::Resampler: scipy.signal.resample_poly(x, up, down) (its default
window ('kaiser', 5.0)) for the sensor rates robodiag meets, resampled to 12 kHz.

Run from the repository root: .venv/bin/python crates/dsp/tests/data/resample_poly/gen_resample_poly.py
(writes resample_poly_golden.json beside it). The streaming resampler's output j equals y[j - delay].
The filter design is checked through `taps_every` / `taps` (every k-th tap, so the 81 381-tap filter of
48 828 -> 12 000 stays small).
"""
import json
import math
import os

import numpy as np
import scipy
from scipy import signal

rng = np.random.default_rng(20261220)
cases = []
for fs_in, fs_out in ((51_200, 12_000), (20_000, 12_000), (48_828, 12_000)):
    g = math.gcd(fs_in, fs_out)
    up, down = fs_out // g, fs_in // g
    n = 3000
    t = np.arange(n) / fs_in
    # Tones in the passband (1 kHz, 4.5 kHz), one above the output Nyquist (7.9 kHz, aliased away), noise.
    x = (np.sin(2 * np.pi * 1000 * t) + 0.5 * np.sin(2 * np.pi * 4500 * t + 0.3)
         + 0.25 * np.sin(2 * np.pi * 7900 * t) + 0.1 * rng.standard_normal(n))
    y = signal.resample_poly(x, up, down)
    # The filter resample_poly designs (scipy/signal/_signaltools.py: firwin(2*half_len+1, 1/max_rate,
    # window=('kaiser', 5.0)) * up).
    max_rate = max(up, down)
    half_len = 10 * max_rate
    h = signal.firwin(2 * half_len + 1, 1.0 / max_rate, window=("kaiser", 5.0)) * up
    every = max(1, len(h) // 400)
    cases.append({"input_hz": fs_in, "output_hz": fs_out, "up": up, "down": down, "taps_len": len(h),
                  "taps_every": every, "taps": h[::every].tolist(), "x": x.tolist(), "y": y.tolist()})
with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "resample_poly_golden.json"), "w") as f:
    json.dump({"source": "scipy " + scipy.__version__, "cases": cases}, f)
