"""The IMU / joint-state resampler: the twin's own sosfilt and stored filter design equal
scipy.signal's (which the twin does not import at start-up)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig

from rotor_twin.ros.resample import (
    _KNOWN_SOS,
    Resampler,
    antialias_sos,
    design_antialias_sos,
    sosfilt,
)


@pytest.mark.parametrize("fs, rate", sorted(_KNOWN_SOS))
def test_stored_designs_are_what_scipy_designs(fs, rate):
    assert np.allclose(antialias_sos(fs, rate), design_antialias_sos(fs, rate), rtol=1e-13, atol=0)


def test_sosfilt_equals_scipy_across_blocks():
    sos = antialias_sos(25600.0, 250.0)
    rng = np.random.default_rng(3)
    zi_ref = np.zeros((sos.shape[0], 6, 2))
    zi = zi_ref.copy()
    for n in (1280, 7, 2560, 1):
        x = rng.normal(size=(6, n)) * 30.0 + 9.81
        y_ref, zi_ref = sig.sosfilt(sos, x, axis=1, zi=zi_ref)
        y = sosfilt(sos, x, zi)
        assert np.allclose(y, y_ref, rtol=1e-12, atol=1e-12)
        assert np.allclose(zi, zi_ref, rtol=1e-12, atol=1e-12)


def test_resampler_output_times_do_not_depend_on_block_boundaries():
    fs, rate = 25600.0, 250.0
    x = np.sin(2 * np.pi * 30.0 * np.arange(25600) / fs)[None, :]
    a, b = Resampler(fs, rate, 1), Resampler(fs, rate, 1)
    ta, va = a.process(0, x)
    parts = [b.process(k, x[:, k : k + 1000]) for k in range(0, 25600, 1000)]
    tb = np.concatenate([p[0] for p in parts])
    vb = np.concatenate([p[1] for p in parts], axis=1)
    assert np.array_equal(ta, tb) and np.allclose(va, vb, atol=1e-12)
    assert np.allclose(np.diff(ta), 1 / rate)
