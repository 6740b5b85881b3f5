"""Shared fixtures: synthetic features files with sidecars, and the robodiag binary."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


def write_features(path: Path, n_sensors=4, windows=60, n_features=8, classes=("normal", "inner_0.007", "outer_0.007"),
                   seed=0, hop_ns=50_000_000, win_ns=84_000_000, pipeline_hash="ab" * 32):
    """Synthetic, overlapping windows: each sensor is one recording of one class; class means differ."""
    rng = np.random.default_rng(seed)
    X, rows = [], []
    for s in range(n_sensors):
        cls = classes[s % len(classes)]
        k = classes.index(cls)
        centre = np.zeros(n_features)
        centre[k % n_features] = 2.0
        centre[(k + 1) % n_features] = -1.0
        drift = rng.normal(0, 0.2, n_features)
        for w in range(windows):
            X.append(centre + drift + rng.normal(0, 0.6, n_features))
            rows.append({"sensor": f"{100 + s}_DE", "window": w, "t_start_ns": w * hop_ns,
                         "t_end_ns": w * hop_ns + win_ns,
                         "label": {"class": cls, "fault": cls.split("_")[0], "diameter_in": None,
                                   "load_hp": 0, "rpm": 1797.0, "source": f"synthetic:{s}", "extra": {}}})
    X = np.asarray(X, dtype=np.float64)
    np.save(path, X)
    side = {"format": "robodiag-features", "version": 1,
            "pipeline": {"name": "synthetic", "hash": pipeline_hash, "spec": {"synthetic": True}},
            "feature_names": [f"f{i:02d}" for i in range(n_features)], "rows": rows,
            "provenance": {"input": "synthetic", "robodiag_version": "0.1.0", "created_by": "tests"}}
    path.with_suffix(".json").write_text(json.dumps(side))
    return X, side


@pytest.fixture(scope="session")
def robodiag_bin():
    env = os.environ.get("ROBODIAG_BIN")
    if env:
        if not Path(env).is_file():
            pytest.fail(f"ROBODIAG_BIN={env} is not a file")
        return env
    for rel in ("target/release/robodiag", "target/debug/robodiag"):
        p = REPO / rel
        if p.is_file():
            return str(p)
    pytest.fail("no robodiag binary: set ROBODIAG_BIN or build it (cargo build -p robodiag-cli --release)")


def daemon_runtime(prefix: str) -> tuple[Path, dict]:
    """A short runtime directory for a daemon under test (iceoryx2's socket paths live under it, 108 bytes
    at most) and the environment that points robodiag at it, without systemd's variables."""
    import tempfile

    run_dir = Path(tempfile.mkdtemp(prefix=prefix, dir="/tmp"))
    env = dict(os.environ, ROBODIAG_RUNTIME_DIR=str(run_dir / "run"))
    for k in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"):
        env.pop(k, None)
    return run_dir, env


def stop_all(procs, run_dir: Path) -> None:
    """Ends the processes (SIGTERM, newest first; killed after 30 s) and removes the runtime directory."""
    import shutil
    import signal
    import subprocess

    for p in reversed(procs):
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(30)
        except subprocess.TimeoutExpired:
            p.kill()
    shutil.rmtree(run_dir, ignore_errors=True)
