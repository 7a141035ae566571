"""Streaming signal front end: every sample is filtered exactly once, on arrival.

* :class:`EnvelopeBank` -- per bearing channel: a few demodulation bands (stateful
  Butterworth band-pass -> square -> low-pass -> decimate), the decimated squared envelope
  in a ring buffer, and a Welch periodogram computed once per completed segment (segments
  overlap 50 %). The envelope spectrum of a window is the mean of the periodograms of the
  segments inside it, so an update costs one short FFT per band, not a whole-window
  Hilbert transform.
* :class:`VelocityRMS` -- acceleration -> band-limited velocity (one IIR: Butterworth
  band-pass times an integrator, bilinear transform), sum of squares per period.
* :class:`DiskStats` -- per disk channel: moments, peak and impact phases of the
  high-passed acceleration per period, plus a decimated low-pass copy (with the shaft
  angle) for order amplitudes over the window.

Square-law demodulation: for a band signal ``y = Re(a e^{j w t})`` one has
``y^2 = |a|^2 / 2 + Re(a^2 e^{2 j w t}) / 2``; the low-pass removes the second term (it
lies above ``2 lo``), so ``2 LP(y^2)`` is the squared Hilbert envelope without a Hilbert
transform.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
import scipy.signal as sig

from rotor_twin.monitor._kernels import disk_block, envelope_bank, sos_sumsq
from rotor_twin.monitor.ringbuffer import RingBuffer

__all__ = ["band_plan", "EnvelopeBank", "VelocityRMS", "DiskStats", "velocity_sos"]

_BP_ORDER = 2  # band-pass prototype order (4 poles, 2 sections)
_LP_ORDER = 4  # envelope low-pass order (2 sections)


def band_plan(fs: float, f_env_max: float, top_fraction: float = 0.45) -> list:
    """Demodulation bands: octaves from ``f_env_max`` up to ``top_fraction * fs``.

    The lowest edge equals the envelope bandwidth ``f_env_max`` so that every band is at
    least as wide as the highest envelope frequency inspected (the fault lines and their
    sidebands survive the band-pass) and shaft harmonics below it are rejected.
    """
    top = top_fraction * fs
    lo = f_env_max
    if lo >= top / 2:  # low sample rate: a single band
        lo = min(lo, top / 2)
        return [(float(lo), float(top))]
    bands = []
    while lo < top:
        hi = min(2 * lo, top)
        bands.append([lo, hi])
        lo = hi
    # a last band narrower than the envelope bandwidth or than half an octave joins its neighbour
    if len(bands) > 1 and (
        bands[-1][1] - bands[-1][0] < f_env_max or bands[-1][1] < 1.5 * bands[-1][0]
    ):
        last = bands.pop()
        bands[-1][1] = last[1]
    return [(float(a), float(b)) for a, b in bands]


class EnvelopeBank:
    """Streaming squared-envelope spectra of one channel in several bands.

    Parameters
    ----------
    fs : float
        Sample rate (Hz).
    f_env_max : float
        Highest envelope frequency of interest (Hz); sets the low-pass, the decimation and
        the lowest band edge.
    segment_s, window_s : float
        Welch segment and window lengths (s). Segments overlap by half.
    bands : list of (lo, hi), optional
        Default :func:`band_plan`.
    """

    def __init__(
        self,
        fs: float,
        f_env_max: float,
        segment_s: float,
        window_s: float,
        bands: list | None = None,
    ) -> None:
        self.fs = float(fs)
        self.f_env_max = float(f_env_max)
        self.bands = (
            band_plan(fs, f_env_max) if bands is None else [tuple(map(float, b)) for b in bands]
        )
        lp_cut = min(self.f_env_max, 0.4 * self.fs)
        # decimate so that fs_env >= 4 f_env_max: what folds onto [0, f_env_max] comes from
        # >= 3 f_env_max, where the order-4 low-pass attenuates >= 38 dB
        self.D = max(1, int(self.fs // (4.0 * lp_cut)))
        self.fs_env = self.fs / self.D
        self.nseg = max(16, int(round(segment_s * self.fs_env)))
        self.hop = self.nseg // 2
        self.n_env_window = int(round(window_s * self.fs_env))
        self.df = self.fs_env / self.nseg
        self.n_bins = min(self.nseg // 2 + 1, int(math.ceil(lp_cut / self.df)) + 2)
        self.freqs = np.arange(self.n_bins) * self.df
        self._lp = sig.butter(_LP_ORDER, lp_cut, "lowpass", fs=self.fs, output="sos")
        nyq = self.fs / 2
        self._bp = []
        for lo, hi in self.bands:
            hi = min(hi, 0.499 * self.fs)
            if hi >= 0.99 * nyq:
                sos = sig.butter(_BP_ORDER * 2, lo, "highpass", fs=self.fs, output="sos")
            else:
                sos = sig.butter(_BP_ORDER, (lo, hi), "bandpass", fs=self.fs, output="sos")
            self._bp.append(sos)
        ns = max(s.shape[0] for s in self._bp)
        bp = np.zeros((len(self._bp), ns, 6))
        bp[:, :, 0] = 1.0  # pad with identity sections
        bp[:, :, 3] = 1.0
        for b, s in enumerate(self._bp):
            bp[b, : s.shape[0]] = s
        self._bp_arr = np.ascontiguousarray(bp)
        self._lp = np.ascontiguousarray(self._lp)
        self._zbp = np.zeros((len(self._bp), ns, 2))
        self._zlp = np.zeros((len(self._bp), self._lp.shape[0], 2))
        self._out = np.zeros((len(self._bp), 0))
        self._win = sig.get_window("hann", self.nseg, fftbins=True)
        # amplitude-correct scaling: a line of amplitude a in e reads a**2 (on a bin)
        self._scale = (2.0 / self._win.sum()) ** 2
        self._rings = [RingBuffer(self.n_env_window + self.nseg) for _ in self._bp]
        max_segs = (self.n_env_window - self.nseg) // self.hop + 3
        self._segs: list[deque[tuple[int, np.ndarray, float]]] = [
            deque(maxlen=max_segs) for _ in self._bp
        ]
        self.n_in = 0  # input samples seen
        self.n_env = 0  # envelope samples produced

    # -- hot path
    def process(self, x: np.ndarray) -> None:
        """Filter a block (any length) and complete whatever segments it finishes."""
        n = x.shape[0]
        if n == 0:
            return
        offset = (-self.n_in) % self.D
        self.n_in += n
        n_max = (n - offset + self.D - 1) // self.D if n > offset else 0
        if self._out.shape[1] < n_max:
            self._out = np.zeros((len(self._bp), n_max))
        n_new = (
            envelope_bank(
                np.ascontiguousarray(x, dtype=np.float64),
                self._bp_arr,
                self._zbp,
                self._lp,
                self._zlp,
                self.D,
                offset,
                self._out,
            )
            if n_max
            else 0
        )
        for b in range(len(self._bp)):
            self._rings[b].extend(self._out[b, :n_new])
        start = self.n_env
        self.n_env += n_new
        # segment ends are the multiples of hop (>= nseg) in (start, n_env]
        first = max(self.nseg, ((start // self.hop) + 1) * self.hop)
        ends = range(first, self.n_env + 1, self.hop)
        if not len(ends):
            return
        for b in range(len(self._bp)):
            ring = self._rings[b]
            held = len(ring)
            tail = ring.latest(min(held, self.nseg + (self.n_env - ends[0])))
            base = self.n_env - tail.shape[0]
            for end in ends:
                s = tail[end - self.nseg - base : end - base]
                m = s.mean()
                X = np.fft.rfft((s - m) * self._win)[: self.n_bins]
                P = (X.real * X.real + X.imag * X.imag) * self._scale
                self._segs[b].append((end, P, m))

    # -- per update
    def spectra(self) -> list[tuple[np.ndarray, float, int] | None]:
        """Welch spectra over the latest window.

        Returns a list (one per band) of ``(P, mean_e, n_segments)``: ``P`` the averaged
        amplitude-squared spectrum on :attr:`freqs`, ``mean_e`` the mean squared envelope.
        ``None`` for a band without a complete segment in the window.
        """
        now = self.n_env
        lo = now - self.n_env_window
        out: list[tuple[np.ndarray, float, int] | None] = []
        for segs in self._segs:
            sel = [(P, m) for end, P, m in segs if end <= now and end - self.nseg >= lo]
            if not sel:
                out.append(None)
                continue
            P = np.mean([p for p, _ in sel], axis=0) if len(sel) > 1 else sel[0][0].copy()
            out.append((P, float(np.mean([m for _, m in sel])), len(sel)))
        return out


def velocity_sos(fs: float, band: tuple = (10.0, 1000.0), order: int = 4) -> np.ndarray:
    """IIR (sos) that turns acceleration into velocity band-limited to ``band``.

    Analog prototype: Butterworth band-pass of ``order`` (``s^order`` zeros) times ``1/s``
    (one zero removed), edges pre-warped, bilinear transform. In the pass band the gain is
    ``1 / (2 pi f)`` to within 0.3 dB for ``f <= fs / 12``.
    """
    lo, hi = band
    hi = min(hi, 0.45 * fs)
    w = [2 * fs * math.tan(math.pi * f / fs) for f in (lo, hi)]
    z, p, k = sig.butter(order, w, "bandpass", analog=True, output="zpk")
    z = np.asarray(z)
    i = int(np.argmin(np.abs(z)))
    z = np.delete(z, i)
    zd, pd, kd = sig.bilinear_zpk(z, p, k, fs)
    return sig.zpk2sos(zd, pd, kd)


class VelocityRMS:
    """Streaming velocity (from acceleration) with per-period sums of squares."""

    def __init__(self, fs: float, band: tuple = (10.0, 1000.0)) -> None:
        self.sos = np.ascontiguousarray(velocity_sos(fs, band))
        self._zi = np.zeros((self.sos.shape[0], 2))
        self.acc = 0.0
        self.n = 0

    def process(self, x: np.ndarray) -> None:
        if x.shape[0] == 0:
            return
        self.acc += sos_sumsq(self.sos, self._zi, np.ascontiguousarray(x, dtype=np.float64))
        self.n += x.shape[0]

    def take(self) -> tuple[float, int]:
        """(sum of squares, samples) since the last call."""
        out = (self.acc, self.n)
        self.acc, self.n = 0.0, 0
        return out


def _power(powers: dict, k: int) -> np.ndarray:
    """``powers[1] ** k`` by halving, memoised in ``powers``.  A module-level function, not a
    recursive closure: a closure that refers to itself is a reference cycle, and the cycle kept
    every memoised array (megabytes per evaluation) alive until the garbage collector's next
    full pass -- the monitor's RSS rose by ~100 MB between passes."""
    if k not in powers:
        h = k // 2
        powers[k] = _power(powers, h) * _power(powers, k - h)
    return powers[k]


