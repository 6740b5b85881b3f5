"""Where the universal threshold takes the energy (reports/papers.md, "Why the paper's denoising cost 15
points"): per class of the paper's frame (0 hp CWRU, DE, 1050-sample windows), the share of a window's
energy above 750 Hz and the share of its 128 db4 level-7 packet nodes left without energy (< 1e-6 of the
total), without denoising and with the spec's denoisers. The denoiser is the PyWavelets reference of the
spec's (crates/features/tests/data/denoise/gen_denoise.py, golden-tested against it); node energies are of
the coefficients.

Usage: .venv/bin/python scripts/paper-dbn-ds-band-energy.py [CWRU_DIR]
"""
import sys
from pathlib import Path

import numpy as np
import pywt

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "crates/features/tests/data/denoise"))
from gen_denoise import denoise  # noqa: E402

RECORDINGS = {"normal": "097_DE_12k", "inner_0.007": "105_DE", "inner_0.014": "169_DE", "inner_0.021": "209_DE",
              "outer_0.007": "130_DE", "outer_0.014": "197_DE", "outer_0.021": "234_DE"}
SETTINGS = {"none": None, "universal": {}, "best-shannon-sure": {"basis": "best-shannon", "rule": "sure"}}
W = 1050


def node_energies(x):
    wp = pywt.WaveletPacket(x, "db4", mode="symmetric", maxlevel=7)
    return np.array([np.sum(n.data ** 2) for n in wp.get_level(7, "freq")])


def main():
    data = Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/data/cwru") / "npy"
    print("| class | " + " | ".join(f"{s}: E > 750 Hz, empty nodes" for s in SETTINGS) + " |")
    print("|---|" + "---|" * len(SETTINGS))
    for cls, rec in RECORDINGS.items():
        x = np.load(data / f"{rec}.npy").astype(np.float64)
        cells = []
        for opts in SETTINGS.values():
            hi, empty = [], []
            for k in range(len(x) // W):
                w = x[k * W:(k + 1) * W]
                E = node_energies(w if opts is None else denoise(w, **opts))
                hi.append(E[16:].sum() / E.sum())  # node j covers [j, j + 1) x 6000 / 128 Hz
                empty.append(np.mean(E / E.sum() < 1e-6))
            cells.append(f"{100 * np.mean(hi):.1f} %, {100 * np.mean(empty):.0f} %")
        print(f"| {cls} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
