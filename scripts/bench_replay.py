#!/usr/bin/env python
"""Benchmark `rotor-twin replay`: publish lateness and end-to-end timing error.

A synthetic full-rate bag (``rotor_twin.ros.synthetic.synthetic_bag``: three waveforms, three
250 Hz IMUs in bursts, 100 Hz joint states; log times on the twin's schedule with jitter) is
replayed by ``rotor-twin replay`` at each ``--rates``; ``rotor-twin record`` captures it.
Per rate: the replay's own publish lateness (p50 / p99 / max against its schedule; the target
is p99 <= 10 ms), the end-to-end timing error (receive time against the recorded schedule
divided by the rate, median removed: p50 / p99 / max), and whether every message arrived
(counts).  Results go to stdout and ``recordings/bench_replay.json`` with the load average.

    python scripts/bench_replay.py                      # rates 1 and 4, 8 s of bag each
    python scripts/bench_replay.py --rates 1 --seconds 20 --cpu-hogs 2
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
for p in (REPO, REPO / "scripts"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from _bench import hog_run_doc, start_cpu_hogs, stop_cpu_hogs, write_json  # noqa: E402
from rotor_twin.ros.synthetic import synthetic_bag  # noqa: E402
from rotor_twin.ros.testing import ros_env  # noqa: E402


def _percentiles(x: np.ndarray) -> dict:
    a = np.abs(x)
    return {
        "p50_ms": round(float(np.percentile(a, 50)), 3),
        "p99_ms": round(float(np.percentile(a, 99)), 3),
        "max_ms": round(float(a.max()), 3),
    }


def bench_one(bag: Path, rate: float, domain: int, work: Path) -> dict:
    from rotor_twin.bag import BagReader

    env = ros_env(domain)
    with BagReader(bag) as b:
        original: dict = {}
        for m in b.messages():
            original.setdefault(m.topic, []).append(m.log_time)
    out = work / f"again_{rate:g}"
    rec_err = open(work / f"rec_{rate:g}.err", "w")
    rec = subprocess.Popen(
        [sys.executable, "-m", "rotor_twin", "record", "--out", str(out), "--no-status"]
        + ["--topics", *original],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=rec_err,
    )
    try:
        r = subprocess.run(
            [sys.executable, "-m", "rotor_twin", "replay", str(bag), "--rate", str(rate)]
            + ["--wait", "60", "--wait-for", *original, "--delay", "1", "--json"],
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )
        if r.returncode != 0:
            raise RuntimeError(f"replay failed: {r.stderr[-2000:]}")
        rep = json.loads(r.stdout)
        time.sleep(1.5)
        rec.send_signal(signal.SIGINT)
        rec.wait(120)
    finally:
        if rec.poll() is None:
            rec.kill()
        rec_err.close()
    with BagReader(out) as b:
        again: dict = {}
        for m in b.messages():
            again.setdefault(m.topic, []).append(m.log_time)
    base = min(v[0] for v in original.values())
    errors = []
    arrived = 0
    for topic, times in original.items():
        got = again.get(topic, [])
        arrived += min(len(got), len(times))
        errors += [a - (lt - base) / rate for lt, a in zip(times, got, strict=False)]
    e = np.asarray(errors, dtype=np.float64)
    e = (e - np.median(e)) / 1e6
    return {
        "rate": rate,
        "messages": int(sum(len(v) for v in original.values())),
        "arrived": arrived,
        "replay_lateness_ms": rep["lateness"],
        "end_to_end_error_ms": _percentiles(e),
        "elapsed_s": rep["elapsed_s"],
        "realtime_priority": rep["realtime"],
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def main(argv: list | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rates", type=float, nargs="+", default=[1.0, 4.0])
    ap.add_argument("--seconds", type=float, default=8.0, help="bag length (default 8 s)")
    ap.add_argument("--domain", type=int, default=198, help="ROS_DOMAIN_ID (default 198)")
    ap.add_argument("--cpu-hogs", type=int, default=0, metavar="N")
    ap.add_argument("--out", default=str(REPO / "recordings" / "bench_replay.json"))
    args = ap.parse_args(argv)
    load0 = round(os.getloadavg()[0], 2)
    results = []
    hogs = start_cpu_hogs(args.cpu_hogs)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            bag = synthetic_bag(Path(tmp) / "syn", args.seconds, args.domain)
            for rate in args.rates:
                r = bench_one(bag, rate, args.domain, Path(tmp))
                results.append(r)
                lt, e2e = r["replay_lateness_ms"], r["end_to_end_error_ms"]
                print(
                    f"rate {rate:g}: {r['arrived']} of {r['messages']} arrived; replay lateness "
                    f"p50 {lt['p50_ms']:.2f} p99 {lt['p99_ms']:.2f} max {lt['max_ms']:.2f} ms; "
                    f"end-to-end |error| p50 {e2e['p50_ms']:.2f} p99 {e2e['p99_ms']:.2f} "
                    f"max {e2e['max_ms']:.2f} ms (load {r['load_avg_1min']})",
                    flush=True,
                )
    finally:
        stop_cpu_hogs(hogs)
    doc = hog_run_doc(
        "rotor-twin replay of a synthetic full-rate bag, recorded again",
        args.cpu_hogs,
        load0,
        results,
        target="replay lateness p99 <= 10 ms",
    )
    write_json(args.out, doc, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
