#!/usr/bin/env python3
"""Sweep throughput: system-seconds simulated per wall-second, for 64 and 512 runs.

    python scripts/bench_sweep.py                      # 64 and 512 runs of 2 s (+0.5 s settling)
    python scripts/bench_sweep.py --runs 64 --duration 1

Each run is a full sweep point of `rotor-twin sweep` (simulate + run_features) on a grid of the
rub_inner preset (k_c x e x friction). Reported separately:

* JIT compile time of the numba kernels from an empty cache (fresh process), and the time a
  worker takes to load them from the on-disk cache;
* worker-pool start (spawn + imports + cache load), paid once per sweep;
* the sweep itself: runs, wall time, simulated seconds (settling + recorded) per wall-second,
  recorded seconds per wall-second, and the split of a run's time into simulation and features.

The machine's load average is recorded too: the cores are shared, and other jobs slow the
benchmark. Writes recordings/bench_sweep.json.
"""

from __future__ import annotations

import argparse
import itertools
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from _bench import write_json  # noqa: E402

_WARM = (
    "import time; t=time.perf_counter(); from rotor_twin.sweep.worker import "
    "warm_up; w=warm_up(); print(time.perf_counter()-t, w)"
)


def jit_times():
    """(compile from an empty cache, load from the cache) in seconds, each in a fresh process."""
    out = {}
    with tempfile.TemporaryDirectory() as empty:
        for name, cache in (("compile_s", empty), ("cached_load_s", None)):
            env = dict(os.environ)
            if cache:
                env["NUMBA_CACHE_DIR"] = cache
            r = subprocess.run(
                [sys.executable, "-c", _WARM], capture_output=True, text=True, env=env, timeout=900
            )
            if r.returncode != 0:
                raise SystemExit(
                    f"bench_sweep: warm-up failed: {r.stderr.strip().splitlines()[-1:]}"
                )
            total, kernels = map(float, r.stdout.split())
            out[name] = kernels
            out[name.replace("_s", "_process_s")] = total
    return out


def grid(n):
    """n points (64 or 512 or any n <= 8**3) of rub_inner: k_c x e x friction."""
    import numpy as np

    kc = np.linspace(1e10, 3e10, 8)
    ecc = np.linspace(4.7e-5, 6e-5, 8)
    fr = np.linspace(0.05, 0.15, 8)
    pts = [
        {
            "rub.stiffness_n_per_m": float(a),
            "unbalance.eccentricity_m": float(b),
            "rub.friction": float(c),
        }
        for c, a, b in itertools.product(fr, kc, ecc)
    ]
    if n > len(pts):
        raise SystemExit(f"bench_sweep: at most {len(pts)} runs")
    return pts[:n]


def load_average():
    try:
        return list(os.getloadavg())
    except OSError:
        return None


def cpu_model():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def bench(n, duration, settle, jobs, preset):
    from rotor_twin.physics.params import load_preset
    from rotor_twin.sweep.runner import local_pool, run_tasks
    from rotor_twin.sweep.worker import make_task, simulate_features, warm_up

    base = load_preset(preset)
    tasks = [
        make_task(i, base.with_updates(pt), pt, duration_s=duration, settle_s=settle)
        for i, pt in enumerate(grid(n))
    ]
    load0 = load_average()
    t0 = time.perf_counter()
    pool = local_pool(jobs, initializer=warm_up)
    try:
        # start every worker (spawn, imports, kernels from the cache) before the clock of the sweep
        # starts
        list(pool.map(time.sleep, [0.05] * (4 * jobs)))
        t1 = time.perf_counter()
        rows = run_tasks(
            simulate_features, tasks, jobs=jobs, progress=None, desc=f"bench {n}", executor=pool
        )
        t2 = time.perf_counter()
    finally:
        pool.shutdown(wait=True)
    ok = [r for r in rows if r["status"] == "ok"]
    wall = t2 - t1
    sim_s = len(ok) * (duration + settle)
    rec_s = len(ok) * duration
    mean = lambda k: sum(r[k] for r in ok) / len(ok) if ok else float("nan")  # noqa: E731
    cpu = sum(r["sim_cpu_s"] + r["feature_cpu_s"] for r in ok)
    return {
        "runs": n,
        "ok": len(ok),
        "failed": n - len(ok),
        "jobs": jobs,
        "preset": preset,
        "duration_s": duration,
        "settle_s": settle,
        "pool_start_s": t1 - t0,
        "wall_s": wall,
        "simulated_s": sim_s,
        "recorded_s": rec_s,
        "system_s_per_wall_s": sim_s / wall,
        "recorded_s_per_wall_s": rec_s / wall,
        "system_s_per_wall_s_incl_pool_start": sim_s / (t2 - t0),
        "mean_sim_wall_s_per_run": mean("sim_wall_s"),
        "mean_feature_wall_s_per_run": mean("feature_wall_s"),
        "realtime_factor_per_core_sim_only": (duration + settle) / mean("sim_wall_s")
        if ok
        else float("nan"),
        "mean_sim_cpu_s_per_run": mean("sim_cpu_s"),
        "mean_feature_cpu_s_per_run": mean("feature_cpu_s"),
        # what the same work gives when the `jobs` cores are ours alone (CPU seconds, not wall
        # seconds)
        "cpu_bound_system_s_per_wall_s": sim_s / (cpu / jobs) if cpu > 0 else float("nan"),
        "load_average_before": load0,
        "load_average_after": load_average(),
    }


