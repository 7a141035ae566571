"""Synthetic vibration signals for the monitor tests (imported by the other test modules)."""

from __future__ import annotations

import numpy as np
import pytest


def impulse_train(fs, dur, rate, rng, f_res=3000.0, tau=0.0008, jitter=0.005, amp=None):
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


def machine(fs, dur, fr, rng, noise=1.0):
    """1x/2x/3x shaft harmonics plus white noise (a healthy machine)."""
    t = np.arange(int(round(fs * dur))) / fs
    x = (
        0.5 * np.sin(2 * np.pi * fr * t)
        + 0.2 * np.sin(2 * np.pi * 2 * fr * t + 1.0)
        + 0.1 * np.sin(2 * np.pi * 3 * fr * t + 2.0)
    )
    return x + noise * rng.standard_normal(t.size)


def test_impulse_train_has_one_burst_per_period():
    rng = np.random.default_rng(0)
    x = impulse_train(10000.0, 2.0, 50.0, rng, jitter=0.0)
    env = np.abs(x)
    peaks = np.flatnonzero(
        (env[1:-1] > 0.5 * env.max()) & (env[1:-1] >= env[:-2]) & (env[1:-1] >= env[2:])
    )
    starts = peaks[np.insert(np.diff(peaks) > 50, 0, True)]
    assert len(starts) == 99  # bursts at 0, 20 ms, ... (the last 20 ms are left empty)
    m = machine(10000.0, 1.0, 25.0, rng, noise=0.0)
    assert np.std(m) == pytest.approx(np.sqrt((0.5**2 + 0.2**2 + 0.1**2) / 2), rel=1e-3)
