"""Validation of the simulator against closed forms and its own invariants (issue 2)."""

import math

import numpy as np
import pytest

from rotor_twin import Rotor, load_preset
from rotor_twin.analysis import envelope_spectrum, order_amplitudes
from rotor_twin.errors import RunawayError
from rotor_twin.physics.equilibrium import bearing_jacobian


def _closed_form_unbalance_response(rotor):
    """Complex 1x amplitudes X (x = Re X e^{i Omega t}) of the linear 6-DOF system."""
    p = rotor.params
    st = rotor.stepper()
    mb, mr, k = p["bearing.mass_kg"], p["disk.mass_kg"], p["shaft.stiffness_n_per_m"]
    cb, cr = p["bearing.damping_n_s_per_m"], p["disk.damping_n_s_per_m"]
    M = np.diag([mb, mb, mr, mr, mb, mb])
    C = np.diag([cb, cb, cr, cr, cb, cb])
    Kmat = np.zeros((6, 6))
    for a, b in ((0, 2), (4, 2)):  # shaft springs b1-r and r-b2, in x and y
        for d in (0, 1):
            i, j = a + d, b + d
            Kmat[i, i] += k
            Kmat[j, j] += k
            Kmat[i, j] -= k
            Kmat[j, i] -= k
    modes0 = np.zeros_like(st.modes)
    P_h = st._P.copy()
    for side, off in ((0, 0), (1, 4)):
        _, Kb = bearing_jacobian(P_h, modes0, st._S, st._W, rotor.healthy_equilibrium, side)
        Kmat[off : off + 2, off : off + 2] += Kb
    W = 2 * math.pi * p["speed_hz"]
    F = np.zeros(6, complex)
    F[2] = mr * p["unbalance.eccentricity_m"] * W**2
    F[3] = -1j * mr * p["unbalance.eccentricity_m"] * W**2
    return np.linalg.solve(Kmat - W**2 * M + 1j * W * C, F)


@pytest.mark.parametrize("speed_hz", [59.94, 150.0])
def test_linear_limit_matches_closed_form_frequency_response(speed_hz):
    rotor = Rotor({"bearing.model": "linear", "speed_hz": speed_hz, "sim.settle_s": 1.5})
    run = rotor.simulate(0.5)
    X = _closed_form_unbalance_response(rotor)
    names = [
        "bearing_left_x",
        "bearing_left_y",
        "disk_x",
        "disk_y",
        "bearing_right_x",
        "bearing_right_y",
    ]
    for q, name in enumerate(names):
        oa = order_amplitudes(run[name], run["shaft_angle"], fs=run.fs, orders=(1,))
        amp, ph = oa[1], oa.phase[1]
        assert amp == pytest.approx(abs(X[q]), rel=5e-3), name
        dphi = (ph - np.angle(X[q]) + np.pi) % (2 * np.pi) - np.pi
        assert abs(dphi) < 5e-3, name


def _window(preset, substeps, extra=None):
    p = load_preset(preset).with_updates({"sim.substeps": substeps, **(extra or {})})
    st = Rotor(p).stepper()
    st.advance(int(0.3 * 25600))
    return st.advance(int(0.2 * 25600))


@pytest.mark.parametrize("preset", ["healthy", "inner", "outer"])
def test_halving_the_step_changes_bearing_acceleration_below_1e3(preset):
    auto = Rotor(load_preset(preset)).substeps
    a = _window(preset, auto)
    b = _window(preset, 2 * auto)
    for ch in ("bearing_left_ax", "bearing_left_ay"):
        rel = np.sqrt(np.mean((a[ch] - b[ch]) ** 2) / np.mean(b[ch] ** 2))
        assert rel < 1e-3, (ch, rel)


def test_rub_step_convergence_is_fourth_order_before_chaos_sets_in():
    # the rub response is chaotic (errors grow ~e^(130 t)), so check the order on 50 ms
    def run(ns):
        st = Rotor(load_preset("rub").with_updates({"sim.substeps": ns})).stepper()
        return st.advance(int(0.05 * 25600))["disk_ax"]

    ref = run(64)
    e = [np.sqrt(np.mean((run(ns) - ref) ** 2) / np.mean(ref**2)) for ns in (4, 8)]
    assert e[1] < e[0] / 6  # ~2^4 for a fourth-order scheme with located events
    assert e[1] < 1e-4


