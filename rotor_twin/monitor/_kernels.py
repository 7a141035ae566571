"""Compiled (numba) inner loops of the monitor's front end.

One call per channel and block, whatever the block length, so that small blocks (a ROS
message every few ms) cost no more per sample than large ones. The filters are the
transposed direct form II of :func:`scipy.signal.sosfilt` (bit-for-bit the same recursion).
"""

from __future__ import annotations

import numpy as np
from numba import njit

Arr = np.ndarray

__all__ = ["envelope_bank", "sos_sumsq", "disk_block", "sample_indices"]


@njit(cache=True, fastmath=False)
def _bank_generic(
    x: Arr, bp: Arr, zbp: Arr, lp: Arr, zlp: Arr, D: int, offset: int, out: Arr
) -> int:
    n = x.shape[0]
    nb, ns = bp.shape[0], bp.shape[1]
    nl = lp.shape[0]
    k = 0
    for b in range(nb):
        k = 0
        nxt = offset
        for i in range(n):
            v = x[i]
            for s in range(ns):
                y = bp[b, s, 0] * v + zbp[b, s, 0]
                zbp[b, s, 0] = bp[b, s, 1] * v - bp[b, s, 4] * y + zbp[b, s, 1]
                zbp[b, s, 1] = bp[b, s, 2] * v - bp[b, s, 5] * y
                v = y
            v = v * v
            for s in range(nl):
                y = lp[s, 0] * v + zlp[b, s, 0]
                zlp[b, s, 0] = lp[s, 1] * v - lp[s, 4] * y + zlp[b, s, 1]
                zlp[b, s, 1] = lp[s, 2] * v - lp[s, 5] * y
                v = y
            if i == nxt:
                out[b, k] = 2.0 * v
                k += 1
                nxt += D
    return k


@njit(cache=True, fastmath=False)
def _bank_2x2(x: Arr, bp: Arr, zbp: Arr, lp: Arr, zlp: Arr, D: int, offset: int, out: Arr) -> int:
    # two band-pass and two low-pass sections, states in locals (registers)
    n = x.shape[0]
    nb = bp.shape[0]
    c0, c1, c2, c4, c5 = lp[0, 0], lp[0, 1], lp[0, 2], lp[0, 4], lp[0, 5]
    d0, d1, d2, d4, d5 = lp[1, 0], lp[1, 1], lp[1, 2], lp[1, 4], lp[1, 5]
    k = 0
    for b in range(nb):
        a0, a1, a2, a4, a5 = bp[b, 0, 0], bp[b, 0, 1], bp[b, 0, 2], bp[b, 0, 4], bp[b, 0, 5]
        e0, e1, e2, e4, e5 = bp[b, 1, 0], bp[b, 1, 1], bp[b, 1, 2], bp[b, 1, 4], bp[b, 1, 5]
        p0, p1, q0, q1 = zbp[b, 0, 0], zbp[b, 0, 1], zbp[b, 1, 0], zbp[b, 1, 1]
        r0, r1, t0, t1 = zlp[b, 0, 0], zlp[b, 0, 1], zlp[b, 1, 0], zlp[b, 1, 1]
        k = 0
        nxt = offset
        for i in range(n):
            v = x[i]
            y = a0 * v + p0
            p0 = a1 * v - a4 * y + p1
            p1 = a2 * v - a5 * y
            v = y
            y = e0 * v + q0
            q0 = e1 * v - e4 * y + q1
            q1 = e2 * v - e5 * y
            v = y * y
            y = c0 * v + r0
            r0 = c1 * v - c4 * y + r1
            r1 = c2 * v - c5 * y
            v = y
            y = d0 * v + t0
            t0 = d1 * v - d4 * y + t1
            t1 = d2 * v - d5 * y
            if i == nxt:
                out[b, k] = 2.0 * y
                k += 1
                nxt += D
        zbp[b, 0, 0], zbp[b, 0, 1], zbp[b, 1, 0], zbp[b, 1, 1] = p0, p1, q0, q1
        zlp[b, 0, 0], zlp[b, 0, 1], zlp[b, 1, 0], zlp[b, 1, 1] = r0, r1, t0, t1
    return k


def envelope_bank(
    x: Arr, bp: Arr, zbp: Arr, lp: Arr, zlp: Arr, D: int, offset: int, out: Arr
) -> int:
    """Band-pass -> square -> low-pass -> keep every ``D``-th sample, for every band.

    x : (n,) input block; bp : (nb, ns, 6) band-pass sos per band; zbp : (nb, ns, 2) states;
    lp : (nl, 6) low-pass sos; zlp : (nb, nl, 2) states; samples ``offset, offset + D, ...``
    of the block are written (times 2: the squared envelope) to ``out[b, :]``.
    Returns the number of samples written per band.
    """
    if bp.shape[1] == 2 and lp.shape[0] == 2:
        return _bank_2x2(x, bp, zbp, lp, zlp, D, offset, out)
    return _bank_generic(x, bp, zbp, lp, zlp, D, offset, out)


