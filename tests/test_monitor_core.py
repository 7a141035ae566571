"""Unit tests of the monitor's building blocks: ring buffer, alarm state machine, filters,
configuration validation, spectral line scoring."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rotor_twin.errors import ParameterError
from rotor_twin.monitor import AlarmTracker, ChannelConfig, MonitorConfig, RingBuffer
from rotor_twin.monitor.alarm import ERROR, OK, WARN
from rotor_twin.monitor.bearing import find_line, noise_floor
from rotor_twin.monitor.frontend import EnvelopeBank, VelocityRMS, band_plan, velocity_sos
from rotor_twin.monitor.severity import severity_levels, zone
from rotor_twin.monitor.config import SeverityThresholds


# ------------------------------------------------------------------ ring buffer
def test_ringbuffer_keeps_the_newest_samples_in_order():
    rb = RingBuffer(5)
    rb.extend([1, 2, 3])
    assert len(rb) == 3 and not rb.full
    assert rb.latest().tolist() == [1, 2, 3]
    rb.extend([4, 5, 6, 7])  # wraps
    assert rb.full and rb.total == 7
    assert rb.latest().tolist() == [3, 4, 5, 6, 7]
    assert rb.latest(2).tolist() == [6, 7]
    rb.extend(np.arange(10, 22))  # longer than the capacity
    assert rb.latest().tolist() == [17, 18, 19, 20, 21]
    rb.extend([])
    assert rb.total == 19


def test_ringbuffer_latest_is_a_copy_and_checks_n():
    rb = RingBuffer(4)
    rb.extend([1.0, 2.0])
    out = rb.latest()
    out[:] = 0
    assert rb.latest().tolist() == [1.0, 2.0]
    with pytest.raises(ParameterError):
        rb.latest(3)
    with pytest.raises(ParameterError):
        RingBuffer(0)
    rb.clear()
    assert len(rb) == 0 and rb.total == 0


def test_ringbuffer_random_blocks_match_a_plain_array():
    rng = np.random.default_rng(3)
    rb = RingBuffer(37)
    ref = []
    for _ in range(50):
        blk = rng.standard_normal(int(rng.integers(0, 60)))
        rb.extend(blk)
        ref.extend(blk.tolist())
        assert np.array_equal(rb.latest(), np.array(ref[-37:]))


# ------------------------------------------------------------------ alarm state machine
def test_a_single_bad_window_never_flips_the_state():
    tr = AlarmTracker(persistence=3)
    for lv in (ERROR, OK, ERROR, OK, WARN, OK, ERROR, OK):
        assert tr.update(lv, lv) is False
        assert tr.level == OK
    # and a single good window does not clear an alarm
    for _ in range(3):
        tr.update(ERROR, ERROR)
    assert tr.level == ERROR
    for lv in (OK, ERROR, OK, ERROR):
        tr.update(lv, lv)
        assert tr.level == ERROR


def test_persistence_raises_to_the_lowest_level_of_the_run():
    tr = AlarmTracker(persistence=3)
    changed = [tr.update(lv, lv, t=i) for i, lv in enumerate((WARN, ERROR, ERROR))]
    assert changed == [False, False, True]
    assert tr.level == WARN and tr.since_t == 2  # min over the run
    changed = [tr.update(ERROR, ERROR, t=3 + i) for i in range(3)]
    assert changed == [False, False, True] and tr.level == ERROR


def test_hysteresis_holds_the_state_between_the_thresholds():
    tr = AlarmTracker(persistence=2, clear_persistence=2)
    tr.update(ERROR, ERROR)
    tr.update(ERROR, ERROR)
    assert tr.level == ERROR
    # below the nominal error threshold but above the relaxed one: hold
    for _ in range(10):
        assert tr.update(WARN, ERROR) is False
    assert tr.level == ERROR
    tr.update(WARN, WARN)
    assert tr.level == ERROR
    tr.update(OK, WARN)
    assert tr.level == WARN  # max over the clearing run
    tr.update(OK, OK)
    tr.update(OK, OK)
    assert tr.level == OK


def test_alarm_tracker_rejects_bad_arguments():
    with pytest.raises(ParameterError):
        AlarmTracker(persistence=0)
    tr = AlarmTracker()
    with pytest.raises(ParameterError):
        tr.update(3, 3)


# ------------------------------------------------------------------ filters
@pytest.mark.parametrize("fs", [12000.0, 25600.0])
def test_velocity_filter_integrates_in_band_and_rejects_outside(fs):
    n = int(fs * 4)
    t = np.arange(n) / fs
    for f, expect in ((100.0, True), (500.0, True), (2.0, False), (4000.0, False)):
        a = 3.0 * np.sin(2 * np.pi * f * t)
        v = VelocityRMS(fs)
        v.process(a)
        ss, nn = v.take()
        assert nn == n
        v_rms = math.sqrt(ss / nn)
        v_true = 3.0 / (2 * np.pi * f) / math.sqrt(2)
        if expect:
            assert v_rms == pytest.approx(v_true, rel=0.03)
        else:
            assert v_rms < 0.3 * v_true


def test_velocity_sos_is_stable():
    sos = velocity_sos(25600.0)
    from scipy.signal import sos2zpk

    _, p, _ = sos2zpk(sos)
    assert np.all(np.abs(p) < 1)


def test_band_plan_covers_the_envelope_bandwidth():
    for fs, fe in ((12000.0, 655.0), (25600.0, 1205.0), (48000.0, 700.0), (2000.0, 655.0)):
        bands = band_plan(fs, fe)
        assert bands[0][0] <= fe + 1e-9
        assert all(hi <= 0.45 * fs + 1e-9 for _, hi in bands)
        assert all(hi > lo for lo, hi in bands)
        if len(bands) > 1:
            assert all(hi - lo >= fe - 1e-9 for lo, hi in bands)
            # contiguous octaves
            assert all(a[1] == b[0] for a, b in zip(bands, bands[1:], strict=False))
            assert bands[-1][1] == pytest.approx(0.45 * fs)


def _am(fs, dur, fm, fc=2500.0, m=0.5):
    t = np.arange(int(fs * dur)) / fs
    return (1 + m * np.cos(2 * np.pi * fm * t)) * np.cos(2 * np.pi * fc * t)


def test_envelope_bank_finds_the_modulation_and_agrees_with_the_batch_analysis():
    from rotor_twin.analysis.envelope import envelope_spectrum

    fs, fm = 12000.0, 97.0
    x = _am(fs, 4.0, fm)
    bank = EnvelopeBank(fs, 600.0, 1.0, 4.0, bands=[(1800.0, 3200.0)])
    bank.process(x)
    ((P, mean_e, nseg),) = bank.spectra()
    assert nseg == 7
    amp = np.sqrt(P)
    k = int(np.argmax(amp[5:])) + 5
    assert bank.freqs[k] == pytest.approx(fm, abs=bank.df)
    # squared envelope A^2 (1 + m cos)^2 -> line 2 m A^2 = 1.0 at fm, mean 1 + m^2/2
    assert amp[k] == pytest.approx(1.0, rel=0.05)
    assert mean_e == pytest.approx(1.125, rel=0.03)
    f_b, S_b = envelope_spectrum(x, fs, band=(1800.0, 3200.0), nperseg=int(fs))
    kb = int(np.argmin(np.abs(f_b - fm)))
    assert S_b[kb] == pytest.approx(amp[k], rel=0.1)


def test_envelope_bank_is_block_size_invariant():
    fs = 12000.0
    x = _am(fs, 5.0, 61.0) + 0.1 * np.random.default_rng(0).standard_normal(60000)
    a = EnvelopeBank(fs, 600.0, 1.0, 4.0)
    a.process(x)
    b = EnvelopeBank(fs, 600.0, 1.0, 4.0)
    rng = np.random.default_rng(1)
    i = 0
    while i < x.size:
        m = int(rng.integers(1, 3000))
        b.process(x[i : i + m])
        i += m
    for sa, sb in zip(a.spectra(), b.spectra(), strict=True):
        assert sa[2] == sb[2]
        np.testing.assert_allclose(sa[0], sb[0], rtol=1e-9, atol=1e-12 * sa[0].max())


# ------------------------------------------------------------------ severity zones
def test_iso_zones_and_hysteresis():
    th = SeverityThresholds()
    assert [zone(v) for v in (0.5, 1.4, 2.0, 2.8, 4.49, 4.5, 20)] == [
        "A",
        "B",
        "B",
        "C",
        "C",
        "D",
        "D",
    ]
    assert severity_levels(3.0, th) == (WARN, WARN)
    assert severity_levels(2.7, th) == (OK, WARN)  # 2.7 > 0.9 * 2.8: holds warn
    assert severity_levels(2.4, th) == (OK, OK)
    assert severity_levels(5.0, th) == (ERROR, ERROR)
    with pytest.raises(ParameterError):
        SeverityThresholds(zones_mm_s=(2.8, 1.4, 4.5))


# ------------------------------------------------------------------ line scoring
def test_find_line_scores_against_the_median_floor_and_skips_shaft_harmonics():
    rng = np.random.default_rng(5)
    P = rng.exponential(1.0, 800) * 1e-3
    P[300] = 1e-3 * 100.0  # 20 dB over a floor of ~0.69e-3 (median of exp)
    P[240] = 1e-3 * 100.0  # at 5 x 48 Hz: a shaft harmonic
    ln = find_line(P, None, 0.05, 1.0, 290.0, 310.0, fr=48.0)
    assert ln is not None and ln.freq_hz == pytest.approx(300.0, abs=0.5)
    floor = noise_floor(P, 31)
    assert ln.score_db == pytest.approx(10 * math.log10(P[300] / floor[300]), abs=1e-9)
    assert 19.0 < ln.score_db < 24.5  # 10 log10(100 / ln 2) = 21.6 dB, +- the local median
    other = find_line(P, None, 0.05, 1.0, 235.0, 245.0, fr=48.0)
    assert other is None or abs(other.freq_hz - 240.0) > 2
    assert find_line(P, None, 0.05, 1.0, 235.0, 245.0, fr=0.0).freq_hz == pytest.approx(
        240.0, abs=0.5
    )
    excl = find_line(P, None, 0.05, 1.0, 290.0, 310.0, exclude=(300.4,), fr=48.0)
    assert excl is None or abs(excl.freq_hz - 300.0) > 1


# ------------------------------------------------------------------ configuration
def test_config_validation_names_the_field():
    with pytest.raises(ParameterError, match="monitor.fs"):
        MonitorConfig(fs=0, channels=["a"])
    with pytest.raises(ParameterError, match="role"):
        ChannelConfig("a", role="shaft")
    with pytest.raises(ParameterError, match="update_s"):
        MonitorConfig(fs=1000.0, channels=["a"], window_s=4.0, update_s=0.3)
    with pytest.raises(ParameterError, match="bearing"):
        MonitorConfig(fs=1000.0, channels=["a"], bearing="skf9999")
    with pytest.raises(ParameterError, match="unit"):
        ChannelConfig("a", unit="furlong")
    with pytest.raises(ParameterError, match="unique"):
        MonitorConfig(fs=1000.0, channels=["a", "a"])
    with pytest.raises(ParameterError, match="displacement"):
        ChannelConfig("a", displacement=("x", "y"))  # bearing role
    cfg = MonitorConfig(
        fs=1000.0,
        channels=["a", {"name": "d", "role": "disk"}],
        bearing_thresholds={"line_warn_db": 7.0},
    )
    assert cfg.channels[1].role == "disk" and cfg.bearing_thresholds.line_warn_db == 7.0
    assert cfg.n_window == 8 * cfg.n_update


def test_disk_order_amplitudes_agree_with_the_batch_order_analysis():
    from rotor_twin.analysis.orders import order_amplitudes
    from rotor_twin.monitor.frontend import DiskStats
    from rotor_twin.monitor.rub import ORDERS

    fs, fr = 25600.0, 50.0
    n = int(fs * 4)
    phi = 2 * np.pi * fr * np.arange(n) / fs + 0.4
    x = (
        2.0 * np.cos(phi + 0.3)
        + 0.4 * np.cos(0.5 * phi)
        + 0.1 * np.cos(phi / 3 + 1)
        + 0.3 * np.cos(2 * phi)
        + 0.2 * np.cos(3 * phi + 2)
    )
    d = DiskStats(fs, n, 5.0 * 1.25 * fr)
    d.process(x, phi)
    mine = d.order_amplitudes(ORDERS, n // d.D)
    ref = order_amplitudes(x, phi, fs=fs, orders=ORDERS)
    for o, a in zip(ORDERS, (0.1, 0.4, 2.0, 0.3, 0.2), strict=True):
        assert mine[o] == pytest.approx(a, rel=0.02), o
        assert mine[o] == pytest.approx(ref[o], rel=0.03), o


def test_disk_order_amplitudes_leave_no_reference_cycle():
    """The memoised complex exponentials are freed at once (no cycle waiting for the garbage
    collector: that made the monitor process's RSS rise by ~100 MB between collections)."""
    import gc

    from rotor_twin.monitor.frontend import DiskStats
    from rotor_twin.monitor.rub import ORDERS

    fs, fr = 25600.0, 50.0
    n = int(fs * 4)
    phi = 2 * np.pi * fr * np.arange(n) / fs
    d = DiskStats(fs, n, 5.0 * 1.25 * fr)
    d.process(np.cos(phi), phi)
    # Free the garbage of earlier tests first: some takes more than one pass (the matplotlib
    # figure of `diagnose --plot`: the first pass finds ~1600 objects, and only the next finds
    # the ~7800 that those held), and counting it below made this test fail after them.
    passes = [gc.collect()]
    while passes[-1] and len(passes) < 10:
        passes.append(gc.collect())
    assert passes[-1] == 0, f"the collector does not settle before the test: {passes}"
    was = gc.isenabled()
    gc.disable()
    try:
        for _ in range(3):
            d.order_amplitudes(ORDERS, n // d.D)
        assert gc.collect() == 0, "order_amplitudes left garbage in reference cycles"
    finally:
        if was:
            gc.enable()


def test_lazy_noise_floor_equals_the_moving_median():
    """The line search evaluates the floor only at the lines' bins (issue 18); it must be the
    same number the full moving median gives, for odd and even widths and at the edges."""
    from rotor_twin.monitor.bearing import _Spec, noise_floor

    rng = np.random.default_rng(1)
    for w in (31, 30, 5, 8):
        for n in (40, 200, 601):
            P = rng.exponential(size=n) ** 3
            P[rng.integers(0, n, 5)] = 0.0
            sp = _Spec(P, 1.0, 1.0, 0.0, w)
            got = np.array([sp.floor_at(i) for i in range(n)])
            assert np.array_equal(got, noise_floor(P, w)), (w, n)
