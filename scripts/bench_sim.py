#!/usr/bin/env python3
"""Simulator speed benchmark (issue 2): simulated seconds per wall-clock second on one core.

For healthy, rub, rub_inner and rub_outer at 25.6 kHz output with the default (auto) step:
- rotor_twin's compiled kernel over --seconds of simulated time (after warm-up; JIT compile
  time measured separately in a fresh process with an empty numba cache, and the load time
  from a warm cache);
- scipy solve_ivp(RK45) on a plain numpy right-hand side (scripts/_numpy_reference.py) at
  equal accuracy: the loosest rtol whose relative RMS error of the left-bearing acceleration
  over the first 50 ms (against a 64-steps-per-sample reference) is no larger than ours.

Prints a table and writes recordings/bench_sim.json.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from _bench import write_json  # noqa: E402
from rotor_twin import Rotor, load_preset  # noqa: E402

CASES = ("healthy", "rub", "rub_inner", "rub_outer")
HORIZON_S = 0.05


def jit_times():
    """Cold compile and cache load of everything a twin may need (rotor_twin.physics.warmup():
    healthy, rub, defects, their combinations, the contact-refined step), each in a fresh
    process with its imports, in a fresh empty numba cache: wall and CPU seconds."""
    code = (
        "import time; t=time.perf_counter(); import rotor_twin.physics as ph; ph.warmup(); "
        "print(time.perf_counter()-t)"
    )
    out = {}
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d, PYTHONPATH=str(ROOT))
        for what in ("cold", "warm"):
            cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            wall = float(
                subprocess.run(
                    [sys.executable, "-c", code],
                    env=env,
                    capture_output=True,
                    text=True,
                    check=True,
                ).stdout
            )
            cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
            out[what] = (wall, cpu)
    return out["cold"], out["warm"]


def ours_rate(preset, seconds, updates=None):
    """(simulated s per wall s, contact steps, free-flight steps, fraction of samples at the
    contact step) of the default (or ``updates``) configuration."""
    rotor = Rotor(load_preset(preset).with_updates(updates or {}))
    st = rotor.stepper()
    st.advance(2560)
    fs = rotor.params["sim.fs_hz"]
    block = int(fs // 2)
    t0 = time.perf_counter()
    for _ in range(int(round(seconds * 2))):
        st.advance(block)
    wall = time.perf_counter() - t0
    s = st.step_stats()
    return seconds / wall, rotor.substeps, rotor.substeps_free, s["contact_step_fraction"]


def rel(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2) / np.mean(b**2)))


def scipy_equal_accuracy(preset):
    from _numpy_reference import solve

    fs = 25600
    n = int(HORIZON_S * fs)
    ref = (
        Rotor(load_preset(preset).with_updates({"sim.substeps": 64}))
        .stepper()
        .advance(n)["bearing_left_ax"]
    )
    ours = Rotor(load_preset(preset)).stepper().advance(n)["bearing_left_ax"]
    target = rel(ours, ref)
    rotor = Rotor(load_preset(preset))
    tried = []
    for rtol in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10):
        t0 = time.perf_counter()
        t, Y, rhs = solve(rotor, HORIZON_S, rtol=rtol, atol_m=rtol * 1e-5)
        wall = time.perf_counter() - t0
        acc = np.array([rhs(tt, Y[:, j])[6] for j, tt in enumerate(t)])
        err = rel(acc, ref[: len(acc)])
        tried.append({"rtol": rtol, "error": err, "wall_s": wall})
        if err <= target:
            return {
                "rate": HORIZON_S / wall,
                "rtol": rtol,
                "error": err,
                "our_error": target,
                "tried": tried,
            }
    return {
        "rate": None,
        "rtol": None,
        "error": tried[-1]["error"],
        "our_error": target,
        "tried": tried,
        "note": "did not reach our accuracy at rtol 1e-10",
    }


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--seconds", type=float, default=10.0, help="simulated seconds per case for our kernel"
    )
    ap.add_argument("--no-scipy", action="store_true", help="skip the solve_ivp comparison")
    ap.add_argument("--out", default=str(ROOT / "recordings" / "bench_sim.json"))
    args = ap.parse_args(argv)
    load0 = list(os.getloadavg())
    (cold, cold_cpu), (warm, warm_cpu) = jit_times()
    print(
        f"JIT compile of every kernel (empty cache, warmup()): {cold:.1f} s "
        f"({cold_cpu:.1f} s CPU); "
        f"load from cache: {warm:.1f} s ({warm_cpu:.1f} s CPU); imports included"
    )
    res = {
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(),
            "python": platform.python_version(),
        },
        "jit_compile_s": cold,
        "jit_cached_load_s": warm,
        "jit_compile_cpu_s": cold_cpu,
        "jit_cached_load_cpu_s": warm_cpu,
        "jit_measures": "rotor_twin.physics.warmup() in a fresh process, imports included",
        "fs_hz": 25600,
        "cases": {},
    }
    print(
        "steps: RK4 steps per sample at contact / in free flight (contact-refined step, "
        "docs/convergence.md);"
    )
    print(
        "refined: samples run at the contact step; uniform: the contact step everywhere "
        "(sim.substeps fixed)"
    )
    print(
        f"{'case':10s} {'steps':>5s} {'refined':>8s} {'ours x RT':>10s} {'uniform':>8s} "
        f"{'scipy x RT':>11s} {'speed-up':>9s}  accuracy (ours / scipy, rtol)"
    )
    for c in CASES:
        rate, ns, nf, frac = ours_rate(c, args.seconds)
        uni = ours_rate(c, args.seconds, {"sim.substeps": ns})[0] if nf != ns else rate
        row = {
            "substeps": ns,
            "substeps_free": nf,
            "contact_step_fraction": frac,
            "ours_sim_s_per_wall_s": rate,
            "uniform_step_sim_s_per_wall_s": uni,
        }
        if not args.no_scipy:
            sc = scipy_equal_accuracy(c)
            row["scipy_rk45"] = sc
        res["cases"][c] = row
        sc = row.get("scipy_rk45")
        if sc and sc["rate"]:
            print(
                f"{c:10s} {f'{ns}/{nf}':>5s} {frac:8.1%} {rate:10.1f} {uni:8.1f} "
                f"{sc['rate']:11.3f} {rate / sc['rate']:8.0f}x  "
                f"{sc['our_error']:.1e} / {sc['error']:.1e}, {sc['rtol']:g}"
            )
        else:
            print(f"{c:10s} {f'{ns}/{nf}':>5s} {frac:8.1%} {rate:10.1f} {uni:8.1f} {'-':>11s}")
    res["load_average_before"], res["load_average_after"] = load0, list(os.getloadavg())
    print(
        "load average before/after: "
        + " / ".join(
            "/".join(f"{x:.1f}" for x in v)
            for v in (res["load_average_before"], res["load_average_after"])
        )
    )
    write_json(args.out, res, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
