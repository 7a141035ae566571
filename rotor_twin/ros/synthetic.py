"""A synthetic twin for recorder tests and benchmarks: the contract's twin topics at full rate.

Three 25.6 kHz waveforms in 0.05 s blocks, three 250 Hz IMUs, 100 Hz joint states and 1 Hz
diagnostics, with the contract's field layouts and QoS; each message is serialized once and
published raw, so the publisher costs little beside the recorder it feeds
(``scripts/bench_record.py``, ``tests/test_record.py``, ``tests/test_replay.py``).
"""

from __future__ import annotations

import hashlib
import math
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["T0_NS", "SyntheticTwin", "synthetic_bag"]

#: header stamp (ns) of the first block of :func:`synthetic_bag`
T0_NS = 1_800_000_000_000_000_000


class SyntheticTwin:
    """Publishes the contract's twin topics at full rate (serialized once, published raw).

    ``published``: messages per topic; ``digests[topic]``: ``{header stamp ns: (sha1 of the
    CDR bytes, length)}`` of the waveforms (to compare with a bag: the middleware may append
    up to 3 zero bytes of alignment padding to what it delivers).
    """

    def __init__(
        self,
        context,
        namespace="/rotor_twin",
        fs=25600.0,
        block_s=0.05,
        imu_hz=250.0,
        joint_hz=100.0,
        sensors=None,
        imu=True,
        seed=0,
        tone_hz=185.0,
    ):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from sensor_msgs.msg import Imu, JointState, PointCloud2

        from rotor_twin import contract as C
        from rotor_twin.contract.pointcloud import pointfields

        self.C = C
        self.ns = C.normalize_namespace(namespace)
        self.node = Node("twin", namespace=self.ns, context=context, start_parameter_services=False)
        self.fs, self.n = fs, int(round(block_s * fs))
        self.block_s = self.n / fs
        self.sensors = tuple(sensors or C.SENSORS)
        self.imu_hz, self.joint_hz = imu_hz, joint_hz
        self.tone_hz = tone_hz
        self.wave_pub = {
            s: self.node.create_publisher(
                PointCloud2, C.waveform_topic(self.ns, s), C.WAVEFORM_QOS.profile()
            )
            for s in self.sensors
        }
        self.imu_pub = (
            {
                s: self.node.create_publisher(Imu, C.imu_topic(self.ns, s), C.IMU_QOS.profile())
                for s in self.sensors
            }
            if imu
            else {}
        )
        self.js_pub = (
            self.node.create_publisher(
                JointState, C.joint_states_topic(self.ns), C.JOINT_STATES_QOS.profile()
            )
            if imu
            else None
        )
        self.diag_pub = self.node.create_publisher(
            DiagnosticArray, C.DIAGNOSTICS_TOPIC, C.DIAGNOSTICS_QOS.profile()
        )
        self._pf = {s: pointfields(C.waveform_fields(s)) for s in self.sensors}
        self._cls = (PointCloud2, Imu, JointState, DiagnosticArray)
        self.published = Counter()
        self.digests = {C.waveform_topic(self.ns, s): {} for s in self.sensors}
        self.bytes = 0
        self.blocks = 0
        rng = np.random.default_rng(seed)
        self._noise = rng.normal(size=(len(self.sensors), 1 << 16))
        self._stop = threading.Event()
        self._thread = None
        self.lateness = []

    def topics(self):
        names = list(self.digests)
        if self.imu_pub:
            names += [self.C.imu_topic(self.ns, s) for s in self.sensors] + [
                self.C.joint_states_topic(self.ns)
            ]
        return names

    def publishers(self):
        out = list(self.wave_pub.values()) + list(self.imu_pub.values())
        if self.js_pub is not None:
            out.append(self.js_pub)
        return out

    def matched(self, n=1, publishers=None):
        return all(p.get_subscription_count() >= n for p in (publishers or self.publishers()))

    def wait_matched(self, n=1, timeout=20.0, publishers=None):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.matched(n, publishers):
                return True
            time.sleep(0.05)
        return False

    def _block(self, k0, stamp_ns):
        from rclpy.serialization import serialize_message

        from rotor_twin.contract.pointcloud import pack, to_pointcloud

        PointCloud2, Imu, JointState, _ = self._cls
        C, n, fs = self.C, self.n, self.fs
        t = (k0 + np.arange(n)) / fs
        phi = 2 * math.pi * 59.94 * t
        out = []
        for i, s in enumerate(self.sensors):
            j = (k0 * (i + 1)) % ((1 << 16) - n)
            noise = self._noise[i, j : j + n]
            ay = np.sin(2 * math.pi * self.tone_hz * t) + 0.3 * noise
            cols = {
                "t": t,
                "x": 1e-5 * np.cos(phi),
                "y": 1e-5 * np.sin(phi),
                "ax": 0.5 * noise,
                "ay": ay,
                "shaft_angle": phi,
            }
            rec = pack(C.waveform_fields(s), cols)
            msg = PointCloud2()
            msg.header.stamp.sec, msg.header.stamp.nanosec = (
                stamp_ns // 1_000_000_000,
                stamp_ns % 1_000_000_000,
            )
            msg.header.frame_id = C.frame_id(self.ns, s)
            to_pointcloud(msg, C.waveform_fields(s), rec, self._pf[s])
            data = serialize_message(msg)
            out.append((self.wave_pub[s], C.waveform_topic(self.ns, s), data, stamp_ns))
        if self.imu_pub:
            m0 = math.ceil(k0 / fs * self.imu_hz - 1e-9)
            m1 = math.ceil((k0 + n) / fs * self.imu_hz - 1e-9)
            for i, s in enumerate(self.sensors):
                for m in range(m0, m1):
                    msg = Imu()
                    ts = stamp_ns + int(round((m / self.imu_hz - k0 / fs) * 1e9))
                    msg.header.stamp.sec, msg.header.stamp.nanosec = (
                        ts // 1_000_000_000,
                        ts % 1_000_000_000,
                    )
                    msg.header.frame_id = C.frame_id(self.ns, s)
                    msg.linear_acceleration.y = float(self._noise[i, m % (1 << 16)])
                    msg.orientation_covariance[0] = -1.0
                    out.append(
                        (self.imu_pub[s], C.imu_topic(self.ns, s), serialize_message(msg), None)
                    )
            j0 = math.ceil(k0 / fs * self.joint_hz - 1e-9)
            j1 = math.ceil((k0 + n) / fs * self.joint_hz - 1e-9)
            for m in range(j0, j1):
                msg = JointState(
                    name=["shaft"],
                    position=[2 * math.pi * 59.94 * m / self.joint_hz],
                    velocity=[2 * math.pi * 59.94],
                )
                out.append(
                    (self.js_pub, C.joint_states_topic(self.ns), serialize_message(msg), None)
                )
        return out

    def _diag(self):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from rclpy.serialization import serialize_message

        st = DiagnosticStatus(
            name=self.C.twin_status_name(self.ns),
            hardware_id=self.ns,
            message="running",
            values=[KeyValue(key="blocks", value=str(self.blocks))],
        )
        return serialize_message(DiagnosticArray(status=[st]))

    def run(self, duration_s, start_k=0):
        """Publish for ``duration_s`` (blocking) on an absolute schedule."""
        t_start = time.monotonic()
        wall0 = time.time_ns()
        k = start_k
        next_diag = t_start + 1.0
        while not self._stop.is_set():
            i = (k - start_k) // self.n
            due = t_start + (i + 1) * self.block_s
            if i * self.block_s >= duration_s:
                break
            msgs = self._block(k, wall0 + int(i * self.block_s * 1e9))
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            self.lateness.append(time.monotonic() - due)
            for pub, topic, data, stamp in msgs:
                pub.publish(data)
                self.published[topic] += 1
                self.bytes += len(data)
                if stamp is not None:
                    self.digests[topic][stamp] = (hashlib.sha1(data).hexdigest(), len(data))
            self.blocks += 1
            if time.monotonic() >= next_diag:
                next_diag += 1.0
                self.diag_pub.publish(self._diag())
                self.published[self.C.DIAGNOSTICS_TOPIC] += 1
            k += self.n
        return k

    def start(self, duration_s):
        self._thread = threading.Thread(target=self.run, args=(duration_s,), daemon=True)
        self._thread.start()
        return self

    def join(self, timeout=None):
        if self._thread is not None:
            self._thread.join(timeout)

    def stop(self):
        self._stop.set()
        self.join(5.0)

    def destroy(self):
        self.stop()
        self.node.destroy_node()


