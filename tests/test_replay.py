"""rotor-twin replay: timing at rate 1 and 4, bytes unchanged, and a monitor fed by the replay
raising the same alarms as the live monitor recorded in the bag (and rotor-twin diagnose BAG
finding them too).  ROS_DOMAIN_ID 170-179, discovery on localhost.
"""

from __future__ import annotations

import hashlib
import json
import signal
import threading
import time

import numpy as np
import pytest

import rclpy  # noqa: F401  (a dependency: missing means a broken install)
import rosbags  # noqa: F401  (a dependency: missing means a broken install)

from test_record import (
    NS,
    WAVES,
    RawProbe,
    Ros,
    same_payload,
    stamp_of,
    wait_for_file,
)  # noqa: E402

from rotor_twin.bag import BagReader  # noqa: E402
from rotor_twin.ros.synthetic import T0_NS, SyntheticTwin, synthetic_bag  # noqa: E402
from rotor_twin.ros.recorder import msg_class  # noqa: E402
from rotor_twin import contract as C  # noqa: E402


def _synthetic_bag(path, seconds=4.0):
    """A bag like the recorder writes for the twin (waveforms, imu bursts, joint states),
    with log times on the twin's schedule plus per-message jitter."""
    return synthetic_bag(path, seconds, domain=179, namespace=NS)


MONITOR_INPUTS = WAVES + [C.joint_states_topic(NS)]


@pytest.mark.parametrize(
    "rate,domain,topics,seconds", [(1.0, 170, None, 4.0), (4.0, 171, MONITOR_INPUTS, 16.0)]
)
def test_replay_timing_and_bytes(tmp_path, rate, domain, topics, seconds):
    """Replay a full-rate bag (every topic at rate 1: 910 messages/s, 4 s; the monitor's inputs
    at rate 4, 16 s of bag in 4 s); a recorder (DDS receive time stamps, so subscriber-side
    executor delays do not count) captures it: same messages, same bytes, in order, the
    recorded timing scaled by the rate.  Timing only as bounds a loaded machine meets (the
    tight figures, p99 publish lateness <= 10 ms, are measured by scripts/bench_replay.py)."""
    bag = _synthetic_bag(tmp_path / "syn", seconds=seconds)
    with BagReader(bag) as b:
        original = {}
        for m in b.messages(topics=topics):
            original.setdefault(m.topic, []).append((m.log_time, m.data))
    ros = Ros(domain)
    try:
        rep, e = _replay_and_record(ros, tmp_path / "run", bag, original, rate, topics)
        print(
            f"rate {rate:g}: {e.size} messages, |timing error| p50 "
            f"{np.percentile(np.abs(e), 50):.2f} ms, p99 {np.percentile(np.abs(e), 99):.2f} ms, "
            f"max {np.abs(e).max():.2f} ms; replay lateness {rep['lateness']}"
        )
        assert rep["messages"] == sum(len(v) for v in original.values())
        # the replay kept to the schedule: a message late by a second would mean it fell behind
        assert rep["lateness"]["p50_ms"] < 50.0 and rep["lateness"]["p99_ms"] < 1000.0, rep
        # end to end (receiver scheduling and DDS included): typical error
        assert float(np.percentile(np.abs(e), 50)) < 50.0
        base_log = min(v[0][0] for v in original.values())
        span = (max(v[-1][0] for v in original.values()) - base_log) / 1e9 / rate
        assert abs(rep["elapsed_s"] - span) < 1.0 + 0.2 * span, (rep["elapsed_s"], span)
    finally:
        ros.close()