@njit(cache=True, fastmath=False)
def sos_sumsq(sos: Arr, zi: Arr, x: Arr) -> float:
    """Filter ``x`` with ``sos`` (states ``zi`` updated in place); return sum of squares."""
    n = x.shape[0]
    ns = sos.shape[0]
    acc = 0.0
    for i in range(n):
        v = x[i]
        for s in range(ns):
            y = sos[s, 0] * v + zi[s, 0]
            zi[s, 0] = sos[s, 1] * v - sos[s, 4] * y + zi[s, 1]
            zi[s, 1] = sos[s, 2] * v - sos[s, 5] * y
            v = y
        acc += v * v
    return acc


@njit(cache=True, fastmath=False)
def disk_block(
    x: Arr,
    phi: Arr,
    hp: Arr,
    zhp: Arr,
    lp: Arr,
    zlp: Arr,
    D: int,
    offset: int,
    thr2: float,
    hist: Arr,
    ydec: Arr,
    phidec: Arr,
    scratch: Arr,
) -> tuple[float, float, float, int]:
    """Disk-channel front end for one block.

    High-pass ``hp`` (states ``zhp``) -> per-block sums of y^2, y^4 and max |y|; samples with
    ``y^2 > thr2`` (if ``thr2 < 0``: ``-thr2`` x the block's mean square) add their shaft
    angle to ``hist`` (len(hist) bins over one turn); low-pass ``lp`` of y (states ``zlp``;
    an empty ``lp`` passes y through), every ``D``-th sample from ``offset`` into ``ydec``
    and ``phidec``. Returns ``(s2, s4, peak, n_dec)``.
    """
    n = x.shape[0]
    ns = hp.shape[0]
    nl = lp.shape[0]
    s2 = 0.0
    s4 = 0.0
    peak = 0.0
    k = 0
    nxt = offset
    for i in range(n):
        v = x[i]
        for s in range(ns):
            y = hp[s, 0] * v + zhp[s, 0]
            zhp[s, 0] = hp[s, 1] * v - hp[s, 4] * y + zhp[s, 1]
            zhp[s, 1] = hp[s, 2] * v - hp[s, 5] * y
            v = y
        scratch[i] = v
        v2 = v * v
        s2 += v2
        s4 += v2 * v2
        a = abs(v)
        if a > peak:
            peak = a
        u = v
        for s in range(nl):
            y = lp[s, 0] * u + zlp[s, 0]
            zlp[s, 0] = lp[s, 1] * u - lp[s, 4] * y + zlp[s, 1]
            zlp[s, 1] = lp[s, 2] * u - lp[s, 5] * y
            u = y
        if i == nxt:
            ydec[k] = u
            phidec[k] = phi[i]
            k += 1
            nxt += D
    t2 = thr2 if thr2 >= 0 else -thr2 * s2 / max(n, 1)
    nb = hist.shape[0]
    two_pi = 2.0 * np.pi
    if t2 > 0:
        for i in range(n):
            if scratch[i] * scratch[i] > t2:
                ph = phi[i] % two_pi
                b = int(ph * nb / two_pi)
                if b >= nb:
                    b = nb - 1
                if b < 0:
                    b = 0
                hist[b] += 1
    return s2, s4, peak, k


def warm_up() -> None:
    """Compile (or load from cache) both kernels on tiny inputs."""
    x = np.zeros(4)
    sos = np.array([[1.0, 0, 0, 1.0, 0, 0]])
    envelope_bank(
        x, sos[None], np.zeros((1, 1, 2)), sos, np.zeros((1, 1, 2)), 1, 0, np.zeros((1, 4))
    )
    sos2 = np.repeat(sos, 2, axis=0)
    envelope_bank(
        x, sos2[None], np.zeros((1, 2, 2)), sos2, np.zeros((1, 2, 2)), 1, 0, np.zeros((1, 4))
    )
    sos_sumsq(sos, np.zeros((1, 2)), x)
    disk_block(
        x,
        x.copy(),
        sos,
        np.zeros((1, 2)),
        sos,
        np.zeros((1, 2)),
        1,
        0,
        -16.0,
        np.zeros(36, dtype=np.int64),
        np.zeros(4),
        np.zeros(4),
        np.zeros(4),
    )


@njit(cache=True, fastmath=False)
def _sample_indices(t: Arr, fs: float) -> tuple[int, int, int, int]:
    n = t.shape[0]
    k0 = int(np.rint(t[0] * fs))
    prev = k0
    for i in range(1, n):
        k = int(np.rint(t[i] * fs))
        if k - prev != 1:
            return k0, i - 1, prev, k
        prev = k
    return k0, -1, prev, prev + 1


def sample_indices(t: Arr, fs: float) -> tuple[int, int, int, int]:
    """The sample indices ``rint(t * fs)`` of a block, checked in one pass: ``(k0, bad,
    k_a, k_b)`` with ``bad`` = -1 when they step by 1 throughout (then ``k_b`` is the index
    after the last sample), else the position of the first step that does not: sample
    ``bad`` has index ``k_a``, sample ``bad + 1`` index ``k_b``. The same indices as
    ``np.rint(t * fs).astype(np.int64)`` without its temporaries (a block per sensor and
    message)."""
    return _sample_indices(t, float(fs))
