"""Writes the ROS 2 fixtures of tests/io/log_ros2_generic.rs with the reference writer
(`mcap_ros2.writer.Writer`, mcap-ros2-support 0.6.0) and the values the reference reader
(`mcap_ros2.decoder.DecoderFactory`) decodes from them, flattened to robodiag's channel names
(field paths; the top-level `header` left out; bool as 0/1; strings left out) as float32 bits:

- imu_12k.mcap: sensor_msgs/msg/Imu at 12 kHz for 1 s, integer-ns header stamps round(i * 1e9 / 12000),
  a deterministic vibration-like linear_acceleration.z. Expected: imu_12k_az.npy (every az as float32)
  and, in expected.json, every channel of every 499th message.
- float32_multiarray.mcap: std_msgs/msg/Float32MultiArray, no header (log times at 100 Hz).
- wrench.mcap: geometry_msgs/msg/WrenchStamped at 500 Hz.
- custom_le.mcap / custom_be.mcap: robodiag_test/msg/Everything (nested message by bare name and by pkg/Type;
  fixed array, sequences, strings, bounded types, every numeric type, constants,
  defaults, builtin_interfaces/Duration not defined in the text), little-endian and big-endian (the
  reference CdrWriter with kind CDR_BE).
- block.mcap: robodiag_test/msg/SampleBlock, a block of 3-channel samples per message with its rate.

Run from the repository root:
    /work/main/.venv/bin/python crates/io/tests/data/ros2_generic/gen_ros2_generic.py
"""
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType
from mcap_ros2 import _dynamic
from mcap_ros2._cdr import CdrWriter, EncapsulationKind
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer

HERE = Path(__file__).parent
SEP = "=" * 80 + "\n"

HEADER_DEF = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
TIME_DEF = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
VECTOR3_DEF = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"

IMU_DEF = (
    "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
    "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
    "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n"
    + SEP + HEADER_DEF + SEP + TIME_DEF + SEP
    + "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
    + SEP + VECTOR3_DEF
)
F32MA_DEF = (
    "# Please look at the MultiArrayLayout message definition for\n"
    "MultiArrayLayout  layout        # specification of data layout\n"
    "float32[]         data          # array of data\n"
    + SEP + "MSG: std_msgs/MultiArrayLayout\n"
    "MultiArrayDimension[] dim # Array of dimension properties\n"
    "uint32 data_offset        # padding elements at front of data\n"
    + SEP + "MSG: std_msgs/MultiArrayDimension\n"
    "string label   # label of given dimension\nuint32 size    # size of given dimension\n"
    "uint32 stride  # stride of given dimension\n"
)
WRENCH_DEF = (
    "std_msgs/Header header\nWrench wrench\n" + SEP + HEADER_DEF + SEP + TIME_DEF + SEP
    + "MSG: geometry_msgs/Wrench\nVector3  force\nVector3  torque\n" + SEP + VECTOR3_DEF
)
EVERYTHING_DEF = (
    "# Every kind of field robodiag reads.\n"
    "int32 MODE_A=1          # a constant, not a field\n"
    "string NAME=\"a # b\"\n"
    "std_msgs/Header header\n"
    "bool flag\nbyte b\nchar c\nint8 i8 -3\nuint8 u8\nint16 i16\nuint16 u16\nint32 i32\nuint32 u32\n"
    "int64 i64\nuint64 u64\nfloat32 f32 1.5\nfloat64 f64\n"
    "string label\nstring<=8 short_label\n"
    "Inner inner             # bare name: same package\n"
    "robodiag_test/Inner[2] pair  # pkg/Type (the reference parser refuses pkg/msg/Type here)\n"
    "float32[3] fixed\n"
    "int16[] seq\n"
    "uint8[<=4] bounded\n"
    "Inner[] inners\n"
    "string[] names\n"
    "builtin_interfaces/Duration took\n"
    + SEP + HEADER_DEF + SEP + TIME_DEF + SEP
    + "MSG: robodiag_test/Inner\nfloat64 x\nuint8[2] raw\nstring tag\nbuiltin_interfaces/Time when\n"
)
BLOCK_DEF = (
    "std_msgs/Header header\nfloat64 sample_rate_hz\nuint16 channel_count\nuint32 seq\n"
    "float32[] samples  # interleaved frames\n" + SEP + HEADER_DEF + SEP + TIME_DEF
)

