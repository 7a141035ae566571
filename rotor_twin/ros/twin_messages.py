"""Messages of the twin node, built from the engine's blocks (ROS side, no node state).

* :class:`WaveformBuilder`: one PointCloud2 per sensor and block (the contract's layout),
  serialized (CDR bytes made from a per-size template: no message object per block).
* :class:`PacedSamples`: the IMU and JointState messages of a block, resampled at their
  rates, serialized, and released one instant at a time at ``block deadline + (t - block
  start)``: a 250 Hz topic gets one message every 4 ms instead of a block's 12-13 in one
  burst, so a subscriber with a shallow queue (``qos_profile_sensor_data``, depth 5) keeps
  up.  The messages are one block (``block_s``, 50 ms) behind their stamps.  A publisher
  that woke late spreads its backlog (``CATCH_UP`` times the rate, at most
  ``CATCH_UP_BURST`` at once) instead of bursting it.  A kind (IMU, JointState) nobody
  subscribes to is resampled but neither serialized nor paced (checked once a block).
* :class:`TwinOutput`: the publishers and the publishing thread (waveforms of a block at
  once, then its paced IMU / JointState instants).
* :func:`diagnostic_status`: the twin's DiagnosticStatus from the engine's values.

REP 145: ``Imu.linear_acceleration`` is what an accelerometer at the sensor measures in the
sensor frame (x horizontal, y vertical up, z along the shaft: REP 103, right-handed), gravity
included (+g on y at rest); the waveform topics stay dynamic vibration (AC-coupled).
"""

from __future__ import annotations

import heapq
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from itertools import repeat
from operator import itemgetter
from typing import Any

import numpy as np

from rotor_twin import contract as C
from rotor_twin.contract.pointcloud import pointfields, record_dtype, to_pointcloud
from rotor_twin.ros.resample import Resampler
from rotor_twin.twin.engine import Block
from rotor_twin.twin.wire import ResampleState, resample, stamped_rows

__all__ = [
    "WaveformBuilder",
    "PacedSamples",
    "TwinOutput",
    "diagnostic_status",
    "set_stamp",
    "raw_publish",
]

#: longest the stepper waits for the publisher to send a block's waveforms (s)
HANDOFF_S = 0.005
#: instants due this soon are released together (one wake-up: a 100 Hz JointState instant
#: joins the nearest 250 Hz IMU one); they are still ~one block after their stamps (s)
RELEASE_AHEAD_S = 0.002
#: a late publisher catches up at this multiple of the instants' rate, at most
#: ``CATCH_UP_BURST`` instants at once (a token bucket), instead of releasing its backlog at
#: once: more messages at once than a depth-5 reader's queue holds overflow it.  Only a
#: publisher more than ``CATCH_UP_LAG_S`` behind (starved: wake-ups too far apart for the
#: bucket to keep up) releases all that is due.
CATCH_UP = 2.0
CATCH_UP_BURST = 5
CATCH_UP_LAG_S = 0.25
#: instants more than this late are dropped (counted in ``PacedSamples.dropped``): the
#: stream goes back to its schedule after a long stall instead of lagging behind it (s)
MAX_LAG_S = 1.0


def raw_publish(pub: Any) -> Callable[[bytes], None]:
    """``pub.publish`` for serialized bytes without rclpy's per-call dispatch (the handle's
    context manager and two isinstance checks: about half of the ~2 us a serialized publish
    costs, for the twin's ~910 messages a second): the rclpy C++ publisher's
    ``publish_raw`` when this rclpy has one, else ``pub.publish``.  It holds the GIL while it
    runs, so the node cannot be destroyed under it; called after the node's destruction it
    raises RuntimeError (rclpy's RCLError), as ``pub.publish`` does (InvalidHandle)."""
    inner = getattr(pub, "_Publisher__publisher", None)
    fast = getattr(inner, "publish_raw", None)
    return fast if callable(fast) else pub.publish


