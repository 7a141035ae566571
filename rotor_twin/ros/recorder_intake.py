"""What the recorder takes in (split from :mod:`rotor_twin.ros.recorder`): topic names and
message classes, the per-topic state, and the taker thread that drains the recorded
subscriptions (:class:`Intake`, a base of :class:`~rotor_twin.ros.recorder.Recorder`)."""

from __future__ import annotations

import importlib
import re
import threading
import time
from dataclasses import dataclass
from typing import Any

from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import InvalidHandle

from rotor_twin import contract as C

__all__ = [
    "ALWAYS_TYPES",
    "HIDDEN",
    "Intake",
    "TakerGroup",
    "TopicState",
    "default_topics",
    "msg_class",
    "resolve_topic",
]

HIDDEN = re.compile(r"(^|/)_")
ALWAYS_TYPES = {
    C.DIAGNOSTICS_TOPIC: "diagnostic_msgs/msg/DiagnosticArray",
    "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
}
#: messages taken from one subscription per pass (the rest wait for the next pass)
DRAIN_MAX = 2000
#: the taker thread's period: every recorded subscription is drained this often (s)
TAKE_PERIOD_S = 0.01


class TakerGroup(CallbackGroup):
    """The callback group of the recorded subscriptions: the executor never waits for them
    nor runs their callbacks; the recorder's taker thread takes their messages (see
    :meth:`Intake._taker_loop`)."""

    def can_execute(self, entity: object) -> bool:  # noqa: ARG002 - the group's answer
        return False

    def beginning_execution(self, entity: object) -> bool:  # noqa: ARG002
        return False

    def ending_execution(self, entity: object) -> None:
        pass


def resolve_topic(name: str, namespace: str) -> str:
    """Absolute topic name (``bearing_left/waveform`` -> ``<ns>/bearing_left/waveform``)."""
    name = name.strip()
    if name.startswith("/"):
        return "/" + name.strip("/")
    if name.startswith("~"):
        raise ValueError(f"topic {name!r}: private names are not supported")
    return f"{C.normalize_namespace(namespace)}/{name.strip('/')}"


def default_topics(namespace: str) -> dict:
    """``{topic: type}`` subscribed at start without discovery."""
    out = dict(C.topic_names(namespace))
    out.update(ALWAYS_TYPES)
    return out


def msg_class(type_name: str):
    """The Python message class of ``pkg/msg/Name`` (ImportError/AttributeError if absent)."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    pkg, kind, name = parts
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


@dataclass
class TopicState:
    name: str
    type: str
    sub: object = None
    qos_key: tuple = ()
    bag_topic: object = None  # BagWriter Topic (set by the writer thread)
    offered: list | None = None  # offered QoS profiles (set on the first message)
    type_hash: str = ""
    received: int = 0
    dropped: int = 0
    gaps: int = 0
    written_pending: int = 0  # handed to the bag (counted on commit by the bag)
    last_seq: int | None = None
    npub: int = -1
    single_publisher: bool = True
    first_stamp: int | None = None


class Intake:
    """The taker thread's side of the recorder. The recorder sets ``topics``, ``_take_lock``
    (an RLock) and ``_taker_stop`` (an Event) and implements :meth:`_accept`."""

    topics: dict[str, TopicState]
    _take_lock: Any
    _taker_stop: threading.Event

    def _accept(self, st: TopicState, data: bytes, info: dict, npub: int) -> None:
        raise NotImplementedError  # the Recorder's

    def _taker_loop(self) -> None:
        """Every ``TAKE_PERIOD_S``: take every message waiting on every recorded subscription.

        Not the executor: rclpy's executors rebuild their wait set in Python on every pass and
        take one message per subscription per pass, and the twin paces its IMU and joint
        states (250 + 100 instants a second), so an executor-driven recorder woke ~350 times
        a second for a few messages each: most of its CPU, and on a loaded machine its
        queues fell seconds behind (late log times, reader queues overflowing, messages lost
        in transport; docs/reliability.md).  One pass here costs a take per subscription;
        the receive time (the log time) is the middleware's, so the period adds no delay to
        the bag's timing beyond the writer's reorder window."""
        period = TAKE_PERIOD_S
        next_t = time.monotonic()
        while not self._taker_stop.is_set():
            self._drain_all()
            next_t += period
            now = time.monotonic()
            if next_t < now:  # behind (a loaded machine): no catching up in a burst
                next_t = now
            self._taker_stop.wait(next_t - now)

    def _drain_all(self) -> int:
        n = 0
        for st in list(self.topics.values()):
            n += self._drain(st)
        return n

    def _drain(self, st: TopicState) -> int:
        """Take every message waiting on ``st`` (at most DRAIN_MAX); returns how many."""
        n = 0
        with self._take_lock:
            sub = st.sub
            if sub is None:
                return 0
            npub = None
            for _ in range(DRAIN_MAX):
                try:
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, True)
                except InvalidHandle:  # destroyed meanwhile (stop, or a resubscription)
                    break
                if got is None:
                    break
                if npub is None:  # once per pass: the count is a graph query
                    npub = self._publisher_count(st)
                self._accept(st, got[0], got[1], npub)
                n += 1
        return n

    def _on_message(self, st: TopicState, data: bytes, info: dict) -> None:
        """A callback an executor would run (the recorder's group never lets it): take this
        message and the others waiting."""
        with self._take_lock:
            self._accept(st, data, info, self._publisher_count(st))
        self._drain(st)

    def _publisher_count(self, st: TopicState) -> int:
        try:
            return st.sub.get_publisher_count() if st.sub is not None else 0
        except InvalidHandle:
            return 0