def synthetic_bag(
    path: str | Path, seconds: float, domain: int, namespace: str = "/rotor_twin"
) -> Path:
    """A bag like the recorder writes for the twin (waveforms, IMU bursts, joint states) of
    ``seconds``, stamped from :data:`T0_NS`, with log times on the twin's schedule plus up to
    0.2 ms of jitter per message (seeded). ``domain``: the ROS domain of the rclpy context
    the messages are built in (nothing is published)."""
    import rclpy
    from rclpy.context import Context

    from rotor_twin.bag import BagWriter
    from rotor_twin.bag import qos as bag_qos

    types = {
        "waveform": "sensor_msgs/msg/PointCloud2",
        "imu": "sensor_msgs/msg/Imu",
        "joint_states": "sensor_msgs/msg/JointState",
    }
    path = Path(path)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        twin = SyntheticTwin(ctx, namespace)
        w = BagWriter(path)
        topics: dict[str, Any] = {}
        rng = np.random.default_rng(1)
        k = 0
        for i in range(int(seconds / twin.block_s)):
            t_block = T0_NS + int((i + 1) * twin.block_s * 1e9)
            for j, (_pub, topic, data, _stamp) in enumerate(
                twin._block(k, T0_NS + int(i * twin.block_s * 1e9))
            ):
                if topic not in topics:
                    tname = types[topic.rsplit("/", 1)[-1]]
                    topics[topic] = w.add_topic(topic, tname, [bag_qos.profile_dict()])
                lt = t_block + j * 20_000 + int(rng.integers(0, 200_000))
                w.write(topics[topic], lt, lt, data)
            k += twin.n
        w.close()
        twin.destroy()
    finally:
        rclpy.shutdown(context=ctx)
    return path
