"""The printed-equations reference and the paper_regime presets (issue 16)."""

from __future__ import annotations

import math

import numpy as np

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


def _fake_results(tasks, fail_key):
    """Deterministic stand-in metrics per regime task (no simulation): the rub runs at the
    larger k_c have a 20 % smaller 1x; every other quantity fixed."""
    import json

    out = []
    for key, t in tasks.items():
        p = json.loads(t["params_json"])
        rub = p["rub.enabled"]
        one_x = 1e-5 if not rub or p["rub.stiffness_n_per_m"] < 2e10 else 0.8e-5
        if key == fail_key:
            out.append({"key": key, "status": "runaway", "error": "boom", "cpu_s": 0.1})
            continue
        m = dict(peak_radius_m=1.2e-5, x_peak_m=1.1e-5, one_x_m=one_x, half_m=1e-8,
                 third_m=1e-8, disk_3x_m=1e-7, disk_4x_m=1e-7, bear_3x=1.0, bear_4x=0.5,
                 bear_5x=0.2, nonsync=0.1 if rub else 0.001, contact_fraction=0.2 if rub else 0,
                 arcs=3.0 if rub else 0.0, rub_class="partial" if rub else "none",
                 raw_ratio=0.5, env_ratio=0.005)  # fmt: skip
        out.append({"key": key, "status": "ok", "error": "", "cpu_s": 0.1, "m": m})
    return out


def test_regime_evaluation_regions_and_section_without_simulating(tmp_path):
    from rotor_twin.sweep.regime import QUICK_GRID, finish, plan
    from rotor_twin.sweep.regime_report import (
        PrintedSummary,
        printed_text,
        regime_figures,
        render_section,
        where,
    )
    from rotor_twin.sweep.paper_claims import ClaimRow

    tasks, slices, hroles = plan(QUICK_GRID)
    assert len(tasks) < sum(len(s.roles) * 3 for s in slices)  # shared runs simulated once
    fail = hroles[(150.0, 6e-5)]  # used by the healthy map only
    reg = finish(QUICK_GRID, slices, hroles, _fake_results(tasks, fail), wall_s=1.0)
    assert reg.n_failed == 1
    assert np.isnan(reg.healthy.x_peak_m).sum() == 1
    kc = reg.slice("kc")
    # k_c bases 1e8 and 1e10: only 1e10 -> 3e10 crosses the fake 2e10 step (-20 %)
    assert kc.holds["2"][:, 1].tolist() == [1.0] * len(QUICK_GRID.deltas_m)
    assert np.nansum(kc.holds["2"][:, 0]) == 0
    assert "kc:" in reg.region("2")
    assert reg.region("4b").startswith("nowhere in the explored ranges")
    w = where(reg, "2")
    assert w.at_paper == "holds"  # the paper's point is k_c = 1e10 -> 3e10 N/m
    ps = PrintedSummary({}, 0.0)
    assert printed_text(ps, "2").startswith("n/a")
    rows = [ClaimRow("2", "1x falls by 20 %", "-20 %", "x", "no", "why")]
    figs = regime_figures(reg, tmp_path, dpi=30)
    assert set(figs) == {"speed", "kc", "ecc", "healthy"}
    assert all((tmp_path / f).stat().st_size > 1000 for f in figs.values())
    text = "\n".join(render_section(reg, ps, rows, figs))
    assert "## Where the paper's claims hold" in text and "| 2 | 1x falls by 20 % | no |" in text
