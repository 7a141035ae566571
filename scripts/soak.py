#!/usr/bin/env python
"""Soak: twin + monitor + recorder at 25.6 kHz for a while, then check that nothing was lost.

The three node processes are the ones ``rotor-twin up --record DIR`` starts (the launcher's
child registry and :class:`rotor_twin.ros.launcher.Launcher`; nothing of the nodes is
reimplemented here).  This process only watches: a diagnostics subscriber (the twin's,
the monitor's and the recorder's statuses) and psutil (RSS and CPU of each child every
``--rss-period`` s).  Stopping is ordered (the twin first, then the monitor and the
recorder once the twin's final status is in), so that the bag can be compared with
everything the twin published.

Checks (exit code 1 if any fails, 0 if all pass, 2 on bad arguments):

* per sensor: the samples in the bag = the samples the twin published (its final status,
  ``samples_<sensor>``), and the bag's ``t`` is contiguous (every step exactly one sample,
  ``round(t * fs)`` within 1e-3 samples of ``t * fs``, no missing and no duplicated block);
* the twin kept real time: samples per second of receive time over the measured period
  within ``--max-rate-error`` of fs (the twin's overruns and worst lateness are reported);
* the monitor saw no gap, no missing sample, no restart and dropped nothing;
* the recorder dropped nothing, lost nothing in transport and wrote what it received;
* the recorder logged every message with a header in time: the 99th percentile of
  ``log_time - header.stamp`` per topic over the measured period is at most
  ``--max-log-delay-ms`` (default 250; p50 / p99 / max per topic are reported);
* no child died; each child's RSS grew by at most ``--max-rss-growth-mb`` between the start
  of the measured period (after ``--warmup`` s of monitoring) and its end, and, for periods of
  at least 5 min, its least-squares slope is at most ``--max-rss-slope`` MB/min.

The figures and the checks are printed and written as JSON (``--json-out``, default
``recordings/soak.json``).  The bag is deleted after a passing run unless ``--keep-bag``.

    python scripts/soak.py --minutes 10
    python scripts/soak.py --minutes 0.5 --out /tmp/soak --json-out /tmp/soak.json  # as in CI
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import signal
import sys
import threading
import time
from pathlib import Path


REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from rotor_twin.ros.soak import (  # noqa: E402
    MB,
    PROCS,
    bag_waveforms,
    evaluate,
    receive_rate,
    rss_figures,
    summary,
)

#: the launcher's stop budget for the children at the end (s; SIGTERM at 60 %, SIGKILL at 100 %)
STOP_TIMEOUT_S = 30.0


# ---------------------------------------------------------------------- the children
def up_argvs(namespace: str, bag: Path, sets=(), other_subscribers: int = 0):
    """``[(name, argv)]`` of ``rotor-twin up --record BAG --namespace NS [--set ...]``
    (the recorder also prints its final report as JSON). ``other_subscribers``: waveform
    subscribers of the caller's that exist before the twin starts; the twin waits for them
    on top of the recorder and the monitor (it waits for a count, not for names)."""
    from rotor_twin.cli import build_parser
    from rotor_twin.cli.up import prepare
    from rotor_twin.ros.launcher import children

    argv = ["up", "--namespace", namespace, "--record", str(bag)]
    for s in sets:
        argv += ["--set", s]
    args = build_parser().parse_args(argv)
    prepare(args)
    kids = []
    for c in children():
        if c.enabled(args):
            cmd = list(c.command(args))
            if c.name == "recorder":
                cmd.append("--json")
            if c.name == "twin" and other_subscribers:
                i = cmd.index("--start-subscribers") + 1
                cmd[i] = str(int(cmd[i]) + other_subscribers)
            kids.append((c.name, cmd))
    names = [k[0] for k in kids]
    if sorted(names) != sorted(PROCS):
        raise RuntimeError(f"`up --record` starts {names}, expected {list(PROCS)}")
    return kids


class Watch:
    """Diagnostics of the namespace's twin, monitor and recorder, as they arrive."""

    def __init__(self, node, ns):
        from rotor_twin import contract as C
        from rotor_twin.ros.client import DiagnosticsWatcher

        self.ns = ns
        self.lock = threading.Lock()
        self.twin_name = C.twin_status_name(ns)
        self.stream_name = C.stream_status_name(ns)
        self.recorder_name = f"{ns}/recorder: bag"
        self.twin_history = []  # (monotonic, values) of every twin status
        self.latest = {}
        self._w = DiagnosticsWatcher(node, None, self._on)

    def _on(self, d, _prev):
        if d["name"] not in (self.twin_name, self.stream_name, self.recorder_name):
            return
        now = time.monotonic()
        with self.lock:
            self.latest[d["name"]] = dict(d, t=now)
            if d["name"] == self.twin_name:
                self.twin_history.append((now, d["values"]))

    def get(self, name):
        with self.lock:
            return self.latest.get(name)

    def twin(self):
        return self.get(self.twin_name)

    def stream(self):
        return self.get(self.stream_name)

    def recorder(self):
        return self.get(self.recorder_name)


