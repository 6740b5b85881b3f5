"""Golden vectors for robodiag-physics: the spectral-kurtosis filter bank, the squared envelope spectrum
and the defect statistics, computed independently with numpy / scipy from the definitions in the crate
docs (src/lib.rs, src/kurtogram.rs, src/detect.rs).

Run from the repository root:
    /work/main/.venv/bin/python crates/physics/tests/data/make_golden.py
writes crates/physics/tests/data/golden.json.
"""

import json
import math
from pathlib import Path

import numpy as np
import scipy.fft
import scipy.signal

HERE = Path(__file__).resolve().parent


def fault_frequencies(balls, d, pd, angle_deg, fr):
    k = d / pd * math.cos(math.radians(angle_deg))
    return dict(
        shaft=fr,
        ftf=0.5 * fr * (1 - k),
        bpfo=0.5 * balls * fr * (1 - k),
        bpfi=0.5 * balls * fr * (1 + k),
        bsf=pd / (2 * d) * fr * (1 - k * k),
    )


def band_counts(max_level):
    out = [(0.0, 1)]
    if max_level >= 1:
        out.append((1.0, 2))
    for k in range(2, max_level + 1):
        out.append((k - 1 + 0.6, 3 << (k - 2)))
        out.append((float(k), 1 << k))
    return out


def levels(n, max_level, min_bins):
    half = n // 2
    out = []
    for level, nb in band_counts(max_level):
        bins = half // nb
        if bins < max(min_bins, 2):
            break
        out.append((level, nb, bins))
    return out


def whitened(x):
    X = scipy.fft.rfft(x)
    X[0] = 0
    mag = np.abs(X)
    W = np.where(mag > 0, X / np.where(mag > 0, mag, 1), 0)
    return W


def sk_complex(c):
    p = np.abs(c) ** 2
    if p.sum() <= 0:
        return 0.0
    return float(np.mean(p**2) / np.mean(p) ** 2 - 2)


def stage(x, fs, fr, geom, max_level=6, min_bins=8, band_lo=500.0, band_hi_fraction=0.85, harmonics=3):
    n = len(x)
    half = n // 2
    df = fs / n
    keep = (max(math.ceil(band_lo / df), 1), min(math.floor(band_hi_fraction * fs / 2 / df), half))
    W = whitened(x)
    kurt = []
    layout = levels(n, max_level, min_bins)
    f = fault_frequencies(*geom, fr)
    fam = dict(
        inner_race=(f["bpfi"], f["shaft"]),
        outer_race=(f["bpfo"], 0.0),
        ball=(2 * f["bsf"], f["ftf"]),
        cage=(f["ftf"], 0.0),
    )
    min_bw = max(harmonics * fam[d][0] + fam[d][1] for d in ("inner_race", "outer_race", "ball"))
    best = None
    for li, (level, nb, bins) in enumerate(layout):
        for j in range(nb):
            start = j * half // nb
            idx = np.arange(start, start + bins)
            sel = np.where((idx >= keep[0]) & (idx <= keep[1]), W[idx], 0)
            c = np.fft.ifft(sel)
            k = sk_complex(c)
            kept = int(((idx >= keep[0]) & (idx <= keep[1])).sum())
            kurt.append(k if kept > 0 else float("nan"))
            w = fs / 2 / nb
            if w >= min_bw and 2 * kept >= bins and (best is None or k > best[2]):
                best = (li, j, k)
    li, j, k = best
    level, nb, bins = layout[li]
    start = j * half // nb
    full = np.zeros(n, complex)
    lo, hi = max(start, keep[0]), min(start + bins - 1, keep[1])
    full[lo : hi + 1] = 2 * W[lo : hi + 1]
    z = np.fft.ifft(full)
    # Cross-check with scipy: the analytic signal of the band-passed whitened window (the band never holds
    # DC or Nyquist, where hilbert's gain is 1 instead of 2).
    banded = np.zeros(half + 1, complex)
    banded[lo : hi + 1] = W[lo : hi + 1]
    zs = scipy.signal.hilbert(scipy.fft.irfft(banded, n))
    assert np.allclose(zs, z, rtol=0, atol=1e-12 * np.abs(z).max())
    ses = squared_envelope_spectrum(z)
    stats = statistics(ses, fam, df, half, harmonics)
    # The whole range's SES (KurtogramOptions::broadband): per defect the larger statistic is kept.
    full = np.zeros(n, complex)
    full[keep[0] : keep[1] + 1] = 2 * W[keep[0] : keep[1] + 1]
    broad = statistics(squared_envelope_spectrum(np.fft.ifft(full)), fam, df, half, harmonics)
    return dict(
        kurtogram=[None if math.isnan(v) else v for v in kurt],
        band=dict(level=level, index=j, kurtosis=k),
        ses=ses.tolist(),
        statistics=[stats[d] for d in ("inner_race", "outer_race", "ball", "cage")],
        statistics_with_broadband=[max(stats[d], broad[d]) for d in ("inner_race", "outer_race", "ball", "cage")],
    )


