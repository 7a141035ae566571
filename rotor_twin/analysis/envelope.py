"""Band-pass filtering, spectral kurtosis, kurtogram and envelope spectra.

Spectral kurtosis (SK)
----------------------
``SK(f) = <|X(t, f)|^4> / <|X(t, f)|^2>^2 - 2`` over the frames of a Hann
short-time Fourier transform (75 % overlap). Stationary Gaussian noise gives
``SK ~ 0`` (1 at the real-valued DC and Nyquist bins), a constant-amplitude
tone gives ``-1``, and repetitive transients give large positive values.

Kurtogram
---------
An STFT-based *fast kurtogram* on Antoni's 1/3-binary grid: level ``k``
(``k = 1 .. max_level``) uses windows of ``2**(k+1)`` samples, i.e. ``2**k``
bands of width ``fs / 2**(k+1)`` over ``[0, fs/2]``; the intermediate level
``k + log2(3) - 1`` (``k + 0.585``) uses ``3 * 2**k`` samples.  A band is the
STFT bin centred on ``i * fs / nperseg`` with width ``fs / nperseg``.  The DC
and Nyquist bins are never selected.  Antoni's original uses a quasi-analytic
FIR filter-bank tree; the STFT version trades his exact band edges (ours are
offset by half a band) for speed and simplicity -- every level is one
:func:`scipy.signal.stft` call.

Envelope spectrum scaling
-------------------------
The (squared) envelope ``e = |hilbert(bandpass(x))|**2`` has its mean removed
and is turned into a Welch-averaged *amplitude* spectrum (Hann, 50 % overlap,
scaled like :func:`rotor_twin.analysis.amplitude_spectrum`, i.e. a sinusoidal
component of ``e`` of amplitude ``a`` reads ``a``).  For an AM carrier
``x = A (1 + m cos 2 pi f_m t) cos 2 pi f_c t`` whose sidebands are inside
the band, the squared envelope is
``A^2 (1 + m^2/2 + 2 m cos 2 pi f_m t + m^2/2 cos 4 pi f_m t)``, so the line at
``f_m`` is ``2 m A^2`` and the line at ``2 f_m`` is ``m^2 A^2 / 2``
(unit ``U**2``). With ``squared=False`` the envelope ``A (1 + m cos ...)``
gives ``m A`` at ``f_m`` (unit ``U``, for ``m <= 1``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.fft as sp_fft
import scipy.signal as sig

from rotor_twin.analysis._util import as_signal, butter_sos, check_fs
from rotor_twin.analysis.spectrum import welch_amplitude
from rotor_twin.errors import InputError, ParameterError

__all__ = [
    "bandpass",
    "spectral_kurtosis",
    "kurtogram",
    "Kurtogram",
    "select_band",
    "envelope",
    "envelope_spectrum",
]


def _check_band(band, fs):
    try:
        lo, hi = (float(v) for v in band)
    except (TypeError, ValueError):
        raise ParameterError("band", band, "a pair (lo_hz, hi_hz)") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi or hi <= 0:
        raise ParameterError("band", band, f"0 <= lo_hz < hi_hz, finite (fs/2 = {fs / 2:g} Hz)")
    return lo, hi


def bandpass(x, fs, band, order=4, zero_phase=True, axis=-1):
    """Butterworth band-pass filter (second-order sections).

    Parameters
    ----------
    x : array_like
        Real signal, any unit.
    fs : float
        Sample rate in Hz.
    band : (float, float)
        ``(lo_hz, hi_hz)``. ``lo_hz <= 0`` gives a low-pass at ``hi_hz``,
        ``hi_hz >= fs/2`` a high-pass at ``lo_hz``, both: ``x`` is returned
        unfiltered (as a float copy).
    order : int, optional
        Butterworth order of the prototype (band-pass has ``2 * order`` poles).
        Default 4.
    zero_phase : bool, optional
        True (default): :func:`scipy.signal.sosfiltfilt` -- zero phase, the
        magnitude response is squared (edges at -6 dB). False:
        :func:`scipy.signal.sosfilt` (causal, edges at -3 dB).
    axis : int, optional
        Time axis.

    Returns
    -------
    ndarray
        Filtered signal, same shape as ``x``.

    Examples
    --------
    >>> fs = 10000.0
    >>> t = np.arange(10000) / fs
    >>> y = bandpass(np.sin(2 * np.pi * 50 * t) + np.sin(2 * np.pi * 2000 * t), fs, (1000, 3000))
    >>> bool(abs(np.std(y[1000:-1000]) - np.sqrt(0.5)) < 0.01)
    True
    """
    fs = check_fs(fs)
    x = as_signal(x, "x")
    lo, hi = _check_band(band, fs)
    nyq = fs / 2
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= 12:
        raise ParameterError("order", order, "an integer 1..12")
    if lo <= 0 and hi >= nyq:
        return np.array(x, dtype=float, copy=True)
    if lo >= nyq:
        raise ParameterError("band", band, f"lo_hz below the Nyquist frequency {nyq:g} Hz")
    if lo <= 0:
        sos = butter_sos(order, hi, "lowpass", fs=fs)
    elif hi >= nyq:
        sos = butter_sos(order, lo, "highpass", fs=fs)
    else:
        sos = butter_sos(order, (lo, hi), "bandpass", fs=fs)
    if zero_phase:
        n = x.shape[axis]
        padlen = min(n - 1, 3 * (2 * sos.shape[0] + 1))
        return sig.sosfiltfilt(sos, x, axis=axis, padlen=padlen)
    return sig.sosfilt(sos, x, axis=axis)


def _stft_sk(x, fs, nperseg, noverlap=None, window="hann"):
    """SK per bin of the STFT that ``scipy.signal.stft(x, fs, window, nperseg, noverlap,
    detrend=False, boundary=None, padded=False)`` computes (frames from sample 0, hop
    ``nperseg - noverlap``), without its scaling, which SK does not depend on: the frames
    are windowed views of ``x`` transformed by ``scipy.fft.rfft`` in one call, so the
    kurtogram's short windows (down to 4 samples, hop 1) cost no per-frame overhead."""
    if noverlap is None:
        noverlap = (3 * nperseg) // 4
    hop = nperseg - noverlap
    frames = np.lib.stride_tricks.sliding_window_view(x, nperseg)[::hop]
    z = sp_fft.rfft(frames * sig.get_window(window, nperseg), axis=-1)
    p = z.real**2
    p += z.imag**2
    # moments over the frames: one bin's frames made contiguous, so that the sums are
    # pairwise along a row (faster, and more accurate than summing down a column)
    p = np.ascontiguousarray(p.T)
    nf = p.shape[1]
    m2 = p.sum(axis=1) / nf
    m4 = np.einsum("ij,ij->i", p, p) / nf
    with np.errstate(invalid="ignore", divide="ignore"):
        sk = m4 / (m2 * m2) - 2.0
    sk = np.where(m2 > 0, sk, 0.0)
    return sp_fft.rfftfreq(nperseg, 1.0 / fs), sk, frames.shape[0]


