#!/usr/bin/env python3
"""Fleet benchmark: N rigs (N twins + N monitors, ``rotor-twin up --fleet N``) on this machine.

Starts ``rotor-twin up --fleet N`` on a private ROS domain (namespaces /fleet1 .. /fleetN),
waits until every rig streams, lets ``--warmup`` seconds pass, then measures for
``--seconds``:

* CPU of every twin and monitor process (psutil, user + system over the window, % of one
  core) and the total;
* per rig, from an independent subscriber in this process (reliable, like the monitor):
  the stream's real-time factor (samples received / fs / wall seconds), gaps in ``t``
  (contiguity of every block on ``/fleetK/disk/waveform``), and the worst lateness of a
  block (receive time - its deadline header.stamp + width / fs);
* per rig, from /diagnostics: the twin's overruns during the window (counter at the end
  minus at the start) and its own max_lateness_s, and the monitor's gaps during the window
  (likewise) and since its start (``monitor_gaps_total``: a monitor whose start took longer
  than its reader's backlog of blocks reports the lost ones as gaps then).

A rig *holds* when its stream ran at real time (factor >= 0.98), with 0 overruns and 0 gaps
reported by its monitor after the warm-up, and 0 gaps seen by the subscriber. Prints a table
and the load average, and writes JSON (default recordings/bench_fleet.json).

    python scripts/bench_fleet.py N [--seconds 60] [--warmup 15] [--out FILE.json]
"""

from __future__ import annotations

import argparse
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
from rotor_twin.ros.launcher import fleet_namespaces  # noqa: E402
from rotor_twin.ros.testing import Probe, domain_id_for, ros_env, wait_for  # noqa: E402

FS = 25600.0
#: a stream at or above this real-time factor over the window counts as real time
REAL_TIME_MIN = 0.98


class RigWatch:
    """Independent subscriber of one rig's disk waveform: contiguity and lateness."""

    def __init__(self, probe: Probe, ns: str) -> None:
        from sensor_msgs.msg import PointCloud2

        from rotor_twin.contract.pointcloud import decode

        self.ns = ns
        self._decode = decode
        self.lock = threading.Lock()
        self.blocks: list[tuple[float, int, int, float]] = []  # (rx, k0, n, lateness s)
        self.sub = probe.node.create_subscription(
            PointCloud2, C.waveform_topic(ns, "disk"), self._on, C.WAVEFORM_QOS.profile()
        )

    def _on(self, msg) -> None:  # noqa: ANN001 (sensor_msgs/PointCloud2)
        now_wall = time.time()
        rx = time.monotonic()
        t = self._decode(msg)["t"]
        n = int(t.shape[0])
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        late = now_wall - (stamp + n / FS)
        with self.lock:
            self.blocks.append((rx, int(np.rint(t[0] * FS)), n, late))

    def window(self, t0: float, t1: float) -> dict:
        with self.lock:
            b = [x for x in self.blocks if t0 <= x[0] <= t1]
        if len(b) < 2:
            return {"blocks": len(b), "real_time_factor": 0.0, "gaps": None, "worst_late_s": None}
        k = np.array([x[1] for x in b])
        n = np.array([x[2] for x in b])
        gaps = int(np.count_nonzero(k[1:] != k[:-1] + n[:-1]))
        return {
            "blocks": len(b),
            "real_time_factor": float(n.sum() / FS / (t1 - t0)),
            "gaps": gaps,
            "worst_late_s": float(max(x[3] for x in b)),
        }


def _procs(up_pid: int) -> dict[str, psutil.Process]:
    """``{"twin /fleet1": Process, "monitor /fleet1": ...}`` among the children of ``up``."""
    out = {}
    for c in psutil.Process(up_pid).children():
        try:
            cmd = c.cmdline()
        except psutil.Error:
            continue
        if len(cmd) > 5 and cmd[1:3] == ["-m", "rotor_twin"] and cmd[3] in ("twin", "monitor"):
            out[f"{cmd[3]} {cmd[cmd.index('--namespace') + 1]}"] = c
    return out


def _cpu_s(p: psutil.Process) -> float:
    t = p.cpu_times()
    return t.user + t.system


def _num(d: dict | None, key: str) -> float | None:
    try:
        return float((d or {}).get("values", {}).get(key))
    except (TypeError, ValueError):
        return None


