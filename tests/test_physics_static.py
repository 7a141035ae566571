import numpy as np
import pytest

from rotor_twin import Rotor, load_preset
from rotor_twin.physics.bearing import BearingGeometry, hertz_stiffness
from rotor_twin.physics.equilibrium import residual
from rotor_twin.physics.params import Params


@pytest.mark.parametrize("gc,expected", [(0.515, 1.8e10), (0.52, 1.6e10), (0.53, 1.4e10)])
def test_hertz_constant_matches_the_model_note(gc, expected):
    kb = hertz_stiffness(BearingGeometry.from_params(Params({"bearing.groove_curvature": gc})))[
        "ball"
    ]
    assert kb == pytest.approx(expected, rel=0.03)


def test_hertz_constant_can_be_overridden():
    r = Rotor({"bearing.hertz_stiffness_n_per_m1_5": 1.0e10})
    assert r.hertz_stiffness == 1.0e10
    assert r.hertz_stiffness_computed == pytest.approx(1.6e10, rel=0.03)


@pytest.mark.parametrize("preset", ["healthy", "inner", "outer", "rub_inner"])
def test_static_equilibrium_balances_forces(preset):
    r = Rotor(load_preset(preset))
    st = r.stepper()
    res = residual(st._P, st.modes, st._S, st._W, r.equilibrium)
    weight = (2 * 4.0 + 32.1) * 9.81
    assert np.max(np.abs(res)) / weight < 1e-9
    # gravity sags everything, the disk most; no horizontal offset
    eq = r.equilibrium
    assert eq[3] < eq[1] < -r.params["bearing.clearance_m"]
    assert abs(eq[0]) < 1e-12 and abs(eq[2]) < 1e-12


def test_stator_centre_defaults_to_the_disk_equilibrium_and_can_be_offset():
    r = Rotor(load_preset("rub"))
    assert np.allclose(r.stator_center, r.healthy_equilibrium[2:4], atol=0)
    r2 = Rotor(load_preset("rub").with_updates({"rub.stator_offset_x_m": 2e-6}))
    assert r2.stator_center[0] - r.stator_center[0] == pytest.approx(2e-6)


def test_misaligned_stator_equilibrium_includes_the_contact_force():
    # stator offset beyond the clearance: the disk rests against it at equilibrium
    r = Rotor(load_preset("rub").with_updates({"rub.stator_offset_y_m": 12e-6}))
    st = r.stepper()
    assert st.modes[-1] == 1
    res = residual(st._P, st.modes, st._S, st._W, r.equilibrium)
    assert np.max(np.abs(res)) / ((2 * 4.0 + 32.1) * 9.81) < 1e-9
    assert r.equilibrium[3] > r.healthy_equilibrium[3]


def test_stiffness_table_is_what_scipy_computes():
    from rotor_twin.physics.bearing import _KNOWN_STIFFNESS
    from rotor_twin.physics.params import PRESETS, load_preset

    for name in PRESETS:
        g = BearingGeometry.from_params(load_preset(name))
        assert hertz_stiffness(g) == hertz_stiffness(g, known=False)  # bit for bit
    assert len(_KNOWN_STIFFNESS) >= 1
