"""The bag format without ROS nodes: MCAP writer/reader, rosbag2 metadata, crash safety,
schemas, CDR decoding, checked against the independent readers (rosbags, mcap)."""

from __future__ import annotations

import errno
import os
import shutil

import numpy as np
import pytest
import yaml

from rotor_twin.bag import BagReader, BagWriter, Decoder, format_info, repair
from rotor_twin.bag import mcap_reader, mcap_writer, msgdefs
from rotor_twin.bag import qos as bag_qos
from rotor_twin.errors import InputError

import rosbags.rosbag2 as rosbags_rosbag2  # a dependency: missing means a broken install
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag2 import Reader as RosbagsReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

WAVE = "/rotor_twin/bearing_left/waveform"
DIAG = "/diagnostics"
T0 = 1_700_000_000_000_000_000


def _pc2(i, n=1280):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import PointCloud2, PointField

    m = PointCloud2()
    m.header.stamp.sec, m.header.stamp.nanosec = 1000 + i // 20, (i % 20) * 50_000_000
    m.header.frame_id = "rotor_twin/bearing_left"
    m.height, m.width = 1, n
    m.fields = [
        PointField(name="t", offset=0, datatype=8, count=1),
        PointField(name="ay", offset=8, datatype=8, count=1),
    ]
    m.point_step, m.row_step = 16, 16 * n
    rec = np.empty(n, dtype=[("t", "<f8"), ("ay", "<f8")])
    rec["t"] = (i * n + np.arange(n)) / 25600.0
    rec["ay"] = np.random.default_rng(i).normal(size=n)
    m.data = rec.tobytes()
    m.is_dense = True
    return serialize_message(m), rec


def _diag(i):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message

    return serialize_message(
        DiagnosticArray(
            status=[
                DiagnosticStatus(
                    level=b"\x01",
                    name="/rotor_twin/monitor: bearing_left/outer_race",
                    message=f"m{i}",
                    values=[KeyValue(key="level", value="warn")],
                )
            ]
        )
    )


def _write_bag(path, n=60, compression="zstd", flush_every=20, close=True, **kw):
    w = BagWriter(path, compression=compression, **kw)
    q = [bag_qos.profile_dict()]
    tw = w.add_topic(WAVE, "sensor_msgs/msg/PointCloud2", q)
    td = w.add_topic(
        DIAG,
        "diagnostic_msgs/msg/DiagnosticArray",
        [bag_qos.profile_dict(durability="transient_local")],
    )
    recs = []
    for i in range(n):
        data, rec = _pc2(i)
        recs.append((data, rec))
        w.write(tw, T0 + i * 50_000_000, T0 + i * 50_000_000 - 1000, data, i + 1)
        if i % 10 == 0:
            w.write(td, T0 + i * 50_000_000 + 1, T0 + i * 50_000_000, _diag(i))
        if (i + 1) % flush_every == 0:
            w.flush()
    if close:
        w.close()
    return w, recs


