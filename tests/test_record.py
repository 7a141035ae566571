"""rotor-twin record against live publishers: the real twin, a synthetic full-rate twin,
SIGINT / SIGTERM / SIGKILL, and a disk that refuses writes.  Bags are checked with rosbags.

Each test uses its own ROS_DOMAIN_ID (160-169) with discovery on localhost only.
"""

from __future__ import annotations

import hashlib
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import rclpy  # noqa: F401  (a dependency: missing means a broken install)
import rosbags  # noqa: F401  (a dependency: missing means a broken install)
from rosbags.rosbag2 import Reader as RosbagsReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from rotor_twin.ros.synthetic import SyntheticTwin
from rotor_twin.ros.testing import ros_env, wait_for


NS = "/rotor_twin"
WAVES = [f"{NS}/{s}/waveform" for s in ("disk", "bearing_left", "bearing_right")]
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


# ------------------------------------------------------------ helpers (also used by test_replay)
class Ros:
    """An rclpy context on its own domain, with a node for test subscriptions."""

    def __init__(self, domain):
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.domain = domain
        self.env = ros_env(domain)
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("probe", context=self.ctx, start_parameter_services=False)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.procs = []

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)

    def spin_until(self, cond, timeout, what="condition"):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return
            self.ex.spin_once(timeout_sec=0.05)
        raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")

    def popen(self, *args, log=None, preexec_fn=None):
        errf = open(log, "w") if log else subprocess.DEVNULL
        p = subprocess.Popen(
            [sys.executable, "-m", "rotor_twin", *map(str, args)],
            env=self.env,
            stdout=subprocess.PIPE,
            stderr=errf,
            text=True,
            preexec_fn=preexec_fn,
        )
        self.procs.append(p)
        return p

    def subscribed(self, topic, node_name):
        return any(
            i.node_name == node_name for i in self.node.get_subscriptions_info_by_topic(topic)
        )

    def close(self):

        for p in self.procs:
            if p.poll() is None:
                p.kill()
                p.wait(10)
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


class RawProbe:
    """Raw subscriptions counting what arrives: ``got[topic] = [(recv_ns, bytes)]``."""

    def __init__(self, ros, topics, type_name="sensor_msgs/msg/PointCloud2", qos=None):
        from rotor_twin import contract as C
        from rotor_twin.ros.recorder import msg_class

        self.got = {t: [] for t in topics}
        cls = msg_class(type_name)
        q = qos or C.WAVEFORM_QOS.profile()
        self.subs = [
            ros.node.create_subscription(
                cls,
                t,
                lambda data, t=t: self.got[t].append((time.monotonic_ns(), data)),
                q,
                raw=True,
            )
            for t in topics
        ]


def stamp_of(data):
    """Header stamp (ns) of a CDR message whose first field is a std_msgs/Header."""
    sec, nsec = np.frombuffer(data, dtype="<i4", count=2, offset=4)
    return int(sec) * 1_000_000_000 + int(np.uint32(nsec))


def same_payload(digest, data):
    """``data`` is the published message (``digest`` = (sha1, length)) plus at most 3 bytes
    of zero padding added by the middleware."""
    sha, n = digest
    return hashlib.sha1(data[:n]).hexdigest() == sha and len(data) - n < 4 and not any(data[n:])


def bag_messages(path, topics=None):
    """``{topic: [(log_time, bytes)]}`` read with rosbags."""
    out = {}
    with RosbagsReader(path) as r:
        conns = [c for c in r.connections if topics is None or c.topic in topics]
        for c, t, raw in r.messages(conns):
            out.setdefault(c.topic, []).append((t, bytes(raw)))
    return out


def wait_for_file(path, timeout=60):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if Path(path).exists():
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} did not appear")


