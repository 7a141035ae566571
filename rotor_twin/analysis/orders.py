"""Order tracking by resampling on the shaft angle (computed order tracking).

The signal is low-pass filtered (anti-aliasing, zero phase), interpolated onto
a uniform grid of the unwrapped shaft angle ``phi`` with ``samples_per_rev``
points per revolution, and each order ``k`` is read by projection on
``exp(-i k phi)`` over an integer number of revolutions.  Because the grid is
in angle, a speed change does not smear the orders.

Phase convention: ``x ~ sum_k amplitude[k] * cos(k * phi + phase[k])`` with
``phi`` the absolute shaft angle passed in (so for synchronous orders the
phase is relative to the angle origin ``phi = 0 mod 2 pi``; for fractional
orders it depends on the absolute unwrapped angle).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
import scipy.signal as sig

from rotor_twin.analysis._util import as_signal, butter_sos, check_angle, check_fs
from rotor_twin.errors import InputError, ParameterError

__all__ = ["angular_resample", "order_amplitudes", "OrderAmplitudes", "DEFAULT_ORDERS"]

DEFAULT_ORDERS = (0.5, 1 / 3, 1, 2, 3, 4)
_TWO_PI = 2.0 * math.pi


def _check_spr(samples_per_rev):
    if (
        isinstance(samples_per_rev, bool)
        or not isinstance(samples_per_rev, (int, np.integer))
        or samples_per_rev < 4
    ):
        raise ParameterError("samples_per_rev", samples_per_rev, "an integer >= 4")
    return int(samples_per_rev)


def angular_resample(
    x,
    shaft_angle,
    samples_per_rev=64,
    anti_alias=True,
    interp="auto",
    start_angle=None,
    n_revs=None,
):
    """Resample a signal on a uniform shaft-angle grid.

    Parameters
    ----------
    x : array_like
        Signal sampled in time, shape ``(N,)``, any unit.
    shaft_angle : array_like
        Unwrapped, non-decreasing shaft angle in rad at the same instants, ``(N,)``.
    samples_per_rev : int, optional
        Output samples per revolution (default 64; order Nyquist = half of it).
    anti_alias : bool, optional
        If True (default) and the output rate at the *lowest* speed is below
        the input rate, ``x`` is first low-pass filtered (8th-order
        Butterworth, zero phase) at ``0.4 * samples_per_rev`` orders of the
        lowest speed (``1st`` percentile of the per-sample angle increment).
        The filter leaves a small transient (~0.2 % of a component near
        the cutoff) within the first and last revolution.
    interp : {"auto", "cubic", "linear"}, optional
        Interpolation in angle: :class:`scipy.interpolate.CubicSpline`
        (needs a strictly increasing angle; error ~ ``(pi f / fs)**4``) or
        :func:`numpy.interp` (attenuates a component of frequency ``f`` by about
        ``(pi f / fs)**2 / 3``, 2 % at 13 samples per cycle). ``"auto"`` (default):
        cubic when the angle is strictly increasing, else linear.
    start_angle : float, optional
        First grid angle in rad (default ``shaft_angle[0]``); must lie inside
        the record.
    n_revs : int, optional
        Number of whole revolutions to return (default: all that fit).

    Returns
    -------
    theta : ndarray
        Grid angles in rad, ``n_revs * samples_per_rev`` points, spacing
        ``2 pi / samples_per_rev`` -- always an integer number of revolutions.
    xr : ndarray
        Signal at ``theta``.

    Examples
    --------
    >>> t = np.arange(4000) / 1000.0
    >>> phi = 2 * np.pi * (10 * t + 2 * t ** 2)          # 10 -> 26 Hz ramp
    >>> theta, xr = angular_resample(np.cos(3 * phi), phi, 32)
    >>> bool(np.allclose(xr[32:-32], np.cos(3 * theta[32:-32]), atol=1e-3))
    True
    """
    x = as_signal(x, "x", min_len=4, ndim1=True)
    phi = check_angle(shaft_angle, x.size)
    spr = _check_spr(samples_per_rev)
    if interp not in ("auto", "linear", "cubic"):
        raise ParameterError("interp", interp, "'auto', 'cubic' or 'linear'")
    a0 = phi[0] if start_angle is None else float(start_angle)
    if not (phi[0] <= a0 < phi[-1]):
        raise ParameterError(
            "start_angle",
            start_angle,
            f"inside the recorded angle range [{phi[0]:g}, {phi[-1]:g}) rad",
        )
    avail = int(np.floor((phi[-1] - a0) / _TWO_PI + 1e-9))
    if avail < 1:
        raise InputError(
            f"angular_resample: the record covers {(phi[-1] - a0) / _TWO_PI:.3g} "
            "revolutions; at least one whole revolution is needed"
        )
    if n_revs is None:
        n_revs = avail
    elif (
        isinstance(n_revs, bool)
        or not isinstance(n_revs, (int, np.integer))
        or not 1 <= n_revs <= avail
    ):
        raise ParameterError("n_revs", n_revs, f"an integer 1..{avail} (revolutions in the record)")
    n_revs = int(n_revs)
    theta = a0 + _TWO_PI * np.arange(n_revs * spr) / spr
    if anti_alias:
        d = np.diff(phi)
        d = d[d > 0]
        if d.size:
            dmin = float(np.percentile(d, 1.0))  # rad per input sample, lowest speed
            wc = 0.4 * spr * dmin / _TWO_PI / 0.5  # cutoff / input Nyquist
            if wc < 0.9:
                sos = butter_sos(8, max(wc, 1e-6), "lowpass")
                # odd extension over ~5 cutoff periods keeps the edge transient small
                padlen = min(x.size - 1, max(27, int(10.0 / max(wc, 1e-6))))
                x = sig.sosfiltfilt(sos, x, padlen=padlen)
    strict = bool(np.all(np.diff(phi) > 0))
    if interp == "linear" or (interp == "auto" and not strict):
        xr = np.interp(theta, phi, x)
    else:
        from scipy.interpolate import CubicSpline

        if not strict:
            raise InputError(
                "angular_resample: interp='cubic' needs a strictly increasing "
                "shaft_angle (use 'linear' when the shaft stands still)"
            )
        xr = CubicSpline(phi, x)(theta)
    return theta, xr


@dataclass(frozen=True)
class OrderAmplitudes(Mapping):
    """Order amplitudes and phases (behaves as ``dict[order, amplitude]``).

    Attributes
    ----------
    amplitude : dict
        order -> peak amplitude (unit of ``x``); order 0 -> mean value.
    phase : dict
        order -> phase in rad, ``x ~ A cos(k phi + phase)``.
    n_revs : int
        Revolutions used (an integer; a multiple of every order's denominator
        when possible, so the orders are mutually orthogonal).
    samples_per_rev : int
    exact : bool
        True if ``k * n_revs`` is an integer for every order (no leakage
        between orders).
    mean_speed_hz : float
        Mean shaft speed over the revolutions used (``nan`` without ``fs``).

    Examples
    --------
    ``res[1]`` is the 1x amplitude, ``res.phase[1]`` its phase,
    ``dict(res)`` a plain dict of amplitudes.
    """

    amplitude: dict
    phase: dict
    n_revs: int
    samples_per_rev: int
    exact: bool
    mean_speed_hz: float = float("nan")
    complex_amplitude: dict = field(default_factory=dict, repr=False)

    def _key(self, k):
        if k in self.amplitude:
            return k
        for key in self.amplitude:
            if abs(float(key) - float(k)) <= 1e-9 * max(1.0, abs(float(k))):
                return key
        raise KeyError(k)

    def __getitem__(self, k):
        return self.amplitude[self._key(k)]

    def __iter__(self):
        return iter(self.amplitude)

    def __len__(self):
        return len(self.amplitude)


def _denominator(k, max_den=64):
    fr = Fraction(k).limit_denominator(max_den)
    if abs(float(fr) - k) <= 1e-9 * max(1.0, abs(k)):
        return fr.denominator
    return None


def order_amplitudes(
    x,
    shaft_angle,
    fs=None,
    orders=DEFAULT_ORDERS,
    samples_per_rev=None,
    n_revs=None,
    anti_alias=True,
    interp="auto",
):
    """Amplitude and phase of shaft orders, valid under changing speed.

    Parameters
    ----------
    x : array_like
        Signal sampled in time, ``(N,)``, unit ``U``.
    shaft_angle : array_like
        Unwrapped shaft angle in rad, ``(N,)``, non-decreasing.
    fs : float, optional
        Sample rate in Hz; only used to report ``mean_speed_hz``.
    orders : sequence of float, optional
        Orders (multiples of the shaft speed), default ``(0.5, 1/3, 1, 2, 3, 4)``.
        Must be >= 0 and below ``0.4 * samples_per_rev``.
    samples_per_rev : int, optional
        Angle-domain resolution; default ``max(64, 2**ceil(log2(10 * max order)))``.
    n_revs : int, optional
        Revolutions to analyse (the *last* ``n_revs`` of the record). Default:
        the largest multiple of the least common multiple of the orders'
        denominators (e.g. 6 for 1/2 and 1/3) that fits; if not even one
        such block fits, all whole revolutions (``exact=False``).
    anti_alias, interp
        See :func:`angular_resample`.

    Returns
    -------
    OrderAmplitudes
        Mapping order -> amplitude (peak, unit ``U``), with ``.phase`` (rad),
        ``.n_revs``, ``.exact``, ``.mean_speed_hz``.

    Examples
    --------
    >>> fs = 2000.0
    >>> t = np.arange(8000) / fs
    >>> phi = 2 * np.pi * (15 * t + 1.5 * t ** 2)       # 15 -> 27 Hz
    >>> res = order_amplitudes(2.0 * np.cos(2 * phi + 0.3) + 0.5 * np.cos(phi / 2), phi, fs)
    >>> round(res[2], 3), round(res.phase[2], 3), round(res[0.5], 3)
    (2.0, 0.3, 0.5)
    """
    x = as_signal(x, "x", min_len=4, ndim1=True)
    phi = check_angle(shaft_angle, x.size)
    try:
        ords = [float(k) for k in orders]
    except (TypeError, ValueError):
        raise ParameterError("orders", orders, "a sequence of non-negative numbers") from None
    if not ords or any(not (math.isfinite(k) and k >= 0) for k in ords):
        raise ParameterError("orders", orders, "a non-empty sequence of non-negative numbers")
    kmax = max(ords)
    if samples_per_rev is None:
        spr = max(64, int(2 ** math.ceil(math.log2(max(10.0 * kmax, 1.0)))))
    else:
        spr = _check_spr(samples_per_rev)
    if kmax >= 0.4 * spr:
        raise ParameterError(
            "orders", orders, f"orders below 0.4 * samples_per_rev = {0.4 * spr:g}"
        )
    avail = int(np.floor((phi[-1] - phi[0]) / _TWO_PI + 1e-9))
    if avail < 1:
        raise InputError(
            f"order_amplitudes: the record covers {(phi[-1] - phi[0]) / _TWO_PI:.3g} "
            "revolutions; at least one whole revolution is needed"
        )
    dens = [_denominator(k) for k in ords]
    block = 1
    for d in dens:
        if d is not None:
            block = block * d // math.gcd(block, d)
    if n_revs is None:
        use = (avail // block) * block if avail >= block else avail
    else:
        if (
            isinstance(n_revs, bool)
            or not isinstance(n_revs, (int, np.integer))
            or not 1 <= n_revs <= avail
        ):
            raise ParameterError(
                "n_revs", n_revs, f"an integer 1..{avail} (revolutions in the record)"
            )
        use = int(n_revs)
    start = max(phi[0], phi[-1] - use * _TWO_PI)
    theta, xr = angular_resample(
        x, phi, spr, anti_alias=anti_alias, interp=interp, start_angle=start, n_revs=use
    )
    amp, ph, cplx = {}, {}, {}
    m = xr.size
    exact = True
    for k, key in zip(ords, orders, strict=True):
        if k == 0:
            c = complex(xr.mean())
            amp[key], ph[key] = abs(c.real), (0.0 if c.real >= 0 else math.pi)
        else:
            c = complex(2.0 / m * np.sum(xr * np.exp(-1j * k * theta)))
            amp[key], ph[key] = abs(c), float(np.angle(c))
        cplx[key] = c
        if abs(k * use - round(k * use)) > 1e-9 * max(1.0, k * use):
            exact = False
    speed = float("nan")
    if fs is not None:
        fs = check_fs(fs)
        i0 = min(int(np.searchsorted(phi, theta[0])), phi.size - 2)
        i1 = phi.size - 1
        speed = float((phi[i1] - phi[i0]) / _TWO_PI / ((i1 - i0) / fs))
    return OrderAmplitudes(
        amplitude=amp,
        phase=ph,
        n_revs=use,
        samples_per_rev=spr,
        exact=exact,
        mean_speed_hz=speed,
        complex_amplitude=cplx,
    )