def squared_envelope_spectrum(z):
    """The single-sided SES of the analytic signal `z` (the crate docs)."""
    n = len(z)
    e2 = np.abs(z) ** 2
    E = np.fft.rfft(e2 - e2.mean())
    ses = 2 * np.abs(E) / n
    ses[0] = 0
    if n % 2 == 0:
        ses[-1] *= 0.5
    return ses


def statistics(ses, fam, df, half, harmonics):
    """The defect statistics (src/detect.rs)."""
    stats = {}
    width = lambda f: max(0.02 * f, 1.0 * df)
    for name, (fd, sb) in fam.items():
        total, count = 0.0, 0
        shared_total, shared_count = 0.0, 0
        for h in range(1, harmonics + 1):
            for s in ((-1, 0, 1) if sb > 0 else (0,)):
                fl = h * fd + s * sb
                # Shared lines (src/detect.rs): within the search windows of another defect's carrier.
                shared = name != "cage" and any(
                    abs(fl - k * fam[o][0]) <= width(fl) + width(k * fam[o][0])
                    for o in ("inner_race", "outer_race", "ball")
                    if o != name
                    for k in range(1, harmonics + 1)
                )
                tw = max(0.02 * fl, 1.0 * df)
                fw = max(0.10 * fl, 8.0 * df)
                a, b = max(math.ceil((fl - tw) / df), 1), math.floor((fl + tw) / df)
                if b > half or b < a:
                    continue
                fa, fb = max(math.ceil((fl - fw) / df), 1), min(math.floor((fl + fw) / df), half)
                floor_bins = [ses[q] for q in range(fa, fb + 1) if q < a or q > b]
                if len(floor_bins) < 4:
                    continue
                m = len(floor_bins)
                floor = np.sort(floor_bins)[m // 2]
                peak = ses[a : b + 1].max()
                level_db = min(max(20 * math.log10((peak + 1e-300) / (floor + 1e-300)), -100), 100)
                mm = b - a + 1
                null = 10 * math.log10(-math.log2(1 - 2 ** (-1 / mm)))
                if shared:
                    shared_total += max(0.0, level_db - null)
                    shared_count += 1
                else:
                    total += max(0.0, level_db - null)
                    count += 1
        if count == 0:
            total, count = shared_total, shared_count
        stats[name] = total / count if count else 0.0
    return stats



def impacts(n, fs, rate, resonance, rng, fr, modulation):
    t = np.arange(n) / fs
    x = 0.2 * rng.standard_normal(n) + 0.3 * np.sin(2 * np.pi * fr * t)
    period = 1 / rate
    k = 0
    while k * period < n / fs:
        t0 = (k + 0.01 * rng.standard_normal()) * period
        dt = t - t0
        on = (dt >= 0) & (dt < 0.01)
        a = 1 + modulation * math.cos(2 * np.pi * fr * t0)
        x[on] += a * np.exp(-0.05 * 2 * np.pi * resonance * dt[on]) * np.sin(2 * np.pi * resonance * dt[on])
        k += 1
    return x


def main():
    rng = np.random.default_rng(20261220)
    cases = []
    skf6205 = (9, 0.3126, 1.537, 0.0)
    other = (8, 7.5, 45.2, 0.0)
    for name, n, fs, fr, geom, which, res, mod in [
        ("outer_1024_12k", 1024, 12000.0, 29.95, skf6205, "bpfo", 3000.0, 0.0),
        ("inner_2048_12k", 2048, 12000.0, 29.95, skf6205, "bpfi", 3500.0, 0.5),
        ("noise_2048_48k", 2048, 48000.0, 20.0, other, None, 9000.0, 0.0),
        ("outer_4096_48k", 4096, 48000.0, 20.0, other, "bpfo", 9000.0, 0.0),
    ]:
        f = fault_frequencies(*geom, fr)
        if which is None:
            x = rng.standard_normal(n)
        else:
            x = impacts(n, fs, f[which], res, rng, fr, mod)
        out = stage(x, fs, fr, geom)
        cases.append(dict(name=name, fs=fs, fr=fr, geometry=list(geom), x=x.tolist(), **out))
    (HERE / "golden.json").write_text(json.dumps(dict(cases=cases)))


if __name__ == "__main__":
    main()
