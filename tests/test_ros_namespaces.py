"""Two twins (two processes) in different namespaces on one domain do not interfere."""

from __future__ import annotations

import pytest

import signal
import subprocess
import sys
import threading
import time

import numpy as np

from rotor_twin import contract as C
from rotor_twin.ros.testing import Probe, domain_id_for, ros_env, wait_for

#: start DDS nodes / processes; each run takes more than 10 s
pytestmark = [pytest.mark.ros, pytest.mark.slow]

NSS = ("/rig_a", "/rig_b")


def test_two_twins_in_two_namespaces(request):
    from sensor_msgs.msg import PointCloud2

    from rotor_twin.ros.client import DiagnosticsWatcher, TwinClient
    from rotor_twin.contract.pointcloud import decode

    dom = domain_id_for(request.node.name)
    env = ros_env(dom)
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "rotor_twin",
                "twin",
                "--namespace",
                ns,
                "--duration",
                "60",
                "--set",
                f"speed_hz={hz}",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.STDOUT,
            env=env,
        )
        for ns, hz in zip(NSS, (50, 40), strict=True)
    ]
    probe = Probe(dom)
    rx = {ns: [] for ns in NSS}
    lock = threading.Lock()

    def on(ns, msg):
        d = decode(msg)
        with lock:
            rx[ns].append(
                (
                    msg.header.frame_id,
                    float(d["t"][0]),
                    float(d["t"][-1]),
                    float(np.mean(np.diff(d["shaft_angle"]))) * 25600 / (2 * np.pi),
                )
            )

    try:
        subs = [  # noqa: F841 (kept alive while the test runs)
            probe.node.create_subscription(
                PointCloud2,
                C.waveform_topic(ns, "disk"),
                lambda m, ns=ns: on(ns, m),
                C.WAVEFORM_QOS.profile(),
            )
            for ns in NSS
        ]
        diag = DiagnosticsWatcher(probe.node)
        clients = {ns: TwinClient(probe.node, None, ns) for ns in NSS}
        assert wait_for(lambda: all(len(rx[ns]) > 5 for ns in NSS), 60.0), "twins did not start"
        with lock:
            for ns, hz in zip(NSS, (50.0, 40.0), strict=True):
                assert {r[0] for r in rx[ns]} == {C.frame_id(ns, "disk")}
                assert all(abs(r[3] - hz) < 1e-6 for r in rx[ns]), f"{ns} got the other twin's data"
        # inject into a only
        assert clients["/rig_a"].set({"inner_defect.enabled": True, "speed_hz": 45.0})[0][2]
        assert clients["/rig_b"].get(["inner_defect.enabled", "speed_hz"]) == {
            "inner_defect.enabled": False,
            "speed_hz": 40.0,
        }
        assert wait_for(lambda: abs(rx["/rig_a"][-1][3] - 45.0) < 1e-6, 5.0)
        # reset a only: its t restarts, b's goes on
        t_b = rx["/rig_b"][-1][2]
        ok, _ = clients["/rig_a"].reset()
        assert ok
        n_a = len(rx["/rig_a"])
        assert wait_for(lambda: len(rx["/rig_a"]) > n_a + 2, 5.0)
        time.sleep(0.3)
        with lock:
            assert any(r[1] == 0.0 for r in rx["/rig_a"][n_a - 2 :])
            after = [r for r in rx["/rig_b"] if r[1] > t_b - 1e-9]
            assert after and all(r[1] > 0.0 for r in after) and after[-1][2] > t_b
            assert all(abs(r[3] - 40.0) < 1e-6 for r in rx["/rig_b"])

        # each twin has its own diagnostics status
        def faults(ns: str) -> str | None:
            return (diag.latest.get(C.twin_status_name(ns)) or {}).get("values", {}).get("faults")

        assert wait_for(lambda: faults("/rig_a") == "inner_defect", 5.0), diag.latest
        # each status comes at 1 Hz: b's may not have arrived yet on a loaded machine
        assert wait_for(lambda: faults("/rig_b") is not None, 5.0), diag.latest
        assert faults("/rig_b") == "none"
    finally:
        probe.close()
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