@pytest.mark.parametrize("preset,line", [("outer", "bpfo_hz"), ("inner", "bpfi_hz")])
def test_defect_lines_and_harmonics_within_one_bin_at_005_hz(preset, line):
    rotor = Rotor(load_preset(preset))
    run = rotor.simulate(20.0)
    fs = run.fs
    f, S = envelope_spectrum(
        run["bearing_left_ax"], fs, band=(1000.0, 6000.0), nperseg=len(run["t"])
    )
    df = f[1] - f[0]
    assert df == pytest.approx(0.05, rel=1e-6)
    f0 = rotor.info()["fault_frequencies_hz"][line]
    for h in (1, 2, 3, 4):
        sel = (f > h * f0 - 2.0) & (f < h * f0 + 2.0)
        peak = f[sel][np.argmax(S[sel])]
        assert abs(peak - h * f0) <= df, (h, peak, h * f0)
        floor = np.median(S[(f > h * f0 - 20) & (f < h * f0 + 20)])
        assert S[sel].max() > 10 * floor


def test_rub_penetration_is_bounded_by_the_contact_stiffness():
    pen = {}
    for kc in (1e10, 3e10):
        rotor = Rotor(load_preset("rub").with_updates({"rub.stiffness_n_per_m": kc}))
        run = rotor.simulate(1.0)
        dx = run["disk_x"] - rotor.stator_center[0]
        dy = run["disk_y"] - rotor.stator_center[1]
        r = np.hypot(dx, dy)
        vr = (dx * run["disk_vx"] + dy * run["disk_vy"]) / r
        delta = rotor.params["rub.clearance_m"]
        assert run["disk_contact"].mean() > 0.01
        m = rotor.params["disk.mass_kg"]
        f_max = m * rotor.params["unbalance.eccentricity_m"] * (2 * np.pi * 59.94) ** 2 + m * 9.81
        # kinetic energy of the radial approach plus the largest quasi-static load
        allowed = np.max(np.abs(vr)) * np.sqrt(m / kc) + f_max / kc
        pen[kc] = r.max() - delta
        assert 0 < pen[kc] <= 1.5 * allowed, (kc, pen[kc], allowed)
    assert pen[3e10] < pen[1e10]


def test_zero_contact_stiffness_equals_the_healthy_case_exactly():
    a = Rotor(load_preset("rub").with_updates({"rub.stiffness_n_per_m": 0.0})).simulate(0.3)
    b = Rotor(load_preset("healthy")).simulate(0.3)
    for ch in ("disk_x", "disk_ay", "bearing_left_ax"):
        assert np.array_equal(a[ch], b[ch])
    assert a["disk_contact"].any()  # the orbit does cross the clearance circle, without force


def test_blocks_give_the_same_samples_as_one_call_and_runs_are_deterministic():
    p = load_preset("rub_inner").with_updates(
        {
            "slip.fraction": 0.01,
            "noise.accel_rms_m_per_s2": 0.5,
            "speed.ramp_to_hz": 61.0,
            "speed.ramp_start_s": 2.0,
            "speed.ramp_duration_s": 3.0,
        }
    )
    rotor = Rotor(p)
    one = rotor.stepper().advance(10 * 25600)
    st = rotor.stepper()
    blocks = [st.advance(1280) for _ in range(200)]
    for ch in ("disk_x", "disk_ax", "bearing_left_ay", "shaft_angle", "t", "disk_contact"):
        cat = np.concatenate([b[ch] for b in blocks])
        scale = np.max(np.abs(one[ch])) or 1.0
        assert np.max(np.abs(cat - one[ch])) <= 1e-12 * scale, ch
    again = Rotor(p).stepper().advance(10 * 25600)
    assert np.array_equal(again["bearing_left_ax"], one["bearing_left_ax"])
    other_seed = Rotor(p.with_updates({"slip.seed": 7})).stepper().advance(25600)
    assert not np.array_equal(other_seed["bearing_left_ax"], one["bearing_left_ax"][:25600])


