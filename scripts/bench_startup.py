#!/usr/bin/env python3
"""Start-up benchmark: from launching a command to the first waveform an independent
subscriber receives, phase by phase; the cold first block; the largest block gap at a live
fault injection.

For ``rotor-twin twin`` (function :func:`bench_twin`; one function per command, registered in
:data:`COMMANDS`), on a private ROS domain, this process subscribes to
``/<ns>/disk/waveform`` and launches the command ``--runs`` times with a warm numba cache,
then once with an empty ``NUMBA_CACHE_DIR`` (the cold first block). The phases come from the
twin's own ``startup:`` debug log lines (``--ros-args --log-level <ns>.twin:=debug``), whose
timestamps are wall-clock times like this process's:

* ``imports``: launch -> the twin's node created (Python, numpy, rclpy, the context and its
  DDS participant, then numba and the node's modules while discovery runs);
* ``model``: node created -> model set up (its publishers first, so that their discovery runs
  meanwhile; then the numba cache load of every kernel variant and ``Rotor``);
* ``warm-up``: one block computed and its messages built, not published;
* ``discovery``: the conflict check and the wait for already-discovered subscriptions;
* ``first block``: publishing -> the first waveform received here.

The gap figure: after the stream runs, ``rub.enabled=true`` is set live through the twin's
parameter service and the largest wall-clock interval between consecutive waveform blocks
received from 2 s before to 5 s after the injection is reported (warm and cold cache).

The subscriber here is a rotor_twin process, so it loads rotor_twin's Fast DDS profile
(participants re-announce every 1 s); ``--probe-defaults`` runs it on Fast DDS's own defaults
instead (3 s), as a subscriber outside rotor_twin would, while the commands keep the profile:
then about one start in three loses the twin's first seconds to that subscriber
(docs/reliability.md, "discovery of a new twin").

Prints each figure (medians of the warm runs) and writes JSON (default
recordings/bench_startup.json).

    python scripts/bench_startup.py [--runs 3] [--no-cold] [--commands twin] [--probe-defaults]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from _bench import write_json  # noqa: E402
from rotor_twin import contract as C  # noqa: E402
from rotor_twin.ros.testing import Probe, domain_id_for, ros_env, wait_for  # noqa: E402

NS = "/bench_start"
_LOG = re.compile(r"\[(DEBUG|INFO|WARN|ERROR)\] \[(\d+\.\d+)\] \[[^\]]*\]: startup: (.*)$")
PHASES = (
    ("imports", None, "node created"),
    ("model", "node created", "model set up"),
    ("warm-up", "model set up", "warmed up"),
    ("discovery", "warmed up", "publishing"),
)


class Waveforms:
    """Receive times of ``/<ns>/disk/waveform`` blocks in this process (wall clock)."""

    def __init__(self, probe: Probe, ns: str):
        from sensor_msgs.msg import PointCloud2

        self.times: list[float] = []
        self.lock = threading.Lock()
        probe.node.create_subscription(
            PointCloud2, C.waveform_topic(ns, "disk"), self._on, C.WAVEFORM_QOS.profile()
        )

    def _on(self, _msg: object) -> None:
        with self.lock:
            self.times.append(time.time())

    def since(self, t: float) -> list[float]:
        with self.lock:
            return [x for x in self.times if x >= t]


def _phases(log_text: str, t_launch: float, t_first: float | None) -> dict:
    marks: dict[str, float] = {}
    for line in log_text.splitlines():
        m = _LOG.search(line)
        if m:
            marks.setdefault(m.group(3).strip(), float(m.group(2)))
    out: dict[str, float | None] = {}
    for name, a, b in PHASES:
        ta = t_launch if a is None else marks.get(a)
        tb = marks.get(b)
        out[name] = None if ta is None or tb is None else round(tb - ta, 3)
    pub = marks.get("publishing")
    out["first block"] = None if pub is None or t_first is None else round(t_first - pub, 3)
    out["total"] = None if t_first is None else round(t_first - t_launch, 3)
    return out


def _inject_gap(probe: Probe, waves: Waveforms, ns: str) -> float | None:
    """Set rub.enabled=true live; the largest gap between blocks from -2 s to +5 s."""
    from rotor_twin.ros.client import TwinClient

    time.sleep(2.0)
    t_inj = time.time()
    TwinClient(probe.node, None, ns).set({"rub.enabled": True}, timeout=20.0)
    time.sleep(5.0)
    ts = waves.since(t_inj - 2.0)
    return round(float(np.max(np.diff(ts))), 3) if len(ts) > 2 else None


#: the commands' environment on top of ros_env (``--probe-defaults``: their profile back)
CHILD_ENV: dict[str, str] = {}


def _launch_twin(dom: int, ns: str, env_extra: dict, log_path: Path) -> subprocess.Popen:
    env = ros_env(dom)
    env.update(CHILD_ENV)
    env.update(env_extra)
    logger = ns.strip("/").replace("/", ".") + ".twin"
    cmd = [sys.executable, "-m", "rotor_twin", "twin", "--preset", "healthy", "--namespace", ns]
    cmd += ["--ros-args", "--log-level", f"{logger}:=debug"]
    with open(log_path, "w") as fh:
        return subprocess.Popen(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT)


def _one_twin_run(
    probe: Probe, waves: Waveforms, dom: int, env_extra: dict, gap: bool, tmp: Path, i: int
) -> dict:
    log = tmp / f"twin_{i}.log"
    t_launch = time.time()
    p = _launch_twin(dom, NS, env_extra, log)
    try:
        ok = wait_for(lambda: bool(waves.since(t_launch)), 300.0)
        t_first = waves.since(t_launch)[0] if ok else None
        res = _phases(log.read_text(), t_launch, t_first)
        if gap and ok:
            res["gap_at_rub_injection_s"] = _inject_gap(probe, waves, NS)
    finally:
        p.terminate()
        try:
            p.wait(30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    time.sleep(1.0)  # let discovery forget the node before the next run
    return res


def bench_twin(a: argparse.Namespace) -> dict:
    """``rotor-twin twin --preset healthy``: warm runs (median), then one cold run."""
    dom = domain_id_for("bench_startup_twin")
    probe = Probe(dom)
    waves = Waveforms(probe, NS)
    out: dict = {"command": "rotor-twin twin --preset healthy"}
    try:
        with tempfile.TemporaryDirectory() as d:
            tmp = Path(d)
            # one unmeasured run: the cache holds every kernel the twin needs
            _one_twin_run(probe, waves, dom, {}, False, tmp, 0)
            runs = [
                _one_twin_run(probe, waves, dom, {}, i == a.runs, tmp, i)
                for i in range(1, a.runs + 1)
            ]
            out["warm_runs"] = runs
            out["warm_median"] = {
                k: (
                    round(float(np.median([r[k] for r in runs if r.get(k) is not None])), 3)
                    if any(r.get(k) is not None for r in runs)
                    else None
                )
                for k in [*(p[0] for p in PHASES), "first block", "total"]
            }
            out["warm_gap_at_rub_injection_s"] = runs[-1].get("gap_at_rub_injection_s")
            if not a.no_cold:
                with tempfile.TemporaryDirectory() as cache:
                    cold = _one_twin_run(
                        probe, waves, dom, {"NUMBA_CACHE_DIR": cache}, True, tmp, 99
                    )
                out["cold"] = cold
    finally:
        probe.close()
    return out


def _print_twin(res: dict) -> None:
    med = res["warm_median"]
    print(f"{res['command']}: launch -> first /<ns>/disk/waveform received (median of warm runs)")
    for k, v in med.items():
        print(f"  {k:<12} {'-' if v is None else f'{v:.3f} s'}")
    gap = res["warm_gap_at_rub_injection_s"]
    print(f"  largest block gap at a live rub injection (warm): {gap} s")
    if "cold" in res:
        c = res["cold"]
        print(f"  cold cache (empty NUMBA_CACHE_DIR): first block after {c['total']} s", end="")
        print(f" (model {c['model']} s, warm-up {c['warm-up']} s); gap at rub injection", end="")
        print(f" {c.get('gap_at_rub_injection_s')} s")


def bench_up(a: argparse.Namespace) -> dict:
    """``rotor-twin up --preset healthy`` (twin + monitor): launch -> first waveform, warm."""
    from rotor_twin.ros.testing import up_startup_figures

    return up_startup_figures(runs=a.runs, env_extra=CHILD_ENV)


def _print_up(res: dict) -> None:
    runs = ", ".join(f"{v:.2f}" for v in res["runs_s"])
    print(f"{res['command']}: launch -> first waveform, median {res['median_s']:.2f} s ({runs})")


#: command -> (benchmark, printer)
COMMANDS: dict[str, tuple[Callable[[argparse.Namespace], dict], Callable[[dict], None]]] = {
    "twin": (bench_twin, _print_twin),
    "up": (bench_up, _print_up),
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="warm runs per command (median)")
    ap.add_argument("--no-cold", action="store_true", help="skip the empty-cache run")
    ap.add_argument("--commands", default=",".join(COMMANDS), help="comma-separated")
    ap.add_argument("--out", default=str(ROOT / "recordings" / "bench_startup.json"))
    ap.add_argument(
        "--probe-defaults",
        action="store_true",
        help="the receiving subscriber on Fast DDS's defaults, not rotor_twin's profile",
    )
    a = ap.parse_args(argv)
    if a.probe_defaults:  # this process keeps Fast DDS's defaults; the commands get ours
        os.environ["ROTOR_TWIN_DDS_PROFILE"] = "0"
        os.environ.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
        CHILD_ENV["ROTOR_TWIN_DDS_PROFILE"] = "1"
    result: dict = {
        "load_average": list(os.getloadavg()),
        "started": time.ctime(),
        "probe_profile": "fastdds defaults" if a.probe_defaults else "rotor_twin",
    }
    for name in a.commands.split(","):
        fn, show = COMMANDS[name.strip()]
        result[name] = fn(a)
        show(result[name])
    result["load_average_end"] = list(os.getloadavg())
    print(f"load average: {result['load_average']} -> {result['load_average_end']}")
    write_json(a.out, result, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
