import numpy as np
import pytest

from rotor_twin.analysis import contact_arcs_per_rev, orbit_metrics, poincare_section
from rotor_twin.errors import InputError


def test_poincare_periodic_signal_gives_constant_points():
    fs = 2000.0
    t = np.arange(8000) / fs
    phi = 2 * np.pi * (7.3 * t + 0.3 * t**2) + 0.4  # slowly accelerating
    x = np.cos(phi) + 0.3 * np.cos(2 * phi + 1.0)  # 1x-periodic in angle
    y = np.sin(phi) - 0.2 * np.sin(3 * phi)
    for interp, tol in (("linear", 2e-3), ("cubic", 1e-6)):
        ps = poincare_section(phi, x, y, t=t, interp=interp)
        assert len(ps) == int(np.floor((phi[-1]) / (2 * np.pi)))
        assert np.allclose(ps.points[:, 0], 1 + 0.3 * np.cos(1.0), atol=tol)
        assert np.allclose(ps.points[:, 1], 0.0, atol=tol)
        # crossing times solve phi(t) = 2 pi n
        n = ps.rev.astype(float)
        c = 0.4 / (2 * np.pi) - n
        t_exact = (-7.3 + np.sqrt(7.3**2 - 4 * 0.3 * c)) / (2 * 0.3)
        assert np.allclose(ps.t, t_exact, atol=1e-6 if interp == "cubic" else 2e-5)


def test_poincare_half_order_gives_two_points_and_angle0():
    fs = 1000.0
    t = np.arange(10000) / fs
    phi = 2 * np.pi * 10 * t
    ps = poincare_section(phi, np.cos(phi / 2), angle0=np.pi / 2)
    vals = ps.points[:, 0]
    # cos((pi/2 + 2 pi n)/2) alternates +-cos(pi/4)
    assert np.allclose(np.abs(vals), np.cos(np.pi / 4), atol=1e-4)
    assert np.all(np.sign(vals[1:]) == -np.sign(vals[:-1]))
    assert ps.t is None


def test_poincare_errors():
    with pytest.raises(InputError):
        poincare_section(np.arange(10.0), np.ones(9))
    with pytest.raises(InputError):
        poincare_section(np.arange(10.0))


def circle(r, n_rev=20, spr=100, center=(0.0, 0.0)):
    phi = 2 * np.pi * np.arange(n_rev * spr + 1) / spr
    return center[0] + r * np.cos(phi), center[1] + r * np.sin(phi), phi


def test_orbit_circle_larger_than_clearance():
    x, y, phi = circle(1.2e-4, center=(1e-5, -3e-5))
    m = orbit_metrics(x, y, center=(1e-5, -3e-5), clearance=1e-4, shaft_angle=phi)
    assert m["peak_radius_m"] == pytest.approx(1.2e-4, rel=1e-9)
    assert m["mean_radius_m"] == pytest.approx(1.2e-4, rel=1e-9)
    assert m["contact_fraction"] == 1.0
    assert m["rub"] == "full_annular"
    assert m["contact_arcs_per_rev"] == 1.0
    assert m["peak_penetration_m"] == pytest.approx(0.2e-4, rel=1e-6)


def test_orbit_circle_smaller_than_clearance():
    x, y, phi = circle(0.8e-4)
    m = orbit_metrics(x, y, clearance=1e-4, shaft_angle=phi)
    assert m["contact_fraction"] == 0.0 and m["rub"] == "none"
    assert m["contact_arcs_per_rev"] == 0.0
    assert m["peak_radius_m"] == pytest.approx(0.8e-4, rel=1e-9)


def test_orbit_offset_circle_partial_rub():
    # circle of radius 1e-4 offset by 0.5e-4 from the stator centre: radius 0.5..1.5e-4
    x, y, phi = circle(1e-4, center=(0.5e-4, 0.0))
    m = orbit_metrics(x, y, clearance=1.3e-4, shaft_angle=phi)
    assert m["rub"] == "partial"
    assert 0.0 < m["contact_fraction"] < 0.5
    assert m["contact_arcs_per_rev"] == 1.0
    assert m["peak_radius_m"] == pytest.approx(1.5e-4, rel=1e-6)
    m2 = orbit_metrics(x, y, center="mean")
    assert m2["peak_radius_m"] == pytest.approx(1e-4, rel=1e-3)
    assert m2["rub"] is None and np.isnan(m2["contact_fraction"])


def test_contact_flags_override_and_arcs():
    x, y, phi = circle(1e-4, n_rev=10, spr=300)
    flags = (np.cos(3 * phi) > 0.8).astype(np.int8)  # three impacts per revolution
    m = orbit_metrics(x, y, clearance=0.5e-4, contact=flags, shaft_angle=phi)
    assert m["rub"] == "partial"
    assert m["contact_arcs_per_rev"] == 3.0
    assert m["contact_fraction"] == pytest.approx(np.mean(flags))
    assert contact_arcs_per_rev(flags, phi) == 3.0
    # in contact almost always, but 3 of 10 revs have a gap -> still full annular (>= 80 %)
    full = np.ones_like(flags)
    for k in (2, 5, 8):
        full[k * 300 + 10 : k * 300 + 40] = 0
    m = orbit_metrics(x, y, contact=full, shaft_angle=phi)
    assert m["full_contact_revs_fraction"] == pytest.approx(0.7) and m["rub"] == "partial"
    full[8 * 300 + 10 : 8 * 300 + 40] = 1
    m = orbit_metrics(x, y, contact=full, shaft_angle=phi)
    assert m["full_contact_revs_fraction"] == pytest.approx(0.8) and m["rub"] == "full_annular"
