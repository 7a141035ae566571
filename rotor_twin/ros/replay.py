"""Replay a bag: republish the recorded CDR bytes with the recorded timing (scaled by ``rate``).

* One publisher per topic, created with the topic's recorded offered QoS (reliability,
  durability; keep-last ``depth``), then :meth:`Replayer.wait_for_subscribers` until every
  topic (or the ones named) has a matched subscription, or the timeout.
* Messages are published raw (``Publisher.publish(bytes)``: rclpy hands serialized bytes to
  the middleware unchanged), so a subscriber sees exactly what the live one saw, header
  stamps included.
* Timing: message ``i`` is due at ``t0 + (log_time_i - log_time_0) / rate`` on the monotonic
  clock; a worker thread decompresses chunks ahead (the publishing thread slices messages
  out of them between publishes).  Where the process may (``realtime``: root or
  CAP_SYS_NICE) the publishing thread runs at real-time priority 2 and the worker at 1, so
  a busy machine delays neither: a worker preempted by an ordinary process while it holds
  the GIL would otherwise stall the publisher for that process's time slice (tens to
  hundreds of ms, measured with two CPU hogs).  While playing, the interpreter's GIL switch
  interval is 0.5 ms (default 5 ms), so a woken publisher waits at most that for the GIL.
  The lateness of every publish is measured (``lateness`` in the report: p50 / p99 / max).
* ``clock_hz``: also publish ``rosgraph_msgs/Clock`` on ``/clock`` at that rate (wall
  clock; best effort, keep-last 1, as ``ros2 bag play --clock``): the bag time of the
  moment, ``log_time_0 + (now - t0) * rate``, the first one at the first message's log
  time before that message.  Nodes with ``use_sim_time:=true`` then run on the bag's time
  (scaled by ``rate``).  A recorded ``/clock`` is not replayed while the replay makes one.
* ``/rosout`` and ``/parameter_events`` are not replayed unless named in ``topics``.
"""

from __future__ import annotations

import gc
import os
import sys
import threading
import time

import numpy as np
from rclpy.exceptions import InvalidHandle

from rotor_twin.bag.reader import BagReader
from rotor_twin.errors import InputError
from rotor_twin.ros.recorder import msg_class

__all__ = ["Replayer", "parse_remap", "NOT_REPLAYED", "CLOCK_TOPIC", "DEFAULT_CLOCK_HZ"]

NOT_REPLAYED = ("/rosout", "/parameter_events")
CLOCK_TOPIC = "/clock"
DEFAULT_CLOCK_HZ = 100.0
PREFETCH_CHUNKS = 2  # chunks decompressed ahead of the publishing thread


def parse_remap(items) -> dict:
    """``["OLD:=NEW", ...]`` -> ``{old: new}`` (absolute names; InputError if malformed)."""
    out = {}
    for it in items or []:
        old, sep, new = it.partition(":=")
        if not sep or not old.strip() or not new.strip():
            raise InputError(f"--remap {it!r}: expected OLD:=NEW")
        old, new = "/" + old.strip().strip("/"), "/" + new.strip().strip("/")
        out[old] = new
    return out


PUBLISHER_PRIORITY = 2  # SCHED_RR priority of the publishing thread (where allowed)
WORKER_PRIORITY = 1  # ... and of the chunk-decompressing worker (below the publisher)
GIL_SWITCH_S = 0.0005  # the interpreter's switch interval while playing


def _raise_priority(priority: int = PUBLISHER_PRIORITY) -> bool:
    """Real-time priority (SCHED_RR) for the calling thread, where the process may (root /
    CAP_SYS_NICE): on a busy machine a woken thread then gets a CPU at once.  Both threads
    sleep or wait most of the time, so they cannot starve the machine."""
    try:
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(priority))
        return True
    except (AttributeError, OSError):
        return False


def _worker_priority():
    _raise_priority(WORKER_PRIORITY)


def realtime_allowed() -> bool:
    """Whether this process may use real-time scheduling (tried and undone on this thread)."""
    ok = _raise_priority(WORKER_PRIORITY)
    if ok:
        _normal_priority()
    return ok


def _normal_priority():
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass


def _qos_profile(profiles, depth):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    p = profiles[0] if profiles else {}
    rel = (
        ReliabilityPolicy.BEST_EFFORT
        if p.get("reliability") == "best_effort"
        else ReliabilityPolicy.RELIABLE
    )
    dur = (
        DurabilityPolicy.TRANSIENT_LOCAL
        if p.get("durability") == "transient_local"
        else DurabilityPolicy.VOLATILE
    )
    d = max(int(depth), int(p.get("depth") or 0))
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=d, reliability=rel, durability=dur)


