"""A stalled subscriber does not slow the twin or stop the recorder.

Three extra nodes (this process, one executor thread each) subscribe to the three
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

from rotor_twin import contract as C
from rotor_twin.ros.testing import Probe, domain_id_for, ros_env, wait_for

SOAK = Path(__file__).resolve().parents[1] / "scripts" / "soak.py"
SLEEP_S = 2.0
FS = 25600.0


class Stalled:
    """Subscribes to the waveforms with ``reliability``; sleeps SLEEP_S in each callback."""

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

    def close(self):
        self.halt.set()
        self.probe.close()


def test_stalled_subscribers_do_not_slow_the_twin_or_stop_the_recorder(tmp_path, request):
    dom = domain_id_for(request.node.name)
    env = ros_env(dom)
    # ROTOR_TWIN_SOAK_MINUTES=10 makes this the 10-minute soak of docs/reliability.md
    minutes = float(os.environ.get("ROTOR_TWIN_SOAK_MINUTES", "0.3"))
    stalled = [Stalled(dom, "/rotor_twin", r) for r in ("reliable", "best_effort", "keep_all")]
    js = tmp_path / "soak.json"
    proc = subprocess.Popen(
        [
            sys.executable,
            str(SOAK),
            "--minutes",
            str(minutes),
            "--warmup",
            "2",
            "--out",
            str(tmp_path / "soak"),
            "--json-out",
            str(js),
            "--max-log-delay-ms",
            "3000",  # generous, as in tests/test_soak.py
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    try:
        assert wait_for(lambda: all(s.matched() for s in stalled) or proc.poll() is not None, 90.0)
        assert all(s.matched() for s in stalled), "the stalled subscribers never matched the twin"
        out, _ = proc.communicate(timeout=240 + 90 * minutes)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        calls = {s.reliability: s.callbacks() for s in stalled}
        gaps = {s.reliability: s.gaps() for s in stalled}
        for s in stalled:
            s.close()
    rep = json.loads(js.read_text())
    failed = [c for c in rep["checks"] if not c["ok"]]
    # the bag holds every published sample, t contiguous, the received rate is fs (within 0.1 %),
    # the monitor saw no gap and dropped nothing, the recorder dropped / lost nothing and
    # logged every message within 3 s of its header stamp (p99, per topic)
    assert proc.returncode == 0 and not failed, f"{failed}\n{out}"
    fv = rep["twin_final"]["values"]
    hist = [v for _, v in rep["twin_history"] if v.get("state") == "running"]
    late = float(fv["max_lateness_s"])
    # a publish blocked by a stalled reader would make blocks seconds late and pile them up
    assert late < 0.25, f"worst lateness {late} s; overruns {fv['overruns']}"
    assert max(int(v["publish_queue"]) for v in hist) <= 2, [v["publish_queue"] for v in hist]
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
