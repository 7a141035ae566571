"""Messages of the twin node, built from the engine's blocks (ROS side, no node state).

* :class:`WaveformBuilder`: one PointCloud2 per sensor and block (the contract's layout).
* :class:`PacedSamples`: the IMU and JointState messages of a block, resampled at their
  rates and released one instant at a time at ``block deadline + (t - block start)``: a
  250 Hz topic gets one message every 4 ms instead of a block's 12-13 in one burst, so a
  subscriber with a shallow queue (``qos_profile_sensor_data``, depth 5) keeps up.  The
  messages are one block (``block_s``, 50 ms) behind their stamps.
* :class:`TwinOutput`: the publishers and the publishing thread (waveforms of a block at
  once, then its paced IMU / JointState instants).
* :func:`diagnostic_status`: the twin's DiagnosticStatus from the engine's values.

REP 145: ``Imu.linear_acceleration`` is what an accelerometer at the sensor measures in the
sensor frame (x horizontal, y vertical up, z along the shaft: REP 103, right-handed), gravity
included (+g on y at rest); the waveform topics stay dynamic vibration (AC-coupled).
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from rotor_twin import contract as C
from rotor_twin.contract.pointcloud import pack, pointfields, to_pointcloud
from rotor_twin.ros.resample import Resampler
from rotor_twin.twin.engine import Block

__all__ = ["WaveformBuilder", "PacedSamples", "TwinOutput", "diagnostic_status", "set_stamp"]

#: longest the stepper waits for the publisher to send a block's waveforms (s)
HANDOFF_S = 0.005
#: instants due this soon are released together (one wake-up: a 100 Hz JointState instant
#: joins the nearest 250 Hz IMU one); they are still ~one block after their stamps (s)
RELEASE_AHEAD_S = 0.002


def set_stamp(header: Any, ns_total: int) -> None:
    header.stamp.sec = int(ns_total // 1_000_000_000)
    header.stamp.nanosec = int(ns_total % 1_000_000_000)


class WaveformBuilder:
    """PointCloud2 messages of a block, one per sensor (``frames``: sensor -> frame_id)."""

    def __init__(self, frames: dict[str, str]):
        from sensor_msgs.msg import PointCloud2

        self._cls = PointCloud2
        self._fields = {s: C.waveform_fields(s) for s in C.SENSORS}
        self._pfields = {s: pointfields(self._fields[s]) for s in C.SENSORS}
        self._frames = dict(frames)

    def messages(self, b: Block) -> list[tuple[str, Any]]:
        d = b.data
        out = []
        for s in C.SENSORS:
            cols = {
                "t": d["t"],
                "x": d[f"{s}_x"],
                "y": d[f"{s}_y"],
                "ax": d[f"{s}_ax"],
                "ay": d[f"{s}_ay"],
            }
            if s == "disk":
                cols["shaft_angle"] = d["shaft_angle"]
            rec = pack(self._fields[s], cols)
            msg = self._cls()
            set_stamp(msg.header, b.stamp_ns)
            msg.header.frame_id = self._frames[s]
            to_pointcloud(msg, self._fields[s], rec, self._pfields[s])
            out.append((s, msg))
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


class PacedSamples:
    """The IMU (per sensor) and JointState samples of the blocks, released at their times.

    :meth:`add` resamples a block and queues its instants, serialized
    (:class:`SerializedTemplate`), with their release times on the engine clock;
    :meth:`release` publishes (via ``publish_imu(sensor, data)`` and ``publish_js(data)``)
    every instant due by ``now``, and :meth:`next_due` says when the next one is.
    """

    def __init__(self, frames: dict[str, str], imu_rate_hz: float, joint_rate_hz: float):
        from sensor_msgs.msg import Imu, JointState

        self.imu_rate_hz, self.joint_rate_hz = float(imu_rate_hz), float(joint_rate_hz)
        stamp = {
            "sec": (_set("header.stamp.sec"), "i4"),
            "nsec": (_set("header.stamp.nanosec"), "u4"),
        }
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
        self._imu_rs: Resampler | None = None
        self._js_rs: Resampler | None = None
        # (due, kind, payloads): kind 0 = IMU (one payload per sensor), 1 = JointState
        self._queue: deque[tuple[float, int, tuple[bytes, ...]]] = deque()

    def __len__(self) -> int:
        return len(self._queue)

    def _times(self, b: Block, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        dt = t - b.k0 / b.fs
        ns = b.stamp_ns + np.rint(dt * 1e9).astype(np.int64)
        return b.due + dt, ns // 1_000_000_000, ns % 1_000_000_000

    def add(self, b: Block) -> None:
        if b.reset or self._imu_rs is None or self._imu_rs.fs != b.fs:
            self._imu_rs = Resampler(b.fs, self.imu_rate_hz, 2 * len(C.SENSORS), antialias=True)
            self._js_rs = Resampler(b.fs, self.joint_rate_hz, 2, antialias=False)
            self._queue.clear()
        assert self._js_rs is not None
        d = b.data
        x = np.stack([d[f"{s}_{a}"] for s in C.SENSORS for a in ("ax", "ay")])
        t_imu, v = self._imu_rs.process(b.k0, x)
        items: list[tuple[float, int, tuple[bytes, ...]]] = []
        if t_imu.size:
            v[1::2] += b.gravity_m_per_s2  # REP 145: the accelerometer measures gravity (+y up)
            due, sec, nsec = self._times(b, t_imu)
            per = [
                self._imu[s].many(sec=sec, nsec=nsec, x=v[2 * i], y=v[2 * i + 1])
                for i, s in enumerate(C.SENSORS)
            ]
            items += [(t, 0, p) for t, p in zip(due.tolist(), zip(*per, strict=True), strict=True)]
        t_js, w = self._js_rs.process(
            b.k0, np.stack([d["shaft_angle"], d["speed_hz"] * (2 * math.pi)])
        )
        if t_js.size:
            due, sec, nsec = self._times(b, t_js)
            msgs = self._js.many(sec=sec, nsec=nsec, position=w[0], velocity=w[1])
            items += [(t, 1, (m,)) for t, m in zip(due.tolist(), msgs, strict=True)]
        items.sort(key=lambda it: it[0])
        self._queue.extend(items)

    def next_due(self) -> float | None:
        return self._queue[0][0] if self._queue else None

    def release(self, now: float, publish_imu: Any, publish_js: Any) -> int:
        """Publish every instant due by ``now``; returns how many messages were published."""
        n = 0
        q = self._queue
        while q and q[0][0] <= now:
            _, kind, payloads = q.popleft()
            if kind == 0:
                for s, data in zip(C.SENSORS, payloads, strict=True):
                    publish_imu(s, data)
            else:
                publish_js(payloads[0])
            n += len(payloads)
        return n

    def flush(self, publish_imu: Any, publish_js: Any) -> int:
        """Publish everything still queued (at stop)."""
        return self.release(math.inf, publish_imu, publish_js)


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
        self._log = node.get_logger()
        self._frames = frames
        self._waves = WaveformBuilder(frames)
        self._rates = (imu_rate_hz, joint_rate_hz)
        self._paced = PacedSamples(frames, imu_rate_hz, joint_rate_hz)
        self._on_published = on_published
        self.samples = {s: 0 for s in C.SENSORS}
        self.on_block: Callable[[int, int], None] | None = None  # hook(k0, n): tests, benchmarks
        self._queue: queue.Queue[Block] = queue.Queue()
        self._handoff = threading.Event()
        self._stop = threading.Event()
        self._busy = False
        self.thread = threading.Thread(target=self._loop, name="twin-publisher", daemon=True)

    @property
    def queued(self) -> int:
        return self._queue.qsize()

    @property
    def idle(self) -> bool:
        """Nothing queued, being published or paced."""
        return not self._busy and self._queue.empty() and not len(self._paced)

    def warm_up(self, b: Block) -> None:
        """Build (not publish) a block's messages: loads the message types and scipy."""
        self._waves.messages(b)
        PacedSamples(self._frames, *self._rates).add(b)

    def emit(self, b: Block) -> None:
        self._handoff.clear()
        self._queue.put(b)
        self._handoff.wait(HANDOFF_S)

    def stop(self, timeout: float) -> None:
        self._stop.set()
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

    def _publish_imu(self, s: str, m: Any) -> None:
        self._imu_pub[s].publish(m)

    def _loop(self) -> None:
        paced, clock, pub_js = self._paced, time.monotonic, self._js_pub.publish
        while not self._stop.is_set():
            due = paced.next_due()
            timeout = 0.2 if due is None else due - clock()
            try:
                b = self._queue.get(timeout=timeout) if timeout > 0 else self._queue.get_nowait()
            except queue.Empty:
                b = None
            if b is not None:
                self._busy = True
                try:
                    self._publish_block(b)
                except (RuntimeError, ValueError) as err:  # never let the publisher die silently
                    if self._stop.is_set():
                        break
                    self._log.error(f"publishing failed: {err!r}")
            paced.release(clock() + RELEASE_AHEAD_S, self._publish_imu, pub_js)
            self._busy = False
        try:  # the last block's IMU / joint states
            paced.flush(self._publish_imu, pub_js)
        except (RuntimeError, ValueError) as err:
            self._log.debug(f"last IMU samples not published: {err!r}")

    def _publish_block(self, b: Block) -> None:
        n = b.n
        for s, msg in self._waves.messages(b):
            self.wave_pub[s].publish(msg)
            self.samples[s] += n
        self._handoff.set()
        self._on_published()
        self._paced.add(b)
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