class Replayer:
    """Republish ``bag`` (a path or :class:`BagReader`) from ``node``.

    Parameters
    ----------
    topics : list, optional
        Recorded topic names to replay (default: all but :data:`NOT_REPLAYED`).
    remap : dict
        ``{recorded name: published name}``.
    rate : float
        Playback speed factor (> 0).
    start_s : float
        Skip the first ``start_s`` seconds of the bag.
    loop : bool
        Start over at the end (until :meth:`stop`).
    depth : int
        Publisher keep-last depth: how far (in messages per topic) a reliable subscriber may
        fall behind before the oldest unacknowledged messages are overwritten.
    """

    def __init__(
        self,
        node,
        bag,
        topics=None,
        remap=None,
        rate: float = 1.0,
        start_s: float = 0.0,
        loop: bool = False,
        depth: int = 1000,
        realtime: bool = True,
        clock_hz: float | None = None,
    ):
        if not rate > 0:
            raise InputError(f"--rate = {rate!r}: allowed: a number > 0")
        if clock_hz is not None and not clock_hz > 0:
            raise InputError(f"--clock = {clock_hz!r}: allowed: a rate in Hz > 0")
        self.node = node
        self.reader = bag if isinstance(bag, BagReader) else BagReader(bag)
        self.rate = float(rate)
        self.loop = bool(loop)
        self.realtime = bool(realtime)
        self.realtime_applied = False
        self._rt = False
        self.remap = dict(remap or {})
        names = list(self.reader.topics)
        if topics:
            want = ["/" + t.strip().strip("/") for t in topics]
            missing = [t for t in want if t not in self.reader.topics]
            if missing:
                raise InputError(
                    f"--topics {missing[0]!r}: not in the bag (it has {', '.join(sorted(names))})"
                )
            names = want
        else:
            names = [n for n in names if n not in NOT_REPLAYED]
        if clock_hz is not None:
            names = [n for n in names if self.remap.get(n, n) != CLOCK_TOPIC]
        bad = [o for o in self.remap if o not in self.reader.topics]
        if bad:
            raise InputError(f"--remap {bad[0]!r}: not a topic of the bag")
        start, end = self.reader.time_range()
        if start is None:
            raise InputError(f"bag {str(self.reader.path)!r}: holds no messages")
        if start_s < 0 or start_s * 1e9 > end - start:
            raise InputError(
                f"--start = {start_s!r}: allowed: 0 to {(end - start) / 1e9:.3f} s "
                "(the bag's duration)"
            )
        self.start_ns = start + int(round(start_s * 1e9))
        self.publishers = {}
        self.skipped = {}
        for n in names:
            t = self.reader.topics[n]
            try:
                cls = msg_class(t.type)
            except (ImportError, AttributeError, ValueError):
                self.skipped[n] = f"message type {t.type} is not installed"
                continue
            self.publishers[n] = node.create_publisher(
                cls, self.remap.get(n, n), _qos_profile(t.offered_qos_profiles, depth)
            )
        if not self.publishers:
            raise InputError(
                "nothing to replay"
                + (f" ({next(iter(self.skipped.values()))})" if self.skipped else "")
            )
        self.published = {n: 0 for n in self.publishers}
        self.clock_hz = clock_hz
        self.clock_published = 0
        self._clock_pub = None
        if clock_hz is not None:
            from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
            from rosgraph_msgs.msg import Clock

            self._clock_msg = Clock()
            self._clock_pub = node.create_publisher(
                Clock,
                CLOCK_TOPIC,
                QoSProfile(
                    history=HistoryPolicy.KEEP_LAST,
                    depth=1,
                    reliability=ReliabilityPolicy.BEST_EFFORT,
                ),
            )
        self.lateness_ns: list = []
        self.loops = 0
        self._stop = threading.Event()

    # ------------------------------------------------------------------ matching
    def unmatched(self, topics=None) -> list:
        names = self.publishers if topics is None else [t for t in topics if t in self.publishers]
        return [n for n in names if self.publishers[n].get_subscription_count() < 1]

    def wait_for_subscribers(self, timeout_s: float, topics=None, ok=lambda: True) -> list:
        """Wait until every publisher (or those of ``topics``) has a subscriber; returns the
        topics still without one when ``timeout_s`` ran out."""
        end = time.monotonic() + max(0.0, timeout_s)
        while ok() and not self._stop.is_set():
            left = self.unmatched(topics)
            if not left or time.monotonic() >= end:
                return left
            time.sleep(0.02)
        return self.unmatched(topics)

    # ------------------------------------------------------------------ playing
    def stop(self):
        self._stop.set()

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    def _passes(self):
        """Messages of every pass (None between passes), decoded in this thread: a worker
        thread only decompresses chunks ahead (without the GIL), so no Python thread
        competes with the publishing one."""
        while not self._stop.is_set():
            yield from self.reader.messages(
                topics=list(self.publishers),
                start=self.start_ns,
                prefetch=PREFETCH_CHUNKS,
                worker_init=_worker_priority if self._rt else None,
            )
            yield None
            if not self.loop:
                return

    def _publish_clock(self, bag_ns: int) -> None:
        c = self._clock_msg.clock
        c.sec, c.nanosec = divmod(int(bag_ns), 1_000_000_000)
        self._clock_pub.publish(self._clock_msg)
        self.clock_published += 1

    def play(self, ok=lambda: True) -> dict:
        """Publish until the end of the bag (or :meth:`stop` / ``ok()`` False); returns the
        report."""
        self._rt = self.realtime and realtime_allowed()
        it = self._passes()
        m = next(it, None)  # the first chunk is decoded before the clock starts
        gc_was = gc.isenabled()
        gc.disable()  # no collector pauses while publishing (the loop makes no cycles)
        switch_was = sys.getswitchinterval()
        sys.setswitchinterval(GIL_SWITCH_S)
        self.realtime_applied = self._rt and _raise_priority(PUBLISHER_PRIORITY)
        clock = time.perf_counter_ns
        rate = self.rate
        t_bag0 = None
        t_wall0 = None
        clock_period = None if self._clock_pub is None else int(1e9 / self.clock_hz)
        next_tick = 0
        pubs = self.publishers
        late = self.lateness_ns
        t_begin = time.monotonic()
        try:
            while not self._stop.is_set() and ok():
                if m is None:  # a pass ended
                    self.loops += 1
                    if not self.loop:
                        break
                    t_bag0 = None
                    m = next(it, None)
                    if m is None:
                        break
                    continue
                if t_bag0 is None:
                    t_bag0 = m.log_time
                    t_wall0 = clock() + 5_000_000  # 5 ms lead: the first sleeps are on time
                    next_tick = t_wall0
                due = t_wall0 + int((m.log_time - t_bag0) / rate)
                while clock_period is not None and next_tick <= due and not self._stop.is_set():
                    # the clock ticks due before this message, each at its time
                    wait = next_tick - clock()
                    if wait > 0:
                        time.sleep(wait / 1e9)
                    self._publish_clock(t_bag0 + int((next_tick - t_wall0) * rate))
                    behind = clock() - next_tick
                    # late (a stall): skip the ticks missed, the clock never goes back
                    next_tick += clock_period * (1 + max(0, behind // clock_period))
                while True:
                    wait = due - clock()
                    if wait <= 0 or self._stop.is_set():
                        break
                    time.sleep(min(wait, 100_000_000) / 1e9)
                    if not ok():
                        break
                if self._stop.is_set() or not ok():
                    break
                late.append(clock() - due)
                pubs[m.topic].publish(m.data)
                self.published[m.topic] += 1
                m = next(it, None)  # read the next one while there is time
        finally:
            it.close()
            sys.setswitchinterval(switch_was)
            if gc_was:
                gc.enable()
            if self.realtime_applied:
                _normal_priority()
        self._stop.set()
        self.elapsed_s = time.monotonic() - t_begin
        return self.report()

    def wait_acked(self, timeout_s: float = 2.0):
        """Wait until reliable subscribers acknowledged everything (best effort: no-op)."""
        from rclpy.duration import Duration

        for p in self.publishers.values():
            try:
                p.wait_for_all_acked(Duration(seconds=timeout_s))
            except (InvalidHandle, RuntimeError) as err:  # rcl refused (context shutting down)
                self.node.get_logger().debug(f"{p.topic_name}: not waiting for acks: {err!r}")

    def report(self) -> dict:
        lat = np.asarray(self.lateness_ns, dtype=np.float64) / 1e6
        timing = (
            {
                "p50_ms": round(float(np.percentile(lat, 50)), 3),
                "p99_ms": round(float(np.percentile(lat, 99)), 3),
                "max_ms": round(float(lat.max()), 3),
            }
            if lat.size
            else {}
        )
        return {
            "bag": str(self.reader.path),
            "rate": self.rate,
            "published": dict(self.published),
            "messages": int(sum(self.published.values())),
            "loops": self.loops,
            "skipped": dict(self.skipped),
            "remap": dict(self.remap),
            "lateness": timing,
            "clock_hz": self.clock_hz,
            "clock_messages": self.clock_published,
            "elapsed_s": round(getattr(self, "elapsed_s", 0.0), 3),
            "realtime": self.realtime_applied,
        }

    def close(self):
        self.reader.close()