def _replay_and_record(ros, work, bag, original, rate, topics):
    """Record while ``bag`` is replayed; check every message arrived with its bytes; return the
    replay's report and the end-to-end timing errors (ms, median removed)."""
    work.mkdir()
    out = work / "again"
    rec = ros.popen(
        "record", "--out", out, "--topics", *original, "--no-status", log=work / "rec.err"
    )
    wait_for_file(out / "metadata.yaml")
    ros.spin_until(lambda: all(ros.subscribed(t, "recorder") for t in original), 60, "the recorder")
    sel = ["--topics", *topics] if topics else []
    p = ros.popen(
        "replay", bag, "--rate", rate, *sel, "--wait", "30", "--json", log=work / "replay.err"
    )
    ros.spin_until(lambda: p.poll() is not None, 120, "the replay to finish")
    out_json, _ = p.communicate()
    assert p.returncode == 0, (work / "replay.err").read_text()
    rep = json.loads(out_json)
    time.sleep(1.0)
    rec.send_signal(signal.SIGINT)
    assert rec.wait(60) == 0, (work / "rec.err").read_text()
    with BagReader(out) as b:
        again = {}
        for m in b.messages():
            again.setdefault(m.topic, []).append((m.log_time, m.data))
    errors = []
    base_log = min(v[0][0] for v in original.values())
    for topic, msgs in original.items():
        arrived = again.get(topic, [])
        assert len(arrived) == len(msgs), f"{topic}: {len(arrived)} of {len(msgs)} arrived"
        for (lt, data), (arr, rdata) in zip(msgs, arrived, strict=True):
            assert same_payload((hashlib.sha1(data).hexdigest(), len(data)), rdata), (
                f"{topic}: bytes changed"
            )
            errors.append(arr - (lt - base_log) / rate)
    e = np.asarray(errors, dtype=np.float64)
    return rep, (e - np.median(e)) / 1e6


def test_replay_options(tmp_path):
    """--start, --topics and --remap; the waveforms go to the remapped name."""
    bag = _synthetic_bag(tmp_path / "syn", seconds=2.0)
    ros = Ros(172)
    try:
        new = "/replayed/disk/waveform"
        probe = RawProbe(ros, [new])
        p = ros.popen(
            "replay",
            bag,
            "--topics",
            WAVES[0],
            "--remap",
            f"{WAVES[0]}:={new}",
            "--start",
            "1",
            "--rate",
            "2",
            "--wait",
            "30",
            "--json",
            log=tmp_path / "replay.err",
        )
        ros.spin_until(lambda: p.poll() is not None, 60, "the replay to finish")
        ros.spin(0.3)
        out, _ = p.communicate()
        assert p.returncode == 0, (tmp_path / "replay.err").read_text()
        rep = json.loads(out)
        assert rep["published"] == {WAVES[0]: 20} and len(probe.got[new]) == 20
        assert stamp_of(probe.got[new][0][1]) == T0_NS + 20 * 50_000_000
    finally:
        ros.close()


@pytest.mark.ros
def test_replay_clock_drives_a_sim_time_node(tmp_path):
    """``--clock``: /clock carries the bag's time scaled by --rate (here 4), so a node with
    use_sim_time reads, when each replayed block arrives, the block's recorded log time."""
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    bag = _synthetic_bag(tmp_path / "syn", seconds=4.0)
    with BagReader(bag) as b:
        logged = {(m.topic, stamp_of(m.data)): m.log_time for m in b.messages(topics=WAVES)}
        first, last = b.time_range()
    ros = Ros(176)
    try:
        sim = rclpy.create_node(
            "sim_time_probe",
            context=ros.ctx,
            parameter_overrides=[Parameter("use_sim_time", value=True)],
        )
        ros.ex.add_node(sim)
        seen = []  # (sim time when a block arrived, its recorded log time)
        ticks = []
        for w in WAVES:
            sim.create_subscription(
                msg_class("sensor_msgs/msg/PointCloud2"),
                w,
                lambda d, w=w: seen.append(
                    (sim.get_clock().now().nanoseconds, logged[(w, stamp_of(d))])
                ),
                C.WAVEFORM_QOS.profile(),
                raw=True,
            )
        sim.create_subscription(
            Clock,
            "/clock",
            lambda m: ticks.append(m.clock.sec * 1_000_000_000 + m.clock.nanosec),
            QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT),
        )
        p = ros.popen(
            "replay",
            bag,
            "--rate",
            "4",
            "--topics",
            *WAVES,
            "--clock",
            "--wait",
            "30",
            "--json",
            log=tmp_path / "replay.err",
        )
        ros.spin_until(lambda: p.poll() is not None, 120, "the replay to finish")
        ros.spin(0.5)
        out, _ = p.communicate()
        assert p.returncode == 0, (tmp_path / "replay.err").read_text()
        rep = json.loads(out)
        assert rep["clock_hz"] == 100.0 and rep["messages"] == len(logged)
        # 100 Hz of wall time over a ~1 s replay (the bag's 4 s at rate 4)
        assert 0.7 * 100 * rep["elapsed_s"] <= rep["clock_messages"] <= 1.3 * 100 * rep["elapsed_s"]
        assert len(ticks) >= 0.7 * rep["clock_messages"], (len(ticks), rep["clock_messages"])
        assert ticks == sorted(ticks) and first <= ticks[0] < first + 50_000_000
        assert last - 200_000_000 <= ticks[-1] <= last
        assert len(seen) == len(logged)
        err_ms = np.array([now - lt for now, lt in seen]) / 1e6
        print(
            f"sim time - recorded log time at arrival: p50 {np.median(err_ms):.1f} ms, "
            f"min {err_ms.min():.1f}, max {err_ms.max():.1f} ms (bag time, rate 4)"
        )
        # the sim clock reads the block's bag time: within one clock tick (40 ms of bag time at
        # rate 4) plus delivery typically, within 2 s of bag time (0.5 s of wall time: this
        # process's executor on a loaded machine) always
        assert abs(float(np.median(err_ms))) < 100.0 and np.abs(err_ms).max() < 2000.0
        sim.destroy_node()
    finally:
        ros.close()


