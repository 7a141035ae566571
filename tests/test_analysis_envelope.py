import numpy as np
import pytest
from scipy.signal import fftconvolve

from rotor_twin.analysis import (
    bandpass,
    envelope_spectrum,
    kurtogram,
    peak_near,
    select_band,
    spectral_kurtosis,
)
from rotor_twin.errors import InputError, ParameterError

FS = 25600.0


def am(A, m, fc, fm, T=2.0, fs=FS):
    t = np.arange(int(T * fs)) / fs
    return A * (1 + m * np.cos(2 * np.pi * fm * t)) * np.cos(2 * np.pi * fc * t)


@pytest.mark.parametrize("fm", [37.0, 37.4])
def test_am_squared_envelope_closed_form(fm):
    A, m = 2.0, 0.5
    f, S = envelope_spectrum(am(A, m, 3000.0, fm), FS, band=(2500, 3500), nperseg=int(FS))
    _, a1 = peak_near(f, S, fm)
    _, a2 = peak_near(f, S, 2 * fm)
    assert a1 == pytest.approx(2 * m * A**2, rel=5e-3)  # 4.0
    assert a2 == pytest.approx(m**2 * A**2 / 2, rel=1e-2)  # 0.5
    assert S[0] < 1e-2 * a1  # mean removed


def test_am_plain_envelope_and_max_freq():
    A, m = 2.0, 0.5
    f, S = envelope_spectrum(
        am(A, m, 3000.0, 40.0),
        FS,
        band=(2000, 4000),
        nperseg=int(FS),
        squared=False,
        max_freq=500.0,
    )
    assert f[-1] <= 500.0
    assert S[np.argmin(abs(f - 40.0))] == pytest.approx(m * A, rel=5e-3)  # 1.0
    assert S[np.argmin(abs(f - 80.0))] < 1e-3


def test_am_needs_band_with_sidebands():
    # band too narrow cuts the sidebands -> line collapses (the scaling test can fail)
    f, S = envelope_spectrum(am(2.0, 0.5, 3000.0, 37.0), FS, band=(2990, 3010), nperseg=int(FS))
    assert S[37] < 0.5


def impulse_signal(noise, seed, T=1.0, f_rep=107.0, fn=3000.0, zeta=0.05):
    n = int(T * FS)
    t = np.arange(n) / FS
    imp = np.zeros(n)
    imp[np.round(np.arange(0.003, T, 1 / f_rep) * FS).astype(int)] = 1.0
    tt = np.arange(int(0.02 * FS)) / FS
    h = np.exp(-zeta * 2 * np.pi * fn * tt) * np.sin(2 * np.pi * fn * np.sqrt(1 - zeta**2) * tt)
    x0 = fftconvolve(imp, h)[:n]
    rng = np.random.default_rng(seed)
    s = x0.std()
    return x0 + noise * s * rng.standard_normal(n) + 3 * s * np.sin(2 * np.pi * 30 * t)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_impulse_train_kurtogram_and_envelope(seed):
    x = impulse_signal(noise=1.0, seed=seed)
    K = kurtogram(x, FS, min_bandwidth_hz=1000.0)
    lo, hi = K.best_band
    assert lo < 3000.0 < hi
    assert hi - lo >= 1000.0
    assert K.best_kurtosis > 1.0
    f, S, band = envelope_spectrum(
        x, FS, band="kurtogram", min_bandwidth_hz=1000.0, return_band=True
    )
    assert band == pytest.approx((lo, hi))
    for k in (1, 2, 3):
        fk, ak = peak_near(f, S, k * 107.0, tol_hz=2.0)
        assert abs(fk - k * 107.0) < 0.2
        bg = np.median(S[(f > k * 107 - 40) & (f < k * 107 + 40)])
        assert ak > 10 * bg
    # the interfering 30 Hz sine (constant envelope) leaves no envelope line
    _, a30 = peak_near(f, S, 30.0, tol_hz=1.0)
    assert a30 < 0.1 * peak_near(f, S, 107.0)[1]


def test_kurtogram_structure_and_min_bandwidth():
    x = impulse_signal(noise=1.0, seed=3)
    K = kurtogram(x, FS, max_level=5)
    assert list(K.levels[:3]) == pytest.approx([1.0, 1.585, 2.0], abs=1e-3)
    assert list(K.nperseg) == [4, 6, 8, 12, 16, 24, 32, 48, 64]
    K2 = kurtogram(x, FS, max_level=8, min_bandwidth_hz=2000.0)
    assert np.all(K2.bandwidth_hz >= 2000.0)
    assert K2.best_bandwidth_hz >= 2000.0
    f, lv, img = K.as_image(256)
    assert img.shape == (len(K.levels), 256)


def test_select_band_sk_method():
    x = impulse_signal(noise=1.0, seed=4)
    lo, hi = select_band(x, FS, 1000.0, method="sk")
    assert lo < 3000.0 < hi and hi - lo >= 1000.0
    assert select_band(x, FS, method="full") == (0.0, FS / 2)
    with pytest.raises(ParameterError):
        select_band(x, FS, None, method="sk")


def test_spectral_kurtosis_reference_values():
    rng = np.random.default_rng(5)
    n = 2**17
    t = np.arange(n) / FS
    x = rng.standard_normal(n) + 10 * np.cos(2 * np.pi * 5000 * t)
    f, sk = spectral_kurtosis(x, FS, nperseg=256)
    assert sk[np.argmin(abs(f - 5000))] == pytest.approx(-1.0, abs=0.05)  # tone
    noise_bins = (f > 500) & (f < 4000)
    assert abs(np.median(sk[noise_bins])) < 0.05  # Gaussian


def test_bandpass_response():
    n = int(FS)
    t = np.arange(n) / FS
    sl = slice(2000, -2000)
    for f0, gain in [(3000.0, 1.0), (500.0, 0.0), (8000.0, 0.0)]:
        y = bandpass(np.sin(2 * np.pi * f0 * t), FS, (2000, 4000))
        assert np.std(y[sl]) * np.sqrt(2) == pytest.approx(gain, abs=2e-3)
    # edges at -6 dB with zero phase (squared Butterworth magnitude)
    y = bandpass(np.sin(2 * np.pi * 2000 * t), FS, (2000, 4000))
    assert np.std(y[sl]) * np.sqrt(2) == pytest.approx(0.5, abs=0.01)
    # zero phase: in-band sine not delayed
    y = bandpass(np.sin(2 * np.pi * 3000 * t), FS, (2000, 4000))
    assert np.max(np.abs(y[sl] - np.sin(2 * np.pi * 3000 * t)[sl])) < 0.01
    # low-pass / high-pass / passthrough
    assert np.allclose(bandpass(t, FS, (0, FS / 2)), t)
    y = bandpass(np.sin(2 * np.pi * 100 * t), FS, (0, 1000))
    assert np.std(y[sl]) * np.sqrt(2) == pytest.approx(1.0, abs=2e-3)


def test_errors():
    x = np.zeros(1000)
    with pytest.raises(ParameterError):
        bandpass(x, FS, (4000, 2000))
    with pytest.raises(ParameterError):
        bandpass(x, FS, (20000, 30000))
    with pytest.raises(InputError):
        kurtogram(np.zeros(50), FS)
    with pytest.raises(ParameterError):
        kurtogram(np.zeros(1000), FS, min_bandwidth_hz=7000)