def spectral_kurtosis(x, fs, nperseg=256, noverlap=None, window="hann"):
    """STFT-based spectral kurtosis.

    Parameters
    ----------
    x : array_like
        Real 1-D signal.
    fs : float
        Sample rate in Hz.
    nperseg : int, optional
        STFT window length in samples (frequency resolution ``fs/nperseg`` Hz);
        must leave at least 4 frames. Default 256.
    noverlap : int, optional
        Default ``3 * nperseg // 4``.
    window : str, optional
        Default ``"hann"``.

    Returns
    -------
    f : ndarray
        Frequencies in Hz.
    sk : ndarray
        Spectral kurtosis (dimensionless, 0 for Gaussian noise).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> f, sk = spectral_kurtosis(rng.standard_normal(100000), 1000.0, nperseg=64)
    >>> bool(np.all(np.abs(sk[2:-2]) < 0.15))
    True
    """
    fs = check_fs(fs)
    x = as_signal(x, "x", min_len=16, ndim1=True)
    try:
        nperseg = int(nperseg)
    except (TypeError, ValueError):
        raise ParameterError("nperseg", nperseg, "an integer >= 4") from None
    if nperseg < 4:
        raise ParameterError("nperseg", nperseg, "an integer >= 4")
    if noverlap is None:
        noverlap = (3 * nperseg) // 4
    if not 0 <= int(noverlap) < nperseg:
        raise ParameterError("noverlap", noverlap, f"0 <= noverlap < nperseg = {nperseg}")
    hop = nperseg - int(noverlap)
    if x.size < nperseg + 3 * hop:
        raise InputError(
            f"spectral_kurtosis: {x.size} samples are too few for nperseg={nperseg} "
            f"(need {nperseg + 3 * hop})"
        )
    f, sk, _ = _stft_sk(x - x.mean(), fs, nperseg, int(noverlap), window)
    return f, sk


