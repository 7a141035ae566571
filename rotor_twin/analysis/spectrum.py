"""Amplitude spectra, sub-bin peak reading and a Welch PSD wrapper.

Scaling
-------
:func:`amplitude_spectrum` is *amplitude-correct* for lines: a sine
``A cos(2 pi f0 t + p)`` whose frequency falls on a bin gives ``amp == A`` at
that bin (window coherent gain removed, one-sided bins doubled, DC and
Nyquist bins not doubled, so a constant ``c`` reads ``c`` at 0 Hz).  Between
bins the raw value drops by the window's scalloping loss (Hann: down to
0.849 A, -1.42 dB) which :func:`peak_near` corrects.
"""

from __future__ import annotations

import numpy as np
import scipy.signal as sig

from rotor_twin.analysis._util import as_signal, check_fs
from rotor_twin.errors import InputError, ParameterError

__all__ = ["amplitude_spectrum", "peak_near", "welch_psd", "welch_amplitude"]


def amplitude_spectrum(x, fs, window="hann", nfft=None, axis=-1):
    """One-sided, amplitude-correct spectrum of a single windowed block.

    Parameters
    ----------
    x : array_like
        Real signal (any unit ``U``); the transform runs along ``axis``.
    fs : float
        Sample rate in Hz.
    window : str, tuple or array_like, optional
        Anything :func:`scipy.signal.get_window` accepts (periodic/DFT-even
        form), or an explicit array of length ``x.shape[axis]``. Default ``"hann"``.
    nfft : int, optional
        FFT length >= number of samples (zero padding). Default: no padding.
    axis : int, optional
        Time axis. Default -1.

    Returns
    -------
    f : ndarray
        Frequencies in Hz, ``nfft // 2 + 1`` bins spaced ``fs / nfft``.
    amp : ndarray
        Peak amplitude in ``U`` per bin: ``2 |X_k| / sum(w)`` (``|X_0| / sum(w)``
        at DC and at the Nyquist bin for even ``nfft``).

    Examples
    --------
    >>> fs = 1000.0
    >>> t = np.arange(1000) / fs
    >>> f, a = amplitude_spectrum(0.5 + 2.0 * np.sin(2 * np.pi * 50 * t), fs)
    >>> round(float(a[50]), 6), round(float(a[0]), 6)
    (2.0, 0.5)
    """
    fs = check_fs(fs)
    x = as_signal(x, "x")
    x = np.moveaxis(x, axis, -1)
    n = x.shape[-1]
    if nfft is None:
        nfft = n
    else:
        try:
            nfft = int(nfft)
        except (TypeError, ValueError):
            raise ParameterError(
                "nfft", nfft, f"an integer >= the number of samples ({n})"
            ) from None
        if nfft < n:
            raise ParameterError("nfft", nfft, f"an integer >= the number of samples ({n})")
    if isinstance(window, np.ndarray) or (
        isinstance(window, (list,)) and window and not isinstance(window[0], str)
    ):
        w = np.asarray(window, dtype=float)
        if w.shape != (n,):
            raise ParameterError("window", f"array of shape {w.shape}", f"an array of length {n}")
    else:
        try:
            w = sig.get_window(window, n, fftbins=True)
        except (ValueError, TypeError) as e:
            raise ParameterError(
                "window", window, f"a scipy.signal.get_window name ({e})"
            ) from None
    cg = w.sum()
    if not cg > 0:
        raise ParameterError("window", window, "a window with a positive sum")
    spec = np.fft.rfft(x * w, n=nfft, axis=-1)
    amp = np.abs(spec) * (2.0 / cg)
    amp[..., 0] *= 0.5
    if nfft % 2 == 0:
        amp[..., -1] *= 0.5
    f = np.fft.rfftfreq(nfft, d=1.0 / fs)
    return f, np.moveaxis(amp, -1, axis)


def _hann_kernel(delta):
    """|W(delta)| / W(0) of a Hann window for a tone ``delta`` bins off centre."""
    delta = np.asarray(delta, dtype=float)
    out = np.sinc(delta) / (1.0 - delta**2)
    return np.where(np.abs(np.abs(delta) - 1.0) < 1e-12, 0.5, out)


