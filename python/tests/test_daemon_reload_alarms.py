"""A SIGHUP reload resets every alarm to OK: the new bundle's verdicts earn their own levels, the old
bundle's ERROR is not carried over silently. The daemon logs each reset as a level change
(`reason=reload`), and the bridge (reading the daemon's shared memory) sees the health's `reloads` count
grow and publishes the reset on the fleet alarm key and /diagnostics.

Sessions on 127.0.0.1 only, multicast scouting off. Needs the `robodiag` and `robodiag-bridge` binaries
(as test_bridge_interop.py finds them) and the bundled model.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
from pathlib import Path

import pytest

zenoh = pytest.importorskip("zenoh")

from conftest import daemon_runtime, stop_all  # noqa: E402
from test_bridge_interop import REPO, binary, free_port, session  # noqa: E402
from test_bridge_imu_in import wait_for  # noqa: E402


def test_sighup_resets_every_alarm_to_ok(tmp_path: Path) -> None:
    robodiag = binary("ROBODIAG_BIN", "robodiag")
    bridge = binary("ROBODIAG_BRIDGE_BIN", "robodiag-bridge")
    model = REPO / "models" / "default"
    if not (model / "bundle.json").is_file():
        pytest.skip("no bundled model")
    log = tmp_path / "outer.mcap"
    subprocess.run(
        [robodiag, "simulate", "--kind", "bearing", "--fault", "outer", "--seconds", "3",
         "--seed", "5", "--out", log],
        check=True, capture_output=True,
    )
    run_dir, env = daemon_runtime("rdhup-")
    for k in ("RUST_LOG", "ROBODIAG_LOG"):
        env.pop(k, None)
    prefix = f"rdhup-{os.getpid()}/"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    daemon_err = tmp_path / "daemon.err"
    bridge_err = tmp_path / "bridge.err"
    procs = []
    alarms: list[dict] = []
    lock = threading.Lock()

    def on_alarm(sample) -> None:
        with lock:
            alarms.append(json.loads(sample.payload.to_string()))

    def levels() -> list[str]:
        with lock:
            return [a["level"] for a in alarms]

    try:
        daemon = subprocess.Popen(
            [robodiag, "daemon", "--prefix", prefix, "--health-period", "0.1", "--bundle", model],
            env=env, stdout=subprocess.DEVNULL, stderr=open(daemon_err, "w"),
        )
        procs.append(daemon)
        wait_for(lambda: "listening on" in daemon_err.read_text(), 60, "the daemon listening", [daemon_err])
        with session(listen=endpoint) as s:
            s.declare_subscriber("robodiag/rover3/*/alarm", on_alarm)
            procs.append(subprocess.Popen(
                [bridge, "--prefix", prefix, "--connect", endpoint, "--robot", "rover3"],
                env=env, stdout=subprocess.DEVNULL, stderr=open(bridge_err, "w"),
            ))
            # The bridge's first health report is in: it has seen the daemon's reload count (0).
            s.declare_subscriber("robodiag/rover3/health", lambda smp: health.set())
            health = threading.Event()
            assert health.wait(60), bridge_err.read_text()
            subprocess.run(
                [robodiag, "publish", log, "--speed", "0", "--prefix", prefix],
                env=env, check=True, capture_output=True,
            )
            wait_for(lambda: "error" in levels(), 60, "the outer-race fault raising ERROR",
                     [daemon_err, bridge_err])
            daemon.send_signal(signal.SIGHUP)
            wait_for(lambda: "swapped in the reloaded bundle" in daemon_err.read_text(), 60,
                     "the reload", [daemon_err])
            wait_for(lambda: levels()[-1] == "ok", 30, "the alarm reset to ok on the fleet key",
                     [daemon_err, bridge_err])
        with lock:
            last = alarms[-1]
        assert last["from"] == "error" and last["sensor"] == "sim_DE", alarms
        reset = [l for l in daemon_err.read_text().splitlines() if "alarm level changed" in l and "reload" in l]
        assert len(reset) == 1 and "sim_DE" in reset[0] and "error" in reset[0], daemon_err.read_text()
    finally:
        stop_all(procs, run_dir)