class Sampler(threading.Thread):
    """RSS and CPU time of the children every ``period`` s (psutil), plus the load average."""

    def __init__(self, pids: dict, period: float):
        super().__init__(daemon=True, name="rss-sampler")
        import psutil

        self.procs = {n: psutil.Process(p) for n, p in pids.items()}
        self.period = period
        self.samples = []  # (monotonic, {name: (rss_bytes, cpu_s)}, loadavg1)
        self._halt = threading.Event()

    def sample(self):
        import psutil

        row = {}
        for n, p in self.procs.items():
            try:
                ct = p.cpu_times()
                row[n] = (p.memory_info().rss, ct.user + ct.system)
            except psutil.Error:  # the process is gone
                row[n] = None
        self.samples.append((time.monotonic(), row, os.getloadavg()[0]))

    def run(self):
        while not self._halt.is_set():
            self.sample()
            self._halt.wait(self.period)

    def stop(self):
        self._halt.set()
        self.join(5.0)


# ---------------------------------------------------------------------- the run
def _wait(cond, timeout, la=None, step=0.1):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        if la is not None and not la.check():
            return False
        time.sleep(step)
    return bool(cond())


def _recorder_report(log_dir: Path):
    try:
        lines = (log_dir / "recorder.log").read_text().splitlines()
    except OSError:
        return None
    for line in reversed(lines):
        if line.startswith("{") and '"received"' in line:
            try:
                return json.loads(line)
            except ValueError:
                return None
    return None


