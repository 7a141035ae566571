"""Safe defaults (issue #8): DDS discovery on localhost unless the user opts out, no node
parameter that can name a file, and every file a command writes inside the output it was
given.  (rerun servers bound to 127.0.0.1: tests/test_viz.py.)"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from rotor_twin.physics.params import SPECS
from rotor_twin import contract as C
from rotor_twin.ros import safe_environment
from rotor_twin.ros.testing import domain_id_for, ros_env


def test_discovery_is_localhost_unless_the_user_chose():
    assert safe_environment({})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert (
        safe_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": ""})["ROS_AUTOMATIC_DISCOVERY_RANGE"]
        == "LOCALHOST"
    )
    assert (
        safe_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})[
            "ROS_AUTOMATIC_DISCOVERY_RANGE"
        ]
        == "SUBNET"
    )


def test_launcher_children_get_localhost_discovery():
    from rotor_twin.ros.launcher import Launcher

    env = {k: v for k, v in os.environ.items() if k != "ROS_AUTOMATIC_DISCOVERY_RANGE"}
    la = Launcher([("twin", ["twin"])], out=None, env=env)
    assert la.children[0].env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    la = Launcher(
        [("twin", ["twin"])], out=None, env={**env, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    )
    assert la.children[0].env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


def test_fastdds_profile_applies_unless_the_user_chose(tmp_path, monkeypatch):
    """With Fast DDS every node gets the packaged profile (heartbeat 100 ms, not 3 s: the
    paced topics' seconds-late and lost messages; participants announced every 1 s, not 3 s:
    a twin's first blocks lost to a subscriber started before it; docs/reliability.md); a
    profiles file of the user's, another middleware or ROTOR_TWIN_DDS_PROFILE=0 keep theirs."""
    import xml.etree.ElementTree as ET

    from rotor_twin.ros import FASTDDS_PROFILE

    monkeypatch.chdir(tmp_path)
    var = "FASTRTPS_DEFAULT_PROFILES_FILE"
    assert safe_environment({})[var] == str(FASTDDS_PROFILE)
    assert safe_environment({"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"})[var] == str(FASTDDS_PROFILE)
    assert var not in safe_environment({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    assert var not in safe_environment({"ROTOR_TWIN_DDS_PROFILE": "0"})
    assert safe_environment({var: "/mine.xml"})[var] == "/mine.xml"
    assert var not in safe_environment({"FASTDDS_DEFAULT_PROFILES_FILE": "/mine.xml"})
    (tmp_path / "DEFAULT_FASTRTPS_PROFILES.xml").write_text("<profiles/>")
    assert var not in safe_environment({})
    (tmp_path / "DEFAULT_FASTRTPS_PROFILES.xml").unlink()
    # the packaged file: one default publisher profile, heartbeat 0 s + 100 000 000 ns
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    pub = ET.parse(FASTDDS_PROFILE).getroot().find("f:publisher", ns)
    assert pub is not None and pub.get("is_default_profile") == "true"
    hb = pub.find("f:times/f:heartbeatPeriod", ns)
    assert (hb.find("f:sec", ns).text, hb.find("f:nanosec", ns).text) == ("0", "100000000")
    # ... and one default participant profile, announcements every 1 s + 0 ns
    part = ET.parse(FASTDDS_PROFILE).getroot().find("f:participant", ns)
    assert part is not None and part.get("is_default_profile") == "true"
    la = part.find("f:rtps/f:builtin/f:discovery_config/f:leaseAnnouncement", ns)
    assert (la.find("f:sec", ns).text, la.find("f:nanosec", ns).text) == ("1", "0")
    from rotor_twin.ros.launcher import Launcher

    env = {k: v for k, v in os.environ.items() if k not in (var, "RMW_IMPLEMENTATION")}
    la = Launcher([("twin", ["twin"])], out=None, env=env)
    assert la.children[0].env[var] == str(FASTDDS_PROFILE)


@pytest.mark.ros
def test_fastdds_reads_the_packaged_profile_without_error():
    """A node process with the profile: Fast DDS parses it (a bad file is an XMLPARSER error
    on stderr, and the profile would silently not apply)."""
    code = (
        "import rclpy; from rotor_twin.ros.runtime import init_context; "
        "from std_msgs.msg import String; ctx = init_context(); "
        "n = rclpy.create_node('hb', context=ctx); n.create_publisher(String, 'x', 10); "
        "n.destroy_node(); rclpy.shutdown(context=ctx); print('ok')"
    )
    env = {k: v for k, v in ros_env(domain_id_for("fastdds_profile")).items()}
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60
    )
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
    assert "XMLPARSER" not in r.stderr and "rror" not in r.stderr, r.stderr


def test_no_node_parameter_can_name_a_file():
    """Every string parameter of the nodes is an enumeration, a catalog key or read-only:
    none is used as a path, so setting parameters cannot make a node write anywhere."""
    free = []
    for p in list(C.TWIN_PARAMS) + list(C.MONITOR_PARAMS):
        if p.kind is str and not p.choices and p.key not in ("namespace", "bearing"):
            free.append(p.key)
    for s in SPECS.values():
        if s.kind is str and not s.choices:
            free.append(s.key)
    assert not free, free
    # the monitor's `bearing` is a key of the bearing catalog (or 'twin'), never opened as a file
    from rotor_twin.analysis.bearing_frequencies import get_bearing
    from rotor_twin.errors import ParameterError

    with pytest.raises(ParameterError):
        get_bearing("../../etc/passwd")


@pytest.mark.parametrize("ns", ["../../tmp/x", "/a/../b", "a b", "/rotor_twin/.."])
def test_path_like_namespaces_are_refused(ns):
    from rotor_twin.errors import ParameterError

    with pytest.raises(ParameterError):
        C.normalize_namespace(ns)


def _tree(root):
    return {os.path.relpath(os.path.join(d, f), root) for d, _, fs in os.walk(root) for f in fs}


def test_recorder_writes_only_inside_its_output_directory(request, tmp_path):
    """`record --out DIR` with split files and `up --log-dir` create files under DIR only
    (the working directory is tmp_path, so a stray default path would show up there)."""
    env = ros_env(domain_id_for(request.node.name))
    out = tmp_path / "nested" / "bag"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "rotor_twin",
            "record",
            "--out",
            str(out),
            "--duration",
            "1",
            "--split-duration",
            "0.3",
            "--namespace",
            "/confined",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    created = _tree(tmp_path)
    assert created and all(p.startswith(os.path.join("nested", "bag") + os.sep) for p in created), (
        created
    )
    logs = tmp_path / "logs"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "rotor_twin",
            "up",
            "--namespace",
            "/confined",
            "--duration",
            "1",
            "--no-monitor",
            "--log-dir",
            str(logs),
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    new = _tree(tmp_path) - created
    assert new == {os.path.join("logs", "twin.log")}, new
