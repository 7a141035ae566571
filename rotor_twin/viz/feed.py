"""Contract messages -> :class:`TwinLogger` calls, for the live bridge and the bag converter.

A message may be an rclpy message object or the dict that
:meth:`rotor_twin.bag.BagReader.decode` returns; both are read by field name.

Times: the waveform ``t`` field is the simulation time. The other topics are stamped with
ROS time (the twin's real-time schedule), so :class:`StampClock` maps a ROS stamp to
simulation time with the offset ``stamp - t[0]`` of the latest waveform block; the monitor's
statuses carry their own stream time (``t_s``), which is used when present.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from rotor_twin import contract as C
from rotor_twin.contract.pointcloud import decode as decode_pointcloud
from rotor_twin.viz.logger import TwinLogger

__all__ = ["Feeder", "StampClock", "get", "stamp_ns"]


def get(msg, name, default=None):
    """``msg.name`` or ``msg[name]``."""
    if isinstance(msg, dict):
        return msg.get(name, default)
    return getattr(msg, name, default)


def stamp_ns(msg) -> int | None:
    h = get(msg, "header")
    st = get(h, "stamp") if h is not None else None
    if st is None:
        return None
    return int(get(st, "sec", 0)) * 1_000_000_000 + int(get(st, "nanosec", 0))


def _as_cloud(msg):
    if not isinstance(msg, dict):
        return msg
    return SimpleNamespace(
        fields=[SimpleNamespace(**f) for f in msg["fields"]],
        point_step=msg["point_step"],
        width=msg["width"],
        height=msg["height"],
        is_bigendian=msg["is_bigendian"],
        data=msg["data"],
    )


class StampClock:
    """ROS stamp (ns) -> simulation time (s), from the waveform blocks' (stamp, t[0])."""

    def __init__(self):
        self.offset_ns: int | None = None

    def observe(self, stamp: int | None, t0: float) -> None:
        if stamp is not None:
            self.offset_ns = stamp - int(round(t0 * 1e9))

    def sim(self, stamp: int | None, fallback: float | None = None) -> float | None:
        if stamp is None or self.offset_ns is None:
            return fallback
        return (stamp - self.offset_ns) / 1e9


class Feeder:
    """Route contract messages of one namespace to a :class:`TwinLogger`.

    ``topic_kind(topic)`` tells what a topic is (``("waveform", sensor)``,
    ``("envelope", sensor)``, ``("joint_states", None)``, ``("diagnostics", None)`` or None).
    ``counts`` of the logger gain ``msgs/<kind>``.
    """

    def __init__(self, logger: TwinLogger, namespace: str = C.DEFAULT_NAMESPACE):
        self.logger = logger
        self.ns = C.normalize_namespace(namespace)
        self.clock = StampClock()
        self._kinds = {}
        for s in C.SENSORS:
            self._kinds[C.waveform_topic(self.ns, s)] = ("waveform", s)
        for s in C.BEARING_SENSORS:
            self._kinds[C.spectrum_topic(self.ns, s)] = ("envelope", s)
        self._kinds[C.joint_states_topic(self.ns)] = ("joint_states", None)
        self._kinds[C.DIAGNOSTICS_TOPIC] = ("diagnostics", None)

    def topic_kind(self, topic: str):
        return self._kinds.get(topic)

    @property
    def topics(self) -> dict:
        return dict(self._kinds)

    def feed(self, topic: str, msg) -> None:
        kind = self._kinds.get(topic)
        if kind is None:
            return
        what, sensor = kind
        self.logger.counts[f"msgs/{what}"] += 1
        if what == "waveform":
            self.waveform(sensor, msg)
        elif what == "envelope":
            self.envelope(sensor, msg)
        elif what == "joint_states":
            self.joint_states(msg)
        else:
            self.diagnostics(msg)

    def waveform(self, sensor: str, msg) -> None:
        cols = decode_pointcloud(_as_cloud(msg))
        t = cols.get("t")
        if t is None or t.size == 0:
            return
        self.clock.observe(stamp_ns(msg), float(t[0]))
        self.logger.waveform(
            sensor,
            t,
            cols["x"],
            cols["y"],
            cols["ax"],
            cols["ay"],
            shaft_angle=cols.get("shaft_angle"),
        )

    def envelope(self, sensor: str, msg) -> None:
        t = self.clock.sim(stamp_ns(msg), fallback=self.logger.t_last_raw())
        if t is None:
            return
        cols = decode_pointcloud(_as_cloud(msg))
        if "frequency" not in cols or "amplitude" not in cols:
            return
        self.logger.envelope_spectrum(
            sensor, t, cols["frequency"].astype(np.float64), cols["amplitude"].astype(np.float64)
        )

    def joint_states(self, msg) -> None:
        t = self.clock.sim(stamp_ns(msg))
        if t is None:
            return
        names = list(get(msg, "name", []) or [])
        i = names.index(C.SHAFT_JOINT) if C.SHAFT_JOINT in names else 0
        vel = get(msg, "velocity", [])
        pos = get(msg, "position", [])
        if vel is None or len(vel) <= i:
            return
        self.logger.joint_state(
            t,
            position=float(pos[i]) if pos is not None and len(pos) > i else None,
            velocity=float(vel[i]),
        )

    def diagnostics(self, msg) -> None:
        t = self.clock.sim(stamp_ns(msg), fallback=self.logger.t_last_raw())
        statuses = []
        for st in get(msg, "status", []) or []:
            values = {get(kv, "key"): get(kv, "value") for kv in (get(st, "values", []) or [])}
            statuses.append(
                (get(st, "name", ""), get(st, "level", 0), get(st, "message", ""), values)
            )
        self.logger.diagnostics(t, statuses, namespace=self.ns)
