"""The shared-memory client (see the package docs)."""

from __future__ import annotations

import ctypes
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Optional

import iceoryx2 as iox2

from . import wire
from .wire import WIRE_VERSION, WireVersionError, decode_name

#: The prefix of every file robodiag's iceoryx2 nodes create (`transport::shm::SHM_PREFIX`).
SHM_PREFIX = "robodiag_"
#: Event id sent after every sample (`transport::shm::EV_DATA`).
EV_DATA = 0
#: The services' settings (`WireType::QOS` of the Rust types): buffer, publishers, subscribers.
QOS = {wire.WireVerdict: (256, 2, 8), wire.Health: (16, 2, 8)}
#: iceoryx2's notifier-dropped / notifier-dead event ids the daemon's services use.
EV_NOTIFIER_DROPPED = 253
EV_NOTIFIER_DEAD = 254


def runtime_dir() -> Path:
    """robodiag's runtime directory, as the daemon finds it: `$ROBODIAG_RUNTIME_DIR`, else
    `$XDG_RUNTIME_DIR/robodiag`, else `/tmp/robodiag-<uid>`."""
    d = os.environ.get("ROBODIAG_RUNTIME_DIR")
    if d:
        return Path(d)
    x = os.environ.get("XDG_RUNTIME_DIR")
    if x:
        return Path(x) / "robodiag"
    return Path(f"/tmp/robodiag-{os.getuid()}")


@dataclass(frozen=True)
class Verdict:
    """One verdict, as `robodiag listen` prints it (the wire carries no physics details)."""

    sensor: str
    window: int
    t_end_ns: int
    class_name: str
    class_id: Optional[int]
    belief: float
    plausibility: float
    uncertainty: float
    conflict: float
    rule: str
    evidences: int
    masses: dict
    alarm: str
    latency_us: float
    sequence: int
    component: Optional[str] = None
    component_belief: Optional[float] = None
    component_plausibility: Optional[float] = None
    decimation: int = 1
    novel: bool = False

    @classmethod
    def from_wire(cls, w: wire.WireVerdict) -> "Verdict":
        if w.version != WIRE_VERSION:
            raise WireVersionError(
                f"verdict of wire version {w.version}; this robodiag_client reads version {WIRE_VERSION}"
            )
        n = min(w.n_classes, wire.MAX_CLASSES)
        names = [decode_name(w.class_names[i]) for i in range(n)]
        if w.class_id == wire.UNDECIDED:
            class_name, class_id = "undecided", None
        else:
            class_id = w.class_id
            class_name = names[class_id] if 0 <= class_id < n else "?"
        masses = {names[i]: w.masses[i] for i in range(n)}
        masses["*"] = w.masses[n]
        component = None
        if w.n_components > 0:
            component = decode_name(w.component_name) or "undecided"
        return cls(
            sensor=decode_name(w.sensor),
            window=w.window,
            t_end_ns=w.t_end_ns,
            class_name=class_name,
            class_id=class_id,
            belief=w.belief,
            plausibility=w.plausibility,
            uncertainty=w.uncertainty,
            conflict=w.conflict,
            rule=wire.RULES.get(w.rule, "single"),
            evidences=w.evidences,
            masses=masses,
            alarm=wire.ALARMS.get(w.alarm, "warn"),
            latency_us=w.latency_ns / 1e3,
            sequence=w.sequence,
            component=component,
            component_belief=w.component_belief if w.n_components > 0 else None,
            component_plausibility=w.component_plausibility if w.n_components > 0 else None,
            decimation=w.decimation,
            novel=bool(w.flags & wire.VERDICT_NOVEL),
        )

    def to_dict(self) -> dict:
        """The keys of the verdict's JSON line (`class` for :attr:`class_name`)."""
        d = {
            "sensor": self.sensor, "window": self.window, "t_end_ns": self.t_end_ns,
            "class": self.class_name, "class_id": self.class_id, "belief": self.belief,
            "plausibility": self.plausibility, "uncertainty": self.uncertainty,
            "conflict": self.conflict, "rule": self.rule, "evidences": self.evidences,
            "masses": self.masses, "alarm": self.alarm, "latency_us": self.latency_us,
        }
        if self.component is not None:
            d.update(component=self.component, component_belief=self.component_belief,
                     component_plausibility=self.component_plausibility)
        if self.decimation != 1:
            d["decimation"] = self.decimation
        if self.novel:
            d["novel"] = True
        return d