T0 = 1_700_000_000 * 10**9


def header(t_ns, frame_id="imu"):
    return {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}, "frame_id": frame_id}


def f32_bits(v):
    return int(np.array([float(v)], dtype=np.float64).astype(np.float32).view(np.uint32)[0])


def flatten(obj, prefix, out):
    """robodiag's channel values of a decoded message, in field order."""
    if isinstance(obj, SimpleNamespace):
        for name in type(obj).__slots__:
            if prefix == "" and name == "header":
                continue
            flatten(getattr(obj, name), f"{prefix}.{name}" if prefix else name, out)
    elif isinstance(obj, (list, tuple, bytes, bytearray, np.ndarray)):
        for i, v in enumerate(obj):
            flatten(v, f"{prefix}[{i}]", out)
    elif isinstance(obj, str):
        pass
    else:
        out.append((prefix, float(obj)))


def decoded(path):
    """(log_time, header stamp ns or None, [(name, value)]) per message, via the reference reader."""
    rows = []
    with open(path, "rb") as f:
        for _schema, _channel, message, ros_msg in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            vals = []
            flatten(ros_msg, "", vals)
            stamp = None
            if "header" in type(ros_msg).__slots__:
                s = ros_msg.header.stamp
                stamp = s.sec * 10**9 + s.nanosec
            rows.append((message.log_time, stamp, vals))
    return rows


def summary(rows, every=1):
    names = [n for n, _ in rows[0][2]]
    return {
        "messages": len(rows),
        "channels": names,
        "rows": [
            {
                "index": i,
                "log_time": r[0],
                "stamp": r[1],
                "bits": [f32_bits(v) for _, v in r[2]],
            }
            for i, r in enumerate(rows)
            if i % every == 0
        ],
    }


def write_imu(expected):
    rate = 12_000
    n = rate  # 1 s
    path = HERE / "imu_12k.mcap"
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, chunk_size=1 << 20)
        # No message index (16 uncompressed bytes a message would double the file); chunk index and
        # summary stay. The reader does not use the index.
        w._writer._Writer__index_types = IndexType.ALL & ~IndexType.MESSAGE
        schema = w.register_msgdef("sensor_msgs/msg/Imu", IMU_DEF)
        for i in range(n):
            t = T0 + round(i * 1e9 / rate)
            ts = i / rate
            # A shaft line at 29.5 Hz, a bearing tone at 1234 Hz with a 29.5 Hz modulation, quantized
            # to 1/128 m/s^2 (so the file stays small).
            az = 9.81 + 0.8 * math.sin(2 * math.pi * 29.5 * ts) + 0.3 * (
                1 + math.cos(2 * math.pi * 29.5 * ts)
            ) * math.sin(2 * math.pi * 1234.0 * ts)
            az = round(az * 128) / 128
            msg = {
                "header": header(t, "imu_link"),
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                "orientation_covariance": [0.0] * 9,
                "angular_velocity": {"x": 0.0, "y": 0.0, "z": 0.125},
                "angular_velocity_covariance": [0.0] * 9,
                "linear_acceleration": {"x": 0.0, "y": -0.5, "z": az},
                "linear_acceleration_covariance": [0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.01],
            }
            w.write_message("/imu/data", schema, msg, log_time=t + 40_000 + (i % 5) * 1000)
        w.finish()
    rows = decoded(path)
    names = [nm for nm, _ in rows[0][2]]
    k = names.index("linear_acceleration.z")
    az = np.array([r[2][k][1] for r in rows], dtype=np.float64).astype("<f4")
    np.save(HERE / "imu_12k_az.npy", az)
    e = summary(rows, every=499)
    e["rate_hz"] = rate
    e["first_stamp"] = rows[0][1]
    expected["imu_12k.mcap"] = e


