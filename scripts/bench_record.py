#!/usr/bin/env python
"""Benchmark the recorder: CPU and MB/s at the twin's full data rate, per compression.

A synthetic twin (:class:`rotor_twin.ros.synthetic.SyntheticTwin`: the contract's topics at
their default rates -- three 25.6 kHz waveforms in 0.05 s blocks, three 250 Hz IMUs, 100 Hz
joint states, 1 Hz diagnostics -- with the contract's field layouts and QoS) publishes in this
process;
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
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from _bench import hog_run_doc, start_cpu_hogs, stop_cpu_hogs, write_json  # noqa: E402
from rotor_twin.ros.synthetic import SyntheticTwin  # noqa: E402
from rotor_twin.ros.testing import ros_env  # noqa: E402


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
    doc = hog_run_doc(
        "rotor-twin record at the twin's full rate (synthetic twin, contract layout)",
        args.cpu_hogs,
        load0,
        results,
    )
    write_json(args.out, doc, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
