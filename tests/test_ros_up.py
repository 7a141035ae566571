"""Two processes: `rotor-twin up` in a subprocess; this test's own rclpy node subscribes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from rotor_twin import contract as C
from rotor_twin.ros.testing import Probe, domain_id_for, ros_env, wait_for

#: start DDS nodes / processes; each run takes more than 10 s
pytestmark = [pytest.mark.ros, pytest.mark.slow]

NS = "/up_test"
FS = 25600.0


class Streams:
    def __init__(self, probe):
        from sensor_msgs.msg import PointCloud2

        from rotor_twin.contract.pointcloud import decode

        self.lock = threading.Lock()
        self.rx = {s: [] for s in C.SENSORS}
        self.msgs = {}
        self._decode = decode
        self.subs = [
            probe.node.create_subscription(
                PointCloud2,
                C.waveform_topic(NS, s),
                lambda m, s=s: self._on(s, m),
                C.WAVEFORM_QOS.profile(),
            )
            for s in C.SENSORS
        ]

    def _on(self, sensor, msg):
        now = time.monotonic()
        d = self._decode(msg)
        with self.lock:
            self.rx[sensor].append((now, int(np.rint(d["t"][0] * FS)), int(msg.width)))
            self.msgs[sensor] = msg

    def count(self, sensor="disk"):
        with self.lock:
            return len(self.rx[sensor])

    def get(self, sensor):
        with self.lock:
            return list(self.rx[sensor])


@pytest.fixture(scope="module")
def up():
    from rotor_twin.ros.client import DiagnosticsWatcher, TwinClient

    dom = domain_id_for("test_ros_up")
    env = ros_env(dom)
    proc = subprocess.Popen(
        [sys.executable, "-m", "rotor_twin", "up", "--namespace", NS, "--duration", "300"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=env,
        text=True,
    )
    lines = []
    threading.Thread(target=lambda: [lines.append(x) for x in proc.stdout], daemon=True).start()
    probe = Probe(dom)
    streams = Streams(probe)
    diag = DiagnosticsWatcher(probe.node, NS)
    small = _imu_and_joint_states(probe.node)
    try:
        ok = wait_for(lambda: all(streams.count(s) >= 2 for s in C.SENSORS), 60.0)
        assert ok, "no waveforms from `rotor-twin up`:\n" + "".join(lines[-30:])
        yield {
            "proc": proc,
            "env": env,
            "streams": streams,
            "diag": diag,
            "lines": lines,
            "small": small,
            "probe": probe,
            "client": TwinClient(probe.node, None, NS),
        }
    finally:
        probe.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()


def test_waveforms_full_rate_no_gap_fields_by_name(up):
    st = up["streams"]
    time.sleep(1.0)  # let start-up transients pass
    start = {s: st.count(s) for s in C.SENSORS}
    time.sleep(10.5)
    for s in C.SENSORS:
        rx = st.get(s)[start[s] :]
        k = np.array([r[1] for r in rx])
        n = np.array([r[2] for r in rx])
        assert np.all(k[1:] == k[:-1] + n[:-1]), f"{s}: gap in t"
        wall = np.array([r[0] for r in rx])
        cum = np.cumsum(n)
        assert wall[-1] - wall[0] > 9.5
        # samples per second of wall time over ~200 blocks; Theil-Sen, so that a late block
        # (a scheduling hiccup of this shared machine, caught up by the twin) does not tilt it
        from scipy.stats import theilslopes

        rate = theilslopes(cum, wall - wall[0])[0]
        twin = up["diag"].twin() or {}
        # a generous bound (any machine, even at load 5): the tight figure is bench_ros's
        assert abs(rate / FS - 1) < 0.3, (
            f"{s}: effective rate {rate:.1f} Hz; twin: {twin.get('values')}; load {os.getloadavg()}"
        )
        msg = st.msgs[s]
        names = [f.name for f in msg.fields]
        assert names == [f.name for f in C.waveform_fields(s)]
        assert msg.height == 1 and msg.is_dense and msg.header.frame_id == C.frame_id(NS, s)
        from rotor_twin.contract.pointcloud import decode

        d = decode(msg)
        for f in C.waveform_fields(s):
            assert d[f.name].dtype == np.float64 and np.all(np.isfinite(d[f.name]))
        assert np.allclose(np.diff(d["t"]), 1 / FS, rtol=1e-6)


def _wait_level(diag, sensor, fault, levels, timeout):
    name = C.monitor_status_name(NS, sensor, fault)
    ok = wait_for(lambda: (diag.latest.get(name) or {}).get("level") in levels, timeout)
    return ok, diag.latest.get(name)


def test_injected_inner_race_defect_raises_error_within_5_s_and_bad_value_is_refused(up):
    diag, client, st = up["diag"], up["client"], up["streams"]
    name = C.monitor_status_name(NS, "bearing_left", "inner_race")
    assert wait_for(lambda: (diag.latest.get(name) or {}).get("values", {}).get("t_s"), 30.0), (
        "the monitor never evaluated:\n" + "".join(up["lines"][-30:])
    )
    assert diag.latest[name]["level"] == "OK"

    # an invalid value through the CLI: refused with a reason, exit 2, the stream goes on
    env = dict(up["env"])
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "rotor_twin",
            "inject",
            "--namespace",
            NS,
            "inner_defect.width_m=-0.001",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert r.returncode == 2, r.stdout + r.stderr
    assert "refused: inner_defect.width_m = -0.001: allowed" in r.stdout
    n = st.count()
    assert wait_for(lambda: st.count() >= n + 10, 5.0), "the stream stopped after a refused value"

    t_set = time.monotonic()
    res = client.set({"inner_defect.enabled": True})
    t_acc = time.monotonic()
    assert res[0][2], res
    ok, s = _wait_level(diag, "bearing_left", "inner_race", ("ERROR",), 5.0 - (t_acc - t_set))
    latency = time.monotonic() - t_set
    assert ok, f"bearing_left/inner_race not ERROR within 5 s of the injection: {s}"
    assert float(s["values"]["score"]) >= float(s["values"]["threshold_error"])
    print(f"alarm latency {latency:.2f} s")
    other = diag.latest[C.monitor_status_name(NS, "bearing_right", "inner_race")]
    assert other["level"] == "OK"


def test_status_cli_prints_twin_and_monitor(up):
    r = subprocess.run(
        [sys.executable, "-m", "rotor_twin", "status", "--namespace", NS],
        capture_output=True,
        text=True,
        env=up["env"],
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert (
        f"{NS}/twin: simulator" in r.stdout and f"{NS}/monitor: bearing_left/inner_race" in r.stdout
    )
    assert "real-time factor" in r.stdout
    assert f"{NS}/monitor: stream" in r.stdout


def test_monitor_stream_has_no_gaps_and_up_logs_are_prefixed(up):
    s = up["diag"].latest[C.stream_status_name(NS)]
    assert s["values"]["gaps"] == "0" and s["values"]["state"] == "monitoring", s
    assert s["values"]["bearing"].startswith("twin:")
    fault = up["diag"].latest[C.monitor_status_name(NS, "bearing_left", "inner_race")]
    assert fault["hardware_id"] == f"{NS}/bearing_left"  # unique per rig
    lines = up["lines"]
    assert any(x.startswith("[twin] ") for x in lines) and any(
        x.startswith("[monitor] ") for x in lines
    )


def test_a_second_up_in_the_same_namespace_is_refused(up):
    r = subprocess.run(
        [sys.executable, "-m", "rotor_twin", "up", "--namespace", NS, "--duration", "30"],
        capture_output=True,
        text=True,
        env=up["env"],
        timeout=180,
    )
    # both children detect their running counterparts; whichever exits first is the one named,
    # with its reason, as a refused input (exit 2)
    assert r.returncode == 2 and "already publishing" in r.stdout, r.stdout + r.stderr
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        ("rotor-twin: error: twin: ", "rotor-twin: error: monitor: ")
    ), r.stderr
    s = up["diag"].latest[C.stream_status_name(NS)]
    assert s["values"]["restarts"] == "0" and s["values"]["gaps"] == "0", (
        "the running twin was disturbed"
    )


def _stamp_s(m) -> float:  # noqa: ANN001 (a message with a header, or its CDR bytes)
    if isinstance(m, bytes):  # little-endian CDR: 4-byte encapsulation, then the stamp
        import struct

        sec, nsec = struct.unpack_from("<iI", m, 4)
        return sec + nsec * 1e-9
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def _imu_and_joint_states(node):
    """Reliable subscriptions to the left bearing's IMU and the joint states, for
    :func:`test_imu_and_joint_states`: ``{"imu": [(receive time, CDR bytes)], "js": [...]}``."""
    from sensor_msgs.msg import Imu, JointState

    small = {"imu": [], "js": [], "subs": []}
    small["subs"] = [
        node.create_subscription(
            Imu,
            C.imu_topic(NS, "bearing_left"),
            lambda m: small["imu"].append((time.monotonic(), bytes(m))),
            C.IMU_QOS.profile(),  # reliable: nothing may be lost
            raw=True,  # 250 a second: the test process only reads the stamps (cheap under load)
        ),
        node.create_subscription(
            JointState,
            C.joint_states_topic(NS),
            lambda m: small["js"].append((time.monotonic(), m)),
            C.JOINT_STATES_QOS.profile(),
        ),
    ]
    return small


def test_imu_and_joint_states(up):
    """Nothing lost over 10 s of stream: every IMU (250 Hz) and joint-state (100 Hz) sample
    stamped in a 10 s window arrives, on reliable subscriptions made for this test (by the
    module's fixture, so that the window runs while the tests before this one do), and the
    window's last one arrives within 30 s of it (a loaded test process may lag behind; the
    rate a sensor-data subscriber gets, >= 99.5 %, is bench_ros's figure)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Imu

    small = up["small"]
    try:
        assert wait_for(lambda: len(small["imu"]) > 0 and len(small["js"]) > 0, 15.0)
        # the window starts 0.5 s after the first sample of both (a window of the running
        # stream, not of the subscriptions' matching); it ran while the tests above did
        s0 = max(_stamp_s(small["imu"][0][1]), _stamp_s(small["js"][0][1])) + 0.5
        s1 = s0 + 10.0
        done = wait_for(
            lambda: _stamp_s(small["imu"][-1][1]) >= s1 and _stamp_s(small["js"][-1][1]) >= s1,
            40.0,
        )
    finally:
        for sub in small["subs"]:
            up["probe"].node.destroy_subscription(sub)
    assert done, f"the 10 s window did not arrive within 30 s after it; load {os.getloadavg()}"
    imu = [x for x in list(small["imu"]) if s0 <= _stamp_s(x[1]) < s1]
    js = [x for x in list(small["js"]) if s0 <= _stamp_s(x[1]) < s1]
    assert abs(len(imu) - 2500) <= 1 and abs(len(js) - 1000) <= 1, (len(imu), len(js))
    st = [_stamp_s(m) for _, m in imu]
    assert np.allclose(np.diff(st), 1 / 250.0, atol=2e-6), "IMU samples must be at t = m / 250 Hz"
    imu = [(t, deserialize_message(raw, Imu)) for t, raw in imu]
    m = imu[-1][1]
    assert m.orientation_covariance[0] == -1.0 and m.angular_velocity_covariance[0] == -1.0
    assert m.header.frame_id == C.frame_id(NS, "bearing_left") and m.linear_acceleration.z == 0.0
    ay = np.array([x.linear_acceleration.y for _, x in imu])
    assert 0 < np.std(ay) < 100.0
    j = js[-1][1]
    assert list(j.name) == [C.SHAFT_JOINT] and abs(j.velocity[0] - 2 * np.pi * 59.94) < 1e-6
    pos = np.array([x.position[0] for _, x in js])
    assert np.all(np.diff(pos) > 0)