def write_simple(expected, name, topic, type_name, msgdef, make, n, period_ns, kind=None):
    path = HERE / name
    original = _dynamic.CdrWriter
    if kind is not None:
        _dynamic.CdrWriter = lambda out: CdrWriter(out, kind=kind)
    try:
        with open(path, "wb") as f:
            w = Writer(f, compression=CompressionType.ZSTD, chunk_size=4096)
            schema = w.register_msgdef(type_name, msgdef)
            for i in range(n):
                t = T0 + i * period_ns + (i * 7919) % 997  # integer-ns jitter under 1 us
                w.write_message(topic, schema, make(i, t), log_time=t)
            w.finish()
    finally:
        _dynamic.CdrWriter = original
    expected[name] = summary(decoded(path))


def f32ma(i, _t):
    return {
        "layout": {"dim": [{"label": "joint", "size": 6, "stride": 6}], "data_offset": 0},
        "data": [math.sin(0.1 * i + j) * (j + 1) for j in range(6)],
    }


def wrench(i, t):
    return {
        "header": header(t, "tool0"),
        "wrench": {
            "force": {"x": 0.5 * i, "y": -1.0, "z": 20.0 + math.sin(i / 10)},
            "torque": {"x": 0.01 * i, "y": 0.0, "z": -0.25},
        },
    }


def everything(i, t):
    inner = lambda k: {  # noqa: E731
        "x": k * 0.25, "raw": [k % 256, (k * 3) % 256], "tag": "t" * (k % 4),
        "when": {"sec": k, "nanosec": 1000 * k},
    }
    return {
        "header": header(t, "x" * (i % 5)),
        "flag": i % 2 == 1,
        "b": 200 + i % 50,
        "c": 65 + i % 26,
        "i8": -100 + i,
        "u8": 250 - i,
        "i16": -30000 + 3 * i,
        "u16": 65000 + i,
        "i32": -2_000_000_000 + i,
        "u32": 4_000_000_000 + i,
        "i64": -(2**62) + i,
        "u64": 2**64 - 1 - i,
        "f32": 1.5 + i / 3,
        "f64": math.pi * i,
        "label": "label-" + "z" * (i % 7),
        "short_label": "s" * (i % 8),
        "inner": inner(i),
        "pair": [inner(i + 1), inner(i + 2)],
        "fixed": [i, -i, 0.5],
        "seq": [i, i + 1, -i, 7],
        "bounded": [1, 2, 3],
        "inners": [inner(i + 3)],
        "names": ["a", "bb" * (i % 3)],
        "took": {"sec": 3, "nanosec": 5},  # mcap_ros2 reads an undefined Duration.sec as uint32
    }


def block(i, t):
    frames, chans, rate = 100, 3, 3000.0
    samples = [
        math.sin(2 * math.pi * 50 * ((i * frames + f) / rate) + c) * (c + 1)
        for f in range(frames)
        for c in range(chans)
    ]
    return {
        "header": header(t, "daq"),
        "sample_rate_hz": rate,
        "channel_count": chans,
        "seq": i,
        "samples": samples,
    }


def main():
    expected = {}
    write_imu(expected)
    write_simple(expected, "float32_multiarray.mcap", "/joints/effort",
                 "std_msgs/msg/Float32MultiArray", F32MA_DEF, f32ma, 50, 10_000_000)
    write_simple(expected, "wrench.mcap", "/ft_sensor/wrench",
                 "geometry_msgs/msg/WrenchStamped", WRENCH_DEF, wrench, 200, 2_000_000)
    write_simple(expected, "custom_le.mcap", "/custom", "robodiag_test/msg/Everything",
                 EVERYTHING_DEF, everything, 20, 1_000_000)
    write_simple(expected, "custom_be.mcap", "/custom", "robodiag_test/msg/Everything",
                 EVERYTHING_DEF, everything, 20, 1_000_000, kind=EncapsulationKind.CDR_BE)
    # Blocks: 100 frames of 3 channels at 3 kHz per message, messages 100 frames apart.
    write_simple(expected, "block.mcap", "/daq/block", "robodiag_test/msg/SampleBlock",
                 BLOCK_DEF, block, 10, 100 * 10**9 // 3000)
    (HERE / "expected.json").write_text(json.dumps(expected, separators=(",", ":")) + "\n")
    for p in sorted(HERE.iterdir()):
        print(f"{p.name}: {p.stat().st_size} bytes")


if __name__ == "__main__":
    main()
