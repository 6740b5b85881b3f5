"""Rewrites a robodiag sample log (`robodiag simulate` output) as a ROS 2 bag of
`sensor_msgs/msg/Imu` messages, as a robot's IMU driver would record it with `ros2 bag record`:
one message per frame, the sample in `linear_acceleration.z`, integer-nanosecond header stamps.
Written with the official writer (`mcap_ros2.writer.Writer`).

    python scripts/own-robot/sim_to_ros2.py SIM.mcap OUT.mcap [--topic /imu/data]

The robodiag sample message layout is documented in crates/io/src/log/mod.rs.
"""

import argparse
import struct

from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap_ros2.writer import Writer

SEP = "=" * 80 + "\n"
IMU_DEF = (
    "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
    "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
    "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n"
    + SEP + "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    + SEP + "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
    + SEP + "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
    + SEP + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
)
T0 = 1_700_000_000 * 10**9


def blocks(path):
    """(rate, t_first_ns, samples of channel 0) of every robodiag sample message, in log order."""
    with open(path, "rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages(log_time_order=True):
            d = message.data
            if d[:4] != b"RDSM":
                continue
            rate, t0, _seq, frames, nch, slen = struct.unpack_from("<dQQIHH", d, 8)
            at = 40 + slen
            for _ in range(nch):
                (n,) = struct.unpack_from("<H", d, at)
                at += 2 + n
            at += (-at) % 4
            samples = struct.unpack_from(f"<{frames * nch}f", d, at)
            yield rate, t0, samples[::nch]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sim")
    p.add_argument("out")
    p.add_argument("--topic", default="/imu/data")
    a = p.parse_args()
    with open(a.out, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        schema = w.register_msgdef("sensor_msgs/msg/Imu", IMU_DEF)
        zeros = [0.0] * 9
        msg = {
            "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "imu_link"},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            "orientation_covariance": zeros,
            "angular_velocity": {"x": 0.0, "y": 0.0, "z": 0.0},
            "angular_velocity_covariance": zeros,
            "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 0.0},
            "linear_acceleration_covariance": zeros,
        }
        i = 0
        for rate, _t0, samples in blocks(a.sim):
            for s in samples:
                t = T0 + round(i * 1e9 / rate)
                msg["header"]["stamp"] = {"sec": t // 10**9, "nanosec": t % 10**9}
                msg["linear_acceleration"]["z"] = s
                w.write_message(a.topic, schema, msg, log_time=t)
                i += 1
        w.finish()


if __name__ == "__main__":
    main()
