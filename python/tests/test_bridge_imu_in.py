"""Interop, the other direction: `sensor_msgs/msg/Imu` published into Zenoh by independent
implementations reaches the daemon through robodiag-bridge's `[[ros2.input]]`, and the daemon's verdicts
equal `robodiag replay` of the same samples.

The samples are a simulated outer-race log (`robodiag simulate`), read here with the `mcap` package
(robodiag's sample messages, layout in crates/io/src/log/sample_msg.rs). Every sample becomes one Imu
message (`linear_acceleration.z`), its header stamp the sample's time, serialized with `rosbags` (an
independent ROS 2 message library) and put by the `eclipse-zenoh` package on the rmw_zenoh data key
with the rmw_zenoh attachment (sequence, source timestamp, GID). The bridge maps the field onto the
log's channel; the daemon's verdicts (`robodiag daemon --print`) must equal replay's window by window.

Every session is on 127.0.0.1 with multicast scouting off. Needs the `robodiag` and `robodiag-bridge`
binaries (as test_bridge_interop.py finds them) and the bundled model; skips when any is missing.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import time
from pathlib import Path

import pytest

zenoh = pytest.importorskip("zenoh")
typesys = pytest.importorskip("rosbags.typesys")
mcap_reader = pytest.importorskip("mcap.reader")

from conftest import daemon_runtime, stop_all  # noqa: E402
from test_bridge_interop import REPO, binary, free_port, session  # noqa: E402

IMU = "sensor_msgs/msg/Imu"
IMU_DDS = "sensor_msgs::msg::dds_::Imu_"


def sample_blocks(log: Path):
    """(sensor, channels, rate, t_first_ns, samples) of every robodiag sample message, in log order."""
    out = []
    with open(log, "rb") as f:
        for _schema, channel, message in mcap_reader.make_reader(f).iter_messages(log_time_order=True):
            if channel.message_encoding != "robodiag.samples.v1":
                continue
            d = message.data
            assert d[:4] == b"RDSM"
            rate, t_first, _seq, frames, nch, slen = struct.unpack_from("<dQQIHH", d, 8)
            at = 40
            sensor = d[at:at + slen].decode()
            at += slen
            names = []
            for _ in range(nch):
                (n,) = struct.unpack_from("<H", d, at)
                names.append(d[at + 2:at + 2 + n].decode())
                at += 2 + n
            at += (-at) % 4
            samples = struct.unpack_from(f"<{frames * nch}f", d, at)
            out.append((sensor, names, rate, t_first, samples))
    return out


def wait_for(pred, timeout: float, what: str, logs: list[Path] = ()):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(0.05)
    shown = "\n".join(f"--- {p.name}:\n{p.read_text()[-3000:]}" for p in logs if p.is_file())
    raise AssertionError(f"watchdog: {what} within {timeout} s\n{shown}")


def test_imu_into_the_daemon_equals_replay(tmp_path: Path) -> None:
    robodiag = binary("ROBODIAG_BIN", "robodiag")
    bridge = binary("ROBODIAG_BRIDGE_BIN", "robodiag-bridge")
    model = REPO / "models" / "default"
    if not (model / "bundle.json").is_file():
        pytest.skip("no bundled model")
    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    type_hash = store.hash_rihs01(IMU)
    Imu = store.types[IMU]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Quaternion = store.types["geometry_msgs/msg/Quaternion"]
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    import numpy as np

    log = tmp_path / "outer.mcap"
    subprocess.run(
        [robodiag, "simulate", "--kind", "bearing", "--fault", "outer", "--seconds", "3",
         "--seed", "5", "--out", log],
        check=True, capture_output=True,
    )
    blocks = sample_blocks(log)
    assert blocks and {b[0] for b in blocks} == {"sim_DE"} and blocks[0][1] == ["DE"]
    rate = blocks[0][2]
    t0 = blocks[0][3]
    samples = [x for b in blocks for x in b[4]]
    # The log is gapless: block k starts at its frame's time.
    frames = 0
    for b in blocks:
        assert abs(b[3] - (t0 + frames * 1e9 / rate)) < 1e3
        frames += len(b[4])

    replay = subprocess.run(
        [robodiag, "replay", log, "--model", model, "--print", "-q", "--ignore-label-rpm"],
        check=True, capture_output=True, text=True,
    ).stdout
    expected = {v["window"]: v for v in (json.loads(l) for l in replay.splitlines() if l.startswith("{"))}
    assert len(expected) >= 5, "replay gave too few verdicts"

    # A short runtime directory: iceoryx2's socket paths live under it (108 bytes at most).
    run_dir, env = daemon_runtime("rdimu-")
    prefix = f"rdimu-{os.getpid()}/"
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    config = tmp_path / "bridge.toml"
    config.write_text(
        "[zenoh]\nconnect = []\n"
        f"listen = [\"{endpoint}\"]\nrobot = \"rover2\"\n"
        "[ros2]\ndiagnostics_period_s = 0.2\n"
        "[[ros2.input]]\ntopic = \"/imu\"\ntype = \"sensor_msgs/msg/Imu\"\nsensor = \"sim_DE\"\n"
        f"rate_hz = {rate}\n"
        "[ros2.input.channels]\nlinear_acceleration.z = \"DE\"\n"
    )
    daemon_out = tmp_path / "daemon.jsonl"
    daemon_err = tmp_path / "daemon.err"
    bridge_err = tmp_path / "bridge.err"
    daemon = subprocess.Popen(
        [robodiag, "daemon", "--print", "--prefix", prefix, "--health-period", "0.2", "--bundle", model],
        env=env, stdout=open(daemon_out, "w"), stderr=open(daemon_err, "w"),
    )
    procs = [daemon]
    try:
        wait_for(lambda: "listening on" in daemon_err.read_text(), 60, "the daemon listening")
        br = subprocess.Popen(
            [bridge, "--config", config, "--prefix", prefix],
            env=env, stdout=subprocess.DEVNULL, stderr=open(bridge_err, "w"),
        )
        procs.append(br)
        counters = []
        with session(connect=endpoint) as s:
            s.declare_subscriber("robodiag/rover2/bridge", lambda smp: counters.append(smp.payload.to_string()))
            # The bridge's subscription is in the ROS 2 graph (rmw_zenoh's liveliness token).
            def subscribed():
                toks = [str(r.ok.key_expr) for r in s.liveliness().get("@ros2_lv/0/**", timeout=2) if r.ok]
                return any(f"/MS/%/%/robodiag_bridge/%imu/{IMU_DDS}/{type_hash}/" in t for t in toks)
            wait_for(subscribed, 60, "the bridge's /imu subscription token", [bridge_err, daemon_err])
            pub = s.declare_publisher(
                f"0/imu/{IMU_DDS}/{type_hash}",
                congestion_control=zenoh.CongestionControl.BLOCK,
                reliability=zenoh.Reliability.RELIABLE,
            )
            gid = bytes(range(16))
            zero9 = np.zeros(9, dtype=np.float64)
            for n, x in enumerate(samples):
                t = t0 + int(n * 1e9 / rate)
                msg = Imu(
                    header=Header(stamp=Time(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000), frame_id="imu"),
                    orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                    orientation_covariance=zero9,
                    angular_velocity=Vector3(x=0.0, y=0.0, z=0.0),
                    angular_velocity_covariance=zero9,
                    linear_acceleration=Vector3(x=0.0, y=0.0, z=float(x)),
                    linear_acceleration_covariance=zero9,
                )
                attachment = struct.pack("<qqB", n + 1, time.time_ns(), 16) + gid
                pub.put(bytes(store.serialize_cdr(msg, IMU)), attachment=attachment)

            def all_verdicts():
                lines = [l for l in daemon_out.read_text().splitlines() if l.startswith("{")]
                return len(lines) >= len(expected) and lines
            wait_for(all_verdicts, 120, f"{len(expected)} verdicts from the daemon", [bridge_err, daemon_err])
            # The bridge's counters: every message taken, nothing refused or dropped.
            def counted():
                for c in reversed(counters):
                    st = json.loads(c)["inputs"]["/imu"]
                    if st["messages"] == len(samples):
                        return st
                return None
            stats = wait_for(counted, 30, "the bridge's counters of every message", [bridge_err])
            pub.undeclare()
        assert stats["refused"] == 0 and stats["dropped"] == 0 and stats["gaps"] == 0, stats
        assert stats["rate_hz"] == rate, stats
    finally:
        stop_all(procs, run_dir)
    got = {}
    for l in daemon_out.read_text().splitlines():
        if l.startswith("{"):
            v = json.loads(l)
            got[v["window"]] = v
    assert sorted(got) == sorted(expected), (sorted(got), sorted(expected), bridge_err.read_text())
    for w, want in expected.items():
        have = got[w]
        assert have["sensor"] == "sim_DE"
        assert have["class"] == want["class"], (w, have, want)
        assert have["alarm"] == want["alarm"], (w, have, want)
        assert abs(have["belief"] - want["belief"]) < 1e-6, (w, have["belief"], want["belief"])
        assert abs(have["t_end_ns"] - want["t_end_ns"]) < 1000, (w, have["t_end_ns"], want["t_end_ns"])
    # The comparison is not between two "normal"s: the simulated fault is found.
    assert any(v["class"] != "normal" for v in expected.values()), expected
