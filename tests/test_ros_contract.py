"""The ROS contract: docs vs contract, codecs, validation, resampling (without running nodes);
and the running nodes against it (the session's shared ``rotor-twin up``)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from rotor_twin.errors import ParameterError
from rotor_twin.physics.params import SPECS, load_preset
from rotor_twin import contract as C

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "msgs_docs"


# ------------------------------------------------------------------ docs
def test_docs_generated_tables_match_the_contract():
    from rotor_twin.contract import docs

    assert docs.check() == [], "run `python -m rotor_twin.contract.docs` and commit msgs_docs/"


def test_docs_name_every_topic_field_parameter_and_service():
    text = (DOCS / "topics.md").read_text() + (DOCS / "parameters.md").read_text()
    for t in C.TOPICS:
        assert t.pattern.replace("{ns}", "<ns>").replace("{sensor}", "<sensor>") in text
        assert t.msg_type in text
    for s in C.SENSORS:
        for f in C.waveform_fields(s):
            assert f"`{f.name}`" in text
    for key in list(SPECS) + [p.key for p in C.TWIN_PARAMS + C.MONITOR_PARAMS]:
        assert f"`{key}`" in text, key
    for s in C.SERVICES:
        assert s.srv_type in text


def _python_blocks(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), re.S)


def test_docs_subscriber_example_is_short_valid_and_uses_the_contract(capsys):
    blocks = _python_blocks(DOCS / "topics.md")
    assert blocks, "topics.md needs the rclpy subscriber example"
    code = blocks[-1]
    assert len(code.strip().splitlines()) <= 15
    compile(code, "subscriber-example", "exec")
    topics = re.findall(r'"(/[^"]+)"', code)
    assert topics and all(t in C.topic_names() for t in topics)
    names = re.findall(r"rec\['(\w+)'\]", code)
    fields = {f.name for f in C.waveform_fields("bearing_left")}
    assert names and set(names) <= fields
    # run its callback on a real block (without init/spin)
    from sensor_msgs.msg import PointCloud2

    from rotor_twin.contract.pointcloud import pack, to_pointcloud

    ns = {}
    exec(code.split("rclpy.init()")[0], ns)
    f = C.waveform_fields("bearing_left")
    cols = {x.name: np.full(16, 2.5) for x in f}
    cols["t"] = np.arange(16) / 25600 + 1.0
    ns["on_block"](to_pointcloud(PointCloud2(), f, pack(f, cols)))
    assert "t = 1.000 s, 16 samples, max |ay| = 2.5 m/s^2" in capsys.readouterr().out


def test_readme_commands_exist():
    from rotor_twin.cli import build_parser

    text = (DOCS / "README.md").read_text()
    cmds = set(re.findall(r"rotor-twin ([a-z]+)", text))
    known = set(build_parser()._subparsers._group_actions[0].choices)
    assert {"up", "inject", "status", "demo"} <= cmds
    assert cmds <= known, cmds - known


# ------------------------------------------------------------------ contract basics
def test_names():
    assert C.waveform_topic("rig_2", "disk") == "/rig_2/disk/waveform"
    assert C.normalize_namespace("/a/b/") == "/a/b"
    assert C.frame_id("/a/b", "disk") == "a/b/disk"
    assert C.parse_monitor_status_name(
        C.monitor_status_name("/x", "bearing_left", "inner_race")
    ) == ("/x", "bearing_left", "inner_race")
    for bad in ("", "/", "1abc", "/a//b", "a b", "/a-b"):
        with pytest.raises(ParameterError):
            C.normalize_namespace(bad)
    assert len(C.topic_names()) == 3 + 3 + 1 + 2 + 1


def test_waveform_qos_covers_one_second():
    lo = next(p for p in C.TWIN_PARAMS if p.key == "block_s").lo
    assert C.WAVEFORM_QOS.reliability == "reliable" and C.WAVEFORM_QOS.depth * lo >= 1.0
    prof = C.WAVEFORM_QOS.profile()
    assert prof.depth == C.WAVEFORM_QOS.depth
    from rclpy.qos import ReliabilityPolicy

    assert C.WAVEFORM_QOS.profile("best_effort").reliability == ReliabilityPolicy.BEST_EFFORT


def test_time_fields_are_float64():
    for s in C.SENSORS:
        kinds = {f.name: f.datatype for f in C.waveform_fields(s)}
        assert kinds["t"] == "float64"
    assert dict((f.name, f.datatype) for f in C.waveform_fields("disk"))["shaft_angle"] == "float64"


# ------------------------------------------------------------------ PointCloud2 codec
def test_pointcloud_round_trip_reads_fields_by_name():
    from sensor_msgs.msg import PointCloud2

    from rotor_twin.contract.pointcloud import decode, pack, to_pointcloud

    fields = C.waveform_fields("disk")
    n = 1280
    cols = {f.name: np.random.default_rng(1).standard_normal(n) for f in fields}
    cols["t"] = (123456789 + np.arange(n)) / 25600.0
    msg = to_pointcloud(PointCloud2(), fields, pack(fields, cols))
    assert (msg.height, msg.width, msg.point_step, msg.is_dense) == (1, n, 48, True)
    assert [f.name for f in msg.fields] == [f.name for f in fields]
    out = decode(msg)
    for k in cols:
        assert np.array_equal(out[k], cols[k])  # bit-exact, float64
    assert np.all(np.diff(np.rint(out["t"] * 25600)) == 1)


def test_decode_uses_the_message_layout_not_assumptions():
    """A foreign layout: big-endian, padding, float32 and a reordered field list."""
    from sensor_msgs.msg import PointCloud2, PointField

    from rotor_twin.contract.pointcloud import decode

    dt = np.dtype(
        {"names": ["ay", "t"], "formats": [">f4", ">f8"], "offsets": [12, 0], "itemsize": 20}
    )
    rec = np.zeros(3, dt)
    rec["t"] = [1.0, 2.0, 3.0]
    rec["ay"] = [0.5, -0.5, 2.0]
    msg = PointCloud2(
        height=1,
        width=3,
        point_step=20,
        row_step=60,
        is_bigendian=True,
        is_dense=True,
        fields=[
            PointField(name="ay", offset=12, datatype=7, count=1),
            PointField(name="t", offset=0, datatype=8, count=1),
        ],
    )
    msg.data = rec.tobytes()
    out = decode(msg)
    assert out["t"].tolist() == [1.0, 2.0, 3.0] and out["ay"].tolist() == [0.5, -0.5, 2.0]


# ------------------------------------------------------------------ parameter validation
def _validate(changes, model=None):
    from rotor_twin.ros.twin_node import validate_changes

    node = {p.key: p.default for p in C.TWIN_PARAMS}
    return validate_changes(model or load_preset("healthy"), node, changes)


@pytest.mark.parametrize(
    "changes, words",
    [
        ({"inner_defect.width_m": -0.001}, "allowed"),
        ({"rub.friction": math.nan}, "finite"),
        ({"speed_hz": math.inf}, "finite"),
        ({"speed_hz": 5000.0}, "[0, 1000]"),
        ({"speed_hz": "60"}, "wrong type string"),
        ({"rub.enabled": 1.5}, "wrong type double"),
        ({"sim.fs_hz": 51200.0}, "cannot change while running"),
        ({"bearing.n_balls": 9}, "cannot change while running"),
        ({"imu_rate_hz": 100.0}, "cannot change while running"),
        ({"rub.frction": 0.2}, "did you mean rub.friction"),
        ({"inner_defect.width_m": 0.03}, "smaller than the ball diameter"),
        ({"inner_defect.bearing": "middle"}, "'left', 'right'"),
        ({"block_s": 0.001}, "[0.01, 1]"),
        (
            {"rub.stator_offset_x_m": 1e-6},
            "the stator centre is fixed",
        ),  # fixed when the Rotor is built
    ],
)
def test_invalid_changes_are_refused_with_the_reason(changes, words):
    with pytest.raises(ParameterError) as e:
        _validate(changes)
    key = next(iter(changes))
    assert str(e.value).startswith(f"{key} = ") and words in str(e.value)


def test_valid_changes():
    new, model, node = _validate(
        {
            "speed_hz": 30,
            "inner_defect.enabled": True,
            "block_s": 0.1,
            "sim.fs_hz": 25600.0,
            "namespace": "/rotor_twin",
        }
    )
    assert model == {"speed_hz": 30.0, "inner_defect.enabled": True} and node == {"block_s": 0.1}
    assert new["speed_hz"] == 30.0 and isinstance(new["speed_hz"], float)


# ------------------------------------------------------------------ resampling (IMU)
def test_imu_resampler_is_anti_aliased_and_block_independent():
    from rotor_twin.ros.resample import Resampler

    fs, rate = 25600.0, 250.0
    k = np.arange(int(3 * fs))
    t = k / fs
    x = np.stack(
        [
            np.sin(2 * np.pi * 60.0 * t),
            np.sin(2 * np.pi * 5123.0 * t),
            np.sin(2 * np.pi * 140.0 * t),
        ]
    )
    r = Resampler(fs, rate, 3)
    outs, times = [], []
    for a, b in ((0, 1280), (1280, 1281), (1281, 7000), (7000, len(k))):
        tt, v = r.process(a, x[:, a:b])
        times.append(tt)
        outs.append(v)
    tt, v = np.concatenate(times), np.concatenate(outs, axis=1)
    assert np.allclose(tt, np.arange(len(tt)) / rate)  # t = m / rate, whatever the blocks
    late = tt > 1.0
    assert abs(np.sqrt(2) * np.std(v[0, late]) - 1.0) < 0.02  # 60 Hz passes (0.4 rate = 100 Hz)
    assert np.max(np.abs(v[1, late])) < 1e-3  # 5.1 kHz does not alias
    assert np.max(np.abs(v[2, late])) < 1e-3  # 140 Hz (> rate/2) is stopped
    r2 = Resampler(fs, rate, 3)
    tt2, v2 = r2.process(0, x)
    assert np.allclose(v2, v) and np.allclose(tt2, tt)


# ------------------------------------------------------------------ CLI plumbing
def test_inject_value_typing():
    from rotor_twin.ros.client import parse_assignments

    got = parse_assignments(
        [
            "speed_hz=60",
            "rub.enabled=true",
            "slip.seed=3",
            "inner_defect.bearing=right",
            "block_s=0.1",
            "bogus=x",
            "speed_hz=abc",
        ][:-1]
    )
    assert got == {
        "speed_hz": 60.0,
        "rub.enabled": True,
        "slip.seed": 3,
        "inner_defect.bearing": "right",
        "block_s": 0.1,
        "bogus": "x",
    }
    assert isinstance(got["speed_hz"], float)
    assert parse_assignments(["speed_hz=abc"]) == {
        "speed_hz": "abc"
    }  # sent as is; the twin refuses it
    # a bool key takes 1 / 0 on the command line as --set does; the ROS value is a bool
    assert parse_assignments(["rub.enabled=1", "inner_defect.enabled=0"]) == {
        "rub.enabled": True,
        "inner_defect.enabled": False,
    }
    assert parse_assignments(["rub.enabled=2"]) == {"rub.enabled": "2"}


def test_up_children_are_one_explicit_list(tmp_path):
    from rotor_twin.cli import build_parser
    from rotor_twin.cli.up import prepare
    from rotor_twin.ros import launcher

    assert [c.name for c in launcher.children()] == ["recorder", "twin", "monitor", "viewer"]
    args = build_parser().parse_args(["up", "--record", str(tmp_path), "--namespace", "/x"])
    prepare(args)
    kids = launcher.launch_entries(args)
    assert [k[0] for k in kids] == ["recorder", "twin", "monitor"]  # the recorder starts first
    assert kids[0][1][:5] == ["record", "--namespace", "/x", "--out", str(tmp_path)]
    args = build_parser().parse_args(["up", "--fleet", "2", "--namespace", "/plant/rig"])
    prepare(args)
    kids = launcher.launch_entries(args)
    assert [(k[0], k[1][:3]) for k in kids] == [
        ("twin1", ["twin", "--namespace", "/plant/rig1"]),
        ("monitor1", ["monitor", "--namespace", "/plant/rig1"]),
        ("twin2", ["twin", "--namespace", "/plant/rig2"]),
        ("monitor2", ["monitor", "--namespace", "/plant/rig2"]),
    ]


@pytest.mark.parametrize(
    "argv",
    [
        ["up", "--preset", "nope"],
        ["twin", "--set", "rub.frction=1"],
        ["up", "--namespace", "1bad"],
        ["inject"],
        ["monitor", "--window-s", "-1"],
    ],
)
def test_cli_errors_are_one_line_exit_2(cli, argv):
    r = cli(*argv, timeout=60)
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith("rotor-twin: error:") and len(r.stderr.strip().splitlines()) == 1


def test_stream_publishers_keep_5_s_at_the_default_rates_and_none_is_keep_all():
    """Reliable repair of a sample the transport dropped needs the writer to still hold it:
    up to 2 s on a loaded machine (docs/reliability.md), so each stream keeps 5 s; and a
    keep-last writer never waits for a stalled reader."""
    node = {p.key: p.default for p in C.TWIN_PARAMS}
    assert C.WAVEFORM_QOS.depth * node["block_s"] >= 5.0
    assert C.IMU_QOS.depth / node["imu_rate_hz"] >= 5.0
    assert C.JOINT_STATES_QOS.depth / node["joint_rate_hz"] >= 5.0
    from rclpy.qos import HistoryPolicy

    for q in (C.WAVEFORM_QOS, C.IMU_QOS, C.JOINT_STATES_QOS, C.SPECTRUM_QOS, C.DIAGNOSTICS_QOS):
        assert q.profile().history == HistoryPolicy.KEEP_LAST


# ------------------------------------------------------------------ the running nodes
def test_running_nodes_offer_exactly_the_contract_topics_and_services(shared_up):
    """Every topic and service of the contract, in the namespace, with the contract's type;
    nothing else under the namespace."""
    node, ns = shared_up.probe.node, shared_up.ns
    want_topics = C.topic_names(ns)
    want_services = {s.name(ns): s.srv_type for s in C.SERVICES}

    def mine(pairs):
        return {n: list(t) for n, t in pairs if n.startswith(ns + "/") or n == C.DIAGNOSTICS_TOPIC}

    def topics():
        return mine(node.get_topic_names_and_types())

    def services():
        return mine(node.get_service_names_and_types())

    def complete():
        return all(node.count_publishers(n) > 0 for n in want_topics) and set(want_services) <= set(
            services()
        )

    assert shared_up.wait_for(complete, 30.0), (topics(), services())
    got = topics()
    assert set(got) == set(want_topics), set(got) ^ set(want_topics)
    for name, msg_type in want_topics.items():
        assert got[name] == [msg_type], (name, got[name])
    srv = services()
    for name, srv_type in want_services.items():
        assert srv[name] == [srv_type], (name, srv[name])
