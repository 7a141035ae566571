"""A stalled subscriber does not slow the twin or stop the recorder.

Three extra nodes (in a child process, one executor thread each; the child ends with
os._exit, so a Fast DDS teardown deadlock of its participants cannot hang the test,
eProsima/Fast-DDS#6502) subscribe to the three
waveforms -- reliable keep-last 100 like the contract's, best effort, and reliable keep-all
(which never lets a sample go, so it could only hold the twin up if anything could) -- and
sleep 2 s in every callback, while ``scripts/soak.py`` runs twin + monitor + recorder
(``rotor-twin up --record``'s processes) and checks afterwards that the bag holds every
sample the twin published with a contiguous ``t``, that the twin kept real time, that the
monitor and the recorder report no gap (and would report one: see tests/test_soak.py), and
that the recorder logged every message within 3 s of its header stamp at p99 (it once fell
seconds behind on the 250 Hz IMU bursts here and lost thousands of them).  The stalled
keep-last readers themselves lose blocks, and ``t`` shows where (as msgs_docs/topics.md
says); the keep-all one keeps them all, in its own memory.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np

from test_soak import run_soak, soak

from rotor_twin import contract as C
from rotor_twin.ros.testing import Probe, domain_id_for, wait_for

SLEEP_S = 2.0
FS = 25600.0


class Stalled:
    """Subscribes to the waveforms with ``reliability``; sleeps SLEEP_S in each callback.
    (Runs in the child process of :class:`StalledProcess`.)"""

    def __init__(self, domain, ns, reliability):
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import PointCloud2

        from rotor_twin.contract.pointcloud import decode

        self.probe = Probe(domain, f"stalled_{reliability}")
        self.reliability = reliability
        self.lock = threading.Lock()
        self.rx = {s: [] for s in C.SENSORS}
        self.halt = threading.Event()
        self._decode = decode
        if reliability == "keep_all":  # reliable, unlimited history: never lets a sample go
            qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        else:
            qos = C.WAVEFORM_QOS.profile(reliability)
        self.subs = [
            self.probe.node.create_subscription(
                PointCloud2, C.waveform_topic(ns, s), lambda m, s=s: self._on(s, m), qos
            )
            for s in C.SENSORS
        ]

    def _on(self, sensor, msg):
        t = self._decode(msg)["t"]
        with self.lock:
            self.rx[sensor].append((int(np.rint(t[0] * FS)), int(t.shape[0])))
        self.halt.wait(SLEEP_S)  # the stall (cut short only when the test ends)

    def matched(self):
        return all(s.get_publisher_count() > 0 for s in self.subs)

    def callbacks(self):
        with self.lock:
            return sum(len(v) for v in self.rx.values())

    def gaps(self):
        """Per sensor: how many times consecutive received blocks are not contiguous."""
        with self.lock:
            return {
                s: sum(a + n != b for (a, n), (b, _) in zip(v, v[1:], strict=False))
                for s, v in self.rx.items()
            }


RELIABILITIES = ("reliable", "best_effort", "keep_all")


def _child(domain: int, ns: str) -> None:
    """The child process: the three stalled subscribers; prints ``ready``, then ``matched
    {...}`` (once all matched, or after 90 s), and on ``stop`` from stdin ``result {...}``,
    then ends with os._exit: its participants are never destroyed. Several Fast DDS
    participants in one process can deadlock on teardown (eProsima/Fast-DDS#6502: the
    receive and event threads on the PDP mutex); here that cannot hang the test."""
    stalled = [Stalled(domain, ns, r) for r in RELIABILITIES]
    print("ready", flush=True)

    def report_matched() -> None:
        wait_for(lambda: all(s.matched() for s in stalled), 90.0)
        print("matched " + json.dumps({s.reliability: s.matched() for s in stalled}), flush=True)

    threading.Thread(target=report_matched, daemon=True).start()
    sys.stdin.readline()  # "stop" (or EOF: the test is gone)
    calls = {s.reliability: s.callbacks() for s in stalled}
    gaps = {s.reliability: s.gaps() for s in stalled}
    for s in stalled:
        s.halt.set()
    print("result " + json.dumps({"calls": calls, "gaps": gaps}), flush=True)
    os._exit(0)


class StalledProcess:
    """The stalled subscribers in a child process (:func:`_child`): ``matched()`` and, after
    ``stop()``, ``calls`` and ``gaps``, as the in-process Stalled objects gave them."""

    def __init__(self, domain: int, ns: str) -> None:
        from rotor_twin.ros.testing import ros_env

        code = f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
        code += "from test_stalled_subscriber import _child; _child(int(sys.argv[1]), sys.argv[2])"
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code, str(domain), ns],
            env=ros_env(domain),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        if not wait_for(lambda: "ready" in self.lines or self.proc.poll() is not None, 120.0):
            raise AssertionError("the stalled subscribers' process did not start")
        assert "ready" in self.lines, self.lines

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.strip())

    def _json(self, tag: str) -> dict | None:
        got = [x for x in self.lines if x.startswith(tag + " ")]
        return json.loads(got[-1][len(tag) + 1 :]) if got else None

    def matched(self) -> dict | None:
        return self._json("matched")

    def stop(self) -> dict:
        """Ask for the counts, then end the child (killed if it does not end by itself)."""
        try:
            assert self.proc.stdin is not None
            self.proc.stdin.write("stop\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            pass
        wait_for(lambda: self._json("result") is not None or self.proc.poll() is not None, 30.0)
        if self.proc.poll() is None:
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self._json("result") or {}


def test_stalled_subscribers_do_not_slow_the_twin_or_stop_the_recorder(tmp_path, request):
    """The short soak (scripts/soak.py: twin + monitor + recorder, 30 s measured, every check
    of the 10-minute run) with the three stalled subscribers beside it: the soak's checks
    pass, the bag holds every sample the twin says it published, the twin kept its schedule,
    and the stall was real."""
    dom = domain_id_for(request.node.name)
    # ROTOR_TWIN_SOAK_MINUTES=10 makes this the 10-minute soak of docs/reliability.md
    minutes = float(os.environ.get("ROTOR_TWIN_SOAK_MINUTES", "0.5"))
    stalled = StalledProcess(dom, "/rotor_twin")
    got: dict = {}
    run = threading.Thread(
        target=lambda: got.update(
            soak=run_soak(
                tmp_path,
                request,
                # the stalled subscribers exist before the twin: without this it counted
                # them as its recorder and monitor and started before the recorder matched
                # (a bag without its first 1.55 s once, stressed fresh clone)
                "--other-subscribers",
                str(len(RELIABILITIES)),
                minutes=minutes,
                warmup=2.0,
                timeout=240 + 90 * minutes,
                domain=dom,
            )
        ),
        daemon=True,
    )
    try:
        run.start()
        # matched while the soak runs (they stall from the twin's first blocks or soon after)
        wait_for(lambda: stalled.matched() is not None or not run.is_alive(), 120.0)
        matched = stalled.matched() or {}
        run.join(300 + 90 * minutes)
    finally:
        res = stalled.stop()
    calls, gaps = res.get("calls", {}), res.get("gaps", {})
    assert calls, f"no counts from the stalled subscribers' process: {stalled.lines[-5:]}"
    assert matched and all(matched.values()), (
        f"the stalled subscribers never matched the twin: {matched}"
    )
    assert "soak" in got, "the soak did not finish (or raised: see above)"
    rc, rep, text = got["soak"]
    assert rep is not None, text
    failed = [c for c in rep["checks"] if not c["ok"]]
    # the bag holds every published sample, t contiguous, the received rate is fs (within 0.1 %),
    # the monitor saw no gap and dropped nothing, the recorder dropped / lost nothing and
    # logged every message within 3 s of its header stamp (p99, per topic), RSS flat
    assert rc == 0 and not failed, f"{failed}\n{text}"
    assert {c["check"] for c in rep["checks"]} >= {
        "recorder: nothing dropped or lost",
        "recorder: log time - header stamp in time",
        "twin: RSS flat",
        "monitor: RSS flat",
        "recorder: RSS flat",
    }
    assert all(rep["rss"][p]["samples"] >= 10 for p in soak.PROCS)
    assert not Path(rep["bag"]).exists(), "a passing run deletes its bag"
    fv = rep["twin_final"]["values"]
    for s in C.SENSORS:
        w = rep["bag_waveforms"][s]
        assert w["samples"] == int(fv[f"samples_{s}"]) >= FS * minutes * 60, (s, w, fv)
    hist = [v for _, v in rep["twin_history"] if v.get("state") == "running"]
    late = float(fv["max_lateness_s"])
    # a publish blocked by a stalled reader would make blocks SLEEP_S (2 s) late per stalled
    # callback and pile them up (40 blocks per stall): bounds below that which a loaded
    # machine meets (at load 11-12: 0.46 s, a queue of 10 blocks at the start; the quiet
    # machine's figures, < 0.25 s and <= 2, are the soak's report)
    assert late < 0.75 * SLEEP_S, f"worst lateness {late} s; overruns {fv['overruns']}"
    queue = [int(v["publish_queue"]) for v in hist]
    assert max(queue) <= 20, queue
    print(
        f"twin: overruns {fv['overruns']}, max lateness {late} s, real-time factors "
        f"{[v['real_time_factor'] for v in hist]}; stalled callbacks {calls}, gaps they saw {gaps}"
    )
    # the stall was real, and the stalled keep-last readers see their losses in t
    measured = minutes * 60
    for rel in ("reliable", "best_effort", "keep_all"):
        assert calls[rel] >= 0.6 * measured / SLEEP_S, (rel, calls[rel])
        assert calls[rel] < 2 * (measured + 30) / SLEEP_S, (rel, calls[rel])
    for rel in ("reliable", "best_effort"):
        assert sum(gaps[rel].values()) >= 1, (rel, gaps[rel])
