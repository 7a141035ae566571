"""The twin's messages without DDS: the serialized waveforms are the message rclpy would
serialize (the same fields and data bytes; CDR padding bytes are unspecified), and the
paced IMU / JointState instants are released on schedule, a late publisher's backlog
spread out (never more than one instant per release), every instant published once and
in order."""

from __future__ import annotations

import numpy as np
import pytest

from rotor_twin import contract as C
from rotor_twin.contract.pointcloud import decode, pack, pointfields, to_pointcloud
from rotor_twin.ros import twin_messages as TM
from rotor_twin.twin.engine import Block

FS = 25600.0
FRAMES = {s: C.frame_id("/test_ns", s) for s in C.SENSORS}


def _block(k0: int, n: int, due: float, reset: bool = False) -> Block:
    rng = np.random.default_rng(k0)
    t = np.arange(k0, k0 + n) / FS
    d = {"t": t, "shaft_angle": 2 * np.pi * 30 * t, "speed_hz": np.full(n, 30.0)}
    for s in C.SENSORS:
        for c in ("x", "y", "ax", "ay"):
            d[f"{s}_{c}"] = rng.normal(size=n)
    stamp = 1_700_000_000_123_456_789 + round(k0 * 1e9 / FS)
    return Block(k0, d, stamp, FS, reset, due, 9.81)


@pytest.mark.parametrize("n", [1280, 7, 1])
def test_serialized_waveforms_are_what_rclpy_serializes(n):
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import PointCloud2

    b = _block(12_345, n, 1.0)
    got = dict(TM.WaveformBuilder(FRAMES).serialized(b))
    assert set(got) == set(C.SENSORS)
    for s in C.SENSORS:
        f = C.waveform_fields(s)
        cols = {c: b.data[f"{s}_{c}"] for c in ("x", "y", "ax", "ay")}
        cols["t"] = b.data["t"]
        if s == "disk":
            cols["shaft_angle"] = b.data["shaft_angle"]
        msg = PointCloud2()
        TM.set_stamp(msg.header, b.stamp_ns)
        msg.header.frame_id = FRAMES[s]
        to_pointcloud(msg, f, pack(f, cols), pointfields(f))
        assert len(got[s]) == len(serialize_message(msg)), s
        back = deserialize_message(got[s], PointCloud2)
        for name in ("height", "width", "is_bigendian", "point_step", "row_step", "is_dense"):
            assert getattr(back, name) == getattr(msg, name), name
        assert back.fields == msg.fields
        assert bytes(back.data) == bytes(msg.data)
        assert back.header.frame_id == FRAMES[s]
        assert back.header.stamp.sec * 10**9 + back.header.stamp.nanosec == b.stamp_ns
        dec = decode(back)
        for c, v in cols.items():
            np.testing.assert_array_equal(dec[c], v)


class _Sink:
    def __init__(self) -> None:
        self.imu: dict[str, list] = {s: [] for s in C.SENSORS}
        self.js: list = []

    def imu_cb(self, s: str, data: bytes) -> None:
        self.imu[s].append(data)

    def js_cb(self, data: bytes) -> None:
        self.js.append(data)


def _stamps(raws: list, cls: type) -> list[int]:
    from rclpy.serialization import deserialize_message

    out = []
    for r in raws:
        m = deserialize_message(r, cls)
        out.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
    return out


def test_paced_instants_on_schedule_one_wake_each():
    """On time: each instant at its time (IMU every 4 ms; JointState with the IMU instant
    due within RELEASE_AHEAD_S), all of a block's instants, in order."""
    from sensor_msgs.msg import Imu, JointState

    ps = TM.PacedSamples(FRAMES, 250.0, 100.0)
    sink = _Sink()
    n = 1280
    for i in range(4):
        ps.add(_block(i * n, n, 10.0 + (i + 1) * n / FS, reset=(i == 0)))
    releases = 0
    while len(ps):
        due = ps.next_due()
        assert due is not None
        got = ps.release(due, sink.imu_cb, sink.js_cb)
        assert 0 < got <= len(C.SENSORS) + 1  # one IMU instant (+ one JointState)
        releases += 1
    n_imu = (4 * n - 1) * 250 // int(FS) + 1  # instants 0 .. 0.196 s at 4 ms
    assert [len(v) for v in sink.imu.values()] == [n_imu] * 3
    assert len(sink.js) == (4 * n - 1) * 100 // int(FS) + 1
    assert releases == n_imu  # every JointState instant rode with an IMU one
    st = _stamps(sink.imu["disk"], Imu)
    assert np.all(np.diff(st) > 0)
    assert np.all(np.diff(_stamps(sink.js, JointState)) > 0)