@dataclass(frozen=True)
class Health:
    """One health report of the daemon (the main fields; :attr:`raw` holds the whole structure)."""

    sequence: int
    t_ns: int
    uptime_ns: int
    n_sensors: int
    is_final: bool
    reloads: int
    reload_failures: int
    totals: dict
    alarms: dict = field(default_factory=dict)
    raw: Optional[wire.Health] = None

    @classmethod
    def from_wire(cls, h: wire.Health) -> "Health":
        if h.version != WIRE_VERSION:
            raise WireVersionError(
                f"health report of wire version {h.version}; this robodiag_client reads version {WIRE_VERSION}"
            )
        totals = {name: getattr(h.total, name) for name, _ in wire.HealthCounters._fields_ if name != "per_class"}
        alarms = {}
        for i in range(min(h.n_alarms, wire.MAX_HEALTH_ALARMS)):
            slot = h.alarms[i]
            alarms[decode_name(slot.sensor)] = {
                "level": wire.ALARMS.get(slot.level, "warn"), "changes": slot.changes,
            }
        copy = wire.Health()
        ctypes.memmove(ctypes.byref(copy), ctypes.byref(h), ctypes.sizeof(h))
        return cls(
            sequence=h.sequence, t_ns=h.t_ns, uptime_ns=h.uptime_ns, n_sensors=h.n_sensors,
            is_final=bool(h.is_final), reloads=h.reloads, reload_failures=h.reload_failures,
            totals=totals, alarms=alarms, raw=copy,
        )


class Client:
    """A subscriber of the daemon's verdicts and health (see the package docs).

    `prefix` is prepended to the service names (the daemon's `--prefix`), `runtime` is robodiag's
    runtime directory (default :func:`runtime_dir`). The services are opened, or created with the
    daemon's settings when the daemon is not running yet (it then joins them).
    """

    def __init__(self, prefix: str = "", runtime: Optional[Path] = None, node_name: str = "robodiag-py"):
        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        root = str(runtime or runtime_dir())
        if not root.endswith("/"):
            root += "/"
        Path(root).mkdir(mode=0o750, parents=True, exist_ok=True)
        config = iox2.config.default()
        config.global_cfg.root_path = iox2.Path.new(root)
        config.global_cfg.prefix = iox2.FileName.new(SHM_PREFIX)
        self._node = (
            iox2.NodeBuilder.new()
            .config(config)
            .name(iox2.NodeName.new(node_name))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        self._verdicts, self._verdict_listener = self._open(f"{prefix}robodiag/verdicts", wire.WireVerdict)
        self._health, self._health_listener = self._open(f"{prefix}robodiag/health", wire.Health)

    def _open(self, name: str, t):
        buffer, pubs, subs = QOS[t]
        service = (
            self._node.service_builder(iox2.ServiceName.new(name))
            .publish_subscribe(t)
            .subscriber_max_buffer_size(buffer)
            .history_size(0)
            .enable_safe_overflow(False)
            .max_publishers(pubs)
            .max_subscribers(subs)
            .max_nodes(pubs + subs + 4)
            .open_or_create()
        )
        event = (
            self._node.service_builder(iox2.ServiceName.new(f"{name}/event"))
            .event()
            .max_notifiers(pubs + 2)
            .max_listeners(subs + 2)
            .max_nodes(pubs + subs + 4)
            .notifier_dropped_event(iox2.EventId.new(EV_NOTIFIER_DROPPED))
            .notifier_dead_event(iox2.EventId.new(EV_NOTIFIER_DEAD))
            .open_or_create()
        )
        return (service, service.subscriber_builder().create()), event.listener_builder().create()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Releases the ports (also done when the client is garbage-collected)."""
        for attr in ("_verdicts", "_health", "_verdict_listener", "_health_listener"):
            port = getattr(self, attr, None)
            if isinstance(port, tuple):
                port[1].delete()
            elif port is not None:
                port.delete()
            setattr(self, attr, None)

    @staticmethod
    def _take(sub, listener, t, decode, timeout: Optional[float]):
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            sample = sub.receive()
            if sample is not None:
                # Copy out of shared memory before the sample is released.
                payload = t()
                ctypes.memmove(ctypes.byref(payload), sample.payload(), ctypes.sizeof(t))
                sample.delete()
                return decode(payload)
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return None
            # Sleep until the daemon notifies (at most 100 ms, so a timeout is honoured).
            wait = 0.1 if left is None else min(0.1, left)
            listener.timed_wait(iox2.Duration.from_secs_f64(wait))

    def receive_verdict(self, timeout: Optional[float] = None) -> Optional[Verdict]:
        """The next verdict, or None after `timeout` seconds (None: wait for ever)."""
        return self._take(self._verdicts[1], self._verdict_listener, wire.WireVerdict, Verdict.from_wire, timeout)

    def receive_health(self, timeout: Optional[float] = None) -> Optional[Health]:
        """The next health report, or None after `timeout` seconds."""
        return self._take(self._health[1], self._health_listener, wire.Health, Health.from_wire, timeout)

    def verdicts(self, timeout: Optional[float] = None) -> Iterator[Verdict]:
        """Verdicts as they come, until none came for `timeout` seconds (None: for ever)."""
        while (v := self.receive_verdict(timeout)) is not None:
            yield v

    def health(self, timeout: Optional[float] = None) -> Iterator[Health]:
        """Health reports as they come, until none came for `timeout` seconds."""
        while (h := self.receive_health(timeout)) is not None:
            yield h
