"""`--ros-args` on the twin: namespace remapping, -p and --params-file values read back
through the twin's parameter services, refusal of bad values and of unparsable arguments."""

from __future__ import annotations

import subprocess
import sys

import pytest

from rotor_twin.cli import split_ros_args
from rotor_twin.ros.testing import Probe, domain_id_for, ros_env, wait_for


def test_split_ros_args_follows_rclpy():
    """Everything after --ros-args up to -- is ROS; several blocks; argparse sees the rest."""
    from rclpy.utilities import remove_ros_args

    argv = ["twin", "--preset", "outer", "--ros-args", "-r", "__ns:=/a", "--", "--duration"]
    argv += ["3", "--ros-args", "-p", "speed_hz:=40.0", "--ros-args", "--log-level", "debug"]
    other, ros = split_ros_args(argv)
    assert other == ["twin", "--preset", "outer", "--duration", "3"]
    assert ros == ["-r", "__ns:=/a", "-p", "speed_hz:=40.0", "--log-level", "debug"]
    assert remove_ros_args(["prog", *argv])[1:] == other  # the same split as rclpy's
    assert split_ros_args(["twin"]) == (["twin"], [])


def _twin(dom: int, *args: str, duration: float = 4.0) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "rotor_twin", "twin", "--preset", "healthy"]
    cmd += ["--duration", str(duration), *args]
    return subprocess.Popen(
        cmd, env=ros_env(dom), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _streams_with_speed(request, ros_args: list[str], ns: str = "/rig2") -> dict:
    """Start the twin with ``ros_args``; returns the parameters read back while it streams."""
    from sensor_msgs.msg import PointCloud2

    from rotor_twin import contract as C
    from rotor_twin.ros.client import TwinClient

    dom = domain_id_for(request.node.name)
    probe = Probe(dom)
    got: list[str] = []
    probe.node.create_subscription(
        PointCloud2,
        C.waveform_topic(ns, "disk"),
        lambda m: got.append(m.header.frame_id),
        C.WAVEFORM_QOS.profile(),
    )
    p = _twin(dom, "--ros-args", *ros_args, duration=6.0)
    try:
        assert wait_for(lambda: len(got) >= 3, 120.0), (
            f"nothing on {ns}/disk/waveform: {p.stderr.read() if p.poll() is not None else ''}"
        )
        client = TwinClient(probe.node, None, ns)
        vals = client.get(["speed_hz", "namespace", "rub.friction"], timeout=20.0)
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err[-2000:]
        vals["frame_id"] = got[0]
        return vals
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        probe.close()


@pytest.mark.ros
def test_namespace_remap_and_p_override(request):
    vals = _streams_with_speed(request, ["-r", "__ns:=/rig2", "-p", "speed_hz:=40.0"])
    assert vals["speed_hz"] == 40.0
    assert vals["namespace"] == "/rig2"
    assert vals["frame_id"].startswith("rig2")


@pytest.mark.ros
def test_params_file_in_the_ros2_yaml_form(request, tmp_path):
    """`/<ns>/<node>:` -> ros__parameters, nested maps = dotted model keys; the `/**` section
    applies too, the more specific one wins (rcl's rules)."""
    f = tmp_path / "rig2.yaml"
    f.write_text(
        "/**:\n"
        "  ros__parameters:\n"
        "    speed_hz: 35.0\n"
        "    rub:\n"
        "      friction: 0.2\n"
        "/rig2/twin:\n"
        "  ros__parameters:\n"
        "    speed_hz: 40.0\n"
    )
    vals = _streams_with_speed(request, ["-r", "__ns:=/rig2", "--params-file", str(f)])
    assert vals["speed_hz"] == 40.0
    assert vals["rub.friction"] == 0.2


@pytest.mark.ros
@pytest.mark.parametrize(
    "ros_args, reason",
    [
        (["-p", "speed_hz:=-5.0"], "speed_hz = -5.0: allowed: a finite number in [0, 1000] Hz"),
        (["-p", "rub.enabled:=maybe"], "rub.enabled = 'maybe': allowed: true or false"),
        (["-p", "speed_hzz:=40.0"], "speed_hzz = 40.0: unknown parameter; did you mean speed_hz"),
        (["-p", "imu_rate_hz:=5.0"], "imu_rate_hz = 5.0: allowed:"),
    ],
)
def test_bad_parameter_value_is_refused_with_the_reason(cli, ros_args, reason):
    r = cli("twin", "--duration", "1", "--ros-args", *ros_args, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"rotor-twin: error: {reason}"), r.stderr


@pytest.mark.ros
@pytest.mark.parametrize(
    "ros_args", [["-r"], ["-p", "speed_hz"], ["--no-such-ros-flag"], ["-r", "__ns:=bad ns"]]
)
def test_unparsable_ros_args_exit_2_with_one_line(cli, ros_args):
    r = cli("twin", "--duration", "1", "--ros-args", *ros_args, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("rotor-twin: error: --ros-args"), r.stderr


def test_commands_without_a_node_refuse_ros_args(cli):
    r = cli("presets", "--ros-args", "-r", "__ns:=/x", timeout=60)
    assert r.returncode == 2
    assert "creates no ROS node" in r.stderr