def test_replay_ros_args_remap(tmp_path):
    """``--ros-args -r FROM:=TO`` remaps a replayed topic as --remap does."""
    bag = _synthetic_bag(tmp_path / "syn", seconds=1.0)
    ros = Ros(177)
    try:
        new = "/remapped_by_ros_args/disk/waveform"
        probe = RawProbe(ros, [new])
        p = ros.popen(
            "replay",
            bag,
            "--topics",
            WAVES[0],
            "--wait",
            "30",
            "--json",
            "--ros-args",
            "-r",
            f"{WAVES[0]}:={new}",
            log=tmp_path / "replay.err",
        )
        ros.spin_until(lambda: p.poll() is not None, 60, "the replay to finish")
        ros.spin(0.3)
        out, _ = p.communicate()
        assert p.returncode == 0, (tmp_path / "replay.err").read_text()
        assert json.loads(out)["published"] == {WAVES[0]: 20}
        assert len(probe.got[new]) == 20
    finally:
        ros.close()


# ------------------------------------------------------------------ replay into a monitor
def _alarms_from_probe(arrays_raw, ns=NS):
    from rotor_twin.bag.cdr import Decoder
    from rotor_twin.bag.msgdefs import message_definition
    from rotor_twin.io.bag import alarm_changes

    dec = Decoder.from_schema(
        "diagnostic_msgs/msg/DiagnosticArray",
        message_definition("diagnostic_msgs/msg/DiagnosticArray")[1],
    )
    return alarm_changes([dec.decode(d) for _, d in arrays_raw], ns)[0]


def _key(alarms):
    return [(a["sensor"], a["fault"], a["from"], a["to"], round(a["t"], 3)) for a in alarms]


#: stream seconds of the live bag
LIVE_S = 8


