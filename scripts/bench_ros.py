#!/usr/bin/env python3
"""Benchmark of the ROS side at real time (25.6 kHz by default).

Starts ``rotor-twin up`` (twin + monitor, two processes) on a private ROS domain, subscribes
to the disk waveform and (unless ``--no-paced-readers``) to the IMU and joint-state topics at
``qos_profile_sensor_data`` from this process (the twin paces those only for subscribers, so
without them its figure would leave the pacing out), and measures:

* CPU of the twin and of the monitor process (psutil, user + system time over a window,
  in % of one core), healthy and with rub enabled (the rub contact costs the integrator more);
* publish-to-receive latency of the waveform blocks: receive time - (header.stamp +
  width / fs), the block's deadline on the twin's schedule (p50 / p99 / max);
* alarm latency: wall time from the accepted parameter change (inner race defect, then rub)
  to the ERROR status on /diagnostics, and the same in stream time (the status's since_t_s
  minus the stream time at the injection).

Prints a summary and writes JSON (default recordings/bench_ros.json).

    python scripts/bench_ros.py [--window 20] [--out recordings/bench_ros.json] [-- extra up args]

``--qos-check SECONDS`` measures instead what a monitoring stack's subscriber gets of the paced
IMU and joint states (issue 12): ``rotor-twin up --preset healthy --record`` (twin, monitor,
recorder) and, in a process of its own, a subscriber with ``rclpy.qos.qos_profile_sensor_data``
(best effort, depth 5) on ``<ns>/<sensor>/imu`` (x3) and ``<ns>/shaft/joint_states``; after
``--warmup`` s it counts, per topic over the window, the messages expected from the header
stamps (span x rate + 1), the distinct ones received, the % and the largest stamp gap;
``--stress N`` runs N CPU-bound processes (scripts/stress.py) during the window. Prints a
table and writes JSON (default recordings/bench_ros_qos.json) with the load averages.

    python scripts/bench_ros.py --qos-check 60 [--stress 2] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import psutil  # noqa: E402

from _bench import write_json  # noqa: E402
from rotor_twin import contract as C  # noqa: E402
from rotor_twin.ros.testing import (  # noqa: E402
    Probe,
    domain_id_for,
    ros_env,
    up_children,
    wait_for,
)

NS = "/bench"


def _children(proc):
    from rotor_twin.ros.testing import up_children

    return {k: v for k, v in up_children(proc.pid).items() if k in ("twin", "monitor")}


def _cpu(procs, seconds):
    t0 = {n: p.cpu_times() for n, p in procs.items()}
    w0 = time.monotonic()
    time.sleep(seconds)
    t1 = {n: p.cpu_times() for n, p in procs.items()}
    dw = time.monotonic() - w0
    res = {
        n: 100.0 * ((t1[n].user + t1[n].system) - (t0[n].user + t0[n].system)) / dw for n in procs
    }
    res["total"] = sum(res[n] for n in procs)
    res["rss_mb"] = {n: round(p.memory_info().rss / 1e6, 1) for n, p in procs.items()}
    res["window_s"] = round(dw, 2)
    return {k: (round(v, 2) if isinstance(v, float) else v) for k, v in res.items()}


def kernel_cost_pct(changes: dict | None = None, sim_s: float = 5.0) -> dict:
    """The kernel's cost alone, measured here: ``Stepper.advance`` in 0.05 s blocks for
    ``sim_s`` of simulated time, on the twin's configuration (healthy preset, rub-ready time
    step, ``changes`` applied live), as % of one core: CPU time (thread time, comparable
    with the psutil CPU figures of the processes) and wall time (1 / real-time factor)."""
    from rotor_twin.physics.params import load_preset
    from rotor_twin.physics.rotor import Rotor

    st = Rotor(load_preset("healthy"), rub_ready=True).stepper()
    n = round(0.05 * st.params["sim.fs_hz"])
    st.advance(n)
    if changes:
        st.update(changes)
        for _ in range(20):  # rub engages within a revolution
            st.advance(n)
    blocks = max(1, round(sim_s / 0.05))
    c0, w0 = time.thread_time(), time.perf_counter()
    for _ in range(blocks):
        st.advance(n)
    cpu, wall = time.thread_time() - c0, time.perf_counter() - w0
    return {
        "cpu_pct": round(100 * cpu / (blocks * 0.05), 2),
        "wall_pct": round(100 * wall / (blocks * 0.05), 2),
    }


def _pct(a, q):
    return round(float(np.percentile(a, q)) * 1e3, 2) if len(a) else None


# --- --qos-check: IMU / JointState reception at qos_profile_sensor_data (issue 12) -----------


def _nominal_rates_hz(ns: str = NS) -> dict[str, float]:
    """Topic -> its rate at the twin's default parameters (imu_rate_hz, joint_rate_hz)."""
    d = {p.key: p.default for p in C.TWIN_PARAMS}
    rates = {C.imu_topic(ns, s): float(d["imu_rate_hz"]) for s in C.SENSORS}
    rates[C.joint_states_topic(ns)] = float(d["joint_rate_hz"])
    return rates