@dataclass(frozen=True)
class Kurtogram:
    """Result of :func:`kurtogram`.

    Attributes
    ----------
    levels : ndarray
        Level labels (1, 1.585, 2, 2.585, ...).
    nperseg : ndarray of int
        STFT window length per level.
    bandwidth_hz : ndarray
        Band width per level, ``fs / nperseg``.
    freqs : list of ndarray
        Band centre frequencies (Hz) per level.
    sk : list of ndarray
        Spectral kurtosis per band per level.
    best_level, best_fc_hz, best_bandwidth_hz, best_kurtosis : float
        The selected band (largest SK among admissible bands).
    best_band : (float, float)
        ``(lo_hz, hi_hz)`` of the selected band.
    """

    levels: np.ndarray
    nperseg: np.ndarray
    bandwidth_hz: np.ndarray
    freqs: list = field(repr=False)
    sk: list = field(repr=False)
    best_level: float
    best_fc_hz: float
    best_bandwidth_hz: float
    best_kurtosis: float
    best_band: tuple

    def as_image(self, n_freq=512):
        """Resample every level onto a common frequency grid for plotting.

        Returns ``(f, levels, K)`` with ``K`` of shape ``(len(levels), n_freq)``
        (nearest band), suitable for ``pcolormesh``.
        """
        nyq = self.freqs[0][-1]
        f = np.linspace(0.0, nyq, int(n_freq))
        img = np.empty((len(self.levels), f.size))
        for i, (fc, k) in enumerate(zip(self.freqs, self.sk, strict=True)):
            df = fc[1] - fc[0]
            idx = np.clip(np.rint(f / df).astype(int), 0, fc.size - 1)
            img[i] = k[idx]
        return f, self.levels.copy(), img


def _default_max_level(n):
    # largest window 2**(L+1) leaving >= ~32 frames (75 % overlap), at most level 9
    lvl = int(np.floor(np.log2(max(n, 64) / 8.0))) - 1
    return int(np.clip(lvl, 1, 9))