@pytest.mark.parametrize("preset", ["rub_inner", "outer"])
def test_blocks_equal_one_call_exactly_at_constant_speed(preset):
    # constant speed without slip: the kernel takes the unbalance and cage angles of every
    # step from a per-sample grid (no trigonometric calls); blocks must not matter
    rotor = Rotor(load_preset(preset))
    one = rotor.stepper().advance(2 * 25600)
    for block in (1280, 997, 1):
        st = rotor.stepper()
        n = 8000 if block == 1 else 2 * 25600
        parts = [st.advance(min(block, n - i)) for i in range(0, n, block)]
        for ch in (
            "disk_x",
            "disk_ax",
            "bearing_left_ay",
            "bearing_right_ax",
            "shaft_angle",
            "disk_contact",
        ):
            assert np.array_equal(np.concatenate([b[ch] for b in parts]), one[ch][:n]), (block, ch)


def test_angle_grid_equals_direct_evaluation():
    # a vanishing cage slip switches the kernel to evaluating every angle directly; over a
    # short, non-chaotic window the two agree to rounding
    p = load_preset("inner")
    a = Rotor(p).stepper().advance(5120)
    b = Rotor(p.with_updates({"slip.fraction": 1e-300})).stepper().advance(5120)
    for ch in ("bearing_left_ax", "bearing_right_ay", "disk_ax", "disk_x"):
        assert np.max(np.abs(a[ch] - b[ch])) <= 1e-9 * np.max(np.abs(a[ch])), ch
    assert not np.array_equal(a["bearing_left_ax"], b["bearing_left_ax"])  # two code paths


def test_sample_times_and_accelerations_from_the_equations_of_motion():
    st = Rotor(load_preset("inner")).stepper()
    b = st.advance(4000)
    assert np.allclose(np.diff(b["t"]), 1 / 25600, rtol=0, atol=1e-15)
    # the acceleration output is the model's, not a difference quotient: compare to the
    # central difference of the velocity where the force is smooth (no defect edge nearby)
    dv = (b["disk_vx"][2:] - b["disk_vx"][:-2]) * 25600 / 2
    a = b["disk_ax"][1:-1]
    assert np.median(np.abs(dv - a)) < 1e-3 * np.std(a)


def test_speed_ramp_is_phase_continuous_and_integrates_to_the_angle():
    p = {
        "speed_hz": 0.0,
        "speed.ramp_to_hz": 50.0,
        "speed.ramp_start_s": 0.1,
        "speed.ramp_duration_s": 1.0,
    }
    st = Rotor(p).stepper()
    b = st.advance(int(1.5 * 25600))
    t = b["t"]
    f = np.clip((t - 0.1) / 1.0, 0, 1) * 50.0
    assert np.allclose(b["speed_hz"], f, atol=1e-9)
    phi_exact = (
        2
        * np.pi
        * np.where(t < 0.1, 0.0, np.where(t < 1.1, 25.0 * (t - 0.1) ** 2, 25.0 + 50.0 * (t - 1.1)))
    )
    assert np.max(np.abs(b["shaft_angle"] - phi_exact)) < 1e-9
    # a step change while running: the speed jumps, the angle does not
    phi_before = st.speed.angle_at(st.k)
    st.set_speed(30.0)
    c = st.advance(256)
    assert c["speed_hz"][0] == pytest.approx(30.0)
    assert c["shaft_angle"][0] == pytest.approx(phi_before, abs=1e-12)
    assert np.all(np.diff(c["shaft_angle"]) > 0)


def test_live_update_applies_at_the_next_block_and_refuses_bad_values():
    st = Rotor(load_preset("healthy")).stepper()
    st.advance(2560)
    from rotor_twin.errors import ParameterError

    with pytest.raises(ParameterError, match="inner_defect.width_m"):
        st.update({"inner_defect.enabled": True, "inner_defect.width_m": -1e-3})
    assert not st.params["inner_defect.enabled"]  # nothing changed
    with pytest.raises(ParameterError, match="cannot change while running"):
        st.update({"disk.mass_kg": 40.0})
    st.update({"inner_defect.enabled": True})
    b = st.advance(25600)
    f, S = envelope_spectrum(b["bearing_left_ax"], 25600, band=(1000.0, 6000.0))
    bpfi = 4.9154 * 59.94
    near = (f > bpfi - 3) & (f < bpfi + 3)
    assert S[near].max() > 10 * np.median(S[(f > 150) & (f < 450)])