def run(n: int, seconds: float, warmup: float, start_timeout: float) -> dict:
    from rotor_twin.ros.client import DiagnosticsWatcher

    nss = fleet_namespaces(n)
    dom = domain_id_for(f"bench_fleet_{n}")
    probe = Probe(dom, "bench_fleet")
    watches = {ns: RigWatch(probe, ns) for ns in nss}
    diag = DiagnosticsWatcher(probe.node)
    t_launch = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "rotor_twin", "up", "--fleet", str(n), "--preset", "healthy"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=ros_env(dom),
        text=True,
    )
    lines: list[str] = []
    threading.Thread(target=lambda: [lines.append(x) for x in proc.stdout], daemon=True).start()
    try:
        ok = wait_for(lambda: all(len(w.blocks) >= 2 for w in watches.values()), start_timeout)
        if not ok:
            raise SystemExit(
                "bench_fleet: not every rig streamed within "
                f"{start_timeout:g} s:\n" + "".join(lines[-30:])
            )
        t_all = time.monotonic() - t_launch
        time.sleep(warmup)
        procs = _procs(proc.pid)
        cpu0 = {k: _cpu_s(p) for k, p in procs.items()}
        d0 = {ns: diag.latest.get(C.twin_status_name(ns)) for ns in nss}
        m0 = {ns: diag.latest.get(C.stream_status_name(ns)) for ns in nss}
        t0 = time.monotonic()
        time.sleep(seconds)
        t1 = time.monotonic()
        cpu1 = {k: _cpu_s(p) for k, p in procs.items()}
        time.sleep(1.5)  # the diagnostics of the window's end
        load = os.getloadavg()
        rigs = {}
        for ns in nss:
            tw, mon = (
                diag.latest.get(C.twin_status_name(ns)),
                diag.latest.get(C.stream_status_name(ns)),
            )
            ov0, ov1 = _num(d0[ns], "overruns"), _num(tw, "overruns")
            g0, g1 = _num(m0[ns], "gaps"), _num(mon, "gaps")
            rigs[ns] = {
                **watches[ns].window(t0, t1),
                "twin_cpu_pct": 100 * (cpu1[f"twin {ns}"] - cpu0[f"twin {ns}"]) / (t1 - t0),
                "monitor_cpu_pct": 100
                * (cpu1[f"monitor {ns}"] - cpu0[f"monitor {ns}"])
                / (t1 - t0),
                "overruns": None if ov0 is None or ov1 is None else int(ov1 - ov0),
                "twin_max_lateness_s": _num(tw, "max_lateness_s"),
                "monitor_gaps": None if g0 is None or g1 is None else int(g1 - g0),
                "monitor_gaps_total": None if g1 is None else int(g1),
                "monitor_state": (mon or {}).get("values", {}).get("state"),
            }
            r = rigs[ns]
            r["holds"] = bool(
                r["real_time_factor"] >= REAL_TIME_MIN
                and r["overruns"] == 0
                and r["gaps"] == 0
                and r["monitor_gaps"] == 0
            )
    finally:
        probe.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
    total = sum(r["twin_cpu_pct"] + r["monitor_cpu_pct"] for r in rigs.values())
    return {
        "n": n,
        "seconds": seconds,
        "warmup_s": warmup,
        "all_streaming_after_s": t_all,
        "load_average": load,
        "cpus": os.cpu_count(),
        "total_cpu_pct": total,
        "holds": all(r["holds"] for r in rigs.values()),
        "rigs": rigs,
    }


def _fmt(v: object, f: str = "{:.2f}") -> str:
    return "-" if v is None else f.format(v)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("n", type=int, nargs="+", help="rigs (several: one run each, e.g. 2 4 8)")
    ap.add_argument("--seconds", type=float, default=60.0, help="measured window (default 60)")
    ap.add_argument("--warmup", type=float, default=15.0, help="after all stream (default 15)")
    ap.add_argument("--start-timeout", type=float, default=180.0)
    ap.add_argument("--out", default=str(ROOT / "recordings" / "bench_fleet.json"))
    a = ap.parse_args(argv)
    results = []
    for n in a.n:
        r = run(n, a.seconds, a.warmup, a.start_timeout)
        results.append(r)
        print(
            f"\nfleet N = {n}: {a.seconds:g} s after {a.warmup:g} s warm-up "
            f"(all rigs streaming {r['all_streaming_after_s']:.1f} s after launch); load average "
            f"{', '.join(f'{x:.2f}' for x in r['load_average'])} on {r['cpus']} CPUs"
        )
        print(
            f"  {'rig':10s} {'RT factor':>9s} {'gaps':>5s} {'worst late':>10s} {'overruns':>8s} "
            f"{'twin %':>7s} {'monitor %':>9s} {'mon gaps':>8s} {'(total)':>7s}  holds"
        )
        for ns, x in r["rigs"].items():
            print(
                f"  {ns:10s} {_fmt(x['real_time_factor'], '{:.3f}'):>9s} "
                f"{_fmt(x['gaps'], '{}'):>5s} "
                f"{_fmt(x['worst_late_s'], '{:.3f} s'):>10s} {_fmt(x['overruns'], '{}'):>8s} "
                f"{x['twin_cpu_pct']:7.1f} {x['monitor_cpu_pct']:9.1f} "
                f"{_fmt(x['monitor_gaps'], '{}'):>8s} {_fmt(x['monitor_gaps_total'], '{}'):>7s}  "
                f"{'yes' if x['holds'] else 'NO'}"
            )
        print(f"  total CPU {r['total_cpu_pct']:.0f} % of one core; holds: {r['holds']}")
    held = [r["n"] for r in results if r["holds"]]
    print(f"\nlargest N that holds: {max(held) if held else 'none'} (of {a.n})")
    write_json(Path(a.out), {"runs": results, "largest_n_holding": max(held, default=None)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
