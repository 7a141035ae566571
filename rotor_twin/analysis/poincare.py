"""Once-per-revolution (stroboscopic) Poincaré sections."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rotor_twin.analysis._util import as_signal, check_angle
from rotor_twin.errors import InputError, ParameterError

__all__ = ["poincare_section", "PoincareSection"]

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class PoincareSection:
    """Result of :func:`poincare_section`.

    Attributes
    ----------
    points : ndarray, shape (n_crossings, n_signals)
        Signal values at the crossings (column ``j`` = ``signals[j]``).
    t : ndarray or None
        Crossing times in s (only if ``t`` was given).
    rev : ndarray of int
        Revolution number ``n`` of each crossing (angle ``angle0 + 2 pi n``).
    sample_index : ndarray
        Fractional sample index of each crossing.
    """

    points: np.ndarray
    t: np.ndarray | None
    rev: np.ndarray
    sample_index: np.ndarray

    @property
    def signals(self):
        """Tuple of 1-D arrays, one per input signal."""
        return tuple(self.points[:, j] for j in range(self.points.shape[1]))

    def __len__(self):
        return self.points.shape[0]


def _lagrange4(y, i, u):
    """Cubic Lagrange through samples i-1, i, i+1, i+2 at i + u (0 <= u < 1)."""
    ym1, y0, y1, y2 = y[i - 1], y[i], y[i + 1], y[i + 2]
    return (
        -u * (u - 1) * (u - 2) / 6 * ym1
        + (u + 1) * (u - 1) * (u - 2) / 2 * y0
        - (u + 1) * u * (u - 2) / 2 * y1
        + (u + 1) * u * (u - 1) / 6 * y2
    )


def poincare_section(shaft_angle, *signals, angle0=0.0, t=None, interp="linear"):
    """Sample signals where the shaft angle crosses ``angle0 + 2 pi n``.

    Parameters
    ----------
    shaft_angle : array_like
        Unwrapped, non-decreasing shaft angle in rad, ``(N,)``.
    *signals : array_like
        Any number of signals ``(N,)`` (e.g. ``disk_x, disk_y, disk_vx``).
    angle0 : float, optional
        Section phase in rad (default 0).
    t : array_like, optional
        Sample times in s, ``(N,)``; crossing times are returned if given.
    interp : {"linear", "cubic"}, optional
        ``"linear"``: crossing located by linear interpolation of the angle,
        signals linearly interpolated. ``"cubic"``: 4-point Lagrange
        interpolation of angle (crossing refined by Newton iterations) and
        signals -- error ~ ``h**4`` instead of ``h**2``. Crossings in the
        first or last sample interval fall back to linear.

    Returns
    -------
    PoincareSection
        ``.points`` ``(n_crossings, len(signals))``, ``.t``, ``.rev``,
        ``.sample_index``. Crossings are the angles ``angle0 + 2 pi n`` inside
        ``(shaft_angle[0], shaft_angle[-1]]`` (first sample included if it
        is exactly on the section).

    Examples
    --------
    >>> fs = 1000.0
    >>> tt = np.arange(2000) / fs
    >>> phi = 2 * np.pi * 7.3 * tt
    >>> ps = poincare_section(phi, np.cos(phi), np.sin(phi), t=tt, interp="cubic")
    >>> bool(np.allclose(ps.points, [1.0, 0.0], atol=1e-6)), len(ps)
    (True, 15)
    """
    phi = check_angle(shaft_angle)
    n = phi.size
    if not signals:
        raise InputError("poincare_section: pass at least one signal")
    sigs = [as_signal(s, f"signals[{j}]", ndim1=True) for j, s in enumerate(signals)]
    for j, s in enumerate(sigs):
        if s.size != n:
            raise InputError(
                f"poincare_section: signals[{j}] has {s.size} samples, shaft_angle has {n}"
            )
    tt = None
    if t is not None:
        tt = as_signal(t, "t", ndim1=True)
        if tt.size != n:
            raise InputError(f"poincare_section: t has {tt.size} samples, shaft_angle has {n}")
    if interp not in ("linear", "cubic"):
        raise ParameterError("interp", interp, "'linear' or 'cubic'")
    try:
        a0 = float(angle0)
    except (TypeError, ValueError):
        raise ParameterError("angle0", angle0, "an angle in rad") from None
    if not math.isfinite(a0):
        raise ParameterError("angle0", angle0, "a finite angle in rad")

    n_first = math.ceil((phi[0] - a0) / _TWO_PI)
    n_last = math.floor((phi[-1] - a0) / _TWO_PI)
    revs = np.arange(n_first, n_last + 1, dtype=np.int64)
    targets = a0 + _TWO_PI * revs
    # interval i: phi[i] <= target < phi[i+1]  (target == phi[-1] -> last sample)
    i = np.searchsorted(phi, targets, side="right") - 1
    i = np.clip(i, 0, n - 1)
    at_end = i >= n - 1
    i_int = np.minimum(i, n - 2)
    dphi = phi[i_int + 1] - phi[i_int]
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(dphi > 0, (targets - phi[i_int]) / dphi, 0.0)
    u = np.where(at_end, 1.0, np.clip(u, 0.0, 1.0))

    cubic = np.zeros(revs.size, bool)
    if interp == "cubic" and n >= 4:
        cubic = (i_int >= 1) & (i_int <= n - 3) & ~at_end
        ic, uc = i_int[cubic], u[cubic].copy()
        for _ in range(4):  # Newton on the cubic angle interpolant
            f0 = _lagrange4(phi, ic, uc) - targets[cubic]
            h = 1e-6
            d = (_lagrange4(phi, ic, uc + h) - _lagrange4(phi, ic, uc - h)) / (2 * h)
            with np.errstate(invalid="ignore", divide="ignore"):
                step = np.where(d > 0, f0 / d, 0.0)
            uc = np.clip(uc - step, 0.0, 1.0)
        u[cubic] = uc

    def sample(y):
        out = y[i_int] + u * (y[i_int + 1] - y[i_int])
        if np.any(cubic):
            out[cubic] = _lagrange4(y, i_int[cubic], u[cubic])
        return out

    pts = np.column_stack([sample(s) for s in sigs]) if revs.size else np.empty((0, len(sigs)))
    t_cross = (
        sample(tt) if (tt is not None and revs.size) else (np.empty(0) if tt is not None else None)
    )
    return PoincareSection(points=pts, t=t_cross, rev=revs, sample_index=i_int + u)
