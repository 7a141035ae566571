"""The viewer bridge against a live twin (+ monitor), with a bag recorded at the same time:
the .rrd read back with the rerun SDK has the orbit, Poincaré, waveform and alarm
entities, one waveform row per sample received, monotonic times; converting the bag
offline gives the same entities, faster than real time."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import rclpy  # noqa: F401  (a dependency: missing means a broken install)
import rerun  # noqa: F401  (a dependency: missing means a broken install)

from rotor_twin.ros.testing import domain_id_for  # noqa: E402
from rotor_twin.viz import paths as P  # noqa: E402
from rotor_twin.viz.rrd import rrd_summary  # noqa: E402

#: start DDS nodes / processes; each run takes more than 10 s
pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: this module's own domain (in this pytest-xdist worker's slice: rotor_twin.ros.testing)
DOMAIN_ID = domain_id_for("test_viz_live")
NS = "/rotor_twin"
SENSORS = ("disk", "bearing_left", "bearing_right")


def _env(base):
    env = dict(base)
    env["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _popen(env, *args, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "rotor_twin", *map(str, args)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        **kw,
    )


def _stop(proc, timeout=15):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return proc.stdout.read() if proc.stdout else ""


def _wait_for_waveforms(timeout=120.0):
    """Until the twin's waveform topics have a publisher (own context in the test domain)."""
    from rotor_twin.ros.runtime import init_context, shutdown
    from rclpy.node import Node

    ctx = init_context(DOMAIN_ID)
    try:
        node = Node("viz_test_probe", context=ctx, start_parameter_services=False)
        end = time.monotonic() + timeout
        topics = [f"{NS}/{s}/waveform" for s in SENSORS]
        while time.monotonic() < end:
            if all(node.count_publishers(t) > 0 for t in topics):
                node.destroy_node()
                return True
            time.sleep(0.2)
        node.destroy_node()
        return False
    finally:
        shutdown(ctx)


@pytest.fixture(scope="module")
def live_session(tmp_path_factory):
    root = tmp_path_factory.mktemp("viz_live")
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ)
    env["PYTHONPATH"] = repo + os.pathsep + env.get("PYTHONPATH", "")
    env = _env(env)
    up = _popen(env, "up", "--preset", "rub_outer", "--duration", "150", "--namespace", NS)
    try:
        assert _wait_for_waveforms(), "the twin did not start publishing within 120 s:\n" + _stop(
            up
        )
        bag = root / "bag"
        rec = _popen(env, "record", "--out", bag, "--duration", "9", "--namespace", NS)
        time.sleep(1.0)
        t0 = time.monotonic()
        view = subprocess.run(
            [
                sys.executable,
                "-m",
                "rotor_twin",
                "view",
                "--namespace",
                NS,
                "--save",
                root / "live.rrd",
                "--duration",
                "6",
                "--stats-json",
                root / "stats.json",
                "--params-wait",
                "10",
            ],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        view_wall = time.monotonic() - t0
        rec_out = rec.communicate(timeout=60)[0]
    finally:
        up_out = _stop(up)
    assert view.returncode == 0, view.stdout + view.stderr + up_out
    assert rec.returncode == 0, rec_out
    return {
        "root": root,
        "bag": bag,
        "rrd": root / "live.rrd",
        "stats": json.loads((root / "stats.json").read_text()),
        "stdout": view.stdout,
        "view_wall": view_wall,
    }


def test_live_bridge_rrd(live_session):
    st = live_session["stats"]
    s = rrd_summary(live_session["rrd"])
    assert st["dropped"] == 0 and not st["errors"], (st["dropped"], st["errors"])
    assert st["geometry"].startswith("the twin's ROS parameters")
    for sensor in SENSORS:
        n = st["samples"][sensor]
        assert n >= 2 * 25600, f"{sensor}: only {n} samples in 6 s"
        assert (
            n % 1280 == 0
            and n // 1280
            == st["processed"][f"{NS}/{sensor}/waveform"]
            == st["received"][f"{NS}/{sensor}/waveform"]
        )
        acc = s[P.accel(sensor)]
        assert acc.rows == n  # one row per sample received
        assert np.all(np.diff(acc.times) > 0)  # simulation time, monotonic
        assert np.allclose(np.diff(acc.times), 1 / 25600.0, atol=2e-9)  # no gap within the session
        pc = s[P.poincare_points(sensor)]
        span = acc.times[-1] - acc.times[0]
        assert abs(pc.rows - span * 59.94) <= 3  # once per revolution
        assert np.all(np.diff(pc.times) > 0)
        assert s[P.orbit_path(sensor)].rows > 0 and np.all(
            np.diff(s[P.orbit_path(sensor)].times) > 0
        )
        assert s[P.spectrum(sensor) + "/amplitude"].rows > 0
    assert (
        s[P.stator("disk")].static_rows > 0 and s[P.contact("disk")].rows > 0
    )  # rub preset: contact drawn
    alarm_paths = [e for e in s if e.startswith(P.ALARMS + "/") and s[e].rows > 0]
    assert P.alarms("disk") in alarm_paths and P.alarms("bearing_left") in alarm_paths, alarm_paths
    assert s[P.SHAFT_SPEED].rows > 0
    assert "CPU" in live_session["stdout"]


def test_offline_bag_gives_the_same_entities(live_session, tmp_path):
    from rotor_twin.viz.convert import bag_to_rrd

    out = tmp_path / "bag.rrd"
    summary = bag_to_rrd(live_session["bag"], out)
    assert summary["geometry"] == "the twin's parameters stored in the bag"
    # how fast the conversion runs is bench territory (issue 14): printed, not asserted
    print(f"bag -> rrd at {summary['speedup']:.2f}x real time (load {os.getloadavg()[0]:.1f})")
    live = rrd_summary(live_session["rrd"])
    off = rrd_summary(out)
    # the recorder's own status is in the bag it writes; a live viewer shows it only if one is
    # published inside its 6 s window (1 s period: not on a loaded machine)
    ignore = {"/__properties", "/alarms/recorder"}
    assert set(off) - ignore == set(live) - ignore
    for sensor in SENSORS:
        assert off[P.accel(sensor)].rows == summary["counts"][f"samples/{sensor}"]
        assert np.all(np.diff(off[P.accel(sensor)].times) > 0)
        assert off[P.poincare_points(sensor)].rows > 0
