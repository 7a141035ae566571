import numpy as np
import pytest

from rotor_twin.analysis import amplitude_spectrum, peak_near, welch_amplitude, welch_psd
from rotor_twin.errors import InputError, ParameterError

FS = 2000.0
N = 2000  # 1 Hz bins


def tone(f0, amp, phase=0.0, n=N, fs=FS):
    t = np.arange(n) / fs
    return amp * np.cos(2 * np.pi * f0 * t + phase)


def test_on_bin_amplitude_and_dc():
    f, a = amplitude_spectrum(0.7 + tone(100.0, 2.5), FS)
    assert f[1] - f[0] == pytest.approx(1.0)
    assert a[100] == pytest.approx(2.5, rel=1e-9)
    assert a[0] == pytest.approx(0.7, rel=1e-9)
    assert a[200] < 1e-9


def test_nyquist_not_doubled():
    x = 1.3 * np.cos(np.pi * np.arange(64))  # alternating sign = Nyquist tone
    f, a = amplitude_spectrum(x, 64.0, window="boxcar")
    assert f[-1] == 32.0
    assert a[-1] == pytest.approx(1.3, rel=1e-12)


@pytest.mark.parametrize("f0", [137.0, 137.13, 137.29, 137.5, 137.77])
@pytest.mark.parametrize("phase", [0.0, 1.1, 2.5])
def test_peak_near_hann_subbin(f0, phase):
    rng = np.random.default_rng(1)
    x = tone(f0, 3.0, phase) + 0.5 * tone(311.4, 1.0) + 0.01 * rng.standard_normal(N)
    f, a = amplitude_spectrum(x, FS)
    fr, ar = peak_near(f, a, 137.4, tol_hz=3.0)
    assert ar == pytest.approx(3.0, rel=5e-3)
    assert abs(fr - f0) < 0.02  # bins are 1 Hz
    raw = a[int(round(f0))]
    if abs(f0 - round(f0)) > 0.2:  # the raw bin is visibly scalloped
        assert raw < 0.97 * 3.0


def test_peak_near_parabolic_zero_padded():
    f, a = amplitude_spectrum(tone(137.37, 3.0), FS, nfft=4 * N)
    fr, ar = peak_near(f, a, 137.0, tol_hz=2.0, method="parabolic")
    assert ar == pytest.approx(3.0, rel=5e-3)
    assert abs(fr - 137.37) < 0.01


def test_peak_near_rel_tol_and_window_clip():
    x = tone(100.0, 1.0) + tone(110.0, 5.0)
    f, a = amplitude_spectrum(x, FS)
    fr, ar = peak_near(f, a, 100.0, rel_tol=0.03)
    assert fr == pytest.approx(100.0, abs=0.01) and ar == pytest.approx(1.0, rel=5e-3)
    assert np.isnan(peak_near(f, a, 5000.0)[0])


def test_axis_and_2d():
    x = np.stack([tone(50.0, 1.0), tone(50.0, 2.0)], axis=0)
    f, a = amplitude_spectrum(x.T, FS, axis=0)
    assert a.shape == (N // 2 + 1, 2)
    assert a[50, 1] == pytest.approx(2.0, rel=1e-9)


def test_welch_amplitude_and_psd():
    rng = np.random.default_rng(2)
    x = tone(250.0, 1.2, n=20 * N) + 0.3 * rng.standard_normal(20 * N)
    f, a = welch_amplitude(x, FS, nperseg=1000)
    fr, ar = peak_near(f, a, 250.0)
    assert ar == pytest.approx(1.2, rel=0.01)
    f, p = welch_psd(x, FS, nperseg=1000)
    var = 1.2**2 / 2 + 0.3**2
    assert np.trapezoid(p, f) == pytest.approx(var, rel=0.03)


def test_errors():
    with pytest.raises(ParameterError):
        amplitude_spectrum(np.ones(10), -1.0)
    with pytest.raises(ParameterError):
        amplitude_spectrum(np.ones(10), 1.0, nfft=5)
    with pytest.raises(InputError):
        amplitude_spectrum(np.array([1.0, np.nan, 2.0]), 1.0)