def run_soak(
    minutes: float,
    out: Path,
    namespace: str = "/rotor_twin",
    warmup_s: float = 10.0,
    rss_period_s: float | None = None,
    sets=(),
    echo=None,
    other_subscribers: int = 0,
) -> dict:
    """Run, stop in order, read the bag; returns the raw figures (see :func:`evaluate`)."""
    from rotor_twin import contract as C
    from rotor_twin.ros.launcher import Launcher
    from rotor_twin.ros.testing import Probe

    ns = C.normalize_namespace(namespace)
    out.mkdir(parents=True, exist_ok=True)
    bag, log_dir = out / "bag", out / "logs"
    if bag.exists() and any(bag.iterdir()):
        raise SystemExit(f"soak: {bag} exists and is not empty (choose another --out)")
    kids = up_argvs(ns, bag, sets, other_subscribers)
    measured_s = minutes * 60.0
    period = rss_period_s or max(1.0, min(5.0, measured_s / 60.0))  # >= 60 samples up to 5 min
    fig = {
        "minutes": minutes,
        "namespace": ns,
        "bag": str(bag),
        "log_dir": str(log_dir),
        "children": kids,
        "warmup_s": warmup_s,
        "rss_period_s": period,
        "events": [],
    }

    def event(msg):
        fig["events"].append((round(time.monotonic() - t_launch, 3), msg))
        if echo:
            echo(f"[soak] {msg}")

    dom = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    probe = Probe(dom, "soak_watch")
    watch = Watch(probe.node, ns)
    la = Launcher(kids, out=None, log_dir=log_dir)
    t_launch = time.monotonic()
    wall0_ns = time.time_ns()
    sampler = None
    died = None
    try:
        la.start()
        pids = {c.name: c.pid for c in la.children}
        fig["pids"] = pids
        event(f"started {', '.join(f'{n} (pid {p})' for n, p in pids.items())}")
        sampler = Sampler(pids, period)
        sampler.start()
        ok = _wait(
            lambda: (watch.stream() or {}).get("values", {}).get("state") == "monitoring", 120.0, la
        )
        if not ok:
            died = la.failed
            raise RuntimeError(
                f"the monitor never reached state monitoring (children: {la.failed or 'alive'}; "
                f"stream: {watch.stream()}; twin: {watch.twin()})"
            )
        event("monitor monitoring")
        _wait(lambda: la.failed is not None, warmup_s, la)
        if la.failed:
            died = la.failed
            raise RuntimeError(
                f"child {la.failed[0]} died during the warm-up (exit code {la.failed[1]})"
            )
        t_start = time.monotonic()
        sampler.sample()
        event(f"measured period starts (load average {os.getloadavg()[0]:.2f})")
        fig["load_start"] = os.getloadavg()
        _wait(lambda: la.failed is not None, measured_s, la, step=0.5)
        if la.failed:
            died = la.failed
            event(f"child {la.failed[0]} died (exit code {la.failed[1]})")
        t_end = time.monotonic()
        sampler.sample()
        fig["load_end"] = os.getloadavg()
        event(f"measured period ends (load average {fig['load_end'][0]:.2f})")
        # ordered stop: the twin first (its final status carries the published counts)
        twin = next(c for c in la.children if c.name == "twin")
        t_stop = time.monotonic()
        twin.signal(
            signal.SIGTERM
        )  # (SIGINT is ignored by a node process started with SIGINT ignored)
        if not _wait(lambda: twin.poll() is not None, 10.0):
            twin.signal(signal.SIGKILL)
        fig["twin_exit_code"] = twin.poll()
        got_final = _wait(
            lambda: (watch.twin() or {}).get("values", {}).get("state") == "stopped", 5.0
        )
        event(
            f"twin exited with code {twin.poll()}; final status "
            f"{'received' if got_final else 'MISSING'}"
        )
        final = watch.twin() if got_final else None

        def monitor_done():  # the monitor analysed the last block (or the twin's count is unknown)
            st = watch.stream()
            if final is None or st is None or st["t"] < t_stop:
                return False
            end_t = (int(final["values"]["samples_disk"]) - 1) / float(final["values"]["fs_hz"])
            return float(st["values"].get("stream_time_s") or 0) >= end_t - 1e-6

        got_mon = _wait(monitor_done, 5.0)
        event(
            "monitor's last stream status "
            f"{'covers the last block' if got_mon else 'does NOT cover the last block'}"
        )
        fig["twin_final"] = final
        fig["twin_history"] = [(round(t - t_start, 3), v) for t, v in watch.twin_history]
        fig["stream_final"] = watch.stream()
        fig["recorder_status"] = watch.recorder()
        fig["monitor_covers_last_block"] = got_mon
    finally:
        if sampler is not None:
            sampler.stop()
        # a generous stop budget: a child that needs seconds to exit on a loaded machine
        # (the monitor took over 4.5 s at load 19) still stops cleanly, and is not counted
        # as died
        la.stop(timeout=STOP_TIMEOUT_S)
        codes = {c.name: c.poll() for c in la.children}
        probe.close()
    fig["exit_codes"] = codes
    fig["died"] = died
    fig["recorder_report"] = _recorder_report(log_dir)
    fig["t_start_s"], fig["t_end_s"] = t_start - t_launch, t_end - t_launch
    fig["rss"] = rss_figures(sampler.samples, t_start, t_end)
    fig["load_samples"] = [round(s[2], 2) for s in sampler.samples if t_start <= s[0] <= t_end]
    fig["rss_series_mb"] = {
        "columns": ["t_s", *PROCS],
        "rows": [
            [
                round(t - t_start, 2),
                *[None if row.get(n) is None else round(row[n][0] / MB, 2) for n in PROCS],
            ]
            for t, row, _ in sampler.samples
        ],
    }
    fs = float((fig.get("twin_final") or {}).get("values", {}).get("fs_hz") or 25600.0)
    fig["fs_hz"] = fs
    t_read = time.monotonic()
    fig["bag_waveforms"], info = bag_waveforms(bag, ns, fs)
    fig["bag_info"] = {
        k: info[k] for k in ("message_count", "size_bytes", "complete", "custom_data", "problems")
    }
    fig["bag_info"]["custom_data"] = {
        k: v for k, v in info["custom_data"].items() if not k.endswith("_params")
    }
    # receive rate over the measured period (log times are wall-clock ns)
    t0 = t_start - t_launch
    t1 = t_end - t_launch
    for w in fig["bag_waveforms"].values():
        w["receive_rate_hz"] = receive_rate(w.pop("_blocks"), t0, t1, wall0_ns)
    from rotor_twin.bag.timing import lateness

    fig["log_minus_stamp_ms"] = {
        k: v.as_dict()
        for k, v in lateness(
            bag,
            since_ns=wall0_ns + int(t0 * 1e9),
            until_ns=wall0_ns + int(t1 * 1e9),
        ).items()
    }
    fig["bag_read_s"] = round(time.monotonic() - t_read, 1)
    return fig


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="measured period (default 10)")
    ap.add_argument(
        "--warmup",
        type=float,
        default=10.0,
        help="seconds of monitoring before the measured period",
    )
    ap.add_argument(
        "--out",
        default=None,
        help="directory for the bag and the logs (default recordings/soak_<time>)",
    )
    ap.add_argument(
        "--json-out", default=str(REPO / "recordings" / "soak.json"), help="JSON report"
    )
    ap.add_argument("--namespace", default="/rotor_twin")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="twin parameter (repeatable)",
    )
    ap.add_argument(
        "--rss-period",
        type=float,
        default=None,
        help="RSS sampling period (default 5 s, less for short runs)",
    )
    ap.add_argument("--max-rss-growth-mb", type=float, default=20.0)
    ap.add_argument(
        "--max-rss-slope", type=float, default=1.0, help="MB/min, checked for runs of >= 5 min"
    )
    ap.add_argument(
        "--max-rate-error",
        type=float,
        default=1e-3,
        help="relative error of the received sample rate",
    )
    ap.add_argument(
        "--max-log-delay-ms",
        type=float,
        default=250.0,
        help="limit of the p99 of log_time - header.stamp per topic (default 250 ms)",
    )
    ap.add_argument(
        "--other-subscribers",
        type=int,
        default=0,
        help="waveform subscribers of yours already running: the twin waits for them as well "
        "as for the recorder and the monitor before its first block (default 0)",
    )
    ap.add_argument("--keep-bag", action="store_true", help="keep the bag after a passing run")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    if not (a.minutes > 0 and a.warmup >= 0):
        ap.error("--minutes must be > 0 and --warmup >= 0")
    if a.other_subscribers < 0:
        ap.error(f"--other-subscribers = {a.other_subscribers}: allowed: an integer >= 0")
    out = Path(a.out) if a.out else REPO / "recordings" / time.strftime("soak_%Y%m%d-%H%M%S")
    echo = None if a.quiet else (lambda m: print(m, flush=True))
    jp = Path(a.json_out)
    jp.parent.mkdir(parents=True, exist_ok=True)
    try:
        fig = run_soak(
            a.minutes, out, a.namespace, a.warmup, a.rss_period, a.set, echo, a.other_subscribers
        )
    except RuntimeError as err:  # a child died before the measured period, or never started
        jp.write_text(json.dumps({"passed": False, "error": str(err), "out": str(out)}, indent=1))
        print(f"soak: FAILED: {err}; logs in {out / 'logs'}", flush=True)
        return 1
    checks = evaluate(
        fig, a.max_rss_growth_mb, a.max_rss_slope, a.max_rate_error, a.max_log_delay_ms
    )
    passed = all(ok for _, ok, _ in checks)
    fig["checks"] = [{"check": n, "ok": ok, "detail": d} for n, ok, d in checks]
    fig["passed"] = passed
    fig["limits"] = {
        "max_rss_growth_mb": a.max_rss_growth_mb,
        "max_rss_slope_mb_per_min": a.max_rss_slope,
        "slope_checked": a.minutes >= 5,
        "max_rate_error": a.max_rate_error,
        "max_log_delay_ms": a.max_log_delay_ms,
    }
    fig["machine"] = {
        "node": platform.node(),
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        # the middleware settings the children inherited (a Fast DDS XML profile changes
        # the writers' heartbeat period, which decides how late a lost sample is resent)
        "middleware_env": {
            k: v
            for k, v in os.environ.items()
            if k.startswith(("RMW_", "FASTRTPS_", "FASTDDS_", "ROS_DOMAIN", "ROS_AUTOMATIC"))
        },
    }
    fig["date"] = time.strftime("%Y-%m-%d %H:%M:%S %z")
    text = summary(fig, checks)
    print(text, flush=True)
    jp.write_text(json.dumps(fig, indent=1, default=str))
    if passed and not a.keep_bag:
        shutil.rmtree(fig["bag"], ignore_errors=True)
    print(
        f"soak: {'PASSED' if passed else 'FAILED'}; report {jp}"
        + ("" if passed and not a.keep_bag else f"; bag kept in {fig['bag']}"),
        flush=True,
    )
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