@pytest.fixture(scope="module")
def live_bag(tmp_path_factory):
    """8 s of the twin (outer-race fault) with the live monitor, recorded (its alarms come at
    t = 5 s: the bag has 3 s of stream after them, plus what the monitor takes to catch up)."""
    tmp = tmp_path_factory.mktemp("live")
    out = tmp / "live"
    ros = Ros(173)
    try:
        rec = ros.popen("record", "--out", out, log=tmp / "rec.err")
        mon = ros.popen("monitor", log=tmp / "mon.err")
        wait_for_file(out / "metadata.yaml")
        ros.spin_until(
            lambda: all(
                ros.subscribed(t, "recorder") and ros.subscribed(t, "monitor") for t in WAVES
            ),
            60,
            "the recorder's and the monitor's subscriptions",
        )
        # the twin waits for both (recorder, monitor) before its first block, as `up` has it
        twin = ros.popen(
            "twin",
            "--preset",
            "outer",
            "--duration",
            LIVE_S,
            "--start-subscribers",
            "2",
            log=tmp / "twin.err",
        )
        ros.spin_until(lambda: twin.poll() is not None, 180, "the twin to finish")
        ros.spin(2.0)
        for p in (mon, rec):
            p.send_signal(signal.SIGINT)
        assert rec.wait(60) == 0, (tmp / "rec.err").read_text()
        # (it once ran on after SIGINT: the session had inherited SIGINT ignored, and so had
        # the monitor; tests/conftest.py's pytest_configure restores it for the children)
        assert mon.wait(30) == 0, (tmp / "mon.err").read_text()[-2000:]
    finally:
        ros.close()
    from rotor_twin.io.bag import live_alarms

    with BagReader(out) as b:
        alarms, start = live_alarms(b, NS)
        first = {}
        for m in b.messages(topics=WAVES):
            first.setdefault(m.topic, np.frombuffer(b.decode(m)["data"], dtype="<f8", count=1)[0])
            if len(first) == len(WAVES):
                break
    # the recorder was subscribed first: the twin waits for the match, the bag starts at t = 0
    assert first == {w: 0.0 for w in WAVES}, first
    assert alarms, "the live monitor raised no alarm: " + (tmp / "mon.err").read_text()[-2000:]
    print(f"live alarms (monitor started at t = {start}): {_key(alarms)}")
    return out, alarms, start


def _replay_start(bag, live_start):
    """--start (s) that begins the replay at the block the live monitor started with."""
    with BagReader(bag) as b:
        first = b.time_range()[0]
        if live_start is None:
            return 0.0
        k_live = round(live_start * 25600)
        times = []
        for m in b.messages(topics=WAVES):
            d = b.decode(m)
            t0 = np.frombuffer(d["data"], dtype="<f8", count=1)[0]
            if round(t0 * 25600) == k_live:
                times.append(m.log_time)
                if len(times) == len(WAVES):
                    break
    return max(0.0, (min(times) - first) / 1e9 - 0.001)


def _warm_up(ros, diag, live_start):
    """Feed the monitor 0.5 s of synthetic blocks first: its numba kernels load on the first
    block (seconds), which must not stall the timed replay.  The replay then starts a new
    stream for the monitor (t back near 0: a restart; or a jump forward: a gap), so its
    analysis starts afresh at the replay's first block, as the live one did."""
    from rotor_twin.bag.cdr import Decoder
    from rotor_twin.bag.msgdefs import message_definition

    start_k = 100 * 25600 if (live_start or 0.0) < 1.0 else 0
    twin = SyntheticTwin(ros.ctx, NS, imu=False, sensors=None)
    try:
        assert twin.wait_matched(1, 30, list(twin.wave_pub.values()))
        twin.run(0.5, start_k=start_k)

        dec = Decoder.from_schema(
            "diagnostic_msgs/msg/DiagnosticArray",
            message_definition("diagnostic_msgs/msg/DiagnosticArray")[1],
        )

        def warmed():
            # the stream status counts the samples fed: > 0 once the first block (and the
            # kernels' load) is done.  Not its state: with use_sim_time the monitor's clock
            # stands still while it loads, then jumps, so by the next status the 0.5 s of
            # blocks can already read "stale" (it did so on a loaded CI machine)
            for _, d in diag.got["/diagnostics"]:
                if b"monitor: stream" not in d:
                    continue
                for st in dec.decode(d)["status"]:
                    if st["name"].endswith("monitor: stream"):
                        vals = {kv["key"]: kv["value"] for kv in st["values"]}
                        if int(vals.get("samples") or 0) > 0:
                            return True
            return False

        ros.spin_until(warmed, 120, "the monitor to take the warm-up blocks")
    finally:
        twin.node.destroy_node()
    diag.got["/diagnostics"].clear()
    ros.spin(0.5)


