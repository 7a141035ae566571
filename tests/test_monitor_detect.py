"""Detector behaviour of the streaming monitor on synthetic signals: impulse trains at the
bearing frequencies, white noise, rub-like impacts, severity sines, API contracts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rotor_twin.analysis import fault_orders, get_bearing
from rotor_twin.errors import InputError, ParameterError
from rotor_twin.monitor import ChannelConfig, Monitor, MonitorConfig
from tests.helpers.signals import impulse_train, machine

FS = 20000.0
FR = 25.0
ORD = fault_orders(get_bearing("skf6205"))


def _monitor(**kw):
    kw.setdefault("bearing", "skf6205")
    kw.setdefault("channels", [ChannelConfig("acc")])
    return Monitor(MonitorConfig(fs=FS, **kw))


def _final(mon, sensor="acc"):
    return {f: st for (s, f), st in mon.state().items() if s == sensor}


def _run(x, **kw):
    mon = _monitor(**kw)
    verdicts = mon.feed({"acc": x}, speed_hz=FR)
    return mon, verdicts


@pytest.mark.parametrize("seed", [0, 1])
def test_outer_race_train_flags_outer_not_inner(seed):
    rng = np.random.default_rng(seed)
    x = machine(FS, 8.0, FR, rng, noise=0.5) + 2.0 * impulse_train(FS, 8.0, ORD["bpfo"] * FR, rng)
    mon, _ = _run(x)
    st = _final(mon)
    assert st["outer_race"].level == "error"
    assert st["inner_race"].level == "ok" and st["ball"].level == "ok"
    v = st["outer_race"].verdict
    assert v.frequency_hz == pytest.approx(ORD["bpfo"] * FR, rel=0.02)
    assert v.score >= v.threshold_error
    ev = v.evidence
    assert ev["confirmed"] and ev["modulation"] >= ev["thresholds"]["modulation_error"]
    assert ev["harmonics"][1]["frequency_hz"] == pytest.approx(2 * v.frequency_hz, abs=2.5)


@pytest.mark.parametrize("seed", [0, 1])
def test_inner_race_train_modulated_at_1x_flags_inner_with_sidebands(seed):
    rng = np.random.default_rng(seed)
    x = machine(FS, 8.0, FR, rng, noise=0.5) + 2.0 * impulse_train(
        FS, 8.0, ORD["bpfi"] * FR, rng, amp=lambda t: 1 + 0.8 * np.cos(2 * np.pi * FR * t)
    )
    mon, _ = _run(x)
    st = _final(mon)
    assert st["inner_race"].level == "error"
    assert st["outer_race"].level == "ok" and st["ball"].level == "ok"
    ev = st["inner_race"].verdict.evidence
    assert ev["confirmed"] and ev["sideband_db"] >= ev["thresholds"]["sideband_db"]
    sb = [s for s in ev["sidebands"] if s["which"].startswith("1F")]
    assert any(abs(abs(s["frequency_hz"] - ev["frequency_hz"]) - FR) < 1.5 for s in sb)


def test_inner_race_train_without_1x_sidebands_stays_unconfirmed():
    rng = np.random.default_rng(4)
    x = machine(FS, 8.0, FR, rng, noise=0.5) + 2.0 * impulse_train(FS, 8.0, ORD["bpfi"] * FR, rng)
    mon, _ = _run(x)
    st = _final(mon)
    assert st["inner_race"].level == "warn"  # series found, not confirmed
    assert st["inner_race"].verdict.evidence["confirmed"] is False
    assert st["outer_race"].level == "ok"


def test_ball_train_at_2bsf_with_cage_modulation_flags_ball():
    rng = np.random.default_rng(2)
    x = machine(FS, 8.0, FR, rng, noise=0.5) + 2.0 * impulse_train(
        FS,
        8.0,
        2 * ORD["bsf"] * FR,
        rng,
        amp=lambda t: 1 + 0.8 * np.cos(2 * np.pi * ORD["ftf"] * FR * t),
    )
    mon, _ = _run(x)
    st = _final(mon)
    assert st["ball"].level in ("warn", "error")
    assert st["outer_race"].level == "ok" and st["inner_race"].level == "ok"
    mon2, _ = _run(x, detect_ball=False)
    assert ("acc", "ball") not in mon2.state()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_white_noise_and_shaft_harmonics_flag_nothing(seed):
    rng = np.random.default_rng(seed)
    mon = _monitor()
    raw = []
    for _ in range(6):  # 60 s in 10 s blocks
        raw += [
            v
            for v in mon.feed({"acc": machine(FS, 10.0, FR, rng, noise=1.0)}, speed_hz=FR)
            if v.fault != "severity"
        ]
    assert len(raw) == 3 * (mon.n_evaluations)
    assert all(v.raw_level == "ok" for v in raw)
    assert mon.events == [] or all(e.fault == "severity" for e in mon.events)
    assert max(v.score for v in raw if v.score is not None) < 8.0


def test_alarm_needs_persistence_windows_and_verdicts_carry_evidence():
    rng = np.random.default_rng(7)
    x = machine(FS, 8.0, FR, rng, noise=0.5) + 2.0 * impulse_train(FS, 8.0, ORD["bpfo"] * FR, rng)
    mon = _monitor(persistence=3)
    seq = [v for v in mon.feed({"acc": x}, speed_hz=FR) if v.fault == "outer_race"]
    first_raw = next(i for i, v in enumerate(seq) if v.raw_level == "error")
    levels = [v.level for v in seq]
    assert (
        levels[first_raw] == "ok" and levels[first_raw + 1] == "ok"
    )  # one / two windows: no change
    assert levels[first_raw + 2] == "error"
    changed = [v for v in seq if v.changed]
    assert len(changed) == 1 and changed[0].previous == "ok" and mon.events[0] is changed[0]
    d = changed[0].as_dict()
    for key in (
        "frequency_hz",
        "score",
        "threshold_warn",
        "threshold_error",
        "evidence",
        "t",
        "sensor",
        "fault",
    ):
        assert key in d
    assert d["evidence"]["band_hz"] and d["evidence"]["harmonics"][0]["score_db"] > 12
    assert seq[0].t == pytest.approx(4.0 - 1 / FS)  # first full window ends at 4 s


def test_feeding_in_small_blocks_gives_the_same_verdicts():
    rng = np.random.default_rng(3)
    x = machine(FS, 6.0, FR, rng, noise=0.5) + 2.0 * impulse_train(FS, 6.0, ORD["bpfo"] * FR, rng)
    a = _monitor()
    va = a.feed({"acc": x}, speed_hz=FR)
    b = _monitor()
    vb = []
    sizes = np.random.default_rng(0).integers(50, 4000, 200)
    i = 0
    for m in sizes:
        vb += b.feed({"acc": x[i : i + m]}, speed_hz=FR)
        i += m
        if i >= x.size:
            break
    assert len(va) == len(vb) > 0
    for p, q in zip(va, vb, strict=True):
        assert (p.sensor, p.fault, p.raw_level, p.level) == (
            q.sensor,
            q.fault,
            q.raw_level,
            q.level,
        )
        if p.score is not None:
            assert q.score == pytest.approx(p.score, abs=1e-6)


def test_shaft_angle_and_speed_give_the_same_result():
    rng = np.random.default_rng(5)
    x = machine(FS, 6.0, FR, rng, noise=0.5) + 2.0 * impulse_train(FS, 6.0, ORD["bpfo"] * FR, rng)
    phi = 2 * np.pi * FR * np.arange(x.size) / FS + 0.3
    a = _monitor()
    a.feed({"acc": x}, shaft_angle=phi)
    b = _monitor()
    b.feed({"acc": x}, speed_hz=FR)
    sa, sb = _final(a)["outer_race"].verdict, _final(b)["outer_race"].verdict
    assert sa.evidence["shaft_hz"] == pytest.approx(FR, rel=1e-6)
    assert sa.score == pytest.approx(sb.score, abs=1e-6)


def test_latest_spectra_for_publishing():
    rng = np.random.default_rng(6)
    x = machine(FS, 5.0, FR, rng, noise=0.5) + 2.0 * impulse_train(FS, 5.0, ORD["bpfo"] * FR, rng)
    mon = _monitor()
    assert mon.latest_spectra() == {}
    mon.feed({"acc": x}, speed_hz=FR)
    sp = mon.latest_spectra()["acc"]
    assert sp.freqs_hz.shape == sp.amplitude.shape == sp.floor.shape
    k = int(np.argmin(np.abs(sp.freqs_hz - ORD["bpfo"] * FR)))
    assert sp.amplitude[k - 2 : k + 3].max() > 10 * sp.floor[k]
    assert sp.fault_frequencies_hz["bpfo"] == pytest.approx(ORD["bpfo"] * FR)
    assert sp.shaft_hz == pytest.approx(FR)


def test_speed_change_inside_the_window_suspends_bearing_evaluation():
    rng = np.random.default_rng(8)
    x = machine(FS, 6.0, FR, rng, noise=0.5)
    speed = np.where(np.arange(x.size) < x.size // 2, FR, 1.1 * FR)
    mon = _monitor()
    vs = mon.feed({"acc": x}, speed_hz=speed)
    skipped = [v for v in vs if v.fault == "outer_race" and "skipped" in v.evidence]
    assert skipped and all(v.score is None and v.raw_level == v.level for v in skipped)


# ------------------------------------------------------------------ severity
@pytest.mark.parametrize(
    "v_mm_s, level, zone",
    [(1.0, "ok", "A"), (2.0, "ok", "B"), (3.5, "warn", "C"), (6.0, "error", "D")],
)
def test_severity_zone_of_a_sine_of_known_velocity(v_mm_s, level, zone):
    f = 80.0
    t = np.arange(int(FS * 6)) / FS
    a_amp = v_mm_s * 1e-3 * math.sqrt(2) * 2 * np.pi * f  # m/s^2 amplitude
    mon = _monitor()
    mon.feed({"acc": a_amp * np.sin(2 * np.pi * f * t)}, speed_hz=FR)
    v = _final(mon)["severity"].verdict
    assert v.score == pytest.approx(v_mm_s, rel=0.03)
    assert v.evidence["zone"] == zone and mon.state()[("acc", "severity")].level == level


def test_severity_uses_the_channel_unit():
    f = 80.0
    t = np.arange(int(FS * 5)) / FS
    a_si = 3.5e-3 * math.sqrt(2) * 2 * np.pi * f
    mon = _monitor(channels=[ChannelConfig("acc", unit="g")])
    mon.feed({"acc": (a_si / 9.80665) * np.sin(2 * np.pi * f * t)}, speed_hz=FR)
    assert _final(mon)["severity"].verdict.score == pytest.approx(3.5, rel=0.03)
    mon = _monitor(channels=[ChannelConfig("acc", unit=None)])
    mon.feed({"acc": a_si * np.sin(2 * np.pi * f * t)}, speed_hz=FR)
    v = _final(mon)["severity"].verdict
    assert v.score is None and v.evidence["zone"] is None and v.level == "ok"


# ------------------------------------------------------------------ rub
def _disk_signal(rng, dur, sync=True, impacts=True):
    n = int(FS * dur)
    t = np.arange(n) / FS
    phi = 2 * np.pi * FR * t
    x = 2.0 * np.cos(phi) + 0.3 * rng.standard_normal(n)
    if impacts:
        if sync:  # one contact per revolution at a fixed shaft angle
            t_imp = (np.arange(int(dur * FR)) + 0.25) / FR
        else:  # as many impacts at random times
            t_imp = np.sort(rng.uniform(0, dur, int(dur * FR)))
        th = np.arange(int(0.004 * FS)) / FS
        h = 15.0 * np.exp(-th / 0.0005) * np.sin(2 * np.pi * 2000 * th)
        imp = np.zeros(n)
        np.add.at(imp, np.minimum((t_imp * FS).astype(int), n - 1), 1.0)
        x += np.convolve(imp, h)[:n]
    return x, phi


def _rub_monitor(**kw):
    return _monitor(
        channels=[ChannelConfig("disk", role="disk", **kw)],
        **({"clearance_m": 1e-5} if kw.get("displacement") else {}),
    )


def test_synchronous_impacts_flag_rub():
    rng = np.random.default_rng(11)
    x, phi = _disk_signal(rng, 8.0, sync=True)
    mon = _rub_monitor()
    mon.feed({"disk": x}, shaft_angle=phi)
    st = mon.state()[("disk", "rub")]
    assert st.level in ("warn", "error")
    ind = st.verdict.evidence["indicators"]["impacts"]
    assert ind["kurtosis"] > 6 and ind["sync"] > 0.8 and ind["points"] >= 1
    assert st.verdict.frequency_hz == pytest.approx(FR, rel=1e-3)
    assert ("disk", "outer_race") not in mon.state()  # disk role: rub only


def test_random_impacts_and_plain_rotation_do_not_flag_rub():
    rng = np.random.default_rng(12)
    for sync, impacts in ((False, True), (True, False)):
        x, phi = _disk_signal(rng, 8.0, sync=sync, impacts=impacts)
        mon = _rub_monitor()
        vs = mon.feed({"disk": x}, shaft_angle=phi)
        assert all(v.raw_level == "ok" for v in vs), (sync, impacts)
        imp = vs[-1].evidence["indicators"]["impacts"]
        if impacts:
            assert imp["kurtosis"] > 6 and (imp["sync"] or 0) < 0.5  # impulsive but not synchronous


def test_orbit_at_the_clearance_flags_rub():
    rng = np.random.default_rng(13)
    n = int(FS * 6)
    phi = 2 * np.pi * FR * np.arange(n) / FS
    x, _ = _disk_signal(rng, 6.0, impacts=False)
    for radius, expect in ((0.7e-5, "ok"), (1.02e-5, "error")):
        mon = _rub_monitor(displacement=("dx", "dy"))
        vs = mon.feed(
            {"disk": x, "dx": radius * np.cos(phi), "dy": radius * np.sin(phi)}, shaft_angle=phi
        )
        orbit = vs[-1].evidence["indicators"]["orbit"]
        assert mon.state()[("disk", "rub")].level == expect
        assert orbit["fraction"] == pytest.approx(0.0 if expect == "ok" else 1.0)


def test_learned_baseline_detects_a_drop_of_1x():
    rng = np.random.default_rng(14)
    mon = _rub_monitor()
    x, phi = _disk_signal(rng, 8.0, impacts=False)
    mon.feed({"disk": x}, shaft_angle=phi)  # 9 windows: baseline learned after 4
    assert mon._channels["disk"].baseline is not None
    x2, phi2 = _disk_signal(rng, 6.0, impacts=False)
    vs = mon.feed({"disk": 0.6 * x2}, shaft_angle=phi[-1] + phi2 + 2 * np.pi * FR / FS)
    drop = vs[-1].evidence["indicators"]["drop_1x"]
    assert drop["db"] == pytest.approx(20 * math.log10(1 / 0.6), abs=0.5) and drop["points"] == 1
    assert vs[-1].raw_level == "ok"  # support indicator alone: no alarm


# ------------------------------------------------------------------ API errors
def test_feed_rejects_bad_blocks():
    mon = _monitor()
    with pytest.raises(InputError, match="missing"):
        mon.feed({}, speed_hz=FR)
    with pytest.raises(ParameterError, match="channel"):
        mon.feed({"acc": np.zeros(10), "other": np.zeros(10)}, speed_hz=FR)
    with pytest.raises(InputError, match="NaN"):
        mon.feed({"acc": np.array([0.0, np.nan])}, speed_hz=FR)
    with pytest.raises(ParameterError, match="speed_hz"):
        mon.feed({"acc": np.zeros(10)})
    with pytest.raises(ParameterError, match="speed_hz"):
        mon.feed({"acc": np.zeros(10)}, speed_hz=-3.0)
    with pytest.raises(InputError, match="shaft_angle"):
        mon.feed({"acc": np.zeros(10)}, shaft_angle=np.zeros(9))
    with pytest.raises(InputError, match="unwrapped"):
        mon.feed({"acc": np.zeros(10)}, shaft_angle=np.mod(np.arange(10.0), 3.0))
    two = _monitor(channels=["a", "b"])
    with pytest.raises(InputError, match="samples"):
        two.feed({"a": np.zeros(10), "b": np.zeros(11)}, speed_hz=FR)
    assert mon.feed({"acc": np.zeros(0)}, speed_hz=FR) == []