def peak_near(f, amp, f0, tol_hz=None, rel_tol=None, method="hann"):
    """Read a spectral line near ``f0`` with sub-bin frequency and amplitude.

    The largest bin in ``[f0 - tol, f0 + tol]`` is located and refined with
    its neighbours.

    Parameters
    ----------
    f : array_like
        Equally spaced frequencies in Hz (as returned by
        :func:`amplitude_spectrum`, :func:`welch_amplitude` or
        :func:`rotor_twin.analysis.envelope_spectrum`).
    amp : array_like
        Amplitude spectrum (same length as ``f``), not a power spectrum.
    f0 : float
        Expected line frequency in Hz.
    tol_hz : float, optional
        Half-width of the search window in Hz.
    rel_tol : float, optional
        Half-width as a fraction of ``f0`` (used if ``tol_hz`` is None).
        If both are None the window is +-2 bins. The window always contains
        at least the bin nearest to ``f0``.
    method : {"hann", "parabolic", "none"}, optional
        ``"hann"`` (default): exact two-bin interpolation for a Hann-windowed,
        **non zero-padded** spectrum (ratio ``a = X[k+1]/X[k]`` gives the offset
        ``delta = (2a - 1)/(a + 1)`` bins, then the Hann kernel
        ``sinc(delta)/(1 - delta^2)`` is divided out). For a clean tone
        more than ~3 bins from DC the amplitude error is < 0.05 % and the
        frequency error < 0.002 bin.
        ``"parabolic"``: parabola through the log-amplitudes of the three
        bins around the maximum (Gaussian interpolation); window-agnostic and
        suited to zero-padded spectra. For a Hann window without zero padding
        the worst case errors are about 4 % in amplitude and 0.02 bin in
        frequency; with 2x zero padding 0.2 % and 0.002 bin (of the
        unpadded spacing), with 4x padding 0.01 %.
        ``"none"``: the bin itself.

    Returns
    -------
    freq : float
        Estimated line frequency in Hz (``nan`` if ``f0`` is outside ``f``).
    amplitude : float
        Estimated line amplitude in the unit of ``amp`` (``nan`` likewise).

    Notes
    -----
    If the maximum sits on the edge of the search window and the spectrum
    keeps rising outside it (the window clips the flank of a stronger line),
    the bin value is returned without interpolation.

    Examples
    --------
    >>> fs = 1000.0
    >>> t = np.arange(1000) / fs
    >>> f, a = amplitude_spectrum(3.0 * np.cos(2 * np.pi * 123.4 * t), fs)
    >>> fr, ar = peak_near(f, a, 123.0, tol_hz=2.0)
    >>> round(fr, 2), round(ar, 3)
    (123.4, 3.0)
    """
    f = np.asarray(f, dtype=float)
    a = np.asarray(amp, dtype=float)
    if f.ndim != 1 or a.shape != f.shape:
        raise InputError(
            f"peak_near: f and amp must be 1-D of equal length, got {f.shape} and {a.shape}"
        )
    if f.size < 3:
        raise InputError("peak_near: need at least 3 frequency bins")
    if method not in ("hann", "parabolic", "none"):
        raise ParameterError("method", method, "'hann', 'parabolic' or 'none'")
    f0 = float(f0)
    df = f[1] - f[0]
    if not df > 0:
        raise InputError("peak_near: f must be increasing")
    if not np.isfinite(f0) or f0 < f[0] - 0.5 * df or f0 > f[-1] + 0.5 * df:
        return float("nan"), float("nan")
    if tol_hz is None:
        tol = 2.0 * df if rel_tol is None else abs(float(rel_tol) * f0)
    else:
        tol = float(tol_hz)
    if not (np.isfinite(tol) and tol >= 0):
        raise ParameterError(
            "tol_hz", tol_hz if tol_hz is not None else rel_tol, "a finite tolerance >= 0"
        )
    i_near = int(np.clip(np.rint((f0 - f[0]) / df), 0, f.size - 1))
    lo = max(0, min(i_near, int(np.ceil((f0 - tol - f[0]) / df - 1e-9))))
    hi = min(f.size - 1, max(i_near, int(np.floor((f0 + tol - f[0]) / df + 1e-9))))
    k = lo + int(np.argmax(a[lo : hi + 1]))
    if method == "none" or k == 0 or k == f.size - 1:
        return float(f[k]), float(a[k])
    am, a0, ap = a[k - 1], a[k], a[k + 1]
    if am > a0 or ap > a0 or a0 <= 0:  # clipped flank (edge of the window) or empty
        return float(f[k]), float(a0)
    if method == "hann":
        if ap >= am:
            r = ap / a0
            delta = (2.0 * r - 1.0) / (r + 1.0)
        else:
            r = am / a0
            delta = -(2.0 * r - 1.0) / (r + 1.0)
        delta = float(np.clip(delta, -0.5, 0.5))
        return float(f[k] + delta * df), float(a0 / _hann_kernel(delta))
    # log-parabolic (Gaussian) interpolation
    tiny = np.finfo(float).tiny
    lm, l0, lp = np.log(max(am, tiny)), np.log(a0), np.log(max(ap, tiny))
    den = lm - 2.0 * l0 + lp
    if den >= 0:
        return float(f[k]), float(a0)
    delta = float(np.clip(0.5 * (lm - lp) / den, -0.5, 0.5))
    return float(f[k] + delta * df), float(np.exp(l0 - 0.25 * (lm - lp) * delta))