@pytest.mark.parametrize("rate,domain", [(1.0, 174), (4.0, 175)])
def test_replay_into_monitor_gives_the_live_alarms(tmp_path, live_bag, rate, domain):
    bag, live, live_start = live_bag
    start = _replay_start(bag, live_start)
    ros = Ros(domain)
    try:
        diag = RawProbe(
            ros,
            ["/diagnostics"],
            "diagnostic_msgs/msg/DiagnosticArray",
            C.DIAGNOSTICS_QOS.profile(),
        )
        mon = ros.popen("monitor", "--bearing", "paper", log=tmp_path / "mon.err")
        ros.spin_until(
            lambda: all(ros.subscribed(t, "monitor") for t in WAVES),
            60,
            "the monitor's subscriptions",
        )
        _warm_up(ros, diag, live_start)
        p = ros.popen(
            "replay",
            bag,
            "--rate",
            rate,
            "--start",
            f"{start:.6f}",
            "--topics",
            *MONITOR_INPUTS,
            "--wait",
            "30",
            "--json",
            log=tmp_path / "replay.err",
        )
        ros.spin_until(lambda: p.poll() is not None, 120, "the replay to finish")
        out_json, _ = p.communicate()
        assert p.returncode == 0, (tmp_path / "replay.err").read_text()
        rep = json.loads(out_json)
        print(f"replay x{rate:g} into the monitor: lateness {rep['lateness']}")
        assert rep["lateness"]["p99_ms"] < 1000.0, rep["lateness"]  # kept to the schedule
        ros.spin(3.0)
        mon.send_signal(signal.SIGINT)
        mon.wait(30)
        ros.spin(0.2)
        replayed = _alarms_from_probe(diag.got["/diagnostics"])
        print("live:", _key(live))
        print(f"replay x{rate:g}:", _key(replayed))
        assert _key(replayed) == _key(live), (tmp_path / "mon.err").read_text()[-3000:]
    finally:
        ros.close()


def _transitions_with_stamps(arrays, ns=NS):
    """The alarm transitions of decoded DiagnosticArrays (in order), each with the header
    stamp (ns) of the array that first carried it and the monitor's ``lag_s`` in it (how far
    its clock was past the data it had analysed: processing delay, in the clock's time)."""
    from rotor_twin.io.bag import alarm_changes

    out = []
    for i in range(len(arrays)):
        changes = alarm_changes(arrays[: i + 1], ns)[0]
        stamp = int(arrays[i]["header"]["stamp"]["sec"]) * 1_000_000_000 + int(
            arrays[i]["header"]["stamp"]["nanosec"]
        )
        lag = 0.0
        for st in arrays[i]["status"]:
            if st["name"] == f"{ns}/monitor: stream":
                v = {kv["key"]: kv["value"] for kv in st["values"]}.get("lag_s") or "0"
                try:
                    lag = float(v)
                except ValueError:  # not a number: no lag known
                    lag = 0.0
        out += [dict(a, stamp=stamp, lag_s=lag) for a in changes[len(out) :]]
    return out


class _TestClock:
    """Publishes /clock from the test (before the replay's own clock takes over)."""

    def __init__(self, ros, start_ns):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        self.msg = Clock()
        self.pub = ros.node.create_publisher(
            Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        )
        self.start_ns, self.t0 = start_ns, time.monotonic_ns()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.stop.wait(0.01):
            ns = self.start_ns + time.monotonic_ns() - self.t0
            self.msg.clock.sec, self.msg.clock.nanosec = divmod(ns, 1_000_000_000)
            self.pub.publish(self.msg)

    def close(self):
        self.stop.set()
        self.thread.join(5)


