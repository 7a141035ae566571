#!/usr/bin/env python3
"""Floor of the twin's and the monitor's CPU on this machine (issue 18): what their traffic
alone costs with rclpy and Fast DDS, with no physics and no analysis.

Issue 18's targets are ratios to the simulator kernel's cost (twin <= 1.5x, monitor <= 1x).
This measures, in one run and on a private ROS domain, the parts of those ratios that no
change to rotor_twin's own code can remove:

* **publisher** (a process): publishes the twin's own messages -- three waveform blocks per
  ``--block-s``, three IMU messages at 250 Hz and one JointState at 100 Hz, serialized once
  beforehand by rotor_twin's ``WaveformBuilder`` and ``PacedSamples`` from a healthy block --
  each at its instant, with the twin's QoS and ``publish_raw``, from a loop that does nothing
  else. A twin can cost no less than the kernel plus this: ``1 + publisher / kernel`` is the
  floor of the twin's ratio;
* **reader** (a process): the monitor's subscriptions (the three waveform topics, serialized,
  the waveform QoS and the monitor's depth, rclpy's EventsExecutor), whose callbacks do
  nothing;
* **library**: the streaming monitor alone on the same sensors' worth of signal
  (``bench_monitor.py``'s sim layout, 0.05 s blocks, in this process). A monitor can cost
  no less than reader + library: ``(reader + library) / kernel`` is the floor of its ratio;
* **kernel**: ``bench_ros.kernel_cost_pct`` (``Stepper.advance`` alone, healthy), the
  denominator of both ratios, measured after the window.

This process also reads the IMU and joint-state topics at ``qos_profile_sensor_data`` (as
``bench_ros.py`` does: the twin paces them only for subscribers); ``--no-paced-readers``
leaves them unread, and the publisher then does not send them (as the twin would not).

Prints the figures, the floors beside the targets and the load average; writes JSON
(default recordings/bench_floor.json).

    python scripts/bench_floor.py [--window 20] [--warmup 5] [--no-paced-readers]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import psutil  # noqa: E402

from _bench import write_json  # noqa: E402
from rotor_twin import contract as C  # noqa: E402

NS = "/bench_floor"


def _rates_hz() -> tuple[float, float]:
    """The twin's default IMU and joint-state rates (imu_rate_hz, joint_rate_hz)."""
    d = {p.key: p.default for p in C.TWIN_PARAMS}
    return float(d["imu_rate_hz"]), float(d["joint_rate_hz"])


def payloads(block_s: float) -> tuple[list[tuple[str, bytes]], list[tuple[str, bytes]], bytes]:
    """The twin's serialized messages of one healthy block: the waveforms ``[(sensor, raw)]``,
    one IMU instant ``[(sensor, raw)]`` and one JointState."""
    from rotor_twin.physics.params import load_preset
    from rotor_twin.physics.rotor import Rotor
    from rotor_twin.ros.twin_messages import PacedSamples, WaveformBuilder
    from rotor_twin.twin.engine import Block

    st = Rotor(load_preset("healthy"), rub_ready=True).stepper()
    fs = float(st.params["sim.fs_hz"])
    data = st.advance(round(block_s * fs))
    b = Block(k0=0, data=data, stamp_ns=time.time_ns(), fs=fs, reset=True, due=0.0)
    frames = {s: C.frame_id(NS, s) for s in C.SENSORS}
    waves = WaveformBuilder(frames).serialized(b)
    paced = PacedSamples(frames, *_rates_hz())
    paced.add(b)
    imu: list[tuple[str, bytes]] = []
    js: list[bytes] = []
    paced.flush(lambda s, m: imu.append((s, m)), js.append)
    return waves, imu[: len(C.SENSORS)], js[0]


