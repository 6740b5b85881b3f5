"""Interop: robodiag's /diagnostics over Zenoh, read by independent implementations.

The Python `eclipse-zenoh` package (the same Zenoh protocol as the Rust crate) subscribes to the
/diagnostics key that rmw_zenoh would use, `rosbags` (an independent ROS 2 message library) decodes the
CDR payloads, and the statuses and levels must be those of `robodiag replay` on the same simulated log.
The test also checks the type hash against rosbags' own REP-2016 computation, the rmw_zenoh attachment
layout, the liveliness token a ROS 2 graph would discover, and the fleet queryable.

Every session is on 127.0.0.1 with multicast scouting off. Needs the `robodiag` and `robodiag-bridge`
binaries (ROBODIAG_BIN / ROBODIAG_BRIDGE_BIN; the bridge is also looked for beside ROBODIAG_BIN; else
target/debug or target/release of the repo) and the bundled model; skips when any is missing.
"""

from __future__ import annotations

import json
import os
import socket
import struct
import subprocess
import threading
import time
from pathlib import Path

import pytest

zenoh = pytest.importorskip("zenoh")
typesys = pytest.importorskip("rosbags.typesys")

REPO = Path(__file__).resolve().parents[2]
TYPE = "diagnostic_msgs/msg/DiagnosticArray"
DDS_TYPE = "diagnostic_msgs::msg::dds_::DiagnosticArray_"


def binary(env: str, name: str) -> Path:
    if os.environ.get(env):
        return Path(os.environ[env])
    # Beside the robodiag binary CI names (ROBODIAG_BIN, e.g. target/ci/robodiag).
    if os.environ.get("ROBODIAG_BIN"):
        beside = Path(os.environ["ROBODIAG_BIN"]).with_name(name)
        if beside.is_file():
            return beside
    for profile in ("debug", "release"):
        p = REPO / "target" / profile / name
        if p.is_file():
            return p
    pytest.skip(f"no {name} binary (build it, or set {env})")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def session(listen: str | None = None, connect: str | None = None):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([listen] if listen else []))
    conf.insert_json5("connect/endpoints", json.dumps([connect] if connect else []))
    return zenoh.open(conf)


