import numpy as np
import pytest

from rotor_twin.analysis import amplitude_spectrum, angular_resample, order_amplitudes, peak_near
from rotor_twin.errors import InputError, ParameterError

FS = 5120.0


def ramp(f0=20.0, f1=40.0, T=3.0, fs=FS, phi0=0.0):
    t = np.arange(int(T * fs)) / fs
    a = (f1 - f0) / T
    return t, phi0 + 2 * np.pi * (f0 * t + 0.5 * a * t**2)


AMPS = {0.5: 0.4, 1 / 3: 0.25, 1: 2.0, 2: 0.8, 3: 0.3, 4: 0.15}
PHASES = {0.5: 0.2, 1 / 3: -1.0, 1: 0.7, 2: -2.0, 3: 2.9, 4: 1.3}


def synth(phi, noise=0.0, seed=0):
    x = sum(AMPS[k] * np.cos(k * phi + PHASES[k]) for k in AMPS)
    rng = np.random.default_rng(seed)
    return x + 0.1 + noise * rng.standard_normal(phi.size)


@pytest.mark.parametrize("phi0", [0.0, 5.3])
def test_order_amplitudes_under_speed_ramp(phi0):
    t, phi = ramp(phi0=phi0)
    res = order_amplitudes(synth(phi, noise=0.05), phi, FS, samples_per_rev=64)
    assert res.exact and res.n_revs % 6 == 0 and res.n_revs >= 84
    for k, a in AMPS.items():
        assert res[k] == pytest.approx(a, rel=5e-3, abs=2e-3), k
        ph = np.angle(np.exp(1j * (res.phase[k] - PHASES[k])))
        assert abs(ph) < 0.02, k
    assert dict(res).keys() == set(AMPS)
    # mean speed over the last n_revs revolutions of a 20 -> 40 Hz ramp
    assert 30.0 < res.mean_speed_hz < 40.0


def test_fft_smears_but_orders_do_not():
    t, phi = ramp(20.0, 40.0)
    x = 1.0 * np.cos(phi)
    f, a = amplitude_spectrum(x, FS)
    assert peak_near(f, a, 30.0, tol_hz=12.0)[1] < 0.5  # smeared over 20 Hz
    assert order_amplitudes(x, phi, FS, orders=(1,))[1] == pytest.approx(1.0, rel=2e-3)


def test_high_frequency_content_does_not_alias_into_orders():
    t, phi = ramp(20.0, 25.0)
    x = np.cos(2 * phi) + 3.0 * np.cos(2 * np.pi * 1500.0 * t)  # 1500 Hz ~ order 64
    res = order_amplitudes(x, phi, FS, orders=(1, 2, 3), samples_per_rev=32)
    assert res[2] == pytest.approx(1.0, rel=5e-3)
    assert res[1] < 5e-3 and res[3] < 5e-3
    res_alias = order_amplitudes(x, phi, FS, orders=(1, 2, 3), samples_per_rev=32, anti_alias=False)
    assert max(abs(res_alias[2] - 1.0), res_alias[1], res_alias[3]) > abs(res[2] - 1.0)


def test_inexact_orders_flagged():
    t, phi = ramp(30.0, 30.0, T=0.1)  # 3 revolutions: 1/2 and 1/3 need 6
    res = order_amplitudes(np.cos(phi), phi, FS)
    assert res.n_revs == 2 and not res.exact
    assert res[1] == pytest.approx(1.0, rel=1e-3)


def test_angular_resample_grid():
    t, phi = ramp(10.0, 30.0, T=1.0)
    theta, xr = angular_resample(np.sin(3 * phi), phi, 128)
    assert xr.size % 128 == 0
    assert np.allclose(np.diff(theta), 2 * np.pi / 128)
    assert np.max(np.abs(xr[128:-128] - np.sin(3 * theta[128:-128]))) < 1e-4
    theta2, _ = angular_resample(np.sin(3 * phi), phi, 16, n_revs=5)
    assert theta2.size == 80


def test_errors():
    t, phi = ramp()
    with pytest.raises(InputError):
        order_amplitudes(np.ones(100), phi[:100] * 0.001)  # < 1 revolution
    with pytest.raises(InputError):
        order_amplitudes(np.ones(phi.size), phi[::-1])  # decreasing
    with pytest.raises(ParameterError):
        order_amplitudes(np.ones(phi.size), phi, orders=(40,), samples_per_rev=64)
    with pytest.raises(ParameterError):
        order_amplitudes(np.ones(phi.size), phi, orders=(-1,))
