"""The Python shared-memory client (clients/python, package `robodiag_client`, on the iceoryx2 Python
bindings): verdicts received from a running daemon fed by `robodiag publish` of a simulated log equal
`robodiag replay` of that log, window by window; health reports decode; a sample of another wire
version is refused.

Needs the `robodiag` binary (ROBODIAG_BIN, else target/debug or target/release), the bundled model and
the `iceoryx2` Python package (0.10, the daemon's); skips when any is missing.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("iceoryx2")
REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "clients" / "python"))

from robodiag_client import Client, Verdict, WireVersionError  # noqa: E402
from robodiag_client import wire  # noqa: E402
from conftest import daemon_runtime  # noqa: E402
from test_bridge_interop import binary  # noqa: E402


def test_another_wire_version_is_refused() -> None:
    w = wire.WireVerdict()
    w.version = 2
    with pytest.raises(WireVersionError, match="wire version 2"):
        Verdict.from_wire(w)
    w.version = wire.WIRE_VERSION
    w.class_id = wire.UNDECIDED
    w.n_classes = 1
    assert Verdict.from_wire(w).class_name == "undecided"


def test_verdicts_through_shared_memory_equal_replay(tmp_path: Path) -> None:
    robodiag = binary("ROBODIAG_BIN", "robodiag")
    model = REPO / "models" / "default"
    if not (model / "bundle.json").is_file():
        pytest.skip("no bundled model")
    log = tmp_path / "outer.mcap"
    subprocess.run(
        [robodiag, "simulate", "--kind", "bearing", "--fault", "outer", "--seconds", "3",
         "--seed", "7", "--out", log],
        check=True, capture_output=True,
    )
    replay = tmp_path / "replay.jsonl"
    subprocess.run(
        [robodiag, "replay", log, "--model", model, "--out", replay, "--ignore-label-rpm", "-q"],
        check=True, capture_output=True,
    )
    expected = {(v["sensor"], v["window"]): v for v in map(json.loads, replay.read_text().splitlines())}
    assert len(expected) >= 5

    run_dir, env = daemon_runtime("rdpy-")
    runtime = run_dir / "run"
    prefix = f"rdpy-{os.getpid()}/"
    daemon_err = tmp_path / "daemon.err"
    daemon = subprocess.Popen(
        [robodiag, "daemon", "--prefix", prefix, "--health-period", "0.2", "--bundle", model],
        env=env, stdout=subprocess.DEVNULL, stderr=open(daemon_err, "w"),
    )
    got = {}
    healths = []
    try:
        # The client opens (or creates, with the daemon's settings) the services before the daemon
        # publishes, so no verdict is missed.
        with Client(prefix=prefix, runtime=runtime) as c:
            subprocess.run(
                [robodiag, "publish", log, "--speed", "0", "--prefix", prefix],
                env=env, check=True, capture_output=True, timeout=120,
            )
            # Watchdog: every verdict within 60 s of silence at most.
            for v in c.verdicts(timeout=60):
                got[(v.sensor, v.window)] = v
                if len(got) >= len(expected):
                    break
            h = c.receive_health(timeout=30)
            assert h is not None, daemon_err.read_text()
            healths.append(h)
    finally:
        daemon.send_signal(signal.SIGTERM)
        try:
            daemon.wait(30)
        except subprocess.TimeoutExpired:
            daemon.kill()
        shutil.rmtree(run_dir, ignore_errors=True)
    assert sorted(got) == sorted(expected), daemon_err.read_text()
    for key, want in expected.items():
        have = got[key].to_dict()
        for f in ("t_end_ns", "class", "class_id", "belief", "plausibility", "uncertainty", "conflict",
                  "evidences", "masses", "alarm", "component", "component_belief"):
            assert have.get(f) == want.get(f), (key, f, have.get(f), want.get(f))
        assert have["latency_us"] >= 0
    # The outer-race fault is found: not a comparison of two "normal"s.
    assert any(v["class"] != "normal" for v in expected.values())
    h = healths[0]
    assert h.totals["verdicts"] >= 1 and "sim_DE" in h.alarms, h
    assert isinstance(h.raw, wire.Health) and ctypes.sizeof(h.raw) == wire.HEALTH_SIZE


def test_the_ctypes_layout_is_the_c_headers() -> None:
    """Every field offset and size of robodiag_client.wire equals the generated C header's (whose
    `_Static_assert`s come from the Rust layout, crates/bridge/tests/c_header.rs)."""
    import re

    text = (REPO / "clients" / "c" / "robodiag_wire.h").read_text()
    offsets = {(t, f): int(o) for t, f, o in re.findall(r"offsetof\((\w+), (\w+)\) == (\d+)", text)}
    sizes = {t: int(n) for t, n in re.findall(r"sizeof\((\w+)\) == (\d+)", text)}
    checked = 0
    for c_name, t in (
        ("robodiag_verdict", wire.WireVerdict),
        ("robodiag_health_counters", wire.HealthCounters),
        ("robodiag_sensor_alarm_slot", wire.SensorAlarmSlot),
        ("robodiag_health", wire.Health),
    ):
        assert ctypes.sizeof(t) == sizes[c_name], c_name
        header_fields = [f for (tn, f) in offsets if tn == c_name]
        assert [f for f, _ in t._fields_] == header_fields, c_name
        for f, _ in t._fields_:
            assert getattr(t, f).offset == offsets[(c_name, f)], (c_name, f)
            checked += 1
    assert checked > 70