def kurtogram(x, fs, max_level=None, min_bandwidth_hz=None, max_freq_hz=None):
    """STFT-based fast kurtogram (1/3-binary level grid, see module notes).

    Parameters
    ----------
    x : array_like
        Real 1-D signal.
    fs : float
        Sample rate in Hz.
    max_level : int, optional
        Deepest level (window ``2**(max_level+1)`` samples, band width
        ``fs / 2**(max_level+1)``). Default: as deep as leaves about 32 STFT
        frames, at most 9; also capped so that bands stay >= ``min_bandwidth_hz``.
    min_bandwidth_hz : float, optional
        Only bands at least this wide may be selected (levels with narrower
        bands are not computed). Pass several times the highest defect
        frequency searched so that its sidebands survive the band-pass.
    max_freq_hz : float, optional
        Only bands whose upper edge is <= this may be selected (e.g. an
        accelerometer's usable range). Default ``fs/2``.

    Returns
    -------
    Kurtogram
        All levels plus the best band (``.best_band`` = ``(lo_hz, hi_hz)``).

    Raises
    ------
    InputError
        Signal too short; ParameterError for inconsistent limits.

    Examples
    --------
    >>> fs = 20000.0
    >>> rng = np.random.default_rng(0)
    >>> x = rng.standard_normal(40000)
    >>> x[::400] += 40.0                     # clicks
    >>> x = bandpass(x, fs, (4000, 6000)) + 0.2 * rng.standard_normal(40000)
    >>> lo, hi = kurtogram(x, fs, min_bandwidth_hz=500).best_band
    >>> bool(lo < 5000 < hi)
    True
    """
    fs = check_fs(fs)
    x = as_signal(x, "x", min_len=64, ndim1=True)
    x = x - x.mean()
    n = x.size
    nyq = fs / 2
    top = _default_max_level(n) if max_level is None else max_level
    if isinstance(top, bool) or not isinstance(top, (int, np.integer)) or top < 1:
        raise ParameterError("max_level", max_level, "an integer >= 1")
    top = int(top)
    if min_bandwidth_hz is not None:
        bmin = float(min_bandwidth_hz)
        if not (math.isfinite(bmin) and 0 <= bmin < nyq / 2):
            raise ParameterError(
                "min_bandwidth_hz", min_bandwidth_hz, f"0 <= bandwidth < fs/4 = {nyq / 2:g} Hz"
            )
    else:
        bmin = 0.0
    fmax = nyq if max_freq_hz is None else float(max_freq_hz)
    if not 0 < fmax <= nyq:
        raise ParameterError("max_freq_hz", max_freq_hz, f"0 < max_freq_hz <= fs/2 = {nyq:g} Hz")

    grid = []
    for k in range(1, top + 1):
        grid.append((float(k), 2 ** (k + 1)))
        if k < top:
            grid.append((k + math.log2(3) - 1, 3 * 2**k))
    # keep levels with wide-enough bands and enough frames
    grid = [
        (lv, m) for lv, m in grid if fs / m >= bmin * (1 - 1e-12) and n >= m + 8 * (m - 3 * m // 4)
    ]
    if not grid:
        raise InputError(f"kurtogram: {n} samples are too few for bands >= {bmin:g} Hz")

    levels, npers, freqs, sks = [], [], [], []
    best = (-np.inf, None)
    for lv, m in grid:
        f, sk, _ = _stft_sk(x, fs, m)
        levels.append(lv)
        npers.append(m)
        freqs.append(f)
        sks.append(sk)
        bw = fs / m
        ok = np.zeros(f.size, bool)
        ok[1:-1] = True  # never DC / Nyquist
        if m % 2:  # odd window: last bin is not Nyquist
            ok[-1] = True
        ok &= (f + bw / 2) <= fmax * (1 + 1e-12)
        if np.any(ok):
            i = int(np.argmax(np.where(ok, sk, -np.inf)))
            if sk[i] > best[0]:
                best = (float(sk[i]), (lv, f[i], bw))
    if best[1] is None:
        raise InputError("kurtogram: no admissible band (check max_freq_hz / min_bandwidth_hz)")
    lv, fc, bw = best[1]
    band = (max(0.0, fc - bw / 2), min(nyq, fc + bw / 2))
    return Kurtogram(
        levels=np.array(levels),
        nperseg=np.array(npers, dtype=int),
        bandwidth_hz=fs / np.array(npers, dtype=float),
        freqs=freqs,
        sk=sks,
        best_level=float(lv),
        best_fc_hz=float(fc),
        best_bandwidth_hz=float(bw),
        best_kurtosis=best[0],
        best_band=(float(band[0]), float(band[1])),
    )


def select_band(x, fs, min_bandwidth_hz=None, method="kurtogram", max_level=None, max_freq_hz=None):
    """Choose a demodulation band automatically.

    Parameters
    ----------
    x : array_like
        Real 1-D signal.
    fs : float
        Sample rate in Hz.
    min_bandwidth_hz : float, optional
        The returned band is at least this wide (Hz).
    method : {"kurtogram", "sk", "full"}, optional
        ``"kurtogram"`` (default): best band of :func:`kurtogram`.
        ``"sk"``: spectral kurtosis at resolution ~``min_bandwidth_hz / 4``
        (at least 1 bin), clipped at 0, summed over a sliding window
        ``min_bandwidth_hz`` wide; the band is the window with the largest
        sum (needs ``min_bandwidth_hz``).
        ``"full"``: ``(0, fs/2)`` -- no filtering.
    max_level : int, optional
        Passed to :func:`kurtogram`.
    max_freq_hz : float, optional
        Upper limit for the band (Hz); default ``fs/2``.

    Returns
    -------
    (float, float)
        ``(lo_hz, hi_hz)``.

    Examples
    --------
    >>> select_band(np.zeros(1000), 1000.0, method="full")
    (0.0, 500.0)
    """
    fs = check_fs(fs)
    nyq = fs / 2
    if method == "full":
        return (0.0, nyq)
    if method == "kurtogram":
        return kurtogram(
            x, fs, max_level=max_level, min_bandwidth_hz=min_bandwidth_hz, max_freq_hz=max_freq_hz
        ).best_band
    if method != "sk":
        raise ParameterError("method", method, "'kurtogram', 'sk' or 'full'")
    x = as_signal(x, "x", min_len=64, ndim1=True)
    if min_bandwidth_hz is None or not 0 < float(min_bandwidth_hz) < nyq / 2:
        raise ParameterError(
            "min_bandwidth_hz",
            min_bandwidth_hz,
            f"0 < bandwidth < fs/4 = {nyq / 2:g} Hz (required by method='sk')",
        )
    bw = float(min_bandwidth_hz)
    fmax = nyq if max_freq_hz is None else min(nyq, float(max_freq_hz))
    m = int(2 ** np.ceil(np.log2(4 * fs / bw)))
    while m > 8 and x.size < m + 8 * (m // 4):
        m //= 2
    f, sk = spectral_kurtosis(x, fs, nperseg=m)
    df = f[1] - f[0]
    w = max(1, int(round(bw / df)))
    s = np.clip(sk, 0.0, None)
    s[0] = s[-1] = 0.0
    c = np.concatenate(([0.0], np.cumsum(s)))
    sums = c[w:] - c[:-w]  # window starting at bin j covers j..j+w-1
    starts = f[: sums.size] - df / 2
    ok = (starts >= 0) & (starts + w * df <= fmax + 1e-9)
    if not np.any(ok):
        return (max(0.0, fmax - bw), fmax)
    j = int(np.argmax(np.where(ok, sums, -np.inf)))
    lo = float(starts[j])
    return (lo, lo + max(bw, w * df))


def envelope(x, fs, band=None, order=4, squared=True):
    """(Squared) envelope of the band-passed analytic signal.

    Parameters
    ----------
    x : array_like
        Real 1-D signal, unit ``U``.
    fs : float
        Sample rate in Hz.
    band : (float, float) or None
        Band-pass edges in Hz, None = no filtering.
    order : int, optional
        Butterworth order (zero-phase). Default 4.
    squared : bool, optional
        Return ``|z|**2`` (``U**2``, default) or ``|z|`` (``U``).

    Returns
    -------
    ndarray
        Envelope, same length as ``x`` (mean *not* removed).

    Examples
    --------
    >>> t = np.arange(1000) / 1000.0
    >>> e = envelope(2.0 * np.cos(2 * np.pi * 100 * t), 1000.0, squared=False)
    >>> bool(np.allclose(e, 2.0))
    True
    """
    fs = check_fs(fs)
    x = as_signal(x, "x", min_len=8, ndim1=True)
    x = x - x.mean()
    if band is not None:
        x = bandpass(x, fs, band, order=order)
    z = sig.hilbert(x)
    e = z.real**2 + z.imag**2
    return e if squared else np.sqrt(e)


def envelope_spectrum(
    x,
    fs,
    band=None,
    nperseg=None,
    min_bandwidth_hz=None,
    max_freq=None,
    squared=True,
    order=4,
    max_level=None,
    return_band=False,
):
    """Envelope spectrum: band-pass, Hilbert envelope, Welch amplitude spectrum.

    Parameters
    ----------
    x : array_like
        Real 1-D signal (e.g. acceleration in m/s^2), unit ``U``.
    fs : float
        Sample rate in Hz.
    band : None, (lo_hz, hi_hz), "kurtogram", "sk" or "full", optional
        Demodulation band. None / "full": no band-pass. A string selects it
        automatically with :func:`select_band` (``min_bandwidth_hz`` applies).
    nperseg : int, optional
        Welch segment length in samples of the envelope. Default
        ``min(len(x), 2**ceil(log2(fs)))`` -- about 1 s segments, resolution
        <= 1 Hz, averaging when the record is longer.
    min_bandwidth_hz : float, optional
        Minimum width of an automatically chosen band (Hz).
    max_freq : float, optional
        Truncate the output at this frequency (Hz).
    squared : bool, optional
        Squared envelope (default, spectrum in ``U**2``) or envelope (``U``).
    order : int, optional
        Butterworth order of the band-pass (zero phase). Default 4.
    max_level : int, optional
        Passed to :func:`kurtogram`.
    return_band : bool, optional
        Also return the band used (``None`` if unfiltered).

    Returns
    -------
    f : ndarray
        Frequencies in Hz (spacing ``fs / nperseg``).
    S : ndarray
        Amplitude spectrum of the mean-removed (squared) envelope; see the
        module notes for the closed-form AM heights (``2 m A^2`` at ``f_m``).
    band : (float, float) or None
        Only with ``return_band=True``.

    Examples
    --------
    >>> fs = 10000.0
    >>> t = np.arange(20000) / fs
    >>> x = (1 + 0.5 * np.cos(2 * np.pi * 37 * t)) * np.cos(2 * np.pi * 2000 * t)
    >>> f, S = envelope_spectrum(x, fs, band=(1500, 2500), nperseg=10000)
    >>> round(float(S[np.argmin(abs(f - 37))]), 3)    # 2 m A^2 = 1.0
    1.0
    """
    fs = check_fs(fs)
    x = as_signal(x, "x", min_len=16, ndim1=True)
    if isinstance(band, str):
        if band == "full":
            band = None
        else:
            band = select_band(
                x, fs, min_bandwidth_hz=min_bandwidth_hz, method=band, max_level=max_level
            )
            if band[0] <= 0 and band[1] >= fs / 2:
                band = None
    elif band is not None:
        band = _check_band(band, fs)
    e = envelope(x, fs, band=band, order=order, squared=squared)
    if nperseg is None:
        nperseg = min(x.size, int(2 ** np.ceil(np.log2(fs))))
    f, S = welch_amplitude(e, fs, nperseg=nperseg, overlap=0.5, detrend="constant")
    if max_freq is not None:
        keep = f <= float(max_freq)
        f, S = f[keep], S[keep]
    if return_band:
        return f, S, (None if band is None else (float(band[0]), float(band[1])))
    return f, S
