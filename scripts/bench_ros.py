#!/usr/bin/env python3
"""Benchmark of the ROS side at real time (25.6 kHz by default).

Starts ``rotor-twin up`` (twin + monitor, two processes) on a private ROS domain, subscribes
to the waveform from this process and measures:

* CPU of the twin and of the monitor process (psutil, user + system time over a window,
  in % of one core), healthy and with rub enabled (the rub contact costs the integrator more);
* publish-to-receive latency of the waveform blocks: receive time - (header.stamp +
  width / fs), the block's deadline on the twin's schedule (p50 / p99 / max);
* alarm latency: wall time from the accepted parameter change (inner race defect, then rub)
  to the ERROR status on /diagnostics, and the same in stream time (the status's since_t_s
  minus the stream time at the injection).

Prints a summary and writes JSON (default recordings/bench_ros.json).

    python scripts/bench_ros.py [--window 20] [--out recordings/bench_ros.json] [-- extra up args]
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

from rotor_twin import contract as C  # noqa: E402
from rotor_twin.ros.testing import Probe, domain_id_for, ros_env, wait_for  # noqa: E402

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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--window",
        type=float,
        default=20.0,
        help="CPU measurement window per phase (s, default 20)",
    )
    ap.add_argument("--out", default=str(ROOT / "recordings" / "bench_ros.json"))
    ap.add_argument("up_args", nargs="*", help="extra `rotor-twin up` arguments (after --)")
    a = ap.parse_args(argv)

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
    diag = DiagnosticsWatcher(probe.node, NS)
    client = TwinClient(probe.node, None, NS)
    result = {
        "namespace": NS,
        "ros_domain_id": dom,
        "up_args": a.up_args,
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
        result["cpu_healthy_pct_of_one_core"] = _cpu(kids, a.window)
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
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
