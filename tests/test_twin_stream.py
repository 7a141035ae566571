"""The twin as a separate process, seen by independent subscribers: `--duration` counts
stream time, IMU and JointState are paced (a sensor-data QoS subscriber keeps up), REP 145
gravity, and a live rub injection on a warm twin does not stall the stream."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

from rotor_twin import contract as C
from rotor_twin.ros.testing import Probe, domain_id_for, ros_env, wait_for

NS = "/stream_test"


def _twin(dom: int, *args: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "rotor_twin", "twin", "--namespace", NS, *args]
    return subprocess.Popen(
        cmd, env=ros_env(dom), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _final_status(probe: Probe, ns: str):
    from rotor_twin.ros.client import DiagnosticsWatcher

    return DiagnosticsWatcher(probe.node, ns)


@pytest.mark.ros
def test_duration_is_stream_time_every_sample_published_contiguous(request):
    """`--duration 3`: exactly 3 s * fs samples per sensor, contiguous from t = 0, all
    received by a subscriber started before the twin, and the final status says so."""
    from sensor_msgs.msg import PointCloud2

    from rotor_twin.contract.pointcloud import decode

    dom = domain_id_for(request.node.name)
    probe = Probe(dom)
    got: dict[str, list] = {s: [] for s in C.SENSORS}
    lock = threading.Lock()

    def on(msg, s):
        t = decode(msg, copy=True)["t"]
        with lock:
            got[s].append(t)

    for s in C.SENSORS:
        probe.node.create_subscription(
            PointCloud2,
            C.waveform_topic(NS, s),
            lambda m, s=s: on(m, s),
            C.WAVEFORM_QOS.profile(),
        )
    diag = _final_status(probe, NS)
    # discovery of a new participant can take seconds on a busy machine: the twin is told
    # to wait for the one subscriber this test starts (samples published before it is
    # matched would reach nobody: volatile durability)
    p = _twin(dom, "--preset", "healthy", "--duration", "3", "--start-subscribers", "1")
    try:
        _, err = p.communicate(timeout=240)
        assert p.returncode == 0, err[-2000:]
        name = C.twin_status_name(NS)
        assert wait_for(
            lambda: (diag.latest.get(name) or {}).get("values", {}).get("state") == "stopped", 10
        ), "no final status"
        vals = diag.latest[name]["values"]
        fs = 25600.0
        for s in C.SENSORS:
            assert int(vals[f"samples_{s}"]) == 3 * 25600
            assert wait_for(lambda s=s: sum(map(len, got[s])) >= 3 * 25600, 10), s
            with lock:
                t = np.concatenate(got[s])
            assert t.size == 3 * 25600, (s, t.size)
            assert np.allclose(np.diff(t), 1 / fs, rtol=0, atol=1e-9), f"{s}: not contiguous"
            assert abs(t[0] - t.round(9)[0]) < 1e-12
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        probe.close()


_SUBSCRIBER = textwrap.dedent(
    """
    import json, sys, time
    import rclpy
    from rclpy.context import Context
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu, JointState
    ns, seconds = sys.argv[1], float(sys.argv[2])
    ctx = Context(); rclpy.init(context=ctx)
    node = rclpy.create_node("sensor_qos_probe", context=ctx, start_parameter_services=False)
    stamps = {"imu": [], "js": []}
    acc = []
    def st(m): return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    def on_imu(m):
        stamps["imu"].append(st(m)); acc.append((m.linear_acceleration.x, m.linear_acceleration.y,
                                                 m.linear_acceleration.z))
    node.create_subscription(Imu, ns + "/bearing_left/imu", on_imu, qos_profile_sensor_data)
    node.create_subscription(JointState, ns + "/shaft/joint_states",
                             lambda m: stamps["js"].append(st(m)), qos_profile_sensor_data)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx); ex.add_node(node)
    print("ready", flush=True)
    while not stamps["imu"]:
        ex.spin_once(timeout_sec=0.1)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    print(json.dumps({"stamps": stamps, "acc": acc[-50:]}), flush=True)
    """
)


@pytest.mark.ros
@pytest.mark.slow
def test_imu_and_joint_states_reach_a_sensor_data_qos_subscriber(request):
    """qos_profile_sensor_data (best effort, depth 5), in its own process, over 10 s: >= 98 %
    of the 250 Hz IMU and of the 100 Hz JointState; IMU at rest reads +g on y (REP 145)."""
    dom = domain_id_for(request.node.name)
    sub = subprocess.Popen(
        [sys.executable, "-c", _SUBSCRIBER, NS, "10"],
        env=ros_env(dom),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert sub.stdout.readline().strip() == "ready"
    p = _twin(dom, "--preset", "healthy", "--duration", "30")
    try:
        out, err = sub.communicate(timeout=240)
        assert sub.returncode == 0, err[-2000:]
        res = json.loads(out.strip().splitlines()[-1])
        for kind, rate in (("imu", 250.0), ("js", 100.0)):
            st = np.array(res["stamps"][kind])
            expected = round((st[-1] - st[0]) * rate) + 1
            assert expected >= 9.0 * rate, (kind, expected)
            assert len(np.unique(st)) / expected >= 0.98, (kind, len(st), expected)
        acc = np.array(res["acc"])
        assert abs(acc[:, 1].mean() - 9.81) < 1.0 and abs(acc[:, 0].mean()) < 1.0
        assert np.all(acc[:, 2] == 0.0)
    finally:
        for q in (p, sub):
            if q.poll() is None:
                q.kill()
                q.wait()


@pytest.mark.ros
@pytest.mark.slow
def test_live_rub_injection_keeps_block_gaps_under_1_s(request):
    """A warm twin (cache filled by earlier runs): setting rub.enabled=true live does not
    stall the stream (largest wall-clock gap between received blocks <= 1 s, generous)."""
    from sensor_msgs.msg import PointCloud2

    from rotor_twin.ros.client import TwinClient

    dom = domain_id_for(request.node.name)
    probe = Probe(dom)
    times: list[float] = []
    probe.node.create_subscription(
        PointCloud2,
        C.waveform_topic(NS, "disk"),
        lambda _m: times.append(time.monotonic()),
        C.WAVEFORM_QOS.profile(),
    )
    p = _twin(dom, "--preset", "healthy", "--duration", "40")
    try:
        assert wait_for(lambda: len(times) >= 40, 180.0), "no stream"
        t_inj = time.monotonic()
        assert TwinClient(probe.node, None, NS).set({"rub.enabled": True}, timeout=30.0)[0][2]
        assert wait_for(lambda: times[-1] > t_inj + 5.0, 30.0)
        ts = np.array([t for t in times if t >= t_inj - 2.0])
        assert ts.size > 50
        assert np.max(np.diff(ts)) <= 1.0, f"largest gap {np.max(np.diff(ts)):.3f} s"
    finally:
        if p.poll() is None:
            p.terminate()
            p.wait(30)
        probe.close()


@pytest.mark.ros
def test_imu_and_joint_states_are_sent_only_while_someone_subscribes(request):
    """Nobody subscribes: the twin sends no IMU nor JointState (its status counts 0 of
    each: no pacing wake-ups for nobody). A subscriber that comes gets the 250 Hz IMU
    contiguously from its first message; once it leaves, the count stops growing."""
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu

    dom = domain_id_for(request.node.name)
    probe = Probe(dom)
    diag = _final_status(probe, NS)
    p = _twin(dom, "--preset", "healthy", "--duration", "60")

    def counts() -> tuple[int, int] | None:
        st = diag.twin()
        if not st or st["values"].get("state") != "running":
            return None
        v = st["values"]
        return int(v["imu_messages"]), int(v["joint_state_messages"])

    try:
        assert wait_for(lambda: counts() == (0, 0) and _blocks(diag) >= 40, 120.0), diag.twin()
        stamps: list[int] = []
        sub = probe.node.create_subscription(
            Imu,
            NS + "/disk/imu",
            lambda m: stamps.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec),
            qos_profile_sensor_data,
        )
        assert wait_for(lambda: len(stamps) >= 500, 60.0), len(stamps)
        st = np.unique(np.array(stamps[:500]))
        expected = round((st[-1] - st[0]) * 250e-9) + 1
        assert st.size / expected >= 0.9, (st.size, expected)  # (best effort: a loaded probe)
        assert np.all(np.diff(st) >= 3_900_000)  # 250 Hz instants (4 ms), none repeated
        assert wait_for(lambda: (counts() or (0, 0))[0] >= 3 * 400, 30.0), diag.twin()
        probe.node.destroy_subscription(sub)
        time.sleep(2.5)  # the twin's next blocks see no subscriber
        c1 = counts()
        time.sleep(2.5)
        c2 = counts()
        assert c1 is not None and c2 is not None and c2[0] == c1[0], (c1, c2)
    finally:
        if p.poll() is None:
            p.terminate()
            p.wait(30)
        probe.close()


def _blocks(diag) -> int:
    st = diag.twin()
    return int(st["values"].get("blocks", 0)) if st else 0