# ------------------------------------------------------------- metadata and independent readers
@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_rosbags_reads_bag_directory(tmp_path, compression):
    bag = tmp_path / "b"
    _, recs = _write_bag(bag, compression=compression)
    ts = get_typestore(Stores.ROS2_JAZZY)
    with RosbagsReader(bag) as r:
        assert r.message_count == 66
        conns = {c.topic: c for c in r.connections}
        assert conns[WAVE].msgcount == 60 and conns[DIAG].msgcount == 6
        assert conns[WAVE].digest.startswith("RIHS01_")
        assert conns[DIAG].ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        got = [(t, ts.deserialize_cdr(raw, c.msgtype)) for c, t, raw in r.messages([conns[WAVE]])]
    assert [t for t, _ in got] == [T0 + i * 50_000_000 for i in range(60)]
    for (_, m), (_, rec) in zip(got, recs, strict=True):
        arr = np.frombuffer(m.data.tobytes(), dtype=rec.dtype)
        np.testing.assert_array_equal(arr, rec)
    # the mcap library (independent) agrees and validates the CRCs
    from mcap.reader import make_reader

    with open(bag / "b_0.mcap", "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 66
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert reader.get_header().profile == "ros2"
        assert sum(1 for _ in reader.iter_messages()) == 66
        chunk_comp = {ci.compression for ci in summary.chunk_indexes}
    assert chunk_comp == {{"none": ""}.get(compression, compression)}


def test_metadata_yaml_like_ros2_bag(tmp_path):
    bag = tmp_path / "b"
    _write_bag(bag)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (
        info["version"] == 9
        and info["storage_identifier"] == "mcap"
        and info["ros_distro"] == "jazzy"
    )
    assert info["message_count"] == 66
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0
    assert info["duration"]["nanoseconds"] == 59 * 50_000_000 + 0
    assert info["relative_file_paths"] == ["b_0.mcap"]
    assert info["files"][0]["message_count"] == 66
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    tm = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    w = tm[WAVE]["topic_metadata"]
    assert w["type"] == "sensor_msgs/msg/PointCloud2" and w["serialization_format"] == "cdr"
    assert w["type_description_hash"] == msgdefs.type_hash("sensor_msgs/msg/PointCloud2")
    assert w["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert w["offered_qos_profiles"][0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert tm[WAVE]["message_count"] == 60
    assert "&id" not in (bag / "metadata.yaml").read_text()  # no YAML aliases
    assert info["custom_data"]["rotor_twin.chunk_compression"] == "zstd"


def test_schema_is_rosbag2_ros2msg_with_dependencies():
    enc, text = msgdefs.message_definition("sensor_msgs/msg/PointCloud2")
    assert enc == "ros2msg"
    blocks = text.split("=" * 80 + "\n")
    heads = [b.splitlines()[0] for b in blocks[1:]]
    assert heads == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: sensor_msgs/PointField",
    ]
    assert blocks[0].startswith("# This message holds a collection of N-dimensional points")
    assert msgdefs.message_definition("nope_msgs/msg/Nothing") == ("", "")


def test_anyreader_uses_stored_definitions(tmp_path):
    """rosbags' AnyReader builds its types from the schemas in the bag (no typestore given)."""
    bag = tmp_path / "b"
    _, recs = _write_bag(bag, n=12)
    with AnyReader([bag]) as r:
        msgs = [(c.topic, r.deserialize(raw, c.msgtype)) for c, _, raw in r.messages()]
    waves = [m for tp, m in msgs if tp == WAVE]
    assert len(waves) == 12 and waves[3].header.frame_id == "rotor_twin/bearing_left"
    diag = [m for tp, m in msgs if tp == DIAG][0]
    assert diag.status[0].values[0].value == "warn"


def test_own_reader_and_cdr_decoder(tmp_path):
    bag = tmp_path / "b"
    _, recs = _write_bag(bag)
    with BagReader(bag) as b:
        info = b.info()
        assert info["message_count"] == 66 and info["complete"] and not info["problems"]
        assert info["duration_ns"] == 59 * 50_000_000
        assert {t["name"]: t["message_count"] for t in info["topics"]} == {WAVE: 60, DIAG: 6}
        msgs = list(b.messages(topics=[WAVE]))
        assert [m.sequence for m in msgs] == list(range(1, 61))
        d = b.decode(msgs[5])
        np.testing.assert_array_equal(np.frombuffer(d["data"], dtype=recs[5][1].dtype), recs[5][1])
        assert d["header"]["stamp"] == {"sec": 1000, "nanosec": 250_000_000}
        txt = format_info(info)
        assert "Messages:          66" in txt and "zstd" in txt and WAVE in txt
        window = list(b.messages(start=T0 + 10 * 50_000_000, end=T0 + 20 * 50_000_000))
        assert len(window) == 11 and all(
            T0 + 10 * 50_000_000 <= m.log_time < T0 + 20 * 50_000_000 for m in window
        )


@pytest.mark.parametrize(
    "type_name",
    ["sensor_msgs/msg/Imu", "sensor_msgs/msg/JointState", "rcl_interfaces/msg/ParameterEvent"],
)
def test_cdr_decoder_matches_rclpy(type_name):
    from rclpy.serialization import serialize_message

    from rotor_twin.ros.recorder import msg_class

    cls = msg_class(type_name)
    m = cls()
    if type_name.endswith("Imu"):
        m.linear_acceleration.z = -3.5
        m.orientation_covariance[4] = 2.0
    elif type_name.endswith("JointState"):
        m.name, m.position, m.velocity = ["shaft"], [12.5], [376.9]
    else:
        from rcl_interfaces.msg import Parameter, ParameterValue

        m.node = "/rotor_twin/twin"
        m.changed_parameters = [
            Parameter(name="rub.enabled", value=ParameterValue(type=1, bool_value=True))
        ]
    _, text = msgdefs.message_definition(type_name)
    d = Decoder.from_schema(type_name, text).decode(serialize_message(m))
    if type_name.endswith("Imu"):
        assert d["linear_acceleration"]["z"] == -3.5 and d["orientation_covariance"][4] == 2.0
        assert d["orientation"]["w"] == 1.0
    elif type_name.endswith("JointState"):
        assert (
            d["name"] == ["shaft"]
            and d["position"].tolist() == [12.5]
            and d["velocity"].tolist() == [376.9]
        )
    else:
        assert d["node"] == "/rotor_twin/twin"
        assert d["changed_parameters"][0]["name"] == "rub.enabled"
        assert d["changed_parameters"][0]["value"]["bool_value"] is True


# ------------------------------------------------------------------ splitting
def test_split_by_size_and_duration(tmp_path):
    w, _ = _write_bag(tmp_path / "s", n=100, split_size=400_000)
    assert len(w.files) >= 3
    with RosbagsReader(tmp_path / "s") as r:
        assert r.message_count == 110
        ts = [t for _, t, _ in r.messages()]
        assert ts == sorted(ts)
    w, _ = _write_bag(tmp_path / "d", n=100, split_duration_ns=2_000_000_000)
    assert w.files == ["d_0.mcap", "d_1.mcap", "d_2.mcap"]
    with BagReader(tmp_path / "d") as b:
        assert b.message_count == 110 and b.complete
        info = yaml.safe_load((tmp_path / "d" / "metadata.yaml").read_text())[
            "rosbag2_bagfile_information"
        ]
        assert [f["message_count"] for f in info["files"]] == [44, 44, 22]


# ------------------------------------------------------------------ crash safety
def test_killed_writer_leaves_a_readable_bag(tmp_path):
    """What a SIGKILL leaves: committed chunks, a provisional footer, a stale metadata.yaml."""
    bag = tmp_path / "k"
    w, _ = _write_bag(bag, n=70, flush_every=20, close=False)  # 60 committed, 10 in the open chunk
    snapshot = tmp_path / "snap"
    shutil.copytree(bag, snapshot)  # = the disk at the kill
    w.close()
    with RosbagsReader(snapshot) as r:
        n = sum(1 for _ in r.messages())
    assert n == 60 + 6
    with BagReader(snapshot) as b:
        assert not b.complete and b.message_count == 66
        assert any("no summary" in p for p in b.problems)
    # cut inside the last chunk too: our reader stops at the last complete chunk
    f = snapshot / "k_0.mcap"
    data = f.read_bytes()
    f.write_bytes(data[:-30_000])
    with BagReader(snapshot) as b:
        assert 0 < b.message_count < 66 and any("truncated" in p for p in b.problems)
        kept = b.message_count
        assert len(list(b.messages())) == kept
    changed = repair(snapshot)
    assert "k_0.mcap" in changed and "metadata.yaml" in changed
    with RosbagsReader(snapshot) as r:
        assert r.message_count == kept and sum(1 for _ in r.messages()) == kept
    with BagReader(snapshot) as b:
        assert b.complete and b.message_count == kept


def test_every_commit_is_a_valid_mcap(tmp_path):
    p = tmp_path / "x.mcap"
    w = mcap_writer.McapWriter(p, "zstd")
    sid = w.add_schema("std_msgs/msg/String", "ros2msg", b"string data")
    cid = w.add_channel("/a", sid, "cdr", {})
    for i in range(5):
        w.write_message(cid, i, i, b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00")
        w.flush()
        rr = rosbags_rosbag2.storage_mcap.McapReader(p)
        rr.open()
        assert rr.metadata.message_count == i + 1
        rr.close()
    w.close()
    assert mcap_reader.McapFile(p).complete


def test_disk_full_keeps_what_was_committed(tmp_path, monkeypatch):
    bag = tmp_path / "full"
    w, _ = _write_bag(bag, n=40, flush_every=20, close=False)
    real = os.pwrite
    monkeypatch.setattr(
        os,
        "pwrite",
        lambda _fd, _data, _off: (_ for _ in ()).throw(
            OSError(errno.ENOSPC, "No space left on device")
        ),
    )
    data, _ = _pc2(99)
    w.write(w.topic(WAVE), T0 + 10**10, T0 + 10**10, data)
    with pytest.raises(OSError) as e:
        w.flush()
    assert e.value.errno == errno.ENOSPC
    monkeypatch.setattr(os, "pwrite", real)
    w.abort()
    with RosbagsReader(bag) as r:
        assert sum(1 for _ in r.messages()) == 44


def test_unusable_output_is_an_input_error(tmp_path):
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "x").write_text("x")
    with pytest.raises(InputError, match="not empty"):
        BagWriter(tmp_path / "busy")
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="not a directory"):
        BagWriter(tmp_path / "file")
    with pytest.raises(InputError, match="cannot create"):
        BagWriter(tmp_path / "file" / "sub")
    with pytest.raises(InputError, match="free"):
        BagWriter(tmp_path / "big", min_free_bytes=1 << 62)
    with pytest.raises(InputError):
        BagReader(tmp_path / "missing")


