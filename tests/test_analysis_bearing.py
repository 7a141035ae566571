import dataclasses
import math

import pytest

from rotor_twin.analysis import (
    CATALOG,
    BearingGeometry,
    fault_frequencies,
    fault_orders,
    get_bearing,
)
from rotor_twin.errors import ParameterError

# (name, expected orders, relative tolerance). CWRU numbers are from its data sheet,
# computed from slightly rounded dimensions -> 5e-4 relative.
EXPECTED = [
    ("paper", {"bpfo": 3.0846, "bpfi": 4.9154}, 2e-5),
    ("skf6205", {"bpfi": 5.4152, "bpfo": 3.5848, "bsf": 2.3568, "ftf": 0.39828}, 2e-4),
    ("skf6203", {"bpfi": 4.9469, "bpfo": 3.0530, "bsf": 1.9943, "ftf": 0.3817}, 5e-4),
]


@pytest.mark.parametrize("name,expected,rtol", EXPECTED)
def test_catalog_orders(name, expected, rtol):
    o = fault_orders(CATALOG[name])
    for k, v in expected.items():
        assert o[k] == pytest.approx(v, rel=rtol), k


def test_bsf_convention_is_single_spin():
    o = fault_orders(CATALOG["skf6205"])
    assert abs(o["bsf"] - 2.3568) < 1e-3  # D/(2d)(1-(d/D)^2)
    assert abs(2 * o["bsf"] - 2.3568) > 2  # not twice that


def test_frequencies_scale_with_speed_and_identities():
    g = CATALOG["skf6205"]
    f = fault_frequencies(g, 29.95)
    o = fault_orders(g)
    for k in o:
        assert f[k] == pytest.approx(29.95 * o[k], rel=1e-12)
    assert f["bpfo"] + f["bpfi"] == pytest.approx(9 * 29.95, rel=1e-12)
    assert f["bpfo"] == pytest.approx(9 * f["ftf"], rel=1e-12)


def test_contact_angle():
    g0 = BearingGeometry(10, 0.01, 0.05)
    g = BearingGeometry(10, 0.01, 0.05, contact_angle_rad=math.radians(40))
    r = 0.2 * math.cos(math.radians(40))
    assert fault_orders(g)["bpfo"] == pytest.approx(5 * (1 - r), rel=1e-12)
    assert fault_orders(g)["bpfo"] > fault_orders(g0)["bpfo"]


@pytest.mark.parametrize(
    "alias,target",
    [
        ("6205", "skf6205"),
        ("SKF 6205", "skf6205"),
        ("skf-6205", "skf6205"),
        ("SKF6203", "skf6203"),
        ("6203", "skf6203"),
        ("Paper", "paper"),
    ],
)
def test_get_bearing_aliases(alias, target):
    assert get_bearing(alias) is CATALOG[target]


def test_get_bearing_unknown_lists_names():
    with pytest.raises(ParameterError) as ei:
        get_bearing("nsk9999")
    msg = str(ei.value)
    assert "skf6205" in msg and "skf6203" in msg and "paper" in msg


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(n_balls=2, ball_diameter_m=0.01, pitch_diameter_m=0.05),
        dict(n_balls=8.0, ball_diameter_m=0.01, pitch_diameter_m=0.05),
        dict(n_balls=8, ball_diameter_m=0.06, pitch_diameter_m=0.05),
        dict(n_balls=8, ball_diameter_m=-0.01, pitch_diameter_m=0.05),
        dict(n_balls=8, ball_diameter_m=0.01, pitch_diameter_m=0.0),
        dict(n_balls=8, ball_diameter_m=0.01, pitch_diameter_m=0.05, contact_angle_rad=2.0),
        dict(n_balls=8, ball_diameter_m=float("nan"), pitch_diameter_m=0.05),
    ],
)
def test_validation(kwargs):
    with pytest.raises(ParameterError):
        BearingGeometry(**kwargs)


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        CATALOG["paper"].n_balls = 9
