"""Writes imu_mcap_ros2.mcap (sensor_msgs/msg/Imu, CDR, written by the reference `mcap_ros2` writer) and
imu_values.json (the values of every message), used by tests/log_ros2_imu.rs to check robodiag's hand-written
CDR encoder byte for byte and its decoder value for value.

Run from the repository root: .venv/bin/python crates/io/tests/data/ros2_imu/gen_imu_fixture.py   (mcap 1.6.0, mcap-ros2-support 0.6.0)
"""
import json
import math
import struct
from pathlib import Path

from mcap_ros2.writer import Writer
from mcap.writer import CompressionType

HERE = Path(__file__).parent
IMU_MSGDEF = """std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
"""

RATE_HZ = 200.0
N = 24
T0_NS = 1_700_000_000_000_000_000


def main():
    values = []
    with open(HERE / "imu_mcap_ros2.mcap", "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, chunk_size=4096)
        schema = w.register_msgdef("sensor_msgs/msg/Imu", IMU_MSGDEF)
        for i in range(N):
            t = T0_NS + round(i * 1e9 / RATE_HZ)
            frame_id = "imu_link"[: i % 9]  # lengths 0..8 exercise the padding
            v = {
                "stamp_sec": t // 1_000_000_000,
                "stamp_nanosec": t % 1_000_000_000,
                "frame_id": frame_id,
                "orientation": [0.01 * i, -0.02 * i, 0.5, math.sqrt(0.75)],
                "orientation_covariance": [0.001 * (k + i) for k in range(9)],
                "angular_velocity": [math.sin(i), math.cos(i), 0.1 * i],
                "angular_velocity_covariance": [0.002 * k for k in range(9)],
                "linear_acceleration": [math.sin(0.3 * i), 9.81 + 0.01 * i, -0.5 * math.cos(0.7 * i)],
                "linear_acceleration_covariance": [0.003 * k - 0.01 for k in range(9)],
            }
            msg = {
                "header": {"stamp": {"sec": v["stamp_sec"], "nanosec": v["stamp_nanosec"]}, "frame_id": frame_id},
                "orientation": dict(zip("xyzw", v["orientation"])),
                "orientation_covariance": v["orientation_covariance"],
                "angular_velocity": dict(zip("xyz", v["angular_velocity"])),
                "angular_velocity_covariance": v["angular_velocity_covariance"],
                "linear_acceleration": dict(zip("xyz", v["linear_acceleration"])),
                "linear_acceleration_covariance": v["linear_acceleration_covariance"],
            }
            w.write_message("/imu/data", schema, msg, log_time=t, publish_time=t)
            values.append(v)
        w.finish()
    # Floats are stored as their IEEE-754 bit patterns (u64), so the Rust side rebuilds them exactly
    # (serde_json's default float parser is not always correctly rounded).
    def bits(x):
        return struct.unpack("<Q", struct.pack("<d", x))[0]

    for v in values:
        for k, x in list(v.items()):
            if isinstance(x, list):
                v[k] = [bits(e) for e in x]
    (HERE / "imu_values.json").write_text(json.dumps({"rate_hz": RATE_HZ, "messages": values}, indent=0))


if __name__ == "__main__":
    main()
