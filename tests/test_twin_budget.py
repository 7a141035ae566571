"""Issue 18's cheaper paths give what the plain ones gave: the monitor's one-pass sample
indices are numpy's ``rint(t * fs)`` and its first bad step, ``raw_publish`` falls back to
``publish``, ``clock_ns`` falls back to ``now()`` (no DDS)."""

from __future__ import annotations

import numpy as np
import pytest

from rotor_twin.monitor._kernels import sample_indices

FS = 25600.0


def _reference(t: np.ndarray, fs: float) -> tuple[int, int, int, int]:
    k = np.rint(t * fs).astype(np.int64)
    d = np.diff(k)
    if k.size > 1 and not np.all(d == 1):
        bad = int(np.argmax(d != 1))
        return int(k[0]), bad, int(k[bad]), int(k[bad + 1])
    return int(k[0]), -1, int(k[-1]), int(k[-1]) + 1


@pytest.mark.parametrize("n", [1, 2, 1280])
@pytest.mark.parametrize("k0", [0, 123_456_789])
def test_sample_indices_of_a_contiguous_block(n, k0):
    t = (k0 + np.arange(n)) / FS
    assert sample_indices(t, FS) == _reference(t, FS) == (k0, -1, k0 + n - 1, k0 + n)


@pytest.mark.parametrize("jump", [2, 0, -5, 1000])
def test_sample_indices_find_the_first_bad_step(jump):
    k = np.arange(100, 1380)
    k[700:] += jump - 1  # sample 700 follows 699 by `jump` samples
    k[900:] += 3
    t = k / FS
    got = sample_indices(t, FS)
    assert got == _reference(t, FS) == (100, 699, 799, 799 + jump)


def test_sample_indices_of_a_strided_column():
    rec = np.zeros(1280, dtype=[("t", "<f8"), ("x", "<f8")])  # a waveform's field: a view
    rec["t"] = (5 + np.arange(1280)) / FS
    assert sample_indices(rec["t"], FS) == _reference(rec["t"], FS)


def test_raw_publish_and_clock_ns_fall_back_to_the_public_calls():
    from rotor_twin.ros.runtime import clock_ns
    from rotor_twin.ros.twin_messages import raw_publish

    sent: list[bytes] = []

    class Pub:  # no rclpy C++ publisher inside
        def publish(self, m: bytes) -> None:
            sent.append(m)

    raw_publish(Pub())(b"abc")
    assert sent == [b"abc"]

    class Now:
        nanoseconds = 42

    class Clock:  # no handle
        def now(self) -> Now:
            return Now()

    assert clock_ns(Clock())() == 42


def _blocks(sizes: list[int], seed: int = 3) -> list:
    from rotor_twin import contract as C
    from rotor_twin.twin.engine import Block

    rng = np.random.default_rng(seed)
    out, k = [], 1000
    for i, n in enumerate(sizes):
        t = np.arange(k, k + n) / FS
        d = {"t": t, "shaft_angle": 2 * np.pi * 30 * t, "speed_hz": 30.0 + rng.normal(size=n)}
        for s in C.SENSORS:
            for c in ("x", "y", "ax", "ay"):
                d[f"{s}_{c}"] = rng.normal(size=n)
        stamp = 1_700_000_000_987_654_321 + round(k * 1e9 / FS)
        out.append(Block(k, d, stamp, FS, i == 0, 5.0 + (k + n) / FS, 9.81))
        k += n
    return out


@pytest.mark.parametrize("antialias", [True, False])
def test_compiled_resample_is_the_resamplers_bit_for_bit(antialias):
    from rotor_twin.ros.resample import Resampler
    from rotor_twin.twin.wire import ResampleState, resample

    ref = Resampler(FS, 250.0, 3, antialias=antialias)
    st = ResampleState(FS, 250.0, 3, ref.sos)
    rng = np.random.default_rng(0)
    k = 77
    for n in [1, 1, 7, 103, 1280, 1280, 1, 2, 5000]:
        x = rng.normal(size=(3, n))
        t_ref, v_ref = ref.process(k, x)
        m0, v = resample(st, k, x.copy())
        np.testing.assert_array_equal(np.arange(m0, m0 + v.shape[1]) / 250.0, t_ref)
        np.testing.assert_array_equal(v, v_ref)
        k += n
    x = rng.normal(size=(3, 300))  # not contiguous with the last block: starts again
    t_ref, v_ref = ref.process(k + 10, x)
    m0, v = resample(st, k + 10, x.copy())
    np.testing.assert_array_equal(v, v_ref)
    np.testing.assert_array_equal(np.arange(m0, m0 + v.shape[1]) / 250.0, t_ref)


def test_paced_messages_are_the_numpy_paths_bytes():
    """The IMU and JointState bytes queued per block are those of the numpy path (the
    Resampler, SerializedTemplate.many), in the same order, with the same release times."""
    import math

    from rotor_twin import contract as C
    from rotor_twin.ros import twin_messages as TM
    from rotor_twin.ros.resample import Resampler

    frames = {s: C.frame_id("/budget", s) for s in C.SENSORS}
    ps = TM.PacedSamples(frames, 250.0, 100.0)
    imu_rs = Resampler(FS, 250.0, 6, antialias=True)
    js_rs = Resampler(FS, 100.0, 2, antialias=False)
    for b in _blocks([1280, 1280, 7, 1, 1280, 640, 1280]):
        ps.add(b)
        d = b.data
        x = np.stack([d[f"{s}_{a}"] for s in C.SENSORS for a in ("ax", "ay")])
        t_imu, v = imu_rs.process(b.k0, x)
        v[1::2] += b.gravity_m_per_s2
        t_js, w = js_rs.process(b.k0, np.stack([d["shaft_angle"], d["speed_hz"] * 2 * math.pi]))
        ref = []
        for t, kind in ((t_imu, 0), (t_js, 1)):
            dt = t - b.k0 / b.fs
            ns = b.stamp_ns + np.rint(dt * 1e9).astype(np.int64)
            sec, nsec = ns // 1_000_000_000, ns % 1_000_000_000
            if kind == 0:
                per = [
                    ps._imu[s].many(sec=sec, nsec=nsec, x=v[2 * i], y=v[2 * i + 1])
                    for i, s in enumerate(C.SENSORS)
                ]
                ref += list(
                    zip((b.due + dt).tolist(), [0] * len(t), zip(*per, strict=True), strict=True)
                )
            else:
                msgs = ps._js.many(sec=sec, nsec=nsec, position=w[0], velocity=w[1])
                ref += [(due, 1, (m,)) for due, m in zip((b.due + dt).tolist(), msgs, strict=True)]
        ref.sort(key=lambda it: it[0])
        got = [ps._queue.popleft() for _ in range(len(ps._queue))]
        assert got == ref
