"""The contact-refined time step (kernel.advance, docs/convergence.md): with rub on and the
automatic step, only samples in which the disk touches or can reach the stator run at the
contact mode's step; the others at the free-flight step. Every contact onset falls in a
refined sample, the short-horizon error stays near the uniform step's, the statistics of a
chaotic rub run agree with the uniform step's, and blocks still do not matter."""

from __future__ import annotations

import numpy as np
import pytest

from rotor_twin.analysis import run_features
from rotor_twin.errors import ParameterError
from rotor_twin.physics.params import load_preset
from rotor_twin.physics.rotor import Rotor

FS = 25600


def _rel(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2) / np.mean(b**2)))


def test_step_counts_contact_and_free():
    r = Rotor(load_preset("rub"))
    assert (r.substeps, r.substeps_free) == (4, 2)
    assert r.info()["substeps_free"] == 2
    r = Rotor(load_preset("rub").with_updates({"rub.stiffness_n_per_m": 3e10}))
    assert (r.substeps, r.substeps_free) == (6, 2)
    assert (
        Rotor(load_preset("healthy")).substeps_free,
        Rotor(load_preset("healthy")).substeps,
    ) == (2, 2)
    # a fixed sim.substeps alone: one step everywhere (as before); both fixed: as given
    assert Rotor(load_preset("rub").with_updates({"sim.substeps": 8})).substeps_free == 8
    r = Rotor(load_preset("rub").with_updates({"sim.substeps": 8, "sim.substeps_free": 3}))
    assert (r.substeps, r.substeps_free) == (8, 3)
    # the twin's rub-ready rotor keeps the healthy step while rub is off
    r = Rotor(load_preset("healthy"), rub_ready=True)
    assert (r.substeps, r.substeps_free) == (4, 2)


def test_free_step_above_the_contact_step_is_refused():
    with pytest.raises(ParameterError) as e:
        Rotor(load_preset("rub").with_updates({"sim.substeps": 2, "sim.substeps_free": 4}))
    assert "sim.substeps_free" in str(e.value) and "at most sim.substeps = 2" in str(e.value)


@pytest.mark.parametrize("preset,kc", [("rub_inner", 1e10), ("rub", 3e10), ("rub_outer", 2e10)])
def test_every_contact_runs_at_the_contact_step(preset, kc):
    st = Rotor(load_preset(preset).with_updates({"rub.stiffness_n_per_m": kc})).stepper()
    d = st.advance(2 * FS)
    s = st.step_stats()
    assert s["samples"] == 2 * FS
    assert s["coarse_contact_onsets"] == 0  # the reach estimate missed no contact
    in_contact = int(d["disk_contact"].sum())
    assert in_contact > 0.02 * s["samples"]  # the case does rub
    assert in_contact <= s["contact_step_samples"] < 0.25 * s["samples"]  # and refinement is sparse
    assert s["contact_step_fraction"] == s["contact_step_samples"] / s["samples"]


def test_rub_off_never_refines():
    st = Rotor(load_preset("healthy"), rub_ready=True).stepper()
    st.advance(FS // 4)
    assert st.step_stats()["contact_step_samples"] == 0
    st.update({"rub.enabled": True})  # live: the contact step is there when needed
    st.advance(FS)
    s = st.step_stats()
    assert s["contact_step_samples"] > 0 and s["coarse_contact_onsets"] == 0


def test_short_horizon_error_near_the_uniform_step_and_fourth_order():
    # first 50 ms from release (the response is chaotic later), against 64 steps per sample
    def run(c, f):
        st = Rotor(
            load_preset("rub").with_updates({"sim.substeps": c, "sim.substeps_free": f})
        ).stepper()
        return st.advance(int(0.05 * FS))["bearing_left_ax"]

    ref = run(64, 64)
    uniform = _rel(run(4, 4), ref)
    refined = _rel(run(4, 2), ref)
    halved = _rel(run(8, 4), ref)
    assert refined < 3 * uniform
    assert halved < refined / 6  # ~2^4: fourth order, events located
    assert refined < 1e-3


def test_chaotic_rub_statistics_agree_with_the_uniform_step():
    # ensembles of 2 s runs whose unbalance phase differs by 1e-7 rad (they decorrelate within
    # ~0.1 s); the means of the main features agree within a few per cent
    p = load_preset("rub_inner")
    feats = {}
    for lab, (c, f) in {"uniform": (4, 4), "refined": (4, 2)}.items():
        rows = [
            run_features(
                Rotor(
                    p.with_updates(
                        {"sim.substeps": c, "sim.substeps_free": f, "unbalance.phase_rad": 1e-7 * i}
                    )
                ).simulate(2.0, settle_s=0.5)
            )
            for i in range(6)
        ]
        feats[lab] = {
            k: np.mean([r[k] for r in rows]) for k in rows[0] if isinstance(rows[0][k], float)
        }
    u, r = feats["uniform"], feats["refined"]
    for key, tol in (
        ("disk_x_1x_m", 0.01),
        ("disk_y_1x_m", 0.01),
        ("disk_peak_radius_m", 0.005),
        ("contact_fraction", 0.06),
        ("bearing_left_ax_rms", 0.03),
        ("disk_ax_rms", 0.04),
        ("bearing_left_ax_env_bpfi", 0.05),
        ("bearing_left_ax_kurtosis", 0.03),
    ):
        assert abs(r[key] - u[key]) <= tol * abs(u[key]), (key, r[key], u[key])


def test_refined_blocks_equal_one_call():
    rotor = Rotor(load_preset("rub").with_updates({"rub.stiffness_n_per_m": 3e10}))
    one = rotor.stepper().advance(FS)
    st = rotor.stepper()
    parts = [st.advance(min(997, FS - i)) for i in range(0, FS, 997)]
    for ch in ("disk_x", "disk_ax", "bearing_left_ay", "disk_contact"):
        assert np.array_equal(np.concatenate([b[ch] for b in parts]), one[ch]), ch


def test_step_text_names_both_steps():
    from rotor_twin.physics.rotor import step_text

    assert (
        step_text(Rotor(load_preset("rub")).info())
        == "9.77 us (4 per sample) near the stator, 19.5 us (2) elsewhere"
    )
    assert step_text(Rotor(load_preset("healthy")).info()) == "19.5 us (2 per sample)"


def test_simulate_reports_the_step_counters(tmp_path):
    from rotor_twin.physics.runfile import Run

    run = Rotor(load_preset("rub")).simulate(0.2, settle_s=0.1)
    s = run.info["step_stats"]
    assert s["samples"] == round(0.3 * FS) and 0 < s["contact_step_samples"] < s["samples"]
    run.save(tmp_path / "r.npz")
    assert Run.load(tmp_path / "r.npz").info["step_stats"] == s