# ------------------------------------------------------------------ tests
def test_record_live_twin_10s(tmp_path):
    """10 s of the real twin: every waveform block recorded, in order, byte for byte."""
    ros = Ros(160)
    try:
        out = tmp_path / "live"
        rec = ros.popen("record", "--out", out, log=tmp_path / "rec.err")
        wait_for_file(out / "metadata.yaml")
        ros.spin_until(
            lambda: all(ros.subscribed(t, "recorder") for t in WAVES),
            30,
            "the recorder's subscriptions",
        )
        probe = RawProbe(ros, WAVES)
        # the twin waits for both subscribers (recorder, probe) before its first block
        twin = ros.popen(
            "twin",
            "--preset",
            "outer",
            "--duration",
            "10",
            "--start-subscribers",
            "2",
            log=tmp_path / "twin.err",
        )
        ros.spin_until(lambda: twin.poll() is not None, 120, "the twin to finish")
        ros.spin(1.5)
        rec.send_signal(signal.SIGINT)
        assert rec.wait(60) == 0, (tmp_path / "rec.err").read_text()
        assert twin.returncode == 0, (tmp_path / "twin.err").read_text()[-2000:]
        bag = bag_messages(out)
        # the twin's own count (diagnostics "blocks") never exceeds what the bag holds
        twin_blocks = 0
        with RosbagsReader(out) as r:
            conns = [c for c in r.connections if c.topic == "/diagnostics"]
            for c, _, raw in r.messages(conns):
                for st in TYPESTORE.deserialize_cdr(raw, c.msgtype).status:
                    if st.name == f"{NS}/twin: simulator":
                        vals = {kv.key: kv.value for kv in st.values}
                        twin_blocks = max(twin_blocks, int(vals.get("blocks", 0)))
        assert twin_blocks > 0
        for t in WAVES:
            recorded = bag[t]
            seen = probe.got[t]
            # the twin waited for both subscriptions: nothing published before they matched
            first_t = np.frombuffer(
                TYPESTORE.deserialize_cdr(
                    recorded[0][1], "sensor_msgs/msg/PointCloud2"
                ).data.tobytes(),
                dtype="<f8",
                count=1,
            )[0]
            assert first_t == 0.0, f"{t}: first block recorded at t = {first_t} s"
            # --duration 10 is 200 blocks of 50 ms: all of them, none beyond the twin's count
            assert len(recorded) == 200 >= twin_blocks, (t, len(recorded), twin_blocks)
            # from the first block both could receive on, the bag and an independent subscriber
            # hold the same blocks, byte for byte, up to the twin's last block
            common = max(stamp_of(recorded[0][1]), stamp_of(seen[0][1]))
            rb = [hashlib.sha1(d).digest() for _, d in recorded if stamp_of(d) >= common]
            sb = [hashlib.sha1(d).digest() for _, d in seen if stamp_of(d) >= common]
            assert rb == sb and len(rb) > 100, f"{t}: {len(rb)} recorded, {len(sb)} seen"
            times = [lt for lt, _ in recorded]
            assert all(a <= b for a, b in zip(times, times[1:], strict=False)), (
                f"{t}: log times decrease"
            )
            stamps = [stamp_of(d) for _, d in recorded]
            assert all(b - a == 50_000_000 for a, b in zip(stamps, stamps[1:], strict=False)), (
                f"{t}: a block is missing"
            )
            # decoded with rosbags: the contract's fields, contiguous sample times
            m = TYPESTORE.deserialize_cdr(
                recorded[len(recorded) // 2][1], "sensor_msgs/msg/PointCloud2"
            )
            names = [f.name for f in m.fields]
            assert names[:5] == ["t", "x", "y", "ax", "ay"] and m.width == 1280
        tt = np.concatenate(
            [
                np.frombuffer(
                    TYPESTORE.deserialize_cdr(d, "sensor_msgs/msg/PointCloud2").data.tobytes(),
                    dtype="<f8",
                ).reshape(-1, 6)[:, 0]
                for _, d in bag[WAVES[0]]
            ]
        )
        assert np.allclose(np.diff(tt), 1 / 25600.0, rtol=1e-6)
        with RosbagsReader(out) as r:
            assert {c.topic for c in r.connections} >= set(WAVES) | {
                "/diagnostics",
                f"{NS}/shaft/joint_states",
            }
            assert all(c.digest.startswith("RIHS01_") for c in r.connections)
        text = (tmp_path / "rec.err").read_text()
        assert "dropped 0, lost in transport 0" in text
    finally:
        ros.close()


def _recorder_and_synthetic(
    ros, tmp_path, *rec_args, imu=True, log="rec.err", preexec_fn=None, waves_only=False
):
    out = tmp_path / "bag"
    twin = SyntheticTwin(ros.ctx, NS, imu=imu)
    rec = ros.popen("record", "--out", out, *rec_args, log=tmp_path / log, preexec_fn=preexec_fn)
    pubs = list(twin.wave_pub.values()) if waves_only else None
    assert twin.wait_matched(1, 60, pubs), (tmp_path / log).read_text()
    return out, twin, rec


def test_sigkill_loses_at_most_the_last_second(tmp_path):
    ros = Ros(161)
    try:
        out, twin, rec = _recorder_and_synthetic(ros, tmp_path)
        twin.start(30.0)
        time.sleep(5.0)
        rec.send_signal(signal.SIGKILL)
        rec.wait(30)
        first = min(twin.digests[WAVES[0]])
        twin.stop()
        # rosbags opens the directory as the killed recorder left it
        bag = bag_messages(out)
        for t in WAVES:
            stamps = sorted(stamp_of(d) for _, d in bag[t])
            assert stamps[0] == first
            assert stamps[-1] - first >= 4.0e9, (
                f"{t}: only {(stamps[-1] - first) / 1e9:.2f} s on disk"
            )
            assert len(stamps) >= 80 and len(set(stamps)) == len(stamps)
            assert np.all(np.diff(stamps) == 50_000_000), f"{t}: a block is missing"
            bad = [
                stamp_of(d) for _, d in bag[t] if not same_payload(twin.digests[t][stamp_of(d)], d)
            ]
            assert not bad, (
                f"{t}: {len(bad)} of {len(bag[t])} differ, first at {(bad[0] - first) / 1e9} s"
            )
        from rotor_twin.bag import BagReader

        with BagReader(out) as b:
            assert not b.complete
    finally:
        ros.close()


def test_sigterm_closes_split_bag_with_every_message(tmp_path):
    """SIGTERM: summary + metadata written; split by duration; lz4; counts match the publisher."""
    ros = Ros(162)
    try:
        out, twin, rec = _recorder_and_synthetic(
            ros, tmp_path, "--split-duration", "1", "--compression", "lz4"
        )
        twin.run(3.2)
        time.sleep(1.5)
        rec.send_signal(signal.SIGTERM)
        assert rec.wait(60) == 0, (tmp_path / "rec.err").read_text()
        from rotor_twin.bag import BagReader

        with BagReader(out) as b:
            assert b.complete and len(b.files) >= 3, b.files
            assert b.info()["chunk_compression"] == ["lz4"]
            counts = {t: s.message_count for t, s in b.topics.items()}
        with RosbagsReader(out) as r:
            assert r.message_count == sum(counts.values())
            ts = [t for _, t, _ in r.messages()]
            assert ts == sorted(ts)
        for topic in twin.topics():
            assert counts[topic] == twin.published[topic], topic
        md = (out / "metadata.yaml").read_text()
        assert "rotor_twin.status: closed" in md and "rotor_twin.dropped: '0'" in md
    finally:
        ros.close()


def test_disk_error_stops_cleanly_and_the_publisher_goes_on(tmp_path):
    """A write refused at runtime (file size limit -> EFBIG): one-line error, exit 1,
    the bag stays readable and holds a contiguous run of the published blocks, byte for
    byte, the publishing process is unaffected."""
    limit = 6_000_000

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    ros = Ros(163)
    try:
        out, twin, rec = _recorder_and_synthetic(ros, tmp_path, preexec_fn=small_files)
        twin.start(20.0)
        code = rec.wait(60)
        blocks_at_failure = twin.blocks
        time.sleep(0.5)
        assert twin.blocks > blocks_at_failure, "the publisher stopped"
        twin.stop()
        err = (tmp_path / "rec.err").read_text()
        assert code == 1, err
        last = [ln for ln in err.splitlines() if ln.startswith("rotor-twin: error:")]
        assert len(last) == 1 and "recording stopped" in last[0] and "File too large" in last[0]
        assert "FAILED" in err
        bag = bag_messages(out)
        # how much was committed before the limit depends on the machine's pace (chunks are
        # committed every 0.5 s): at least one chunk, and what is there is right
        for t in WAVES:
            stamps = [stamp_of(d) for _, d in bag[t]]
            assert stamps and stamps[0] == min(twin.digests[t]), t
            assert np.all(np.diff(stamps) == 50_000_000), f"{t}: a block is missing"
            assert all(same_payload(twin.digests[t][stamp_of(d)], d) for _, d in bag[t]), t
        assert (out / "bag_0.mcap").stat().st_size <= limit
    finally:
        ros.close()


def test_unwritable_output_fails_at_start(tmp_path, cli):
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "old.mcap").write_bytes(b"x")
    for out, why in (
        ("/dev/null/bag", "cannot create"),
        (busy, "not empty"),
        ("/proc/bag", "cannot create"),
    ):
        r = cli("record", "--out", out, "--duration", "1", timeout=60)
        assert r.returncode == 2, r.stderr
        assert (
            r.stderr.startswith("rotor-twin: error: output")
            and why in r.stderr
            and r.stderr.count("\n") == 1
        )


