"""The automatic time step follows live changes (Stepper.update): a live change that makes
the stiffest mode faster (contact stiffness, damping) raises the RK4 steps per sample at the
block boundary, within MAX_SUBSTEPS; beyond that the change is refused, naming the parameter,
and nothing changes.  A fixed ``sim.substeps`` stays fixed (the user's choice)."""

from __future__ import annotations

import numpy as np
import pytest

from rotor_twin.errors import ParameterError, RunawayError
from rotor_twin.physics.params import load_preset
from rotor_twin.physics.rotor import MAX_SUBSTEPS, Rotor


def test_default_steps_unchanged_by_the_damping_term():
    assert Rotor(load_preset("healthy")).substeps == 2
    assert Rotor(load_preset("rub")).substeps == 4


def test_stiff_live_damping_raises_the_step_count_and_stays_finite():
    st = Rotor(load_preset("healthy")).stepper()
    st.advance(256)
    st.update({"bearing.damping_n_s_per_m": 2e6})  # c/m = 5e5 1/s: 98 steps per sample at 25.6 kHz
    assert st.substeps == 98
    d = st.advance(2560)
    assert all(np.all(np.isfinite(v)) for v in d.values() if isinstance(v, np.ndarray))
    st.update({"bearing.damping_n_s_per_m": 1050.0})  # back: the build-time step again
    assert st.substeps == 2


def test_live_contact_stiffness_raises_the_step_count():
    st = Rotor(load_preset("rub")).stepper()
    st.advance(256)
    st.update({"rub.stiffness_n_per_m": 1e12})  # sqrt(k_c/m_r) = 1.8e5 rad/s: 35 steps per sample
    assert st.substeps == 35
    d = st.advance(1280)
    assert np.all(np.isfinite(d["disk_x"]))


def test_the_same_change_with_a_fixed_step_runs_away():
    st = Rotor(load_preset("healthy").with_updates({"sim.substeps": 2})).stepper()
    st.advance(256)
    st.update({"bearing.damping_n_s_per_m": 2e6})
    assert st.substeps == 2
    with pytest.raises(RunawayError):
        st.advance(2560)


def test_a_change_beyond_the_largest_step_count_is_refused_and_changes_nothing():
    st = Rotor(load_preset("rub")).stepper()
    before = st.params
    with pytest.raises(ParameterError) as e:
        st.update({"bearing.damping_n_s_per_m": 1e8, "rub.friction": 0.2})  # c/m = 2.5e7 1/s
    assert "bearing.damping_n_s_per_m" in str(e.value) and f"at most {MAX_SUBSTEPS}" in str(e.value)
    assert st.params is before and st.substeps == 4