def count_paced(node, ns: str = NS) -> dict[str, int]:
    """Subscribe ``node`` to the IMU and joint-state topics of ``ns`` at
    ``qos_profile_sensor_data``; returns ``{topic: messages received}``, kept counting."""
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu, JointState

    counts = {t: 0 for t in _nominal_rates_hz(ns)}

    def on_paced(topic: str) -> None:
        counts[topic] += 1

    for topic in counts:
        node.create_subscription(
            JointState if topic.endswith("joint_states") else Imu,
            topic,
            lambda _m, t=topic: on_paced(t),
            qos_profile_sensor_data,
        )
    return counts


def reception_stats(rows: np.ndarray, rate_hz: float) -> dict:
    """Reception of one topic from what it delivered in the window, ``rows`` = (header stamp,
    source timestamp, middleware receive timestamp, callback time) in ns per message.
    Expected = the sample instants from the first to the last stamp (span x rate + 1),
    received = the distinct stamps among them; the largest stamp gap; and where the time
    goes: the publisher's lateness (source timestamp - stamp: one block by design, plus the
    pacing's delay), the middleware's (receive - source) and the wait in the subscriber's
    depth-5 queue (callback - receive: a wait beyond 5 / rate means the queue overflowed);
    ``max_published_in_queue_span``: the most messages published within 5 sample periods."""
    stamps, src, rcv, take = (rows[:, i] for i in range(4))
    st = np.unique(stamps)
    if st.size < 2:
        return {"expected": None, "received": int(st.size), "pct": None}
    expected = int(round((st[-1] - st[0]) * 1e-9 * rate_hz)) + 1
    gaps = np.diff(st) * 1e-9
    missing_runs = np.round(gaps * rate_hz).astype(np.int64) - 1
    # the most messages the twin published within 5 sample periods (what a depth-5 queue
    # holds): 5 when paced; more means a catch-up burst after a delayed wake-up
    srt = np.sort(src)
    span_ns = int(5e9 / rate_hz)
    burst = int((np.searchsorted(srt, srt + span_ns, side="left") - np.arange(srt.size)).max())

    def ms(a: np.ndarray) -> dict:
        return {q: _pct(a * 1e-9, v) for q, v in (("p50", 50), ("p99", 99), ("max", 100))}

    res = {
        "expected": expected,
        "received": int(st.size),
        "duplicates": int(stamps.size - st.size),
        "out_of_order": int(np.sum(np.diff(stamps) < 0)),
        "pct": round(100.0 * st.size / expected, 3),
        "missing_runs": int(np.sum(missing_runs > 0)),
        "largest_stamp_gap_ms": round(float(gaps.max()) * 1e3, 2),
        "lateness_ms": ms(take - stamps),
    }
    if np.all(src > 0):  # the MessageInfo timestamps are known
        res |= {
            "largest_publish_gap_ms": round(float(np.diff(srt).max()) * 1e-6, 2),
            "max_published_in_queue_span": burst,
            "publish_after_stamp_ms": ms(src - stamps),
            "transport_ms": ms(rcv - src),
            "queue_wait_ms": ms(take - rcv),
        }
    return res


