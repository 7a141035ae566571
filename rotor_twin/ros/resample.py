"""Block-wise resampling of a full-rate stream at exact times ``m / rate`` (IMU, joint states).

:class:`Resampler` optionally low-passes each channel (a stateful elliptic anti-aliasing
filter: 0.1 dB ripple up to ``0.4 rate``, >= 80 dB beyond ``0.5 rate``), then linearly
interpolates the (now band-limited, hence smooth) signal at ``t_m = m / rate``. Blocks
must be contiguous; the output times do not depend on the block boundaries.

>>> import numpy as np
>>> r = Resampler(fs=1000.0, rate=100.0, n_channels=1, antialias=False)
>>> t, v = r.process(0, np.arange(25.0)[None, :])
>>> t.tolist(), v[0].tolist()
([0.0, 0.01, 0.02], [0.0, 10.0, 20.0])
>>> t, v = r.process(25, np.arange(25.0, 50.0)[None, :])
>>> t.tolist()
[0.03, 0.04]
"""

from __future__ import annotations

import math

import numpy as np


from rotor_twin.errors import ParameterError
from rotor_twin.twin.wire import sosfilt_inplace

__all__ = ["Resampler", "antialias_sos", "sosfilt"]

#: :func:`antialias_sos` of the twin's default IMU configuration (fs 25.6 kHz, 250 Hz), as
#: scipy.signal designs it (tests/test_resample.py checks that it still does): the twin then
#: starts without importing scipy.signal (seconds on a busy machine)
_KNOWN_SOS = {
    (25600.0, 250.0): [
        [
            9.967708906870718e-05,
            -0.0001975202073035478,
            9.967708906870716e-05,
            1.0,
            -1.982980784518089,
            0.9830854839928925,
        ],
        [
            1.0,
            -1.9975096333498752,
            1.0000000000000004,
            1.0,
            -1.9874878332045534,
            0.9877548885491338,
        ],
        [1.0, -1.9987611224088495, 1.0, 1.0, -1.9925846593937946, 0.9930316421436317],
        [
            1.0,
            -1.9990758564985922,
            1.0000000000000002,
            1.0,
            -1.9961672028546185,
            0.9967306365968964,
        ],
        [
            1.0,
            -1.9991715452772818,
            0.9999999999999998,
            1.0,
            -1.9984513806733053,
            0.9990665758388221,
        ],
    ],
}


# the compiled recursion is the twin's (section by section, channels innermost: their
# recursions are independent, so the CPU overlaps them); twin/wire.py uses it too
_sosfilt = sosfilt_inplace


def sosfilt(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> np.ndarray:
    """``scipy.signal.sosfilt(sos, x, axis=1, zi=zi)`` for ``x`` (channels, samples) with
    ``zi`` (sections, channels, 2) updated in place (direct form II transposed, as scipy);
    compiled with numba, so the twin does not import scipy.signal. Returns the output."""
    y = np.array(x, dtype=np.float64, order="C", copy=True)
    _sosfilt(np.ascontiguousarray(sos, dtype=np.float64), y, zi)
    return y


def antialias_sos(fs: float, rate: float) -> np.ndarray:
    """Elliptic low-pass for resampling ``fs`` -> ``rate``: passband 0.4 rate (0 .. +0.1 dB),
    stopband 0.5 rate (>= 80 dB). DC gain normalised to 1."""
    known = _KNOWN_SOS.get((float(fs), float(rate)))
    if known is not None:
        return np.array(known, dtype=np.float64)
    return design_antialias_sos(fs, rate)


def design_antialias_sos(fs: float, rate: float) -> np.ndarray:
    """:func:`antialias_sos` designed by scipy.signal (ellipord, ellip, sosfreqz)."""
    import scipy.signal as sig

    order, _ = sig.ellipord(0.4 * rate, 0.5 * rate, 0.1, 80.0, fs=fs)
    sos = sig.ellip(order, 0.1, 80.0, 0.4 * rate, fs=fs, output="sos")
    _, h = sig.sosfreqz(sos, worN=[0.0], fs=fs)
    sos[0, :3] /= abs(h[0])
    return sos


class Resampler:
    """Resample ``n_channels`` contiguous full-rate channels at ``t = m / rate``.

    Parameters
    ----------
    fs, rate : float
        Input sample rate and output rate (Hz), ``rate <= fs / 2``.
    n_channels : int
    antialias : bool
        Low-pass before sampling (needed for signals with content above rate / 2).
    """

    def __init__(self, fs: float, rate: float, n_channels: int, antialias: bool = True):
        if not (math.isfinite(rate) and 0 < rate <= fs / 2):
            raise ParameterError("rate", rate, f"allowed: 0 < rate <= fs / 2 = {fs / 2:g} Hz")
        self.fs, self.rate, self.n = float(fs), float(rate), int(n_channels)
        self.sos = antialias_sos(fs, rate) if antialias else None
        self.reset()

    def reset(self) -> None:
        """Forget the filter state and the position (next block starts anywhere)."""
        self._zi = None if self.sos is None else np.zeros((self.sos.shape[0], self.n, 2))
        self._prev = None  # (k, values) of the last sample of the previous block
        self._m = None  # index of the next output sample

    def process(self, k0: int, x: np.ndarray):
        """Feed samples ``k0 .. k0 + n - 1`` (``x``: (n_channels, n)); returns
        ``(t, values)``: output times (s) and (n_channels, len(t)) values."""
        x = np.asarray(x, dtype=np.float64)
        n = x.shape[1]
        if n == 0:
            return np.empty(0), np.empty((self.n, 0))
        if self.sos is not None:
            y = sosfilt(self.sos, x, self._zi)
        else:
            y = x
        if self._prev is not None and self._prev[0] == k0 - 1:
            kk0, yy = k0 - 1, np.concatenate([self._prev[1][:, None], y], axis=1)
        else:  # first block (or a restart): start at k0
            kk0, yy = k0, y
            self._m = math.ceil(k0 * self.rate / self.fs - 1e-9)
        k_last = k0 + n - 1
        m_last = math.floor(k_last * self.rate / self.fs + 1e-9)
        ms = np.arange(self._m, m_last + 1, dtype=np.int64)
        self._prev = (k_last, y[:, -1].copy())
        if ms.size == 0:
            return np.empty(0), np.empty((self.n, 0))
        self._m = int(ms[-1]) + 1
        u = ms * (self.fs / self.rate) - kk0  # fractional index into yy
        u = np.clip(u, 0.0, yy.shape[1] - 1)
        i = (
            np.minimum(np.floor(u).astype(np.int64), yy.shape[1] - 2)
            if yy.shape[1] > 1
            else np.zeros(ms.size, np.int64)
        )
        w = u - i if yy.shape[1] > 1 else np.zeros(ms.size)
        if yy.shape[1] > 1:
            vals = yy[:, i] * (1.0 - w) + yy[:, i + 1] * w
        else:
            vals = yy[:, i]
        return ms / self.rate, vals