def test_cli_errors_are_one_line(cli, tmp_path):
    r = cli("record", "--out", "/proc/none/bag", timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "cannot create" in r.stderr
    r = cli("inspect", tmp_path / "nothing", timeout=60)
    assert r.returncode == 2 and r.stderr.startswith("rotor-twin: error:")
    _write_bag(tmp_path / "ok", n=20)
    r = cli("inspect", tmp_path / "ok", timeout=60)
    assert r.returncode == 0 and "Topic information:" in r.stdout and "Count: 20" in r.stdout
    r = cli("replay", tmp_path / "ok", "--rate", "0", timeout=60)
    assert r.returncode == 2 and "--rate" in r.stderr
    r = cli("replay", tmp_path / "ok", "--topics", "/nope", timeout=60)
    assert r.returncode == 2 and "not in the bag" in r.stderr


def test_reader_tolerates_missing_metadata(tmp_path):
    bag = tmp_path / "m"
    _write_bag(bag, n=20)
    (bag / "metadata.yaml").unlink()
    with BagReader(bag) as b:
        assert b.message_count == 22 and any("no metadata.yaml" in p for p in b.problems)
    with BagReader(bag / "m_0.mcap") as b:
        assert b.message_count == 22


def test_io_bag_reader_builds_a_recording(tmp_path):
    """io.bag turns waveform blocks into contiguous channels (the monitor's names)."""
    from rotor_twin.io.bag import is_bag, read_bag

    bag = tmp_path / "r"
    _write_bag(bag, n=30)
    assert is_bag(bag) and is_bag(bag / "r_0.mcap") and not is_bag(tmp_path)
    rec = read_bag(bag)
    assert rec.format == "bag" and rec.fs == 25600.0
    assert list(rec.channels) == ["bearing_left"] and rec.channels["bearing_left"].shape == (
        30 * 1280,
    )
    np.testing.assert_allclose(np.diff(rec.extra["bearing_left_t"]), 1 / 25600.0, rtol=1e-9)
    assert rec.meta["t0_s"] == 0.0 and rec.meta["live_alarms"][0]["to"] == "warn"