@pytest.mark.ros
@pytest.mark.slow
def test_replay_clock_into_a_sim_time_monitor_gives_the_live_alarms_at_bag_time(tmp_path, live_bag):
    """``replay --rate 4 --clock`` into ``monitor --ros-args -p use_sim_time:=true``: the same
    alarm transitions as the live run, each stamped (the monitor's clock = /clock = bag time)
    within one monitor hop (update_s, 0.5 s) of the live one's stamp in the bag, plus the
    processing lag both monitors report with it (``lag_s``; at rate 4 a monitor delayed by a
    loaded machine is 4 s of bag time late per wall second: 38 ms in all at load 17 once,
    ~3 s at load 18 another time)."""
    from rotor_twin.bag.cdr import Decoder
    from rotor_twin.bag.msgdefs import message_definition

    bag, _live, live_start = live_bag
    start = _replay_start(bag, live_start)
    with BagReader(bag) as b:
        live_arrays = [b.decode(m) for m in b.messages(topics=["/diagnostics"])]
        bag_first = b.time_range()[0]
    live = _transitions_with_stamps(live_arrays)
    ros = Ros(178)
    clock = None
    try:
        diag = RawProbe(
            ros,
            ["/diagnostics"],
            "diagnostic_msgs/msg/DiagnosticArray",
            C.DIAGNOSTICS_QOS.profile(),
        )
        # the monitor's clock runs from a minute before the bag while it warms up
        clock = _TestClock(ros, bag_first - 60_000_000_000)
        mon = ros.popen(
            "monitor",
            "--bearing",
            "paper",
            "--ros-args",
            "-p",
            "use_sim_time:=true",
            log=tmp_path / "mon.err",
        )
        ros.spin_until(
            lambda: all(ros.subscribed(t, "monitor") for t in WAVES),
            60,
            "the monitor's subscriptions",
        )
        _warm_up(ros, diag, live_start)
        clock.close()
        p = ros.popen(
            "replay",
            bag,
            "--rate",
            "4",
            "--clock",
            "--start",
            f"{start:.6f}",
            "--topics",
            *MONITOR_INPUTS,
            "--wait",
            "30",
            "--json",
            log=tmp_path / "replay.err",
        )
        ros.spin_until(lambda: p.poll() is not None, 120, "the replay to finish")
        out_json, _ = p.communicate()
        assert p.returncode == 0, (tmp_path / "replay.err").read_text()
        assert json.loads(out_json)["clock_messages"] > 0
        ros.spin(3.0)
        mon.send_signal(signal.SIGINT)
        mon.wait(30)
        ros.spin(0.2)
        dec = Decoder.from_schema(
            "diagnostic_msgs/msg/DiagnosticArray",
            message_definition("diagnostic_msgs/msg/DiagnosticArray")[1],
        )
        replayed = _transitions_with_stamps([dec.decode(d) for _, d in diag.got["/diagnostics"]])
        print("live:", [(_key([a])[0], a["stamp"]) for a in live])
        print("replay x4 on /clock:", [(_key([a])[0], a["stamp"]) for a in replayed])
        assert _key(replayed) == _key(live), (tmp_path / "mon.err").read_text()[-3000:]
        hop_s = 0.5  # the monitor's update_s
        pairs = list(zip(replayed, live, strict=True))
        dt = [(r["stamp"] - a["stamp"]) / 1e9 for r, a in pairs]
        lags = [(r["lag_s"], a["lag_s"]) for r, a in pairs]
        print(f"replayed - live stamps (s of bag time): {[round(x, 3) for x in dt]}; lags {lags}")
        # not wall time (minutes after the bag): bag time, up to a hop and the reported lags
        assert all(
            abs(x) <= hop_s + abs(lr) + abs(la) for x, (lr, la) in zip(dt, lags, strict=True)
        ), (dt, lags)
    finally:
        if clock is not None:
            clock.close()
        ros.close()


def test_diagnose_bag_matches_the_live_alarms(live_bag, cli):
    bag, live, _ = live_bag
    t0 = time.monotonic()
    r = cli("diagnose", bag, "--json", timeout=300)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["format"] == "bag"
    timeline = [
        {"t": e["t"], "sensor": e["sensor"], "fault": e["fault"], "from": e["from"], "to": e["to"]}
        for e in rep["timeline"]
    ]
    assert _key(timeline) == _key(live)
    # faster than real time (the bag holds LIVE_S = 8 s of signal)
    assert time.monotonic() - t0 < rep["duration_s"] + 30
    r = cli("diagnose", bag, timeout=300)
    assert "alarm timeline:" in r.stdout and "outer_race" in r.stdout
