#!/usr/bin/env python3
"""Cost of the streaming monitor (issue 4): CPU time per second of signal, 6 channels at 25.6 kHz.

Configurations (all at 25.6 kHz, paper bearing, shaft 59.94 Hz, 4 s window, 0.5 s updates):

* ``sim layout``: the simulator's six accelerations -- four bearing channels (envelope bank,
  bearing faults, severity) and two disk channels (rub, with the x/y displacements);
* ``6 bearing``: six bearing channels (the most expensive layout).

Each is fed in blocks of 0.1 s and of 0.5 s; the figure is ``process CPU time / signal
duration`` (all threads of the process), the minimum over ``--repeat`` runs (the machine is
shared; the median is reported too). The signals are noise + shaft harmonics + an outer-race
impulse train, so that the detectors do real work. Numba compile/cache-load time is measured
separately and excluded. Prints a table and writes recordings/bench_monitor.json; exits 1 if
a figure exceeds ``--budget`` (default 5 % of one core).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FS = 25600.0
FR = 59.94
#: the simulator's six accelerations: four bearing channels, then the two disk channels
SIM_LAYOUT = (
    "bearing_left_ax",
    "bearing_left_ay",
    "bearing_right_ax",
    "bearing_right_ay",
    "disk_ax",
    "disk_ay",
)


def signals(names, seconds, seed=0):
    from rotor_twin.analysis import fault_orders, get_bearing

    rng = np.random.default_rng(seed)
    n = int(FS * seconds)
    t = np.arange(n) / FS
    bpfo = fault_orders(get_bearing("paper"))["bpfo"] * FR
    # one impulse train (resonance 4 kHz) shared by all channels, different noise
    imp = np.zeros(n)
    idx = (np.arange(0, seconds, 1 / bpfo) * FS).astype(int)
    imp[idx[idx < n]] = 1.0
    th = np.arange(int(0.01 * FS)) / FS
    train = np.convolve(imp, np.exp(-th / 0.0008) * np.sin(2 * np.pi * 4000 * th))[:n]
    out = {}
    for k, nm in enumerate(names):
        out[nm] = (
            2.0 * np.sin(2 * np.pi * FR * t + k)
            + 0.5 * np.sin(2 * np.pi * 3 * FR * t)
            + 2.0 * rng.standard_normal(n)
            + 3.0 * train
        )
    phi = 2 * np.pi * FR * t
    return out, phi


def make(layout):
    from rotor_twin.monitor import ChannelConfig, Monitor, MonitorConfig

    if layout == "sim layout":
        chans = [ChannelConfig(c) for c in SIM_LAYOUT[:4]]
        chans += [
            ChannelConfig(c, role="disk", displacement=("disk_x", "disk_y")) for c in SIM_LAYOUT[4:]
        ]
        cfg = MonitorConfig(fs=FS, channels=chans, bearing="paper", clearance_m=9.5e-6)
    else:
        cfg = MonitorConfig(
            fs=FS, channels=[ChannelConfig(f"acc{i}") for i in range(6)], bearing="paper"
        )
    return Monitor(cfg)


def run_once(layout, seconds, block_s, data):
    mon = make(layout)
    x, phi = data
    keys = [c.name for c in mon.config.channels]
    disp = "disk_x" if layout == "sim layout" else None
    n = phi.size
    blk = int(round(block_s * FS))
    blocks = []
    for i in range(0, n, blk):
        b = {k: x[k][i : i + blk] for k in keys}
        if disp:
            b["disk_x"] = 5e-6 * np.cos(phi[i : i + blk])
            b["disk_y"] = 5e-6 * np.sin(phi[i : i + blk])
        blocks.append((b, phi[i : i + blk]))
    c0, w0 = time.process_time(), time.perf_counter()
    n_verdicts = 0
    for b, p in blocks:
        n_verdicts += len(mon.feed(b, shaft_angle=p))
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    return {
        "cpu_fraction": cpu / seconds,
        "wall_fraction": wall / seconds,
        "evaluations": mon.n_evaluations,
        "verdicts": n_verdicts,
    }


def jit_time(empty_cache=False):
    """Seconds to import the monitor and get its kernels in a fresh process: from the numba
    cache, or compiling them (``empty_cache``: a temporary NUMBA_CACHE_DIR)."""
    import subprocess
    import tempfile

    code = (
        "import time; t=time.perf_counter(); from rotor_twin.monitor import _kernels; "
        "_kernels.warm_up(); print(time.perf_counter()-t)"
    )
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as tmp:
        if empty_cache:
            env["NUMBA_CACHE_DIR"] = tmp
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, cwd=str(ROOT), env=env
        )
    try:
        return float(out.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return None


def kernel_cost(preset: str, seconds: float) -> dict:
    """CPU fraction of one core that ``Rotor(load_preset(preset)).stepper().advance`` costs at
    real time (= 1 / its real-time factor), measured with the process CPU clock in 0.5 s blocks
    after a warm-up block (issue 18: the monitor's budget is this kernel cost)."""
    from rotor_twin import Rotor, load_preset

    rotor = Rotor(load_preset(preset))
    st = rotor.stepper()
    fs = rotor.params["sim.fs_hz"]
    st.advance(int(fs // 10))  # kernels compiled / loaded
    block = int(fs // 2)
    nblk = max(1, int(round(seconds * 2)))
    c0, w0 = time.process_time(), time.perf_counter()
    for _ in range(nblk):
        st.advance(block)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    sim_s = nblk * block / fs
    return {
        "preset": preset,
        "seconds": sim_s,
        "cpu_fraction": cpu / sim_s,
        "real_time_factor_cpu": sim_s / cpu,
        "real_time_factor_wall": sim_s / wall,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="signal per run (default 60 s)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per configuration (default 3)")
    ap.add_argument(
        "--budget", type=float, default=0.05, help="allowed CPU fraction of one core (default 0.05)"
    )
    ap.add_argument(
        "--kernel-preset", default="healthy", help="preset of the kernel-cost run (default healthy)"
    )
    ap.add_argument(
        "--kernel-seconds", type=float, default=10.0, help="simulated s per kernel run (default 10)"
    )
    ap.add_argument("--out", default=str(ROOT / "recordings" / "bench_monitor.json"))
    args = ap.parse_args(argv)

    from rotor_twin.monitor import _kernels

    load_s = jit_time()
    compile_s = jit_time(empty_cache=True)
    _kernels.warm_up()
    results = []
    print(
        f"monitor cost, 6 channels at {FS:g} Hz, {args.seconds:g} s of signal, "
        f"min (median) of {args.repeat} runs"
    )
    print(
        f"  start-up in a fresh process (import + kernels): "
        f"{load_s if load_s is None else round(load_s, 2)} s from the numba cache, "
        f"{compile_s if compile_s is None else round(compile_s, 2)} s compiling"
    )
    for layout in ("sim layout", "6 bearing"):
        names = list(SIM_LAYOUT) if layout == "sim layout" else [f"acc{i}" for i in range(6)]
        data = signals(names, args.seconds)
        run_once(
            layout,
            5.0,
            0.5,
            ({k: v[: int(5 * FS)] for k, v in data[0].items()}, data[1][: int(5 * FS)]),
        )
        for block_s in (0.1, 0.5):
            runs = [run_once(layout, args.seconds, block_s, data) for _ in range(args.repeat)]
            cpu = sorted(r["cpu_fraction"] for r in runs)
            wall = sorted(r["wall_fraction"] for r in runs)
            rec = {
                "layout": layout,
                "block_s": block_s,
                "seconds": args.seconds,
                "cpu_fraction_min": cpu[0],
                "cpu_fraction_median": cpu[len(cpu) // 2],
                "wall_fraction_min": wall[0],
                "evaluations": runs[0]["evaluations"],
                "verdicts": runs[0]["verdicts"],
                "pass": cpu[0] <= args.budget,
            }
            results.append(rec)
            print(
                f"  {layout:10s} block {block_s:.1f} s: CPU {100 * cpu[0]:5.2f} % of one core "
                f"(median {100 * cpu[len(cpu) // 2]:5.2f} %), wall {100 * wall[0]:5.2f} %, "
                f"{rec['evaluations']} evaluations  {'ok' if rec['pass'] else 'OVER BUDGET'}"
            )
    # the simulator kernel's cost in the same run (issue 18): the monitor's budget
    kern = [kernel_cost(args.kernel_preset, args.kernel_seconds) for _ in range(args.repeat)]
    k_cpu = sorted(k["cpu_fraction"] for k in kern)
    kernel = {
        **kern[0],
        "cpu_fraction_min": k_cpu[0],
        "cpu_fraction_median": k_cpu[len(k_cpu) // 2],
    }
    sim = [r for r in results if r["layout"] == "sim layout"]
    mon_cpu = min(r["cpu_fraction_min"] for r in sim)
    ratio = mon_cpu / k_cpu[0]
    la = os.getloadavg()
    print(
        f"  kernel Rotor(load_preset({args.kernel_preset!r})).stepper().advance: "
        f"{100 * k_cpu[0]:.2f} % of one core at real time (real-time factor "
        f"{1 / k_cpu[0]:.1f}x, median {100 * k_cpu[len(k_cpu) // 2]:.2f} %)"
    )
    print(
        f"  monitor (sim layout, 3 sensors x 2 axes) / kernel: {100 * mon_cpu:.2f} % / "
        f"{100 * k_cpu[0]:.2f} % = {ratio:.2f}  (budget 1.0: {'ok' if ratio <= 1 else 'OVER'}); "
        f"load average {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}"
    )
    ok = all(r["pass"] for r in results)
    out = {
        "kernel": kernel,
        "monitor_over_kernel": ratio,
        "fs_hz": FS,
        "channels": 6,
        "budget_cpu_fraction": args.budget,
        "startup_cached_s": load_s,
        "startup_compile_s": compile_s,
        "load_average": list(os.getloadavg()),
        "results": results,
        "pass": ok,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
        "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
    }
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
    print(f"{'within' if ok else 'OVER'} budget ({100 * args.budget:g} %); wrote {path}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
