"""Synthetic vibration signals for the monitor and diagnose tests."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def impulse_train(
    fs: float,
    dur: float,
    rate: float,
    rng: np.random.Generator,
    f_res: float = 3000.0,
    tau: float = 0.0008,
    jitter: float = 0.005,
    amp: Callable[[np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """Decaying resonance bursts at ``rate`` Hz (period jitter as a fraction of the period).

    ``amp(t)`` scales each burst (e.g. a load-zone modulation).
    """
    n = int(round(fs * dur))
    period = 1.0 / rate
    t_imp = np.arange(0.0, dur, period)
    t_imp = t_imp + rng.normal(0.0, jitter * period, t_imp.size)
    t_imp = t_imp[(t_imp >= 0) & (t_imp < dur - 0.02)]
    x = np.zeros(n)
    idx = np.round(t_imp * fs).astype(int)
    a = np.ones(idx.size) if amp is None else amp(t_imp)
    np.add.at(x, idx, a)
    th = np.arange(int(10 * tau * fs)) / fs
    h = np.exp(-th / tau) * np.sin(2 * np.pi * f_res * th)
    return np.convolve(x, h)[:n]


def machine(
    fs: float, dur: float, fr: float, rng: np.random.Generator, noise: float = 1.0
) -> np.ndarray:
    """1x/2x/3x shaft harmonics plus white noise (a healthy machine)."""
    t = np.arange(int(round(fs * dur))) / fs
    x = (
        0.5 * np.sin(2 * np.pi * fr * t)
        + 0.2 * np.sin(2 * np.pi * 2 * fr * t + 1.0)
        + 0.1 * np.sin(2 * np.pi * 3 * fr * t + 2.0)
    )
    return x + noise * rng.standard_normal(t.size)
