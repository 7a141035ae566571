"""Shaft speed from a vibration signal, without a tachometer.

Method (harmonic comb, then refinement):

1. Spectra: the power spectrum of the acceleration (low-passed, one Hann window over the whole
   record, zero-padded) and the squared-envelope spectrum of its high-pass part (above
   ``envelope_hp_hz``): unbalance and misalignment put lines at ``k x`` in the first,
   looseness and impacts modulated by the shaft in the second. Each is divided by its moving
   median (the noise floor) and clipped at 0 dB.
2. Comb: for every candidate ``f`` in the search range, the mean of the log SNR at the bins of
   ``k f`` (``k = 1 .. n_harmonics``) in the better of the two spectra; the candidate with the
   largest mean wins (a sub-multiple ``f / 2`` scores lower: half its teeth fall on noise).
3. Refinement: each harmonic's peak (parabolic interpolation, within +-0.6 % of ``k f``) with
   SNR >= 12 dB; the speed is the weighted least-squares fit ``f_k ~ k f`` (weights SNR). A
   high harmonic fixes ``f`` to ``df / k``.

With a nominal speed (e.g. ``--rpm-nominal``) the search range is +-10 % around it; without,
``lo_hz .. hi_hz`` (default 5 .. 100 Hz, 300 .. 6000 rpm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal as sig
from scipy.ndimage import median_filter

from rotor_twin.analysis._util import as_signal, check_fs
from rotor_twin.errors import InputError, ParameterError

__all__ = ["SpeedEstimate", "estimate_shaft_speed"]

#: a harmonic enters the refinement when it stands this far over the floor (dB): noise bins of a
#: median-normalised periodogram exceed 12 dB with probability ~2e-5
MIN_LINE_DB = 12.0


@dataclass(frozen=True)
class SpeedEstimate:
    """A shaft speed estimated from the signal.

    Attributes
    ----------
    speed_hz : float
        Estimated shaft speed (Hz).
    snr_db : float
        Mean SNR of the comb teeth at the estimate (dB over the floor): the confidence.
    n_lines : int
        Harmonics that entered the refinement.
    spectrum : str
        ``"acceleration"`` or ``"envelope"``: where the comb was found.
    search_hz : (float, float)
        The search range.
    """

    speed_hz: float
    snr_db: float
    n_lines: int
    spectrum: str
    search_hz: tuple[float, float]

    @property
    def rpm(self) -> float:
        return 60.0 * self.speed_hz


def _snr_spectrum(y: np.ndarray, fs: float, pad: int) -> tuple[np.ndarray, float]:
    n = y.shape[0]
    w = np.hanning(n)
    nfft = 1 << int(math.ceil(math.log2(n * pad)))
    P = np.abs(np.fft.rfft((y - y.mean()) * w, nfft)) ** 2
    df = fs / nfft
    floor = median_filter(P, size=max(31, int(round(8.0 / df)) | 1), mode="nearest")
    floor = np.maximum(floor, (P.max() if P.size else 1.0) * 1e-15 + 1e-300)
    snr = 10.0 * np.log10(np.maximum(P / floor, 1.0))
    return snr, df


def _comb(snr: np.ndarray, df: float, cand: np.ndarray, K: int) -> np.ndarray:
    k = np.arange(1, K + 1)
    idx = np.rint(np.outer(cand, k) / df).astype(np.int64)
    ok = idx < snr.shape[0] - 1
    idx = np.minimum(idx, snr.shape[0] - 2)
    # a tooth is the best of the 3 bins around k f (the grid is finer than the line width)
    v = np.maximum(np.maximum(snr[idx], snr[idx - 1]), snr[idx + 1])
    v = np.where(ok, v, 0.0)
    return v.mean(axis=1)


def _refine(snr: np.ndarray, df: float, f0: float, K: int) -> tuple[float, int]:
    num = den = 0.0
    n = 0
    for k in range(1, K + 1):
        c = k * f0
        i0, i1 = int(math.floor(c * 0.994 / df)), int(math.ceil(c * 1.006 / df))
        if i1 >= snr.shape[0] - 1 or i0 < 1:
            break
        i = i0 + int(np.argmax(snr[i0 : i1 + 1]))
        if snr[i] < MIN_LINE_DB or i in (i0, i1):
            continue
        lm, l0, lp = snr[i - 1], snr[i], snr[i + 1]
        den_p = lm - 2 * l0 + lp
        delta = 0.0 if den_p >= 0 else max(-0.5, min(0.5, 0.5 * (lm - lp) / den_p))
        fk = (i + delta) * df
        w = float(snr[i])
        num += w * k * fk
        den += w * k * k
        n += 1
    if n == 0:
        return f0, 0
    return num / den, n


def estimate_shaft_speed(
    x: np.ndarray,
    fs: float,
    nominal_hz: float | None = None,
    lo_hz: float = 5.0,
    hi_hz: float = 100.0,
    n_harmonics: int = 8,
    envelope_hp_hz: float = 1000.0,
) -> SpeedEstimate:
    """Estimate the shaft speed of a constant-speed vibration record (see the module doc).

    >>> import numpy as np
    >>> fs = 12000.0; t = np.arange(int(5 * fs)) / fs
    >>> x = sum(np.cos(2 * np.pi * k * 29.6 * t) / k for k in range(1, 5))
    >>> x = x + 0.1 * np.random.default_rng(0).standard_normal(t.size)
    >>> round(estimate_shaft_speed(x, fs).speed_hz, 2)
    29.6
    """
    fs = check_fs(fs)
    x = as_signal(x, "x", min_len=16, ndim1=True).astype(np.float64)
    if nominal_hz is not None:
        if not (math.isfinite(nominal_hz) and nominal_hz > 0):
            raise ParameterError("nominal_hz", nominal_hz, "a shaft speed in Hz > 0")
        lo_hz, hi_hz = 0.9 * nominal_hz, 1.1 * nominal_hz
    if not (0 < lo_hz < hi_hz):
        raise ParameterError("lo_hz", lo_hz, f"0 < lo_hz < hi_hz = {hi_hz:g}")
    duration = x.shape[0] / fs
    if duration * lo_hz < 10:
        raise InputError(
            f"speed estimate: {duration:.3g} s of signal holds fewer than 10 revolutions at "
            f"{lo_hz:g} Hz; give the speed (--rpm)"
        )
    f_top = min(0.45 * fs, 1.2 * (n_harmonics + 1) * hi_hz)
    # acceleration spectrum, decimated to just above the comb
    D = max(1, int(fs // (2.5 * f_top)))
    lp = sig.butter(4, f_top, "lowpass", fs=fs, output="sos")
    y = sig.sosfilt(lp, x)[::D]
    spectra = {"acceleration": _snr_spectrum(y, fs / D, 4)}
    if envelope_hp_hz < 0.45 * fs:
        hp = sig.butter(4, envelope_hp_hz, "highpass", fs=fs, output="sos")
        e2 = sig.sosfilt(hp, x) ** 2
        e2 = sig.sosfilt(lp, e2)[::D]
        spectra["envelope"] = _snr_spectrum(e2, fs / D, 4)
    best: tuple[float, float, str] | None = None
    for name, (snr, df) in spectra.items():
        step = df / 2.0 / n_harmonics
        cand = np.arange(lo_hz, hi_hz + step, step)
        score = _comb(snr, df, cand, n_harmonics)
        j = int(np.argmax(score))
        if best is None or score[j] > best[0]:
            best = (float(score[j]), float(cand[j]), name)
    assert best is not None
    snr_db, f0, name = best
    snr, df = spectra[name]
    f, n = _refine(snr, df, f0, n_harmonics)
    return SpeedEstimate(float(f), snr_db, n, name, (float(lo_hz), float(hi_hz)))