def _la(v):
    return "n/a" if not v else "/".join(f"{x:.1f}" for x in v)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="64,512", help="comma-separated sweep sizes (default 64,512)")
    ap.add_argument(
        "--duration", type=float, default=2.0, help="recorded seconds per run (default 2)"
    )
    ap.add_argument(
        "--settle", type=float, default=0.5, help="settling seconds per run (default 0.5)"
    )
    ap.add_argument(
        "--jobs", type=int, default=None, help="worker processes (default: one per core)"
    )
    ap.add_argument("--preset", default="rub_inner")
    ap.add_argument("--no-jit", action="store_true", help="skip the JIT compile measurement")
    ap.add_argument("--out", default=str(ROOT / "recordings" / "bench_sweep.json"))
    args = ap.parse_args(argv)

    from rotor_twin.sweep.runner import local_cores

    jobs = args.jobs or local_cores()
    sizes = [int(s) for s in args.runs.split(",") if s.strip()]
    result = {
        "machine": {
            "cores": os.cpu_count(),
            "usable_cores": local_cores(),
            "cpu": cpu_model(),
            "python": platform.python_version(),
        },
        "target_system_s_per_wall_s": 25.0,
        "sweeps": [],
    }
    if not args.no_jit:
        print("JIT: compiling the kernels from an empty cache in a fresh process ...", flush=True)
        result["jit"] = jit_times()
        j = result["jit"]
        print(
            f"JIT compile (empty cache): {j['compile_s']:.1f} s (process incl. "
            f"imports {j['compile_process_s']:.1f} s); "
            f"load from cache: {j['cached_load_s']:.2f} s (process "
            f"{j['cached_load_process_s']:.1f} s)",
            flush=True,
        )
    for n in sizes:
        r = bench(n, args.duration, args.settle, jobs, args.preset)
        result["sweeps"].append(r)
        verdict = "meets" if r["system_s_per_wall_s"] >= 25 else "below"
        print(
            f"{n:4d} runs x ({args.duration:g} + {args.settle:g} s) on {jobs} "
            f"processes: {r['wall_s']:.1f} s wall "
            f"(+ {r['pool_start_s']:.1f} s pool start) -> "
            f"{r['system_s_per_wall_s']:.1f} system-s per wall-s "
            f"({verdict} the target 25), {r['recorded_s_per_wall_s']:.1f} recorded-s "
            f"per wall-s; per run "
            f"{r['mean_sim_wall_s_per_run']:.3f} s simulating + "
            f"{r['mean_feature_wall_s_per_run']:.3f} s features "
            f"({r['realtime_factor_per_core_sim_only']:.0f}x real time per core); "
            f"{r['failed']} failed; "
            f"load average before/after {_la(r['load_average_before'])} / "
            f"{_la(r['load_average_after'])}",
            flush=True,
        )
        print(
            f"     CPU time per run {r['mean_sim_cpu_s_per_run']:.3f} s simulating + "
            f"{r['mean_feature_cpu_s_per_run']:.3f} s "
            f"features -> {r['cpu_bound_system_s_per_wall_s']:.1f} system-s per "
            f"wall-s if the {jobs} cores were ours alone",
            flush=True,
        )
    write_json(Path(args.out), result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