def publisher(seconds: float, block_s: float, paced: bool) -> int:
    """The publisher process: the twin's traffic for ``seconds``, nothing else."""
    from rotor_twin.ros.runtime import init_context, shutdown
    from rotor_twin.ros.twin_messages import RELEASE_AHEAD_S, raw_publish

    waves, imu, js = payloads(block_s)
    ctx = init_context()
    from rclpy.node import Node
    from sensor_msgs.msg import Imu, JointState, PointCloud2

    node = Node("floor_publisher", namespace=NS, context=ctx, start_parameter_services=False)
    wave_pub = {
        s: raw_publish(
            node.create_publisher(PointCloud2, f"{s}/waveform", C.WAVEFORM_QOS.profile())
        )
        for s in C.SENSORS
    }
    imu_pub = {
        s: raw_publish(node.create_publisher(Imu, f"{s}/imu", C.IMU_QOS.profile()))
        for s in C.SENSORS
    }
    js_pub = raw_publish(
        node.create_publisher(JointState, "shaft/joint_states", C.JOINT_STATES_QOS.profile())
    )
    periods = [block_s] + ([1.0 / r for r in _rates_hz()] if paced else [])

    def send(kind: int) -> None:
        if kind == 0:
            for s, raw in waves:
                wave_pub[s](raw)
        elif kind == 1:
            for s, raw in imu:
                imu_pub[s](raw)
        else:
            js_pub(js)

    wake = threading.Lock()
    wake.acquire()  # never released: acquire(timeout) is the twin publisher's sleep
    t0 = time.monotonic() + 0.5
    count = [1] * len(periods)  # the next instant of each kind: t0 + count * period
    due = [t0 + p for p in periods]
    end = t0 + seconds
    print("publishing", flush=True)
    while min(due) <= end:
        left = min(due) - time.monotonic()
        if left > 0:
            wake.acquire(timeout=left)
        now = time.monotonic()
        for k, t in enumerate(due):
            if t <= now + RELEASE_AHEAD_S:
                send(k)
                count[k] += 1
                due[k] = t0 + count[k] * periods[k]
    node.destroy_node()
    shutdown(ctx)
    return 0


def reader(seconds: float) -> int:
    """The reader process: the monitor's waveform subscriptions, callbacks doing nothing."""
    from rotor_twin.ros.monitor_node import READER_DEPTH
    from rotor_twin.ros.runtime import init_context, make_executor, shutdown

    ctx = init_context()
    from rclpy.node import Node
    from sensor_msgs.msg import PointCloud2

    node = Node("floor_reader", namespace=NS, context=ctx, start_parameter_services=False)
    qos = C.WAVEFORM_QOS.profile()
    qos.depth = max(qos.depth, READER_DEPTH)
    got = [0]

    def on_block(_raw: bytes) -> None:
        got[0] += 1

    for s in C.SENSORS:
        node.create_subscription(PointCloud2, f"{s}/waveform", on_block, qos, raw=True)
    ex = make_executor(ctx)
    ex.add_node(node)
    print("reading", flush=True)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.1)
    print(f"received {got[0]}", flush=True)
    ex.shutdown(timeout_sec=1.0)
    node.destroy_node()
    shutdown(ctx)
    return 0