#: MessageInfo stand-in where rclpy does not give it (EventsExecutor): timestamps unknown
NO_INFO = {"source_timestamp": 0, "received_timestamp": 0}


def _p99max(d: dict | None) -> str:
    return f"{d['p99']} / {d['max']}" if d else "-"


def _qos_subscriber(seconds: float, warmup_s: float, executor: str) -> int:
    """The subscriber process of --qos-check: qos_profile_sensor_data on the three IMU
    topics and the joint states; after ``warmup_s`` from the first message of every topic,
    keeps the stamps received during ``seconds`` and prints one JSON line of statistics."""
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu, JointState

    rates = _nominal_rates_hz()
    probe = Probe(int(os.environ["ROS_DOMAIN_ID"]), "sensor_qos_probe", executor)
    got: dict[str, list[tuple[int, int, int, int]]] = {t: [] for t in rates}
    lost: dict[str, int] = dict.fromkeys(rates, 0)
    keep = [True]

    def on(msg, info: dict, topic: str) -> None:
        if keep[0]:
            s = msg.header.stamp
            got[topic].append(
                (
                    s.sec * 1_000_000_000 + s.nanosec,
                    info["source_timestamp"],
                    info["received_timestamp"],
                    time.time_ns(),
                )
            )

    def on_lost(ev, topic: str) -> None:
        lost[topic] = int(ev.total_count)

    for topic in rates:
        cls = JointState if topic.endswith("joint_states") else Imu

        if executor == "single":

            def cb(m, info, t=topic) -> None:  # two parameters: rclpy passes the MessageInfo
                on(m, info, t)

        else:  # rclpy's EventsExecutor (Jazzy) fails on callbacks taking the MessageInfo

            def cb(m, t=topic) -> None:
                on(m, NO_INFO, t)

        probe.node.create_subscription(
            cls,
            topic,
            cb,
            qos_profile_sensor_data,
            event_callbacks=SubscriptionEventCallbacks(
                message_lost=lambda ev, t=topic: on_lost(ev, t)
            ),
        )
    print("ready", flush=True)
    try:
        if not wait_for(lambda: all(got.values()), 180.0):
            print(json.dumps({"error": "no message on " + ", ".join(t for t in got if not got[t])}))
            return 1
        time.sleep(warmup_s)
        w0, c0 = time.time_ns(), time.process_time()
        print("window", flush=True)
        time.sleep(seconds)
        w1, c1 = time.time_ns(), time.process_time()
        keep[0] = False
        time.sleep(0.1)  # a callback running now finishes
    finally:
        probe.close()
    out = {}
    for topic, rate in rates.items():
        a = np.array([x for x in got[topic] if w0 <= x[3] < w1], dtype=np.int64).reshape(-1, 4)
        out[topic] = {
            "rate_hz": rate,
            **reception_stats(a, rate),
            "message_lost_events_total": lost[topic],
        }
    res = {
        "window_s": round((w1 - w0) * 1e-9, 3),
        "subscriber_executor": executor,
        "subscriber_cpu_pct_of_one_core": round(100 * (c1 - c0) / ((w1 - w0) * 1e-9), 1),
        "topics": out,
    }
    print(json.dumps(res), flush=True)
    return 0


