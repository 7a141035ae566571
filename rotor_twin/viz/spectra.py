"""Spectrum and envelope-spectrum bar charts, and their marks (1x orders, BPFO, BPFI).

Bars are decimated by :func:`maxpool` (each group keeps its peak) to at most ``MAX_BARS``;
the marks are re-logged only when the speed, the frequency range or the scale changed.
"""

from __future__ import annotations

import math

import numpy as np
import rerun as rr

from rotor_twin.viz import paths as P
from rotor_twin.viz.config import VizConfig
from rotor_twin.viz.static import C_MARK, C_SPECTRUM

MAX_BARS = 2000


def maxpool(f: np.ndarray, a: np.ndarray, n_max: int) -> tuple[np.ndarray, np.ndarray]:
    """At most ``n_max`` bars, keeping each group's peak (peaks survive decimation)."""
    if f.size <= n_max:
        return f, a
    k = int(math.ceil(f.size / n_max))
    m = (f.size // k) * k
    a2 = a[:m].reshape(-1, k)
    idx = np.argmax(a2, axis=1) + np.arange(a2.shape[0]) * k
    return f[idx], a[idx]


def spectrum_fmax(
    cfg: VizConfig, fs: float, f_r: float | None, orders: float, spectrum: bool
) -> float:
    """Upper frequency (Hz) shown: ``orders`` x the speed (a spectrum, at least 3.3 x BPFI)
    or ``orders`` x BPFI (an envelope spectrum), at most fs/2; 1 kHz without a speed."""
    fo = cfg.fault_orders
    if not f_r or f_r <= 0:
        return 1000.0
    if spectrum:
        base = orders * f_r
        if fo:
            base = max(base, 3.3 * fo["bpfi"] * f_r)
        return min(base, fs / 2)
    return min(orders * (fo["bpfi"] if fo else 4.0) * f_r, fs / 2)


def log_bars(rec: rr.RecordingStream, root: str, f: np.ndarray, amp: np.ndarray) -> float:
    """``<root>/amplitude`` as a bar chart over the frequencies ``f``; returns the bar width."""
    df = float(f[1] - f[0]) if f.size > 1 else 1.0
    rec.log(
        f"{root}/amplitude",
        rr.BarChart(
            amp.astype(np.float32),
            abscissa=f.astype(np.float32),
            color=C_SPECTRUM,
            widths=np.full(f.size, df, np.float32),
        ),
    )
    return df


class Marks:
    """The marks of each chart, re-logged only when they no longer fit."""

    def __init__(self) -> None:
        self._key: dict[str, tuple[float, float, float, bool]] = {}

    def log(
        self,
        rec: rr.RecordingStream,
        cfg: VizConfig,
        root: str,
        fmax: float,
        ymax: float,
        df: float,
        f_r: float | None,
        max_orders: int,
    ) -> None:
        """BarChart 'marks' at 1x .. max_orders x and the BPFO/BPFI harmonics (Hz) up to
        fmax."""
        fam: dict[str, tuple[float, int | None]] = {}
        if f_r and f_r > 0:
            fam["1x"] = (f_r, max_orders)
            fo = cfg.fault_orders
            if fo:
                fam["bpfo"] = (fo["bpfo"] * f_r, None)
                fam["bpfi"] = (fo["bpfi"] * f_r, None)
        height = ymax if ymax > 0 else 1.0
        old = self._key.get(root)
        if (
            old is not None
            and old[1] == fmax
            and old[3] == (cfg.fault_orders is not None)
            and abs(old[0] - (f_r or 0.0)) <= 2e-3 * max(f_r or 0.0, 1e-9)
            and 0.5 * old[2] <= height <= 1.25 * old[2]
        ):
            return  # the marks logged last time still fit (speed and scale unchanged)
        self._key[root] = (f_r or 0.0, fmax, height, cfg.fault_orders is not None)
        width = max(df, fmax / 700.0)
        for name in P.MARKS:
            f0, n_max = fam.get(name, (None, None))
            h = np.empty(0)
            if f0:
                n = int(fmax // f0)
                h = np.arange(1, (n if n_max is None else min(n, n_max)) + 1) * f0
            if h.size == 0:
                rec.log(f"{root}/{name}", rr.Clear(recursive=False))
                continue
            rec.log(
                f"{root}/{name}",
                rr.BarChart(
                    np.full(h.size, height, np.float32),
                    abscissa=h.astype(np.float32),
                    color=C_MARK[name],
                    widths=np.full(h.size, width, np.float32),
                ),
            )