def test_a_late_publisher_spreads_its_backlog_and_drops_beyond_max_lag():
    """Up to CATCH_UP_LAG_S late, woken at each next_due: at most CATCH_UP_BURST instants at once,
    CATCH_UP times their rate on average, nothing lost, in order; more than MAX_LAG_S late: dropped,
    counted; flush publishes the rest."""
    from sensor_msgs.msg import Imu

    ps = TM.PacedSamples(FRAMES, 250.0, 100.0)
    sink = _Sink()
    n = 1280
    for i in range(4):  # 0.2 s of instants, all due by t = 10.2
        ps.add(_block(i * n, n, 10.0 + (i + 1) * n / FS, reset=(i == 0)))
    now, sizes, times = 10.05 + TM.CATCH_UP_LAG_S - 0.01, [], []
    while len(ps):
        due = ps.next_due()
        assert due is not None
        now = max(now, due)
        before = len(ps)
        assert ps.release(now, sink.imu_cb, sink.js_cb) > 0
        sizes.append(before - len(ps))  # instants released now
        times.append(now)
    assert max(sizes) <= TM.CATCH_UP_BURST
    # on average CATCH_UP times the rate (350 instants/s), not at once
    assert times[-1] - times[0] >= (sum(sizes) - TM.CATCH_UP_BURST) / (TM.CATCH_UP * 350) - 1e-9
    assert ps.dropped == 0
    n_imu = (4 * n - 1) * 250 // int(FS) + 1
    assert [len(v) for v in sink.imu.values()] == [n_imu] * 3  # nothing lost, in order
    assert len(sink.js) == (4 * n - 1) * 100 // int(FS) + 1
    assert np.all(np.diff(_stamps(sink.imu["bearing_left"], Imu)) > 0)

    # starved (more than CATCH_UP_LAG_S behind): all that is due at once
    for i in range(4, 8):
        ps.add(_block(i * n, n, 10.0 + (i + 1) * n / FS))
    late = 10.0 + 8 * n / FS + TM.CATCH_UP_LAG_S + 0.01
    queued = len(ps)
    assert ps.release(late, sink.imu_cb, sink.js_cb) > 0 and len(ps) == 0 and queued > 5

    # more than MAX_LAG_S late: dropped to the schedule, counted
    ps.add(_block(8 * n, n, 10.0 + 9 * n / FS))
    queued = len(ps)
    late = 10.0 + 9 * n / FS + TM.MAX_LAG_S + 1.0
    assert queued > 0 and ps.release(late, sink.imu_cb, sink.js_cb) == 0 and len(ps) == 0
    assert ps.dropped == 3 * 13 + 5  # 13 IMU instants (x 3 sensors), 5 JointState
    ps.add(_block(9 * n, n, 20.0))
    left = len(ps)
    assert ps.flush(sink.imu_cb, sink.js_cb) > 0 and len(ps) == 0 and left > 0


def test_a_kind_nobody_reads_is_not_queued_and_resumes_with_the_same_values():
    """``add(b, imu, js)``: a kind without subscribers is neither serialized nor queued (no
    wake-ups for it); switched on again, its instants are byte for byte those of a stream
    that was never switched off (its resampler kept running: no filter transient)."""
    n = 1280
    blocks = [_block(i * n, n, 10.0 + (i + 1) * n / FS, reset=(i == 0)) for i in range(6)]
    always, lazy = TM.PacedSamples(FRAMES, 250.0, 100.0), TM.PacedSamples(FRAMES, 250.0, 100.0)
    want = [(True, True), (False, True), (False, False), (True, False), (True, True), (False, True)]
    for b, (imu, js) in zip(blocks, want, strict=True):
        always.add(b)
        before = len(lazy)
        lazy.add(b, imu, js)
        if not imu and not js:
            assert len(lazy) == before  # nothing queued: no wake-up for this block
        ref = list(always._queue)[len(always) - _count(b) :]
        got = list(lazy._queue)[before:]
        assert got == [q for q in ref if (q[1] == 0 and imu) or (q[1] == 1 and js)]


def _count(b: Block) -> int:
    """Instants (IMU + JointState) of block ``b`` at 250 / 100 Hz."""
    k1 = b.k0 + b.n - 1

    def between(rate: float) -> int:
        return int(np.floor(k1 * rate / FS + 1e-9)) - int(np.ceil(b.k0 * rate / FS - 1e-9)) + 1

    return between(250.0) + between(100.0)