def _segment_args(n, nperseg, overlap):
    if nperseg is None:
        nperseg = n
    try:
        nperseg = int(nperseg)
    except (TypeError, ValueError):
        raise ParameterError(
            "nperseg", nperseg, f"an integer between 8 and the signal length {n}"
        ) from None
    if not 8 <= nperseg:
        raise ParameterError("nperseg", nperseg, f"an integer between 8 and the signal length {n}")
    nperseg = min(nperseg, n)
    if not 0.0 <= float(overlap) < 1.0:
        raise ParameterError("overlap", overlap, "a fraction 0 <= overlap < 1")
    return nperseg, int(round(float(overlap) * nperseg))


def welch_psd(x, fs, nperseg=None, window="hann", overlap=0.5, detrend="constant", axis=-1):
    """Welch power spectral density (thin wrapper of :func:`scipy.signal.welch`).

    Parameters
    ----------
    x : array_like
        Real signal, unit ``U``.
    fs : float
        Sample rate in Hz.
    nperseg : int, optional
        Segment length in samples (default: ``min(len, 4096)``).
    window : str, optional
        Window name, default ``"hann"``.
    overlap : float, optional
        Segment overlap as a fraction, default 0.5.
    detrend : str or False, optional
        Passed to scipy, default ``"constant"`` (mean removed per segment).
    axis : int, optional
        Time axis.

    Returns
    -------
    f : ndarray
        Frequencies in Hz.
    psd : ndarray
        One-sided PSD in ``U**2/Hz`` (integrates to the variance).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> f, p = welch_psd(rng.standard_normal(2 ** 16), 1000.0, nperseg=1024)
    >>> bool(abs(np.trapezoid(p, f) - 1.0) < 0.05)
    True
    """
    fs = check_fs(fs)
    x = as_signal(x, "x", min_len=8)
    n = x.shape[axis]
    nperseg, noverlap = _segment_args(n, min(n, 4096) if nperseg is None else nperseg, overlap)
    return sig.welch(
        x,
        fs=fs,
        window=window,
        nperseg=nperseg,
        noverlap=noverlap,
        detrend=detrend,
        scaling="density",
        axis=axis,
    )


def welch_amplitude(x, fs, nperseg=None, window="hann", overlap=0.5, detrend="constant", axis=-1):
    """Welch-averaged *amplitude* spectrum (same scaling as :func:`amplitude_spectrum`).

    Each segment is windowed and scaled as in :func:`amplitude_spectrum`;
    the squared amplitudes are averaged over segments and the square root is
    returned. A stationary sine of amplitude ``A`` on a bin reads ``A``; noise
    reads its RMS per bin (depends on ``nperseg``).

    Parameters
    ----------
    x : array_like
        Real signal, unit ``U``.
    fs : float
        Sample rate in Hz.
    nperseg : int, optional
        Segment length in samples (default: the whole signal, i.e. one
        windowed periodogram).
    window, overlap, detrend, axis
        As in :func:`welch_psd`.

    Returns
    -------
    f : ndarray
        Frequencies in Hz, spaced ``fs / nperseg``.
    amp : ndarray
        Amplitude in ``U`` per bin.

    Examples
    --------
    >>> fs = 1000.0
    >>> t = np.arange(4000) / fs
    >>> f, a = welch_amplitude(1.5 * np.sin(2 * np.pi * 100 * t), fs, nperseg=1000)
    >>> round(float(a[100]), 4)
    1.5
    """
    fs = check_fs(fs)
    x = as_signal(x, "x", min_len=8)
    n = x.shape[axis]
    nperseg, noverlap = _segment_args(n, nperseg, overlap)
    f, p = sig.welch(
        x,
        fs=fs,
        window=window,
        nperseg=nperseg,
        noverlap=noverlap,
        detrend=detrend,
        scaling="spectrum",
        axis=axis,
    )
    # scipy's one-sided 'spectrum' gives A^2/2 for a line (doubled bins); DC/Nyquist undoubled
    p = np.moveaxis(p, axis, -1).copy()
    p[..., 1:] *= 2.0
    if nperseg % 2 == 0:
        p[..., -1] *= 0.5
    return f, np.moveaxis(np.sqrt(p), -1, axis)
