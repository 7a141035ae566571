#!/usr/bin/env python
"""Benchmark the recorder: CPU and MB/s at the twin's full data rate, per compression.

A synthetic twin (this file's :class:`SyntheticTwin`: the contract's topics at their default
rates -- three 25.6 kHz waveforms in 0.05 s blocks, three 250 Hz IMUs, 100 Hz joint states,
1 Hz diagnostics -- with the contract's field layouts and QoS) publishes in this process;
``rotor-twin record`` runs as a subprocess for ``--seconds`` per compression setting, and
its CPU time (psutil, user + system, including its threads) and the bytes it wrote are
measured.  Results go to stdout and ``recordings/bench_record.json``: per setting, CPU
(% of one core), MB written per second and per minute, input MB/s, compression ratio,
received / written / dropped / lost-in-transport counts, and per topic the p50 / p99 / max
of ``log_time - header.stamp`` (:mod:`rotor_twin.bag.timing`; targets: p99 <= 100 ms at low
load, <= 250 ms with two CPU-bound processes running, which ``--cpu-hogs 2`` starts).

    python scripts/bench_record.py --seconds 60          # the full benchmark
    python scripts/bench_record.py --seconds 10 --compression zstd
    python scripts/bench_record.py --seconds 30 --compression zstd --cpu-hogs 2
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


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


def ros_env(domain_id: int) -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def bench_one(compression, seconds, domain_id, workdir):
    import psutil
    import rclpy
    from rclpy.context import Context

    from rotor_twin.bag import BagReader
    from rotor_twin.bag.timing import lateness

    out = Path(workdir) / f"bench_{compression}"
    env = ros_env(domain_id)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    twin = SyntheticTwin(ctx)
    errf = open(Path(workdir) / f"bench_{compression}.err", "w")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rotor_twin",
            "record",
            "--out",
            str(out),
            "--compression",
            compression,
            "--no-status",
        ],
        env=env,
        stderr=errf,
        stdout=subprocess.DEVNULL,
    )
    try:
        if not twin.wait_matched(1, 60.0):
            raise RuntimeError("the recorder did not subscribe")
        time.sleep(1.0)
        ps = psutil.Process(proc.pid)
        c0 = ps.cpu_times()
        t0 = time.monotonic()
        twin.run(seconds)
        c1 = ps.cpu_times()
        el = time.monotonic() - t0
        time.sleep(1.5)  # let the last messages arrive before stopping
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(300)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGUSR1)  # the recorder dumps its threads' stacks
            time.sleep(2.0)
            errf.flush()
            raise RuntimeError(
                "the recorder did not stop within 300 s after SIGINT:\n"
                + (Path(workdir) / f"bench_{compression}.err").read_text()[-6000:]
            ) from None
    finally:
        if proc.poll() is None:
            proc.kill()
        errf.close()
        twin.destroy()
        rclpy.shutdown(context=ctx)
    cpu = (c1.user + c1.system) - (c0.user + c0.system)
    with BagReader(out) as b:
        info = b.info()
    late = {k: v.as_dict() for k, v in lateness(out, skip_s=1.0).items()}
    size = info["size_bytes"]
    md = info["custom_data"]
    res = {
        "compression": compression,
        "seconds": round(el, 2),
        "recorder_cpu_percent_of_one_core": round(100 * cpu / el, 1),
        "input_mb_per_s": round(twin.bytes / el / 1e6, 3),
        "written_mb_per_s": round(size / el / 1e6, 3),
        "written_mb_per_min": round(60 * size / el / 1e6, 1),
        "ratio": round(twin.bytes / max(1, size), 3),
        "published": int(sum(twin.published.values())),
        "received": int(md.get("rotor_twin.received", -1)),
        "written": int(md.get("rotor_twin.written", -1)),
        "dropped": int(md.get("rotor_twin.dropped", -1)),
        "transport_gaps": int(md.get("rotor_twin.transport_gaps", -1)),
        "messages_in_bag": info["message_count"],
        "publisher_late_p99_ms": round(1e3 * float(np.percentile(twin.lateness, 99)), 2),
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "log_minus_stamp_ms": late,
        "log_minus_stamp_p99_ms_worst": max((v["p99_ms"] for v in late.values()), default=None),
    }
    return res


def start_cpu_hogs(n: int) -> list:
    """``n`` CPU-bound processes (``while True: pass``), to measure under load."""
    return [
        subprocess.Popen([sys.executable, "-c", "while True: pass"], stdin=subprocess.DEVNULL)
        for _ in range(n)
    ]


def stop_cpu_hogs(procs: list) -> None:
    for p in procs:
        p.kill()
    for p in procs:
        p.wait(10)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--seconds", type=float, default=60.0, help="recording length per setting (default 60)"
    )
    ap.add_argument(
        "--compression", nargs="+", default=["none", "zstd", "lz4"], choices=["none", "zstd", "lz4"]
    )
    ap.add_argument("--domain", type=int, default=197, help="ROS_DOMAIN_ID to use (default 197)")
    ap.add_argument("--out", default=str(REPO / "recordings" / "bench_record.json"))
    ap.add_argument(
        "--cpu-hogs",
        type=int,
        default=0,
        metavar="N",
        help="run N CPU-bound processes during the benchmark (default 0)",
    )
    args = ap.parse_args(argv)
    results = []
    load0 = round(os.getloadavg()[0], 2)
    hogs = start_cpu_hogs(args.cpu_hogs)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for comp in args.compression:
                r = bench_one(comp, args.seconds, args.domain, tmp)
                results.append(r)
                print(
                    f"{comp:5s}: recorder CPU {r['recorder_cpu_percent_of_one_core']:5.1f} % of a "
                    f"core, input {r['input_mb_per_s']:.2f} MB/s, written "
                    f"{r['written_mb_per_s']:.2f} MB/s "
                    f"({r['written_mb_per_min']:.0f} MB/min, ratio {r['ratio']:.2f}); published "
                    f"{r['published']}, received {r['received']}, written {r['written']}, dropped "
                    f"{r['dropped']}, lost in transport {r['transport_gaps']} "
                    f"(load {r['load_avg_1min']}); the publisher's own lateness p99 "
                    f"{r['publisher_late_p99_ms']:.0f} ms",
                    flush=True,
                )
                for topic, v in r["log_minus_stamp_ms"].items():
                    print(
                        f"       log_time - stamp {topic}: p50 {v['p50_ms']:.1f} ms, p99 "
                        f"{v['p99_ms']:.1f} ms, max {v['max_ms']:.1f} ms ({v['count']} messages);"
                        f" log_time - publish_time p99 {v['after_publish_p99_ms']:.1f} ms",
                        flush=True,
                    )
    finally:
        stop_cpu_hogs(hogs)
    doc = {
        "benchmark": "rotor-twin record at the twin's full rate (synthetic twin, contract layout)",
        "cpu_count": os.cpu_count(),
        "cpu_hogs": args.cpu_hogs,
        "load_avg_1min_at_start": load0,
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "results": results,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(doc, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