def test_all_topics_exclude_and_best_effort_qos(tmp_path):
    """--all picks up any topic (here a best-effort one: the recorder adapts its QoS and stores
    the offered profile), --exclude drops some; the recorder's status is on /diagnostics."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    ros = Ros(164)
    try:
        pub = ros.node.create_publisher(
            String,
            "/other/chatter",
            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT),
        )
        out, twin, rec = _recorder_and_synthetic(
            ros, tmp_path, "--all", "--exclude", "imu$", waves_only=True
        )
        ros.spin_until(
            lambda: pub.get_subscription_count() >= 1, 30, "the recorder on /other/chatter"
        )
        twin.start(2.5)
        for i in range(25):
            pub.publish(String(data=f"hello {i}"))
            ros.spin(0.1)
        twin.join(30)
        ros.spin(1.5)
        rec.send_signal(signal.SIGINT)
        assert rec.wait(60) == 0, (tmp_path / "rec.err").read_text()
        from rotor_twin.bag import BagReader

        with BagReader(out) as b:
            topics = b.topics
            assert "/other/chatter" in topics and topics["/other/chatter"].message_count >= 20
            assert topics["/other/chatter"].offered_qos_profiles[0]["reliability"] == "best_effort"
            assert not [t for t in topics if t.endswith("/imu")]
            assert topics[WAVES[0]].message_count == twin.published[WAVES[0]]
            statuses = [
                st for m in b.messages(topics=["/diagnostics"]) for st in b.decode(m)["status"]
            ]
        rs = [st for st in statuses if st["name"] == f"{NS}/recorder: bag"]
        assert rs, [st["name"] for st in statuses]
        # a stable id under the namespace, not the bag's path
        assert {st["hardware_id"] for st in rs} == {f"{NS}/recorder"}
        vals = {kv["key"]: kv["value"] for kv in rs[-1]["values"]}
        assert int(vals["received"]) > 0 and vals["dropped"] == "0"
        with RosbagsReader(out) as r:
            conn = [c for c in r.connections if c.topic == "/other/chatter"][0]
            assert conn.ext.offered_qos_profiles[0].reliability.name == "BEST_EFFORT"
            assert [
                TYPESTORE.deserialize_cdr(raw, conn.msgtype).data
                for _, _, raw in r.messages([conn])
            ][0].startswith("hello")
    finally:
        ros.close()


def test_ros_args_namespace_records_that_rig(tmp_path):
    """``record --ros-args -r __ns:=/rig2`` records the /rig2 topics (as --namespace /rig2
    would), its status is ``/rig2/recorder: bag`` with hardware_id ``/rig2/recorder``."""
    ros = Ros(165)
    try:
        out = tmp_path / "bag"
        twin = SyntheticTwin(ros.ctx, "/rig2", imu=False)
        rec = ros.popen(
            "record", "--out", out, "--ros-args", "-r", "__ns:=/rig2", log=tmp_path / "rec.err"
        )
        assert twin.wait_matched(1, 60, list(twin.wave_pub.values())), (
            tmp_path / "rec.err"
        ).read_text()
        twin.run(2.0)
        ros.spin(2.5)  # at least one recorder status
        rec.send_signal(signal.SIGINT)
        assert rec.wait(60) == 0, (tmp_path / "rec.err").read_text()
        from rotor_twin.bag import BagReader

        waves = [f"/rig2/{s}/waveform" for s in ("disk", "bearing_left", "bearing_right")]
        with BagReader(out) as b:
            assert not [t for t in b.topics if t.startswith(NS + "/")], list(b.topics)
            for w in waves:
                assert b.topics[w].message_count == twin.published[w] == 40, w
            statuses = [
                st for m in b.messages(topics=["/diagnostics"]) for st in b.decode(m)["status"]
            ]
        rs = [st for st in statuses if st["name"] == "/rig2/recorder: bag"]
        assert rs and {st["hardware_id"] for st in rs} == {"/rig2/recorder"}
    finally:
        ros.close()


def test_messages_are_taken_without_the_executor(tmp_path):
    """The recorder takes its messages from the middleware in its own thread: with its node
    never spun (an executor held up by a slow callback, or starved on a loaded machine) every
    message the publisher sends is received, written with its receive time, nothing lost.

    (Executor-driven, the paced IMU and joint states waited in the reader queues whenever
    the executor fell behind: seconds late in the bag, and lost once a queue overflowed.)"""
    from rclpy.context import Context

    from rotor_twin.bag import BagReader
    from rotor_twin.bag.writer import BagWriter
    from rotor_twin.ros.recorder import Recorder

    ros = Ros(166)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros.domain)
    rec, stopped = None, False
    try:
        bag = BagWriter(tmp_path / "bag", compression="none")
        rec = Recorder(bag, context=ctx, namespace=NS, publish_status=False, fetch_params=False)
        rec.start()  # subscribes the contract's topics at once; nothing spins rec.node
        twin = SyntheticTwin(ros.ctx, NS, imu=True)
        assert twin.wait_matched(1, 60), "the recorder's subscriptions never matched"
        twin.run(3.0)
        topics = twin.topics()
        sent = {t: twin.published[t] for t in topics}
        assert all(sent.values()), sent

        def received():
            return {t: rec.topics[t].received for t in topics}

        wait_for(lambda: received() == sent, 15.0)
        assert received() == sent
        rep, stopped = rec.stop(), True
        assert rep["dropped"] == 0 and rep["transport_gaps"] == 0, rep
        assert rep["written"] == rep["received"], rep
        with BagReader(tmp_path / "bag") as b:
            after_publish = [m.log_time - m.publish_time for m in b.messages(topics=topics)]
        assert len(after_publish) == sum(sent.values())
        # logged at the middleware's receive time (generous: a loaded machine)
        assert np.percentile(after_publish, 99) < 1e9, np.percentile(after_publish, 99)
        twin.destroy()
    finally:
        if rec is not None:
            if not stopped:
                rec.stop()
            rec.destroy()
        rclpy.shutdown(context=ctx)
        ros.close()


def test_metadata_yaml_text_is_the_same_with_libyaml():
    """metadata.yaml is emitted by libyaml when PyYAML has it (the recorder rewrites it twice a
    second, holding the GIL): the text is the one PyYAML's own emitter writes."""
    import yaml

    from rotor_twin.bag import metadata as md
    from rotor_twin.bag import qos as bag_qos

    prof = bag_qos.profile_dict()
    topics = [
        {
            "name": f"{NS}/{s}/imu",
            "type": "sensor_msgs/msg/Imu",
            "offered_qos_profiles": [prof],
            "type_description_hash": "RIHS01_" + "ab" * 32,
            "message_count": 1250 * i,
        }
        for i, s in enumerate(("disk", "bearing_left", "bearing_right"))
    ]
    files = [{"path": "b_0.mcap", "start": 1_700_000_000_000_000_000, "end": None}]
    custom = {"rotor_twin.twin_params": '{"a": 1, "b": "x: y", "c": [1, 2]}', "n": "0", "e": ""}
    doc = md.build(topics, files, custom)
    text = md.dumps(doc)
    ref = yaml.dump(
        doc,
        Dumper=bag_qos.YamlDumper,
        sort_keys=False,
        default_flow_style=False,
        allow_unicode=True,
    )
    assert text == ref
    assert yaml.safe_load(text) == doc