def set_stamp(header: Any, ns_total: int) -> None:
    header.stamp.sec = int(ns_total // 1_000_000_000)
    header.stamp.nanosec = int(ns_total % 1_000_000_000)


class WaveformBuilder:
    """The PointCloud2 of a block, one per sensor (``frames``: sensor -> frame_id), as
    serialized CDR bytes (published with ``publisher.publish(bytes)``): the serialized
    message of a block of ``n`` points is made once (:class:`SerializedTemplate`), then each
    block is its copy with the stamp patched and the columns written into the data bytes
    (one copy of the data instead of rclpy's message conversion and serialization)."""

    def __init__(self, frames: dict[str, str]):
        self._fields = {s: C.waveform_fields(s) for s in C.SENSORS}
        self._pfields = {s: pointfields(self._fields[s]) for s in C.SENSORS}
        self._dtype = {s: record_dtype(self._fields[s]) for s in C.SENSORS}
        self._frames = dict(frames)
        self._layouts: dict[tuple[str, int], tuple[SerializedTemplate, int]] = {}

    def message(self, s: str, n: int) -> Any:
        """An empty PointCloud2 of ``n`` points of sensor ``s`` (the layout of its blocks)."""
        from sensor_msgs.msg import PointCloud2

        rec = np.zeros(n, dtype=self._dtype[s])
        msg = PointCloud2()
        msg.header.frame_id = self._frames[s]
        to_pointcloud(msg, self._fields[s], rec, self._pfields[s])
        return msg

    def _layout(self, s: str, n: int) -> tuple[SerializedTemplate, int]:
        """The serialized message of ``n`` points of ``s`` and the offset of its data."""
        key = (s, n)
        got = self._layouts.get(key)
        if got is None:
            msg = self.message(s, n)
            size = n * self._dtype[s].itemsize
            msg.data = b"\xab" * size  # found in the serialized bytes by this pattern
            tpl = SerializedTemplate(msg, _STAMP_FIELDS)
            raw = tpl.base.tobytes()
            off = raw.find(b"\xab" * size) if size else len(raw)
            if off < 0 or (size and raw.find(b"\xab" * size, off + 1) >= 0):
                raise RuntimeError("the PointCloud2 data not found once in its serialization")
            got = self._layouts[key] = (tpl, off)
        return got

    def serialized(self, b: Block) -> list[tuple[str, bytes]]:
        """The serialized PointCloud2 of each sensor for block ``b``."""
        d = b.data
        n = b.n
        sec, nsec = divmod(int(b.stamp_ns), 1_000_000_000)
        out = []
        for s in C.SENSORS:
            tpl, off = self._layout(s, n)
            buf = tpl.base.copy()
            tpl.put(buf, sec=sec, nsec=nsec)
            dt = self._dtype[s]
            rec = buf[off : off + n * dt.itemsize].view(dt)
            rec["t"] = d["t"]
            rec["x"], rec["y"] = d[f"{s}_x"], d[f"{s}_y"]
            rec["ax"], rec["ay"] = d[f"{s}_ax"], d[f"{s}_ay"]
            if s == "disk":
                rec["shaft_angle"] = d["shaft_angle"]
            out.append((s, buf.tobytes()))
        return out


class SerializedTemplate:
    """The CDR bytes of one message whose layout is fixed (fixed-length strings and
    sequences), with the byte offsets of the fields that change: many messages are then
    made at once with numpy and published serialized (``publisher.publish(bytes)``), which
    costs a fraction of rclpy's per-field conversion of a message object.

    ``fields``: ``{name: (setter(msg, value), numpy dtype)}``; each field is found in the
    serialized message by a sentinel value written with its setter.
    """

    def __init__(self, msg: Any, fields: dict[str, tuple[Callable[[Any, Any], None], str]]):
        from rclpy.serialization import serialize_message

        self.offsets: dict[str, tuple[int, np.dtype]] = {}
        sentinels = {}
        for i, (name, (setter, dt)) in enumerate(fields.items()):
            dtype = np.dtype(dt).newbyteorder("<")
            value = (0x5A3C0000 + i) if dtype.kind in "iu" else (1.2345678901234e-300 * (i + 1))
            setter(msg, value)
            sentinels[name] = (np.array(value, dtype).tobytes(), dtype)
        raw = serialize_message(msg)
        if raw[:2] != b"\x00\x01":  # CDR little-endian encapsulation
            raise RuntimeError("expected little-endian CDR")
        for name, (pattern, dtype) in sentinels.items():
            off = raw.find(pattern)
            if off < 0 or raw.find(pattern, off + 1) >= 0:
                raise RuntimeError(f"field {name} not found once in the serialized message")
            self.offsets[name] = (off, dtype)
        self.base = np.frombuffer(raw, np.uint8)

    def put(self, buf: np.ndarray, **values: Any) -> None:
        """Write ``values`` (one per field) into ``buf``, a copy of :attr:`base`."""
        for name, v in values.items():
            off, dtype = self.offsets[name]
            buf[off : off + dtype.itemsize].view(dtype)[0] = v

    def rows_plan(self, names: tuple[str, str, str, str]) -> tuple[np.ndarray, np.ndarray]:
        """``(base, offsets)`` for :func:`twin.wire.stamped_rows`: fields ``names`` = (sec,
        nanosec, value a, value b), of types int32, uint32, float64, float64."""
        kinds = [self.offsets[k][1].str for k in names]
        if kinds != ["<i4", "<u4", "<f8", "<f8"]:
            raise RuntimeError(f"fields {names} are {kinds}, not (<i4, <u4, <f8, <f8)")
        return self.base, np.array([self.offsets[k][0] for k in names], np.int64)

    def many(self, **columns: np.ndarray) -> list[bytes]:
        """Serialized messages, one per row of the equal-length ``columns``."""
        n = len(next(iter(columns.values())))
        out = np.tile(self.base, (n, 1))
        for name, col in columns.items():
            off, dtype = self.offsets[name]
            view = out[:, off : off + dtype.itemsize].view(dtype)
            view[:, 0] = col
        return [row.tobytes() for row in out]


def _set(path: str, seq: bool = False) -> Callable[[Any, Any], None]:
    """A setter of the (nested) field ``path``; ``seq``: a sequence of one value."""
    *parents, leaf = path.split(".")

    def setter(msg: Any, value: Any) -> None:
        for p in parents:
            msg = getattr(msg, p)
        setattr(msg, leaf, [value] if seq else value)

    return setter


#: the fields :func:`twin.wire.stamped_rows` writes, in its order
_IMU_NAMES = ("sec", "nsec", "x", "y")
_JS_NAMES = ("sec", "nsec", "position", "velocity")

#: the header stamp of a message (SerializedTemplate fields)
_STAMP_FIELDS = {
    "sec": (_set("header.stamp.sec"), "i4"),
    "nsec": (_set("header.stamp.nanosec"), "u4"),
}


class PacedSamples:
    """The IMU (per sensor) and JointState samples of the blocks, released at their times.

    :meth:`add` resamples a block and queues its instants, serialized from a
    :class:`SerializedTemplate` (both in compiled calls: :mod:`rotor_twin.twin.wire`), with
    their release times on the engine clock;
    :meth:`release` publishes (via ``publish_imu(sensor, data)`` and ``publish_js(data)``)
    every instant due by ``now``, and :meth:`next_due` says when the next one is.
    """

    def __init__(self, frames: dict[str, str], imu_rate_hz: float, joint_rate_hz: float):
        from sensor_msgs.msg import Imu, JointState

        self.imu_rate_hz, self.joint_rate_hz = float(imu_rate_hz), float(joint_rate_hz)
        stamp = _STAMP_FIELDS
        self._imu = {}
        for s in C.SENSORS:
            m = Imu()
            m.header.frame_id = frames[s]
            m.orientation_covariance[0] = -1.0  # orientation not provided (REP 145)
            m.angular_velocity_covariance[0] = -1.0  # angular velocity not provided
            acc = {a: (_set(f"linear_acceleration.{a}"), "f8") for a in ("x", "y")}
            self._imu[s] = SerializedTemplate(m, {**stamp, **acc})
        js = JointState()
        js.name = [C.SHAFT_JOINT]
        kin = {k: (_set(k, seq=True), "f8") for k in ("position", "velocity")}
        self._js = SerializedTemplate(js, {**stamp, **kin})
        self._imu_rs: ResampleState | None = None
        self._js_rs: ResampleState | None = None
        # (template bytes, offsets of sec, nanosec and the two values) for stamped_rows
        self._imu_rows = {s: self._imu[s].rows_plan(_IMU_NAMES) for s in C.SENSORS}
        self._js_rows = self._js.rows_plan(_JS_NAMES)
        # (due, kind, payloads): kind 0 = IMU (one payload per sensor), 1 = JointState
        self._queue: deque[tuple[float, int, tuple[bytes, ...]]] = deque()
        self._fill_hz = CATCH_UP * (self.imu_rate_hz + self.joint_rate_hz)  # token bucket
        self._tokens, self._t_tokens = float(CATCH_UP_BURST), -math.inf
        self.dropped = 0  # messages dropped MAX_LAG_S late

    def __len__(self) -> int:
        return len(self._queue)

    def _state(self, b: Block, rate: float, n: int, antialias: bool) -> ResampleState:
        rs = Resampler(b.fs, rate, n, antialias=antialias)  # (checks the rate)
        return ResampleState(b.fs, rate, n, rs.sos)

    def _instants(self, b: Block, m0: int, count: int, rate: float) -> tuple[list, np.ndarray]:
        """Release times (engine clock) and stamps (ns) of instants ``m0 ..`` of block ``b``."""
        dt = np.arange(m0, m0 + count) / rate - b.k0 / b.fs
        return (b.due + dt).tolist(), b.stamp_ns + np.rint(dt * 1e9).astype(np.int64)

    def add(self, b: Block, imu: bool = True, js: bool = True) -> None:
        """Resample block ``b`` and queue its instants; ``imu`` / ``js`` False: that kind's
        instants are not made nor queued (nobody subscribes), its resampler still runs, so
        that a subscriber that comes later gets the values of an uninterrupted stream."""
        if b.reset or self._imu_rs is None or self._imu_rs.fs != b.fs:
            self._imu_rs = self._state(b, self.imu_rate_hz, 2 * len(C.SENSORS), True)
            self._js_rs = self._state(b, self.joint_rate_hz, 2, False)
            self._queue.clear()
        assert self._js_rs is not None
        d = b.data
        x = np.stack([d[f"{s}_{a}"] for s in C.SENSORS for a in ("ax", "ay")])
        m0, v = resample(self._imu_rs, b.k0, x)
        items: list[tuple[float, int, tuple[bytes, ...]]] = []
        if v.shape[1] and imu:
            v[1::2] += b.gravity_m_per_s2  # REP 145: the accelerometer measures gravity (+y up)
            due, ns = self._instants(b, m0, v.shape[1], self.imu_rate_hz)
            per = [
                stamped_rows(*self._imu_rows[s], ns, v[2 * i], v[2 * i + 1])
                for i, s in enumerate(C.SENSORS)
            ]
            items = list(zip(due, repeat(0), zip(*per, strict=True)))
        kin = np.stack([d["shaft_angle"], d["speed_hz"] * (2 * math.pi)])
        m0, w = resample(self._js_rs, b.k0, kin)
        if w.shape[1] and js:
            due, ns = self._instants(b, m0, w.shape[1], self.joint_rate_hz)
            msgs = stamped_rows(*self._js_rows, ns, w[0], w[1])
            js_items = list(zip(due, repeat(1), zip(msgs)))
            items = list(heapq.merge(items, js_items, key=itemgetter(0))) if items else js_items
        self._queue.extend(items)

    def next_due(self) -> float | None:
        """When :meth:`release` has the next instant to publish (engine clock), or None."""
        if not self._queue:
            return None
        tokens = self._tokens
        refill = (1.0 - tokens) / self._fill_hz if tokens < 1.0 else 0.0
        return max(self._queue[0][0], self._t_tokens + refill)

    def release(self, now: float, publish_imu: Any, publish_js: Any) -> int:
        """Publish the instants due by ``now`` (+ ``RELEASE_AHEAD_S``: a JointState instant
        rides with the IMU one), as many as the token bucket allows: on schedule each at
        its time; late, at ``CATCH_UP`` times their rate, at most ``CATCH_UP_BURST`` at once
        (all that is due when ``CATCH_UP_LAG_S`` behind); ``MAX_LAG_S`` late: dropped.
        Returns the messages published."""
        q = self._queue
        if not q:
            return 0
        if q[0][0] < now - MAX_LAG_S:
            while q and q[0][0] < now - MAX_LAG_S:
                self.dropped += len(q.popleft()[2])
        gap = now - self._t_tokens if self._t_tokens > -math.inf else 0.0
        tokens = min(CATCH_UP_BURST, self._tokens + gap * self._fill_hz)
        if q and q[0][0] < now - CATCH_UP_LAG_S:  # starved: all that is due
            tokens = math.inf
        n = 0
        while q and tokens > 1.0 - 1e-6 and q[0][0] <= now + RELEASE_AHEAD_S:
            _, kind, payloads = q.popleft()
            tokens -= 1.0
            if kind == 0:
                for s, data in zip(C.SENSORS, payloads, strict=True):
                    publish_imu(s, data)
            else:
                publish_js(payloads[0])
            n += len(payloads)
        self._tokens, self._t_tokens = min(tokens, CATCH_UP_BURST), now
        return n

    def flush(self, publish_imu: Any, publish_js: Any) -> int:
        """Publish everything still queued (at stop)."""
        n = 0
        while self._queue:
            self._tokens, self._t_tokens = 1.0, -math.inf
            n += self.release(self._queue[0][0], publish_imu, publish_js)
        return n


class TwinOutput:
    """The twin's sensor publishers on ``node`` and the thread that publishes the blocks.

    :meth:`emit` (the stepping thread) queues a block and waits until its waveforms are
    sent, at most ``HANDOFF_S``: the integrator holds the GIL for a whole block, so without
    this the waveforms would wait for the next block's computation.  ``on_published()`` is
    called after each block's waveforms are sent.
    """

    def __init__(
        self,
        node: Any,
        frames: dict[str, str],
        imu_rate_hz: float,
        joint_rate_hz: float,
        on_published: Callable[[], None],
    ):
        from sensor_msgs.msg import Imu, JointState, PointCloud2

        self.wave_pub = {
            s: node.create_publisher(PointCloud2, f"{s}/waveform", C.WAVEFORM_QOS.profile())
            for s in C.SENSORS
        }
        self._imu_pub = {
            s: node.create_publisher(Imu, f"{s}/imu", C.IMU_QOS.profile()) for s in C.SENSORS
        }
        self._js_pub = node.create_publisher(
            JointState, "shaft/joint_states", C.JOINT_STATES_QOS.profile()
        )
        self._wave_raw = {s: raw_publish(p) for s, p in self.wave_pub.items()}
        self._imu_raw = {s: raw_publish(p) for s, p in self._imu_pub.items()}
        self._js_raw = raw_publish(self._js_pub)
        self._log = node.get_logger()
        self._frames = frames
        self._waves = WaveformBuilder(frames)
        self._rates = (imu_rate_hz, joint_rate_hz)
        self._paced = PacedSamples(frames, imu_rate_hz, joint_rate_hz)
        self._on_published = on_published
        self.samples = {s: 0 for s in C.SENSORS}
        self._n_imu = self._n_js = 0
        self.on_block: Callable[[int, int], None] | None = None  # hook(k0, n): tests, benchmarks
        self._blocks: deque[Block] = deque()
        # a plain lock as the publisher's wake-up signal (released = a block is waiting):
        # one system call per wait, cheaper than queue.Queue's condition variable
        self._wake = threading.Lock()
        self._wake.acquire()
        self._handoff = threading.Event()
        self._stop = threading.Event()
        self._busy = False
        self.thread = threading.Thread(target=self._loop, name="twin-publisher", daemon=True)

    @property
    def queued(self) -> int:
        return len(self._blocks)

    @property
    def dropped(self) -> int:
        """IMU / JointState messages dropped (more than ``MAX_LAG_S`` late)."""
        return self._paced.dropped

    @property
    def idle(self) -> bool:
        """Nothing queued, being published or paced."""
        return not self._busy and not self._blocks and not len(self._paced)

    def warm_up(self, b: Block) -> None:
        """Build (not publish) a block's messages: loads the message types and scipy."""
        self._waves.serialized(b)
        PacedSamples(self._frames, *self._rates).add(b)

    def _signal(self) -> None:
        try:
            self._wake.release()
        except RuntimeError:  # already released: a wake-up is pending
            pass

    def emit(self, b: Block) -> None:
        self._handoff.clear()
        self._blocks.append(b)
        self._signal()
        self._handoff.wait(HANDOFF_S)

    def stop(self, timeout: float) -> None:
        self._stop.set()
        self._signal()
        if self.thread.is_alive():
            self.thread.join(timeout)

    def wait_acked(self, until: float) -> None:
        """Wait (until ``until``, monotonic) for the reliable readers' acknowledgements."""
        from rclpy.duration import Duration

        for pub in self.wave_pub.values():
            left = until - time.monotonic()
            if left <= 0:
                break
            pub.wait_for_all_acked(Duration(seconds=left))

    @property
    def paced_published(self) -> dict[str, int]:
        """IMU (all sensors) and JointState messages published since start."""
        return {"imu_messages": self._n_imu, "joint_state_messages": self._n_js}

    def _publish_imu(self, s: str, m: bytes) -> None:
        self._imu_raw[s](m)
        self._n_imu += 1

    def _publish_js(self, m: bytes) -> None:
        self._js_raw(m)
        self._n_js += 1

    def _loop(self) -> None:
        paced, clock, blocks = self._paced, time.monotonic, self._blocks
        pub_js, pub_imu = self._publish_js, self._publish_imu
        while not self._stop.is_set():
            if not blocks:
                due = paced.next_due()
                timeout = 0.2 if due is None else due - clock()
                if timeout > 0:
                    self._wake.acquire(timeout=timeout)
            if blocks:
                self._busy = True
                try:
                    self._publish_block(blocks.popleft())
                except (RuntimeError, ValueError) as err:  # never let the publisher die silently
                    if self._stop.is_set():
                        break
                    self._log.error(f"publishing failed: {err!r}")
            paced.release(clock(), pub_imu, pub_js)
            self._busy = False
        try:  # the last block's IMU / joint states
            paced.flush(pub_imu, pub_js)
        except (RuntimeError, ValueError) as err:
            self._log.debug(f"last IMU samples not published: {err!r}")

    def _publish_block(self, b: Block) -> None:
        n = b.n
        for s, raw in self._waves.serialized(b):
            self._wave_raw[s](raw)
            self.samples[s] += n
        self._handoff.set()
        self._on_published()
        # IMU and joint states only while someone subscribes (a subscriber that comes gets
        # them from the next block): unread, their pacing was ~3 % of a core (issue 18)
        imu = any(p.get_subscription_count() for p in self._imu_pub.values())
        self._paced.add(b, imu, self._js_pub.get_subscription_count() > 0)
        if self.on_block is not None:
            self.on_block(b.k0, n)


def diagnostic_status(name: str, hardware_id: str, vals: dict[str, str]) -> Any:
    """The twin's DiagnosticStatus: level and message from the state and the overruns."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    st = DiagnosticStatus()
    st.name, st.hardware_id = name, hardware_id
    if vals["state"] == "runaway":
        st.level, st.message = DiagnosticStatus.ERROR, "runaway: " + vals["runaway_cause"]
    elif vals["state"] == "stopped":
        st.level = DiagnosticStatus.OK
        st.message = f"stopped after {vals['blocks']} blocks ({vals['overruns']} overruns)"
    elif vals["overruns_last_period"] != "0":
        st.level = DiagnosticStatus.WARN
        st.message = (
            f"running late: {vals['overruns_last_period']} overruns in the last period (caught up)"
        )
    elif vals["state"] == "starting":
        st.level, st.message = DiagnosticStatus.OK, "starting"
    else:
        st.level = DiagnosticStatus.OK
        st.message = (
            f"running, real-time factor {float(vals['real_time_factor']):.3f}, "
            f"faults: {vals['faults']}"
        )
    st.values = [KeyValue(key=k, value=v) for k, v in vals.items()]
    return st
