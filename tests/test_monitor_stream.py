"""The monitor node's ROS-free parts: BlockStream (matching, gaps, restarts, joining) and the
serialized-waveform reader (the contract's layout read from the CDR bytes = rclpy's decode)."""

from __future__ import annotations

import numpy as np

from rotor_twin import contract as C
from rotor_twin.monitor import ChannelConfig, MonitorConfig
from rotor_twin.monitor.status import fault_status, stream_status
from rotor_twin.monitor.stream import CONFIRM_BLOCKS, JOIN_BLOCKS, BlockStream

FS = 25600.0
N = 1280


def _cfg(fs: float, geometry: object) -> MonitorConfig:
    return MonitorConfig(
        fs=fs,
        bearing=geometry,
        channels=[
            ChannelConfig("bearing_left"),
            ChannelConfig("bearing_right"),
            ChannelConfig("disk", role="disk"),
        ],
        window_s=1.0,
        update_s=0.5,
    )


def _block(k0: int, sensor: str, rng: np.random.Generator) -> dict:
    t = np.arange(k0, k0 + N) / FS
    cols = {"t": t, "ay": 0.3 * np.sin(2 * np.pi * 30 * t) + 0.05 * rng.standard_normal(N)}
    if sensor == "disk":
        cols["shaft_angle"] = 2 * np.pi * 30 * t
    return cols


def _stream() -> tuple[BlockStream, list]:
    logs: list = []
    st = BlockStream(
        C.SENSORS, "disk", "ay", _cfg, now_ns=lambda: 0, log=lambda lv, m: logs.append((lv, m))
    )
    st.geometry = "paper"
    return st, logs


def test_block_stream_feeds_matched_blocks_and_counts_gaps_restarts_duplicates() -> None:
    rng = np.random.default_rng(3)
    st, logs = _stream()
    st.add("disk", _block(0, "disk", rng), 0)  # joining: only one sensor got the first block
    k = N
    for _ in range(JOIN_BLOCKS + 30):
        for s in C.SENSORS:
            st.add(s, _block(k, s, rng), k)
        k += N
    assert st.stats == {
        "gaps": 0,
        "missing_samples": 0,
        "restarts": 0,
        "samples": k - N,
        "dropped": 0,
        "foreign": 0,
    }
    assert st.evaluations > 0 and any("joining" in m for _, m in logs)
    k += N  # one block lost on every sensor: one gap
    for _ in range(2):
        for s in C.SENSORS:
            st.add(s, _block(k, s, rng), k)
        k += N
    assert st.stats["gaps"] == 1 and st.stats["missing_samples"] == N
    for s in C.SENSORS:  # a duplicate of the last block
        st.add(s, _block(k - N, s, rng), k - N)
    assert st.stats["dropped"] == 3
    samples = st.stats["samples"]
    for i in range(CONFIRM_BLOCKS):  # t back to 0, the old stream silent: a restart, not a gap
        assert st.stats["restarts"] == 0
        for s in C.SENSORS:
            st.add(s, _block(i * N, s, rng), 0)
    assert st.stats["restarts"] == 1 and st.stats["gaps"] == 1
    assert st.stats["samples"] == samples + CONFIRM_BLOCKS * N  # the held blocks: none lost
    level, msg, vals = stream_status(st, 0.5, speed_hz=30.0, bearing="paper", waiting_for="x")
    assert level == "warn" and "gap" in msg and vals["gaps"] == "1" and vals["restarts"] == "1"
    level, _, vals = fault_status("bearing_left", "inner_race", None, st.monitor)
    assert level == "ok" and vals["score_unit"] == "dB"


def test_a_second_publisher_from_t0_is_ignored_not_a_restart() -> None:
    """A second twin started in the namespace publishes from t = 0 for a moment before it
    refuses: its blocks, interleaved with the running stream, are counted as foreign; the
    running analysis sees no restart, no gap, every one of its own samples."""
    rng = np.random.default_rng(6)
    st, logs = _stream()
    k = 0
    for _ in range(JOIN_BLOCKS + 10):
        for s in C.SENSORS:
            st.add(s, _block(k, s, rng), k)
        k += N
    evals = st.evaluations
    for i in range(3 * CONFIRM_BLOCKS):  # interleaved: running, newcomer, running, ...
        for s in C.SENSORS:
            st.add(s, _block(k, s, rng), k)
        k += N
        for s in C.SENSORS:
            st.add(s, _block(i * N, s, rng), 0)
    for _ in range(10):
        for s in C.SENSORS:
            st.add(s, _block(k, s, rng), k)
        k += N
    assert st.stats["restarts"] == 0 and st.stats["gaps"] == 0, st.stats
    assert st.stats["foreign"] == 3 * 3 * CONFIRM_BLOCKS, st.stats
    assert st.stats["samples"] == k and st.evaluations > evals
    assert any("another publisher" in m for _, m in logs)
    level, msg, vals = stream_status(st, 0.0, speed_hz=30.0, bearing="paper", waiting_for="x")
    assert level == "warn" and "another publisher" in msg and vals["foreign"] == "36"


def test_block_stream_keeps_blocks_until_the_geometry_is_known() -> None:
    rng = np.random.default_rng(4)
    st, _ = _stream()
    st.geometry = None
    for i in range(JOIN_BLOCKS + 20):
        for s in C.SENSORS:
            st.add(s, _block(i * N, s, rng), 0)
    assert st.monitor is None and st.stats["samples"] == 0
    st.geometry = "paper"
    for s in C.SENSORS:
        st.add(s, _block((JOIN_BLOCKS + 20) * N, s, rng), 0)
    assert st.stats["samples"] == (JOIN_BLOCKS + 21) * N and st.stats["dropped"] == 0


def test_waveform_reader_reads_the_contract_layout_like_rclpy() -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import PointCloud2

    from rotor_twin.contract.pointcloud import decode, pack, to_pointcloud
    from rotor_twin.ros.monitor_wire import WaveformReader

    rng = np.random.default_rng(5)
    for s in C.SENSORS:
        f = C.waveform_fields(s)
        for frame in ("", "a", "rotor_twin/" + s, "/fleet12/bearing_right"):
            for n in (0, 1, 5):
                cols = {x.name: rng.standard_normal(n) for x in f}
                msg = to_pointcloud(PointCloud2(), f, pack(f, cols))
                msg.header.frame_id = frame
                msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
                reader = WaveformReader(s, ("t", "ay", "shaft_angle"))
                stamp, got = reader.read(serialize_message(msg))
                assert reader.fast == 1 and stamp == 12 * 10**9 + 345
                ref = decode(msg)
                assert set(got) == {"t", "ay"} | ({"shaft_angle"} if s == "disk" else set())
                assert all(np.array_equal(got[k], ref[k]) for k in got)
    # another layout (fields reversed): deserialized by rclpy, every field returned
    f = tuple(reversed(C.waveform_fields("disk")))
    msg = to_pointcloud(PointCloud2(), f, pack(f, {x.name: np.arange(3.0) for x in f}))
    reader = WaveformReader("disk", ("t", "ay", "shaft_angle"))
    _, got = reader.read(serialize_message(msg))
    assert reader.slow == 1 and set(got) == {x.name for x in f}
    assert np.array_equal(got["ay"], np.arange(3.0))