@pytest.mark.parametrize("source", ["stdin", "replay"])
def test_diagnostics_over_zenoh_decode_with_rosbags(tmp_path: Path, source: str) -> None:
    """`stdin`: replay's lines piped into the bridge; `replay`: `robodiag-bridge --replay LOG` runs the
    engine's replay itself (a log replayed onto the network with the same config sections)."""
    robodiag = binary("ROBODIAG_BIN", "robodiag")
    bridge = binary("ROBODIAG_BRIDGE_BIN", "robodiag-bridge")
    if not (REPO / "models" / "default" / "bundle.json").is_file():
        pytest.skip("no bundled model")
    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    type_hash = store.hash_rihs01(TYPE)

    log = tmp_path / "outer.mcap"
    subprocess.run(
        [robodiag, "simulate", "--kind", "bearing", "--fault", "outer", "--seconds", "4",
         "--seed", "3", "--out", log],
        check=True, capture_output=True,
    )
    replay = subprocess.run(
        [robodiag, "replay", log, "--print", "-q"], check=True, capture_output=True, text=True,
    ).stdout
    verdicts = [json.loads(l) for l in replay.splitlines() if l.startswith("{")]
    assert verdicts, "replay gave no verdicts"
    final = {}
    for v in verdicts:
        final[v["sensor"]] = v
    levels = {"ok": 0, "warn": 1, "error": 2, "stale": 3}

    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    received: list[tuple[bytes, bytes | None, str]] = []
    lock = threading.Lock()
    got_final = threading.Event()

    def want(msg) -> bool:
        by_name = {s.name: s for s in msg.status}
        return all(
            f"robodiag: {sensor}" in by_name
            and by_name[f"robodiag: {sensor}"].level == levels[v["alarm"]]
            and {kv.key: kv.value for kv in by_name[f"robodiag: {sensor}"].values}.get("window")
            == str(v["window"])
            for sensor, v in final.items()
        )

    def on_sample(sample) -> None:
        payload = bytes(sample.payload.to_bytes())
        attachment = sample.attachment.to_bytes() if sample.attachment is not None else None
        with lock:
            received.append((payload, attachment, str(sample.key_expr)))
        if want(store.deserialize_cdr(payload, TYPE)):
            got_final.set()

    with session(listen=endpoint) as s:
        sub = s.declare_subscriber(f"0/diagnostics/{DDS_TYPE}/*", on_sample)
        common = ["--connect", endpoint, "--robot", "rover1", "--linger", "30"]
        if source == "stdin":
            proc = subprocess.Popen(
                [bridge, "--stdin", *common],
                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            )
        else:
            proc = subprocess.Popen(
                [bridge, "--replay", log, "--robodiag", robodiag, *common],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            )
        try:
            if source == "stdin":
                # Replay's whole output, summary included (the bridge skips what is not a verdict).
                proc.stdin.write(replay)
                proc.stdin.close()
            # Watchdog: the periodic /diagnostics (1 s) carries the final levels once all lines are in.
            assert got_final.wait(60), f"no /diagnostics with the final levels; got {len(received)}"
            tokens = [str(r.ok.key_expr) for r in s.liveliness().get("@ros2_lv/0/**", timeout=10) if r.ok]
            replies = [r.ok.payload.to_string() for r in s.get("robodiag/rover1/state", timeout=10) if r.ok]
        finally:
            proc.terminate()
            proc.wait(30)
        sub.undeclare()

    with lock:
        payload, attachment, key = received[-1]
    assert key == f"0/diagnostics/{DDS_TYPE}/{type_hash}"
    msg = store.deserialize_cdr(payload, TYPE)
    for sensor, v in final.items():
        status = next(st for st in msg.status if st.name == f"robodiag: {sensor}")
        assert status.level == levels[v["alarm"]]
        assert status.hardware_id == f"rover1/{sensor}"
        values = {kv.key: kv.value for kv in status.values}
        assert values["alarm"] == v["alarm"]
        assert values["window"] == str(v["window"])
        assert values["class"] == v["class"]
        assert float(values["belief"]) == v["belief"]
        assert values["evidences"] == str(v["evidences"])
    # The simulated outer-race fault raises an alarm: the comparison is not between two OKs.
    assert any(v["alarm"] == "error" for v in final.values()), final
    # rmw_zenoh's attachment: sequence (i64 LE), source timestamp (i64 LE ns), GID length 16, GID.
    assert attachment is not None and len(attachment) == 33
    seq, stamp, gid_len = struct.unpack_from("<qqB", attachment)
    assert seq >= 1 and gid_len == 16 and abs(stamp / 1e9 - time.time()) < 600
    seqs = [struct.unpack_from("<q", a)[0] for _, a, _ in received if a]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    # The ROS 2 graph sees a node and its /diagnostics publisher.
    assert any("/NN/%/%/robodiag_bridge" in t for t in tokens), tokens
    assert any(f"/MP/%/%/robodiag_bridge/%diagnostics/{DDS_TYPE}/{type_hash}/" in t for t in tokens), tokens
    # The fleet queryable answers with every sensor's level.
    state = json.loads(replies[0])
    assert {k: x["level"] for k, x in state["sensors"].items()} == {k: v["alarm"] for k, v in final.items()}


def test_replay_without_the_robodiag_binary_is_a_clear_error(tmp_path: Path) -> None:
    bridge = binary("ROBODIAG_BRIDGE_BIN", "robodiag-bridge")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    r = subprocess.run(
        [bridge, "--replay", tmp_path / "x.mcap", "--robodiag", tmp_path / "no-robodiag",
         "--connect", endpoint],
        capture_output=True, text=True, timeout=60,
    )
    assert r.returncode != 0
    assert "could not be started" in r.stderr and "ROBODIAG_BIN" in r.stderr, r.stderr
