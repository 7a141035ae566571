"""`rotor-twin up` with `--ros-args` (namespace, -p, params file routed to the right child),
`--duration` in stream time (the recorder holds all of it), and the monitor's per-rig
hardware_id."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

from rotor_twin import contract as C
from rotor_twin.ros.testing import Probe, domain_id_for, ros_env, wait_for

FS = 25600.0


def _up(dom: int, *args: str) -> tuple[subprocess.Popen, list[str]]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "rotor_twin", "up", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=ros_env(dom),
        text=True,
    )
    lines: list[str] = []
    threading.Thread(target=lambda: [lines.append(x) for x in proc.stdout], daemon=True).start()
    return proc, lines


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _rig2_speed_and_ids(request, *ros_args: str) -> dict:
    """`up --preset healthy --ros-args ROS_ARGS` streaming on /rig2: what a ROS user reads
    back (the twin's speed_hz via /rig2/twin/get_parameters, the monitor's hardware_id and
    window_s, the frame of the blocks)."""
    from sensor_msgs.msg import PointCloud2

    from rotor_twin.ros.client import DiagnosticsWatcher, TwinClient

    ns = "/rig2"
    dom = domain_id_for(request.node.name)
    probe = Probe(dom)
    frames: list[str] = []
    probe.node.create_subscription(
        PointCloud2,
        C.waveform_topic(ns, "disk"),
        lambda m: frames.append(m.header.frame_id),
        C.WAVEFORM_QOS.profile(),
    )
    diag = DiagnosticsWatcher(probe.node, ns)
    proc, lines = _up(dom, "--preset", "healthy", "--ros-args", *ros_args)
    try:
        assert wait_for(lambda: len(frames) >= 3, 120.0), "".join(lines[-30:])
        twin = TwinClient(probe.node, None, ns).get(["speed_hz", "namespace"], timeout=20.0)
        name = C.monitor_status_name(ns, "bearing_left", "inner_race")
        assert wait_for(lambda: name in diag.latest, 30.0), "".join(lines[-30:])
        from rcl_interfaces.srv import GetParameters

        cli = probe.node.create_client(GetParameters, f"{ns}/monitor/get_parameters")
        assert cli.wait_for_service(timeout_sec=20.0)
        fut = cli.call_async(GetParameters.Request(names=["window_s"]))
        assert wait_for(fut.done, 20.0)
        return {
            **twin,
            "frame": frames[0],
            "hardware_id": diag.latest[name]["hardware_id"],
            "monitor_window_s": fut.result().values[0].double_value,
            "proc": proc.poll(),
        }
    finally:
        _stop(proc)
        probe.close()


@pytest.mark.ros
@pytest.mark.slow
def test_up_namespace_and_p_go_to_the_right_child(request):
    got = _rig2_speed_and_ids(
        request, "-r", "__ns:=/rig2", "-p", "speed_hz:=40.0", "-p", "window_s:=2.0"
    )
    assert got["proc"] is None, "up stopped early"
    assert got["speed_hz"] == 40.0 and got["namespace"] == "/rig2"
    assert got["frame"] == C.frame_id("/rig2", "disk")
    assert got["hardware_id"] == "/rig2/bearing_left"  # unique per rig (issue 12)
    assert got["monitor_window_s"] == 2.0


@pytest.mark.ros
@pytest.mark.slow
def test_up_params_file_each_child_takes_its_section(request, tmp_path):
    """One file for all children: `/**/twin:` / `/**/monitor:` (the node in any namespace,
    ROS 2's wildcard; a bare `twin:` means the node in the root namespace only)."""
    f = tmp_path / "rig2.yaml"
    f.write_text(
        "/**:\n"
        "  ros__parameters:\n"
        "    use_sim_time: false\n"
        "/**/twin:\n"
        "  ros__parameters:\n"
        "    speed_hz: 40.0\n"
        "/**/monitor:\n"
        "  ros__parameters:\n"
        "    window_s: 2.0\n"
    )
    got = _rig2_speed_and_ids(request, "-r", "__ns:=/rig2", "--params-file", str(f))
    assert got["speed_hz"] == 40.0 and got["monitor_window_s"] == 2.0
    assert got["hardware_id"] == "/rig2/bearing_left"


@pytest.mark.ros
@pytest.mark.parametrize(
    "ros_args, reason",
    [
        (["-p", "speed_hz:=-5.0"], "twin: speed_hz = -5.0: allowed:"),
        (["-p", "window_s:=0.1"], "monitor: window_s = 0.1: allowed:"),
        (["-p", "nope:=1"], "--ros-args -p nope:=1: 'nope' is a parameter of neither"),
        (["-r", "__node:=x"], "--ros-args -r __node:=x: would give every child"),
    ],
)
def test_up_refuses_a_bad_ros_value_in_one_line(cli, ros_args, reason):
    r = cli("up", "--duration", "5", "--ros-args", *ros_args, timeout=180)
    assert r.returncode == 2, r.stdout[-2000:] + r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"rotor-twin: error: {reason}"), r.stderr


@pytest.mark.ros
@pytest.mark.slow
def test_up_duration_is_stream_time_and_the_bag_holds_all_of_it(request, tmp_path):
    """`up --duration 8 --record DIR`: >= 7.9 s of contiguous waveform on every sensor in the
    bag (read with rosbags), and up exits 0 by itself."""
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader
    from sensor_msgs.msg import PointCloud2

    from rotor_twin.contract.pointcloud import decode

    dom = domain_id_for(request.node.name)
    bag = tmp_path / "bag"
    proc, lines = _up(dom, "--namespace", "/dur", "--duration", "8", "--record", str(bag))
    try:
        rc = proc.wait(180)
    finally:
        _stop(proc)
    out = "".join(lines)
    assert rc == 0, out[-3000:]
    assert "twin completed its run" in out, out[-3000:]
    ks: dict[str, list[tuple[int, int]]] = {s: [] for s in C.SENSORS}
    with Reader(bag) as r:
        conns = [c for c in r.connections if c.topic.endswith("/waveform")]
        for c, _t, raw in r.messages(conns):
            d = decode(deserialize_message(bytes(raw), PointCloud2))
            ks[c.topic.split("/")[2]].append((int(np.rint(d["t"][0] * FS)), len(d["t"])))
    for s, blocks in ks.items():
        assert blocks, f"{s}: no waveform in the bag:\n{out[-3000:]}"
        blocks.sort()
        k = np.array([b[0] for b in blocks])
        n = np.array([b[1] for b in blocks])
        assert np.all(k[1:] == k[:-1] + n[:-1]), f"{s}: a gap in the bag"
        assert k[0] == 0, f"{s}: the bag starts at t = {k[0] / FS:.3f} s, not 0"
        assert (k[-1] + n[-1] - k[0]) / FS >= 7.9, f"{s}: {(k[-1] + n[-1]) / FS:.3f} s"
