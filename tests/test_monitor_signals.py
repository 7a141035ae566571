"""Tests of the synthetic vibration signals (tests/helpers/signals.py)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers.signals import impulse_train, machine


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
