"""The twin's paced messages of a block in two compiled calls, without ROS (issue 18).

:func:`resample` is :meth:`rotor_twin.ros.resample.Resampler.process` (anti-aliasing
filter, then linear interpolation at ``m / rate``) in one pass, the same arithmetic in the
same order (tests/test_twin_budget.py checks the values bit for bit).  :func:`stamped_rows`
writes many serialized messages of one fixed layout (a CDR template: the twin's Imu and
JointState) with their header stamp and two float64 values patched at known byte offsets.
Numpy took ~130 small operations a block for the same (20 blocks a second, each on cold
caches after the publisher's sleep: ~1.5 % of a core).
"""

from __future__ import annotations

import math

import numpy as np

from numba import njit

__all__ = ["resample", "stamped_rows", "ResampleState", "sosfilt_inplace"]


@njit(cache=True, nogil=True)
def sosfilt_inplace(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> None:  # pragma: no cover
    # scipy.signal.sosfilt (direct form II transposed) in place on x (channels, samples),
    # zi updated; channels innermost (independent recursions the CPU overlaps)
    n_sec, n_ch, n = sos.shape[0], x.shape[0], x.shape[1]
    z0 = np.empty(n_ch)
    z1 = np.empty(n_ch)
    for s in range(n_sec):
        b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
        for c in range(n_ch):
            z0[c], z1[c] = zi[s, c, 0], zi[s, c, 1]
        for k in range(n):
            for c in range(n_ch):
                v = x[c, k]
                y = b0 * v + z0[c]
                z0[c] = b1 * v - a1 * y + z1[c]
                z1[c] = b2 * v - a2 * y
                x[c, k] = y
        for c in range(n_ch):
            zi[s, c, 0], zi[s, c, 1] = z0[c], z1[c]


@njit(cache=True, nogil=True)
def _interp(
    y: np.ndarray, prev: np.ndarray, has_prev: bool, k0: int, m0: int, m1: int, step: float
) -> np.ndarray:  # pragma: no cover
    n_ch, n = y.shape[0], y.shape[1]
    off = 1 if has_prev else 0  # yy = [prev, y] when the previous block's last sample is known
    ny = n + off
    kk0 = k0 - off
    out = np.empty((n_ch, m1 - m0))
    for j in range(m1 - m0):
        u = float(m0 + j) * step - kk0
        u = min(max(u, 0.0), ny - 1.0)
        if ny > 1:
            i = min(np.int64(np.floor(u)), ny - 2)
            w = u - i
            for c in range(n_ch):
                a = prev[c] if (off and i == 0) else y[c, i - off]
                b = prev[c] if (off and i + 1 == 0) else y[c, i + 1 - off]
                out[c, j] = a * (1.0 - w) + b * w
        else:
            for c in range(n_ch):
                out[c, j] = y[c, 0]
    return out


class ResampleState:
    """The state :meth:`Resampler.process` keeps between blocks (filter, last sample, next
    output index), for :func:`resample`."""

    def __init__(self, fs: float, rate: float, n_channels: int, sos: np.ndarray | None):
        self.fs, self.rate, self.n = float(fs), float(rate), int(n_channels)
        self.sos = None if sos is None else np.ascontiguousarray(sos, dtype=np.float64)
        self.zi = None if self.sos is None else np.zeros((self.sos.shape[0], self.n, 2))
        self.prev_k: int | None = None
        self.prev = np.zeros(self.n)
        self.m: int = 0


def resample(st: ResampleState, k0: int, x: np.ndarray) -> tuple[int, np.ndarray]:
    """Samples ``k0 .. k0 + n - 1`` (``x``: (channels, n), overwritten when filtered) ->
    ``(m0, values)``: the output instants ``m0, m0 + 1, ...`` (times ``m / rate``) and their
    (channels, count) values, as ``Resampler.process`` gives them."""
    n = x.shape[1]
    if n == 0:
        return st.m, np.empty((st.n, 0))
    y = np.ascontiguousarray(x, dtype=np.float64)
    if st.sos is not None:
        assert st.zi is not None
        sosfilt_inplace(st.sos, y, st.zi)
    has_prev = st.prev_k is not None and st.prev_k == k0 - 1
    if not has_prev:
        st.m = math.ceil(k0 * st.rate / st.fs - 1e-9)
    k_last = k0 + n - 1
    m_end = math.floor(k_last * st.rate / st.fs + 1e-9) + 1
    m0 = st.m
    vals = _interp(y, st.prev, has_prev, k0, m0, max(m0, m_end), st.fs / st.rate)
    st.prev_k, st.prev = k_last, y[:, -1].copy()
    st.m = max(m0, m_end)
    return m0, vals


@njit(cache=True, nogil=True)
def _rows(
    base: np.ndarray,
    offs: np.ndarray,
    ns: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover
    o_sec, o_nsec, o_a, o_b = offs[0], offs[1], offs[2], offs[3]
    ab = a.view(np.uint8)
    bb = b.view(np.uint8)
    for r in range(out.shape[0]):
        out[r, :] = base
        sec = ns[r] // 1_000_000_000
        nsec = ns[r] % 1_000_000_000
        for i in range(4):
            out[r, o_sec + i] = (sec >> (8 * i)) & 0xFF
            out[r, o_nsec + i] = (nsec >> (8 * i)) & 0xFF
        for i in range(8):
            out[r, o_a + i] = ab[8 * r + i]
            out[r, o_b + i] = bb[8 * r + i]


def stamped_rows(
    base: np.ndarray, offsets: np.ndarray, ns: np.ndarray, a: np.ndarray, b: np.ndarray
) -> list[bytes]:
    """One message per element of ``ns``: ``base`` (uint8) with the stamp (int32 sec, uint32
    nanosec of ``ns``) and the float64 ``a`` and ``b`` (little-endian) written at
    ``offsets`` = (sec, nanosec, a, b)."""
    m = ns.shape[0]
    if m == 0:
        return []
    if not np.little_endian:  # pragma: no cover (the bytes must be little-endian CDR)
        a, b = a.astype("<f8"), b.astype("<f8")
    out = np.empty((m, base.shape[0]), np.uint8)
    _rows(
        base,
        offsets,
        ns,
        np.ascontiguousarray(a, dtype=np.float64),
        np.ascontiguousarray(b, dtype=np.float64),
        out,
    )
    raw, size = out.tobytes(), base.shape[0]
    return [raw[i : i + size] for i in range(0, m * size, size)]
