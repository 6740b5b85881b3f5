"""The daemon's wire types as ctypes structures: a field-for-field copy of the `#[repr(C)]` types in
crates/edge-daemon/src/wire.rs (`WireVerdict`, `Health`, `HealthCounters`, `SensorAlarmSlot`), with the
same iceoryx2 type names, so iceoryx2 itself refuses a service of another layout version.

`WIRE_VERSION` is the layout version these structures describe; a sample of another version is refused
(:class:`WireVersionError`). The sizes are checked at import against the Rust constants
(`WIRE_VERDICT_SIZE`, `HEALTH_SIZE`), and the test suite checks every field offset against the C header
generated from the Rust layout (clients/c/robodiag_wire.h).
"""

from __future__ import annotations

import ctypes

#: The layout version (`robodiag_edge_daemon::wire::WIRE_VERSION`).
WIRE_VERSION = 4
#: `robodiag::MAX_CLASSES`.
MAX_CLASSES = 32
#: Bytes of a sensor name.
NAME_LEN = 32
#: Bytes of a class name.
CLASS_NAME_LEN = 24
#: Bytes of a component name (`robodiag::COMPONENT_NAME_LEN`).
COMPONENT_NAME_LEN = 24
#: Sensors a health report's alarm table holds.
MAX_HEALTH_ALARMS = 32
#: `class_id` of an undecided verdict.
UNDECIDED = -1
#: `WireVerdict.flags` bit: the healthy baseline refused a healthy verdict.
VERDICT_NOVEL = 1
#: Rule codes (`Rule::code`); anything else (`RULE_SINGLE`, 255) is a single evidence, nothing combined.
RULES = {0: "dempster", 1: "improved", 2: "murphy", 3: "deng", 4: "yager", 5: "pcr5", 6: "voting"}
#: Alarm levels (the ROS 2 DiagnosticStatus levels).
ALARMS = {0: "ok", 1: "warn", 2: "error", 3: "stale"}


class WireVersionError(ValueError):
    """A sample of a wire layout version this package does not know."""


class WireVerdict(ctypes.Structure):
    _fields_ = [
        ("window", ctypes.c_uint64),
        ("t_end_ns", ctypes.c_uint64),
        ("latency_ns", ctypes.c_uint64),
        ("compute_ns", ctypes.c_uint64),
        ("sequence", ctypes.c_uint64),
        ("masses", ctypes.c_double * (MAX_CLASSES + 1)),
        ("belief", ctypes.c_double),
        ("plausibility", ctypes.c_double),
        ("uncertainty", ctypes.c_double),
        ("conflict", ctypes.c_double),
        ("component_belief", ctypes.c_double),
        ("component_plausibility", ctypes.c_double),
        ("class_id", ctypes.c_int32),
        ("sensor_id", ctypes.c_uint32),
        ("evidences", ctypes.c_uint32),
        ("decimation", ctypes.c_uint32),
        ("version", ctypes.c_uint16),
        ("n_classes", ctypes.c_uint16),
        ("rule", ctypes.c_uint8),
        ("flags", ctypes.c_uint8),
        ("n_components", ctypes.c_uint8),
        ("alarm", ctypes.c_uint8),
        ("sensor", ctypes.c_uint8 * NAME_LEN),
        ("class_names", (ctypes.c_uint8 * CLASS_NAME_LEN) * MAX_CLASSES),
        ("component_name", ctypes.c_uint8 * COMPONENT_NAME_LEN),
    ]

    @staticmethod
    def type_name() -> str:
        return "robodiag::wire::Verdict.v4"


class HealthCounters(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_uint64)
        for name in (
            "blocks", "frames", "windows", "verdicts", "undecided", "gaps", "overruns",
            "dropped_frames", "bad_samples", "bad_blocks", "rate_changes", "resets",
            "refused_sensors", "engine_errors", "verdicts_undelivered", "publishers_gone",
            "dead_nodes_cleaned", "latency_p50_ns", "latency_p99_ns", "latency_max_ns",
            "compute_p50_ns", "compute_p99_ns", "compute_max_ns",
        )
    ] + [("per_class", ctypes.c_uint64 * MAX_CLASSES)]

    @staticmethod
    def type_name() -> str:
        return "robodiag::wire::HealthCounters.v1"


class SensorAlarmSlot(ctypes.Structure):
    _fields_ = [
        ("sensor", ctypes.c_uint8 * NAME_LEN),
        ("changes", ctypes.c_uint32),
        ("level", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8 * 3),
    ]

    @staticmethod
    def type_name() -> str:
        return "robodiag::wire::SensorAlarmSlot.v1"


class Health(ctypes.Structure):
    _fields_ = [
        ("sequence", ctypes.c_uint64),
        ("t_ns", ctypes.c_uint64),
        ("uptime_ns", ctypes.c_uint64),
        ("interval_ns", ctypes.c_uint64),
        ("rss_bytes", ctypes.c_uint64),
        ("rss_start_bytes", ctypes.c_uint64),
        ("ring_capacity", ctypes.c_uint64),
        ("ring_max_fill", ctypes.c_uint64),
        ("total", HealthCounters),
        ("last", HealthCounters),
        ("n_sensors", ctypes.c_uint32),
        ("version", ctypes.c_uint16),
        ("n_classes", ctypes.c_uint16),
        ("is_final", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8),
        ("reload_failures", ctypes.c_uint16),
        ("reloads", ctypes.c_uint32),
        ("class_names", (ctypes.c_uint8 * CLASS_NAME_LEN) * MAX_CLASSES),
        ("alarms", SensorAlarmSlot * MAX_HEALTH_ALARMS),
        ("n_alarms", ctypes.c_uint32),
        ("alarm_events_dropped", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "robodiag::wire::Health.v2"


#: The Rust sizes (`WIRE_VERDICT_SIZE`, `HEALTH_COUNTERS_SIZE`, `SENSOR_ALARM_SLOT_SIZE`, `HEALTH_SIZE`).
WIRE_VERDICT_SIZE = 5 * 8 + 8 * (MAX_CLASSES + 1) + 6 * 8 + 4 * 4 + 8 + NAME_LEN + CLASS_NAME_LEN * MAX_CLASSES + COMPONENT_NAME_LEN
HEALTH_COUNTERS_SIZE = 8 * (23 + MAX_CLASSES)
SENSOR_ALARM_SLOT_SIZE = NAME_LEN + 8
HEALTH_SIZE = 8 * 8 + 2 * HEALTH_COUNTERS_SIZE + 16 + CLASS_NAME_LEN * MAX_CLASSES + SENSOR_ALARM_SLOT_SIZE * MAX_HEALTH_ALARMS + 8

for _t, _size in (
    (WireVerdict, WIRE_VERDICT_SIZE),
    (HealthCounters, HEALTH_COUNTERS_SIZE),
    (SensorAlarmSlot, SENSOR_ALARM_SLOT_SIZE),
    (Health, HEALTH_SIZE),
):
    assert ctypes.sizeof(_t) == _size, (_t.__name__, ctypes.sizeof(_t), _size)
    assert ctypes.alignment(_t) in (4, 8)


def decode_name(raw) -> str:
    """A NUL-padded UTF-8 name (the bytes up to the first NUL)."""
    b = bytes(raw)
    return b.split(b"\0", 1)[0].decode("utf-8", errors="replace")
