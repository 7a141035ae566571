"""The printed-equations reference and the paper_regime presets (issue 16)."""

from __future__ import annotations

import math

import pytest

from rotor_twin import Rotor, load_preset
from rotor_twin.analysis import run_features
from rotor_twin.errors import InputError
from rotor_twin.sweep.printed import PaperTable, groups, integrate


def test_printed_groups_are_eq12_as_written():
    p = PaperTable()
    w = 2 * math.pi * 59.94
    g = groups(p, "printed")
    assert g.K == pytest.approx(2.5e7 / (4.0 * w))  # K = k / (m_b1 omega), as printed
    assert g.K_bb1 == pytest.approx(p.k_b_n_per_m1_5 * 5e-6 / (4.0 * w))
    assert g.clearance == p.gamma_m and g.y_forcing == "cos"
    c = groups(p, "consistent")
    assert g.K / c.K == pytest.approx(w)  # the printed K is omega times the consistent one
    assert c.clearance == 1.0 and c.y_forcing == "sin"
    with pytest.raises(InputError, match="scaling"):
        groups(p, "other")


def test_printed_short_case_stays_inside_the_clearance():
    # a few revolutions of the rub case (k_c = 1e10 N/m): with the printed scaling the disk
    # never reaches the stator (R < Delta), so the rub force is never applied
    run = integrate(PaperTable(k_c_n_per_m=1e10), "printed", revs=3, keep_revs=1)
    assert run.status == "ok", run.message
    s = run.summary
    assert math.isfinite(s["X_peak"]) and s["X_peak"] > 0
    assert s["R_peak"] < run.groups.Delta
    assert s["contact_fraction"] == 0.0
    assert s["x_peak_gamma_m"] == pytest.approx(s["X_peak"] * 5e-6)
    assert s["x_peak_gamma_m"] < 2e-5  # far from the paper's 120 / 320 um


@pytest.mark.slow
def test_consistent_scaling_matches_the_simulator_healthy_1x():
    ref = integrate(PaperTable(), "consistent", revs=20, keep_revs=5)
    assert ref.status == "ok", ref.message
    f = run_features(Rotor(load_preset("healthy")).simulate(1.0))
    assert ref.summary["x_1x_gamma_m"] == pytest.approx(f["disk_x_1x_m"], rel=0.05)


def test_runup_preset_healthy_orbit_inside_its_clearance():
    p = load_preset("paper_regime_runup")
    delta = p["rub.clearance_m"]
    # at the start speed, healthy (no rub) and with the ramp off: the orbit fits inside delta
    healthy = p.with_updates({"rub.enabled": False, "speed.ramp_duration_s": 0.0})
    f = run_features(Rotor(healthy).simulate(0.5))
    assert f["disk_peak_radius_m"] < 0.9 * delta
    # with rub on, still at the start speed: the stator is not touched once settled
    f = run_features(Rotor(p.with_updates({"speed.ramp_duration_s": 0.0})).simulate(0.5))
    assert f["contact_fraction"] == 0.0
    assert p["speed.ramp_to_hz"] == load_preset("paper_regime")["speed_hz"]


def test_paper_regime_preset_shows_petals_and_the_kc_effect():
    p = load_preset("paper_regime")
    a = run_features(Rotor(p).simulate(0.5))
    b = run_features(
        Rotor(p.with_updates({"rub.stiffness_n_per_m": 3 * p["rub.stiffness_n_per_m"]})).simulate(
            0.5
        )
    )
    assert a["rub_class"] == "partial" and a["contact_arcs_per_rev"] >= 2
    change = b["disk_x_1x_m"] / a["disk_x_1x_m"] - 1
    assert -0.30 < change < -0.10  # the paper's claim 2: about -20 %