class DiskStats:
    """Per-period statistics of a disk acceleration channel for the rub indicators.

    The signal is high-passed at ``hp_hz`` (removes offsets), then per period: sums of
    ``x^2`` and ``x^4``, ``max |x|``, and a histogram (36 bins of 10 deg) of the shaft angle
    at the samples beyond ``impact_sigma`` times the previous window's RMS (impacts). A low-passed,
    decimated copy of the signal and of the shaft angle feeds the order amplitudes.
    """

    def __init__(
        self,
        fs: float,
        n_window: int,
        f_orders_max: float,
        impact_sigma: float = 4.0,
        hp_hz: float = 2.0,
    ) -> None:
        self.fs = float(fs)
        self.hp = np.ascontiguousarray(sig.butter(2, hp_hz, "highpass", fs=self.fs, output="sos"))
        self._zhp: np.ndarray | None = None
        lp_cut = min(f_orders_max, 0.4 * self.fs)
        self.D = max(1, int(self.fs // (4 * lp_cut)))
        self._lp = (
            np.ascontiguousarray(sig.butter(4, lp_cut, "lowpass", fs=self.fs, output="sos"))
            if self.D > 1
            else np.zeros((0, 6))
        )
        self._zlp: np.ndarray | None = None
        self._scratch = np.empty(0)
        self._ydec = np.empty(0)
        self._pdec = np.empty(0)
        n_dec = n_window // self.D + 2
        self.x_dec = RingBuffer(n_dec)
        self.phi_dec = RingBuffer(n_dec)
        self.n_in = 0
        self.impact_sigma = float(impact_sigma)
        self.ref_rms: float | None = None
        self._hann = np.empty(0)
        self._reset_period()

    N_PHASE_BINS = 36

    def _reset_period(self) -> None:
        self.s2 = 0.0
        self.s4 = 0.0
        self.peak = 0.0
        self.n = 0
        self.hist = np.zeros(self.N_PHASE_BINS, dtype=np.int64)

    def process(self, x: np.ndarray, phi: np.ndarray) -> None:
        n = x.shape[0]
        if n == 0:
            return
        x = np.ascontiguousarray(x, dtype=np.float64)
        phi = np.ascontiguousarray(phi, dtype=np.float64)
        if self._zhp is None:  # start in steady state (no step from an offset)
            self._zhp = np.ascontiguousarray(sig.sosfilt_zi(self.hp) * x[0])
            self._zlp = np.zeros((self._lp.shape[0], 2))
        assert self._zlp is not None
        if self._scratch.shape[0] < n:
            self._scratch = np.empty(n)
            self._ydec = np.empty(n // self.D + 2)
            self._pdec = np.empty(n // self.D + 2)
        offset = (-self.n_in) % self.D
        self.n_in += n
        thr2 = (self.impact_sigma * self.ref_rms) ** 2 if self.ref_rms else -(self.impact_sigma**2)
        s2, s4, peak, k = disk_block(
            x,
            phi,
            self.hp,
            self._zhp,
            self._lp,
            self._zlp,
            self.D,
            offset,
            thr2,
            self.hist,
            self._ydec,
            self._pdec,
            self._scratch,
        )
        self.s2 += s2
        self.s4 += s4
        self.peak = max(self.peak, peak)
        self.n += n
        self.x_dec.extend(self._ydec[:k])
        self.phi_dec.extend(self._pdec[:k])

    def take(self) -> dict:
        out = {"s2": self.s2, "s4": self.s4, "peak": self.peak, "n": self.n, "hist": self.hist}
        self._reset_period()
        return out

    def order_amplitudes(self, orders: Any, n_dec: int) -> dict:
        """Hann-windowed synchronous amplitudes ``{order: amplitude}`` over the last ``n_dec``
        decimated samples (channel units; a component ``A cos(o phi)`` reads ``A``).

        Orders must be multiples of 1/24: ``exp(-j o phi)`` is built as a power of
        ``exp(-j phi / 24)`` (one complex exponential, then products).
        """
        n = min(n_dec, len(self.x_dec))
        x = self.x_dec.latest(n)
        phi = self.phi_dec.latest(n)
        if self._hann.shape[0] != n:  # the same n every evaluation once the window is full
            self._hann = sig.get_window("hann", n, fftbins=False)
        w = self._hann
        xw = (x - x.mean()) * w
        g = w.sum()
        ks = {o: int(round(o * 24)) for o in orders}
        if any(abs(k - 24 * o) > 1e-6 for o, k in ks.items()):
            raise ValueError("orders must be multiples of 1/24")
        base = np.exp(-1j * (phi - phi[0]) / 24.0)
        powers = {1: base}
        out = {}
        for o, k in ks.items():
            z = (xw * _power(powers, k)).sum() if k else xw.sum()
            out[o] = float(2.0 * abs(z) / g)
        return out
