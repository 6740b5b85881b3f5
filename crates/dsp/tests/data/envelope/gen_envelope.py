"""Golden vectors for robodiag-dsp's envelope module, from scipy.signal.hilbert (scipy in the .venv that scripts/setup-python.sh makes).

Run from the repository root: .venv/bin/python crates/dsp/tests/data/envelope/gen_envelope.py  (writes envelope_golden.json beside it)
Signal: x[i] = (1 + 0.6 cos(2 pi 7 i / n)) cos(2 pi 0.23 i) + 0.1 sin(0.9 i + 0.2), for n = 64, 65, 1050.
Stored: analytic signal (re, im), envelope, and the envelope spectrum 2|FFT(e - mean e)|/n for k = 0..n/2
(k = 0 set to 0, the Nyquist bin of even n halved), plus a band-limited envelope spectrum (bins whose
frequency in cycles/sample lies in [0.15, 0.31]: analytic signal from those positive bins only).
"""
import os
import json

import numpy as np
from scipy.signal import hilbert


def signal(n):
    i = np.arange(n)
    return (1 + 0.6 * np.cos(2 * np.pi * 7 * i / n)) * np.cos(2 * np.pi * 0.23 * i) + 0.1 * np.sin(0.9 * i + 0.2)


def env_spectrum(e):
    n = len(e)
    s = 2 * np.abs(np.fft.fft(e - e.mean()))[: n // 2 + 1] / n
    s[0] = 0
    if n % 2 == 0:
        s[n // 2] *= 0.5
    return s


cases = []
for n in [64, 65, 1050]:
    x = signal(n)
    z = hilbert(x)
    e = np.abs(z)
    X = np.fft.fft(x)
    k = np.arange(n)
    f = k / n
    keep = (k >= 1) & (k <= n // 2) & (f >= 0.15) & (f <= 0.31)
    g = np.where(keep, 2.0, 0.0)
    if n % 2 == 0:
        g[n // 2] = np.where(keep[n // 2], 1.0, 0.0)
    zb = np.fft.ifft(X * g)
    cases.append({
        "n": n,
        "re": z.real.tolist(), "im": z.imag.tolist(), "envelope": e.tolist(),
        "spectrum": env_spectrum(e).tolist(),
        "band": [0.15, 0.31], "band_spectrum": env_spectrum(np.abs(zb)).tolist(),
    })
json.dump({"generator": "gen_envelope.py", "cases": cases}, open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "envelope_golden.json"), "w"), separators=(",", ":"))
print("ok")