def library_pct(seconds: float) -> float:
    """The streaming monitor alone (bench_monitor's sim layout, 0.05 s blocks), % of a core."""
    import bench_monitor as bm

    from rotor_twin.monitor import _kernels

    _kernels.warm_up()
    run = bm.run_once("sim layout", seconds, 0.05, bm.signals(list(bm.SIM_LAYOUT), seconds))
    return round(100.0 * run["cpu_fraction"], 2)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--window", type=float, default=20.0, help="CPU window (s, default 20)")
    ap.add_argument("--warmup", type=float, default=5.0, help="before the window (s, default 5)")
    ap.add_argument("--block-s", type=float, default=0.05, help="waveform block (s, default 0.05)")
    ap.add_argument(
        "--no-paced-readers",
        action="store_true",
        help="no IMU / joint-state reader here, and the publisher does not send them",
    )
    ap.add_argument("--out", default=str(ROOT / "recordings" / "bench_floor.json"))
    ap.add_argument("--role", choices=("publisher", "reader"), help=argparse.SUPPRESS)
    ap.add_argument("--seconds", type=float, default=0.0, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.role == "publisher":
        return publisher(a.seconds, a.block_s, not a.no_paced_readers)
    if a.role == "reader":
        return reader(a.seconds)

    from rotor_twin.ros.testing import Probe, domain_id_for, ros_env

    from bench_ros import _cpu, count_paced, kernel_cost_pct

    dom = domain_id_for(f"bench_floor:{time.time()}")
    env = ros_env(dom)
    span = a.warmup + a.window + 5.0
    load0 = [round(x, 2) for x in os.getloadavg()]
    probe = Probe(dom, "bench_floor_probe")
    paced = {} if a.no_paced_readers else count_paced(probe.node, NS)
    base = [sys.executable, str(Path(__file__).resolve()), "--block-s", str(a.block_s)]
    if a.no_paced_readers:
        base.append("--no-paced-readers")
    kids = {}
    try:
        kids["reader"] = subprocess.Popen(
            [*base, "--role", "reader", "--seconds", str(span + 2.0)],
            env=env,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert kids["reader"].stdout is not None
        kids["reader"].stdout.readline()  # "reading": subscriptions exist
        kids["publisher"] = subprocess.Popen(
            [*base, "--role", "publisher", "--seconds", str(span)],
            env=env,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert kids["publisher"].stdout is not None
        kids["publisher"].stdout.readline()  # "publishing"
        time.sleep(a.warmup)
        procs = {n: psutil.Process(p.pid) for n, p in kids.items()}
        p0 = dict(paced)
        print(f"measuring CPU for {a.window:g} s ...", flush=True)
        cpu = _cpu(procs, a.window)
        rx = {t: round((paced[t] - p0[t]) / a.window, 1) for t in paced}
        for p in kids.values():
            p.wait(span + 30)
        received = kids["reader"].stdout.read().strip()
    finally:
        for p in kids.values():
            if p.poll() is None:
                p.kill()
        probe.close()
    lib = library_pct(20.0)
    kernel = kernel_cost_pct()["cpu_pct"]
    res = {
        "namespace": NS,
        "ros_domain_id": dom,
        "paced_readers": not a.no_paced_readers,
        "cpu_count": psutil.cpu_count(),
        "loadavg_start": load0,
        "window_s": a.window,
        "cpu_pct_of_one_core": {**cpu, "monitor_library": lib, "kernel_healthy": kernel},
        "paced_received_per_s": rx,
        "reader_log": received,
        "floors": {
            "twin_per_kernel": round(1.0 + cpu["publisher"] / kernel, 2),
            "monitor_per_kernel": round((cpu["reader"] + lib) / kernel, 2),
        },
        "loadavg_end": [round(x, 2) for x in os.getloadavg()],
    }
    f = res["floors"]
    print("\n== bench_floor ==")
    print(
        f"CPU (% of one core): publisher {cpu['publisher']:.2f} (the twin's messages, nothing "
        f"else), reader {cpu['reader']:.2f} (the monitor's subscriptions, no-op), monitor "
        f"library alone {lib:.2f}, kernel alone {kernel:.2f}"
    )
    if rx:
        print(
            "IMU / joint states read here (sensor-data QoS, msgs/s): "
            + ", ".join(f"{t.rsplit('/', 2)[-2]} {v:g}" for t, v in rx.items())
        )
    print(
        f"floor of twin/kernel: {f['twin_per_kernel']:.2f} (target <= 1.5); floor of "
        f"monitor/kernel: {f['monitor_per_kernel']:.2f} (target <= 1)"
    )
    print(
        f"reader: {received}; load average {load0} -> {res['loadavg_end']} "
        f"on {res['cpu_count']} CPUs"
    )
    write_json(Path(a.out), res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