def qos_check(
    executor: str,
    seconds: float,
    warmup_s: float,
    stress: int,
    record_dir: str | None,
    out: str,
    up_args: list[str],
) -> int:
    """``rotor-twin up --preset healthy --record DIR`` (twin, monitor, recorder), a
    subscriber process of its own at ``qos_profile_sensor_data`` (:func:`_qos_subscriber`),
    optionally ``stress`` CPU-bound processes (scripts/stress.py) from the first message to
    the end; prints a table per topic and writes JSON."""
    import shutil
    import tempfile

    from rotor_twin.ros.client import DiagnosticsWatcher

    dom = domain_id_for(f"bench_ros_qos:{time.time()}")
    env = ros_env(dom)
    me = [sys.executable, str(Path(__file__).resolve())]
    sub = subprocess.Popen(
        [*me, "--qos-subscriber", str(seconds), "--warmup", str(warmup_s), "--executor", executor],
        stdout=subprocess.PIPE,
        env=env,
        text=True,
    )
    if sub.stdout.readline().strip() != "ready":
        raise SystemExit("the subscriber process did not start")
    keep_bag = record_dir is not None
    if record_dir is None:
        (ROOT / "recordings").mkdir(exist_ok=True)
        record_dir = str(
            Path(tempfile.mkdtemp(prefix="qos_check_", dir=ROOT / "recordings")) / "bag"
        )
    cmd = [
        sys.executable,
        "-m",
        "rotor_twin",
        "up",
        "--preset",
        "healthy",
        "--namespace",
        NS,
        "--record",
        record_dir,
        *up_args,
    ]
    print(f"starting {' '.join(cmd[2:])} on ROS_DOMAIN_ID={dom}", flush=True)
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, text=True
    )
    logs: list[str] = []
    threading.Thread(target=lambda: [logs.append(x) for x in proc.stdout], daemon=True).start()
    probe = Probe(dom, "qos_check_diag")
    diag = DiagnosticsWatcher(probe.node, NS)
    stress_proc = None
    result: dict = {
        "mode": "qos-check",
        "namespace": NS,
        "ros_domain_id": dom,
        "command": " ".join(cmd[2:]),
        "subscriber_qos": "rclpy.qos.qos_profile_sensor_data (best effort, volatile, depth 5)",
        "window_s": seconds,
        "warmup_s": warmup_s,
        "stress_processes": stress,
        "cpu_count": psutil.cpu_count(),
        "loadavg_launch": [round(x, 2) for x in os.getloadavg()],
    }
    try:
        line = sub.stdout.readline().strip()
        if line != "window":
            raise SystemExit(f"subscriber: {line}\n" + "".join(logs[-30:]))
        if stress:
            stress_proc = subprocess.Popen(
                [sys.executable, str(ROOT / "scripts" / "stress.py"), str(stress)],
                stdout=subprocess.DEVNULL,
            )
        result["loadavg_start"] = [round(x, 2) for x in os.getloadavg()]
        print(f"measuring for {seconds:g} s (stress: {stress}) ...", flush=True)
        kids = up_children(proc.pid)
        t0 = {n: p.cpu_times() for n, p in kids.items()}
        w0 = time.monotonic()
        res_line, _ = sub.communicate(timeout=seconds + 120)
        dw = time.monotonic() - w0
        result["cpu_pct_of_one_core"] = {}
        for n, p in kids.items():
            try:
                t1 = p.cpu_times()
            except psutil.Error:
                continue
            used = (t1.user + t1.system) - (t0[n].user + t0[n].system)
            result["cpu_pct_of_one_core"][n] = round(100 * used / dw, 1)
        result["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
        res = json.loads(res_line.strip().splitlines()[-1])
        if "error" in res:
            raise SystemExit("subscriber: " + res["error"])
        result.update(res)
        tw = diag.twin()
        result["twin_status_end"] = tw["values"] if tw else None
        result["up_alive_at_end"] = proc.poll() is None
    finally:
        if stress_proc is not None:
            stress_proc.send_signal(signal.SIGINT)
            stress_proc.wait(15)
        probe.close()
        if sub.poll() is None:
            sub.kill()
            sub.wait()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if not keep_bag:
            shutil.rmtree(Path(record_dir).parent, ignore_errors=True)

    print("\n== bench_ros --qos-check (qos_profile_sensor_data subscriber, own process) ==")
    print(
        f"{'topic':<34} {'rate':>5} {'expected':>9} {'received':>9} {'%':>8} "
        f"{'max gap ms':>10} {'pub-stamp p99/max ms':>21} {'queue wait p99/max ms':>22} "
        f"{'burst':>5}"
    )
    worst = 100.0
    for topic, r in result["topics"].items():
        pct = r.get("pct")
        worst = min(worst, pct if pct is not None else 0.0)
        print(
            f"{topic:<34} {r['rate_hz']:>5g} {r.get('expected')!s:>9} {r['received']:>9} "
            f"{pct!s:>8} {r.get('largest_stamp_gap_ms')!s:>10} "
            f"{_p99max(r.get('publish_after_stamp_ms')):>21} "
            f"{_p99max(r.get('queue_wait_ms')):>22} "
            f"{r.get('max_published_in_queue_span')!s:>5}"
        )
    result["worst_pct"] = worst
    result["target_pct"] = 99.5
    tw = result.get("twin_status_end") or {}
    print(
        "pub-stamp: publish (source timestamp) - header stamp, one block (50 ms) by design; "
        "queue wait: callback - middleware receive (> 5 / rate: the depth-5 queue overflowed); "
        "burst: most messages published within 5 sample periods (5 when paced)"
    )
    print(
        f"worst {worst} % (target >= 99.5 %); window {result['window_s']} s after "
        f"{warmup_s:g} s warm-up; stress {stress}; CPU % of one core "
        f"{result['cpu_pct_of_one_core']}, subscriber ({executor} executor) "
        f"{result.get('subscriber_cpu_pct_of_one_core')}; twin real-time factor "
        f"{tw.get('real_time_factor')}, overruns {tw.get('overruns')}; load average "
        f"{result['loadavg_start']} -> {result['loadavg_end']} on {result['cpu_count']} CPUs"
    )
    write_json(Path(out), result)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--window",
        type=float,
        default=20.0,
        help="CPU measurement window per phase (s, default 20)",
    )
    ap.add_argument(
        "--out",
        default=None,
        help="JSON output (default recordings/bench_ros.json, with --qos-check "
        "recordings/bench_ros_qos.json)",
    )
    ap.add_argument(
        "--qos-check",
        type=float,
        metavar="SECONDS",
        default=None,
        help="instead: `up --preset healthy --record` and a subscriber process at "
        "qos_profile_sensor_data on the IMU and joint-state topics; %% received over SECONDS",
    )
    ap.add_argument(
        "--warmup", type=float, default=5.0, help="--qos-check: warm-up before the window (s)"
    )
    ap.add_argument(
        "--stress",
        type=int,
        default=0,
        metavar="N",
        help="--qos-check: N CPU-bound processes (scripts/stress.py) during the window",
    )
    ap.add_argument(
        "--record-dir",
        default=None,
        help="--qos-check: keep the bag in DIR (default: a temporary one, removed)",
    )
    ap.add_argument(
        "--executor",
        choices=("single", "events"),
        default="single",
        help="--qos-check: the subscriber's executor: single (SingleThreadedExecutor, as "
        "rclpy.spin; default) or events (rclpy's EventsExecutor, as the node processes: "
        "cheaper per message, but without the MessageInfo timestamps)",
    )
    ap.add_argument(
        "--no-paced-readers",
        action="store_true",
        help="do not subscribe to the IMU and joint-state topics (by default this process "
        "subscribes to them at qos_profile_sensor_data, so that the twin's figure includes "
        "their pacing: the twin sends them only to subscribers)",
    )
    ap.add_argument("--qos-subscriber", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("up_args", nargs="*", help="extra `rotor-twin up` arguments (after --)")
    a = ap.parse_args(argv)
    if a.qos_subscriber is not None:
        return _qos_subscriber(a.qos_subscriber, a.warmup, a.executor)
    if a.qos_check is not None:
        out = a.out or str(ROOT / "recordings" / "bench_ros_qos.json")
        return qos_check(a.executor, a.qos_check, a.warmup, a.stress, a.record_dir, out, a.up_args)
    a.out = a.out or str(ROOT / "recordings" / "bench_ros.json")

    from rotor_twin.ros.client import DiagnosticsWatcher, TwinClient
    from rotor_twin.contract.pointcloud import decode
    from sensor_msgs.msg import PointCloud2

    dom = domain_id_for(f"bench_ros:{time.time()}")
    env = ros_env(dom)
    cmd = [sys.executable, "-m", "rotor_twin", "up", "--namespace", NS, *a.up_args]
    print(f"starting {' '.join(cmd[2:])} on ROS_DOMAIN_ID={dom}", flush=True)
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, text=True
    )
    logs = []
    threading.Thread(target=lambda: [logs.append(x) for x in proc.stdout], daemon=True).start()
    probe = Probe(dom, "bench_probe")
    lat, lock = [], threading.Lock()
    last_t = [None]
    fs = [None]

    def on_wave(msg):
        now = time.time_ns()
        d = decode(msg)
        t = d["t"]
        if fs[0] is None and len(t) > 1:
            fs[0] = (len(t) - 1) / (t[-1] - t[0])
        if fs[0] is None:
            return
        due = msg.header.stamp.sec * 1e9 + msg.header.stamp.nanosec + msg.width / fs[0] * 1e9
        with lock:
            lat.append((now - due) * 1e-9)
            last_t[0] = float(t[-1])

    probe.node.create_subscription(
        PointCloud2, C.waveform_topic(NS, "disk"), on_wave, C.WAVEFORM_QOS.profile()
    )
    paced = {} if a.no_paced_readers else count_paced(probe.node)
    diag = DiagnosticsWatcher(probe.node, NS)
    client = TwinClient(probe.node, None, NS)
    result = {
        "namespace": NS,
        "ros_domain_id": dom,
        "up_args": a.up_args,
        "paced_readers": bool(paced),
        "cpu_count": psutil.cpu_count(),
        "loadavg_start": [round(x, 2) for x in os.getloadavg()],
    }
    try:
        if not wait_for(lambda: last_t[0] is not None, 90.0):
            raise SystemExit("no waveform within 90 s:\n" + "".join(logs[-30:]))
        stream = C.stream_status_name(NS)
        if not wait_for(
            lambda: (diag.latest.get(stream) or {}).get("values", {}).get("state") == "monitoring",
            60.0,
        ):
            raise SystemExit("the monitor did not start evaluating:\n" + "".join(logs[-30:]))
        kids = _children(proc)
        with lock:
            lat.clear()
        print(f"healthy: measuring CPU for {a.window:g} s ...", flush=True)
        p0 = dict(paced)
        result["cpu_healthy_pct_of_one_core"] = _cpu(kids, a.window)
        result["paced_received_per_s"] = {t: round((paced[t] - p0[t]) / a.window, 1) for t in paced}
        result["kernel_healthy_pct_of_one_core"] = kernel_cost_pct()
        with lock:
            lh = np.array(lat)
        result["latency_ms"] = {
            "n": int(lh.size),
            "p50": _pct(lh, 50),
            "p99": _pct(lh, 99),
            "max": _pct(lh, 100),
            "min": _pct(lh, 0),
        }
        twin_st = diag.twin()
        result["twin_status_healthy"] = twin_st["values"] if twin_st else None

        alarms = {}
        for key, changes, sensor, fault in (
            ("inner_race", {"inner_defect.enabled": True}, "bearing_left", "inner_race"),
            ("rub", {"inner_defect.enabled": False, "rub.enabled": True}, "disk", "rub"),
        ):
            name = C.monitor_status_name(NS, sensor, fault)
            time.sleep(2.0)
            t_stream = last_t[0]
            w0 = time.monotonic()
            res = client.set(changes)
            w1 = time.monotonic()
            assert all(r[2] for r in res), res
            ok = wait_for(lambda n=name: (diag.latest.get(n) or {}).get("level") == "ERROR", 20.0)
            w2 = time.monotonic()
            st = diag.latest.get(name) or {}
            since = st.get("values", {}).get("since_t_s")
            alarms[key] = {
                "detected": ok,
                "wall_latency_s": round(w2 - w0, 3) if ok else None,
                "set_call_s": round(w1 - w0, 3),
                "stream_latency_s": round(float(since) - t_stream, 3) if ok and since else None,
                "score": st.get("values", {}).get("score"),
                "message": st.get("message"),
            }
            print(
                f"{key}: ERROR after {alarms[key]['wall_latency_s']} s (wall), "
                f"{alarms[key]['stream_latency_s']} s (stream)",
                flush=True,
            )
        result["alarm_latency"] = alarms
        print(f"rub: measuring CPU for {a.window:g} s ...", flush=True)
        result["cpu_rub_pct_of_one_core"] = _cpu(kids, a.window)
        result["kernel_rub_pct_of_one_core"] = kernel_cost_pct({"rub.enabled": True})
        for phase in ("healthy", "rub"):
            cpu = result[f"cpu_{phase}_pct_of_one_core"]
            k = result[f"kernel_{phase}_pct_of_one_core"]["cpu_pct"]
            result[f"ratios_{phase}"] = {
                "twin_per_kernel": round(cpu["twin"] / k, 2),
                "monitor_per_kernel": round(cpu["monitor"] / k, 2),
            }
        twin_st = diag.twin()
        result["twin_status_end"] = twin_st["values"] if twin_st else None
        mon_st = diag.latest.get(stream)
        result["monitor_stream_end"] = mon_st["values"] if mon_st else None
        result["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    finally:
        probe.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()

    h, r = result["cpu_healthy_pct_of_one_core"], result["cpu_rub_pct_of_one_core"]
    L = result["latency_ms"]
    print("\n== bench_ros ==")
    for label, c, phase in (("healthy", h, "healthy"), ("with rub", r, "rub")):
        k = result[f"kernel_{phase}_pct_of_one_core"]
        q = result[f"ratios_{phase}"]
        print(
            f"CPU {label:<8} (% of one core): twin {c['twin']:.1f}, monitor {c['monitor']:.1f}, "
            f"total {c['total']:.1f}; kernel alone {k['cpu_pct']:.1f} (wall {k['wall_pct']:.1f}); "
            f"twin/kernel {q['twin_per_kernel']:.2f} (target <= 1.5), "
            f"monitor/kernel {q['monitor_per_kernel']:.2f} (target <= 1)"
        )
    if result["paced_readers"]:
        rx = result["paced_received_per_s"]
        print(
            "IMU / joint states read here (sensor-data QoS, healthy window, msgs/s): "
            + ", ".join(f"{t.rsplit('/', 2)[-2]} {v:g}" for t, v in rx.items())
        )
    else:
        print("no IMU / joint-state reader (--no-paced-readers): the twin does not pace them")
    print(
        f"waveform publish-to-receive latency: p50 {L['p50']} ms, p99 {L['p99']} ms, "
        f"max {L['max']} ms "
        f"({L['n']} blocks)"
    )
    for k, v in result["alarm_latency"].items():
        print(f"alarm latency {k}: {v['wall_latency_s']} s wall, {v['stream_latency_s']} s stream")
    tw = result.get("twin_status_end") or {}
    print(
        f"twin: real-time factor {tw.get('real_time_factor')}, overruns {tw.get('overruns')}, "
        f"substeps {tw.get('substeps')} at contact / {tw.get('substeps_free')} in free flight "
        f"(contact step in {tw.get('contact_step_fraction')} of the samples); "
        f"load average {result['loadavg_start']} -> {result['loadavg_end']} "
        f"on {result['cpu_count']} CPUs"
    )
    write_json(Path(a.out), result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