def test_slip_smears_the_defect_harmonics_and_noise_has_the_set_rms():
    base = load_preset("outer")
    clean = Rotor(base).simulate(4.0)
    slip = Rotor(base.with_updates({"slip.fraction": 0.02})).simulate(4.0)

    def line(run, h):
        f, S = envelope_spectrum(
            run["bearing_left_ax"], run.fs, band=(1000.0, 6000.0), nperseg=len(run["t"])
        )
        f0 = h * 3.0846 * 59.94
        return S[(f > f0 - 0.5) & (f < f0 + 0.5)].max()

    assert line(slip, 3) < 0.5 * line(clean, 3)
    noisy = Rotor(load_preset("healthy").with_updates({"noise.accel_rms_m_per_s2": 2.0})).simulate(
        1.0
    )
    quiet = Rotor(load_preset("healthy")).simulate(1.0)
    n = noisy["disk_ax"] - quiet["disk_ax"]
    assert np.std(n) == pytest.approx(2.0, rel=0.02)
    assert np.array_equal(noisy["disk_x"], quiet["disk_x"])  # displacement noise is separate (off)


def test_runaway_stops_with_a_clear_error_and_keeps_the_valid_samples():
    # permanent contact against a misaligned stator with strong friction: backward whirl grows
    p = load_preset("rub").with_updates(
        {"rub.friction": 0.8, "rub.stator_offset_y_m": 20e-6, "rub.stiffness_n_per_m": 3e10}
    )
    st = Rotor(p).stepper()
    with pytest.raises(RunawayError) as ei:
        for _ in range(400):
            st.advance(1280)
    msg = str(ei.value)
    assert "ran away" in msg and "rub" in msg and "\n" not in msg
    blk = ei.value.block
    assert all(np.all(np.isfinite(v)) for v in blk.values())
    with pytest.raises(RunawayError):
        st.advance(10)
    st.reset()
    assert st.k == 0 and st.failed is None


def test_rub_switched_on_live_engages_inside_the_clearance_without_runaway():
    # the healthy orbit (15 um) exceeds the 9.5 um clearance: the stator must not appear
    # around a disk that is already beyond it
    rotor = Rotor(load_preset("healthy").with_updates({"sim.substeps": 4}))
    for phase in range(6):
        st = rotor.stepper()
        st.advance(12800 + 37 * phase)
        st.update({"rub.enabled": True})
        assert st.params["rub.enabled"]
        b = st.advance(25600)
        assert not st.rub_pending and st.rub_engaged_at is not None
        assert st.rub_engaged_at - (12800 + 37 * phase) / 25600 < 1 / 59.94 + 1e-9
        assert b["disk_contact"].mean() > 0.01 and np.all(np.isfinite(b["disk_ax"]))

    # the engagement instant does not depend on how the run is cut into blocks
    def run(block):
        st = rotor.stepper()
        st.advance(12800)
        st.update({"rub.enabled": True})
        return np.concatenate(
            [st.advance(block)["disk_x"] for _ in range(25600 // block)]
        ), st.rub_engaged_at

    a, ta = run(1280)
    c, tc = run(100)
    assert ta == tc and np.array_equal(a, c)


def test_simulate_writes_the_same_samples_as_the_stepper():
    # simulate() lets the kernel write the record into one array and hands out its rows;
    # settling, noise (keyed by sample index) and chunking must not change any sample
    p = load_preset("rub_inner").with_updates(
        {"noise.accel_rms_m_per_s2": 0.3, "noise.disp_rms_m": 1e-8}
    )
    run = Rotor(p).simulate(1.3, settle_s=0.37)
    st = Rotor(p).stepper()
    st.advance(round(0.37 * 25600))
    ref = st.advance(round(1.3 * 25600))
    assert set(ref) <= set(run.data)
    for k, v in ref.items():
        assert np.array_equal(run[k], v), k
    assert run["t"][0] == pytest.approx(0.37, abs=1 / 25600)
