import math

import pytest

from rotor_twin.errors import InputError, ParameterError
from rotor_twin.physics.params import PRESETS, SCHEMA, Params, load_preset, parse_set


@pytest.mark.parametrize(
    "key,value,needle",
    [
        ("disk.mass_kg", -1.0, "[0.001, 100000] kg"),
        ("rub.clearance_m", 0.0, "(0, 0.01] m"),
        ("speed_hz", math.nan, "finite"),
        ("unbalance.eccentricity_m", math.inf, "finite"),
        ("inner_defect.bearing", "middle", "'left', 'right'"),
        ("bearing.model", "spring", "'hertz', 'linear'"),
        ("bearing.n_balls", 7.5, "integer"),
        ("rub.enabled", "maybe", "true or false"),
        ("rub.friction", "abc", "[0, 2]"),
    ],
)
def test_bad_values_name_key_value_and_range(key, value, needle):
    with pytest.raises(ParameterError) as ei:
        Params({key: value})
    msg = str(ei.value)
    assert msg.startswith(key + " = ")
    assert repr(value) in msg or str(value) in msg
    assert needle in msg
    assert "\n" not in msg


def test_unknown_key_suggests_the_right_one():
    with pytest.raises(ParameterError, match="unknown parameter; did you mean rub.friction"):
        Params({"rub.frction": 0.2})


def test_cross_checks():
    with pytest.raises(ParameterError, match="bearing.ball_diameter_m"):
        Params({"bearing.ball_diameter_m": 0.2})
    with pytest.raises(ParameterError, match="inner_defect.width_m"):
        Params({"inner_defect.width_m": 0.03})
    with pytest.raises(ParameterError, match="needs bearing.model = 'hertz'"):
        Params({"bearing.model": "linear", "outer_defect.enabled": True})


def test_presets_load_and_differ():
    seen = set()
    for name in PRESETS:
        p = load_preset(name)
        seen.add(p)
        if not name.startswith("paper_regime"):  # issue 16: those sit where the picture appears
            assert p["speed_hz"] == pytest.approx(59.94)
    assert len(seen) == len(PRESETS)
    assert (
        load_preset("rub_inner")["rub.enabled"] and load_preset("rub_inner")["inner_defect.enabled"]
    )
    assert load_preset("rub_outer")["outer_defect.angle_rad"] == pytest.approx(-math.pi / 2)
    with pytest.raises(ParameterError, match="preset = 'x'"):
        load_preset("x")


def test_toml_roundtrip_and_preset_key(tmp_path):
    p = load_preset("rub").with_updates({"rub.friction": 0.2, "slip.fraction": 0.01})
    f = tmp_path / "a.toml"
    f.write_text(p.to_toml())
    assert Params.from_toml(f) == p
    g = tmp_path / "b.toml"
    g.write_text('preset = "rub_outer"\n[outer_defect]\nwidth_m = 4e-3\n')
    q = Params.from_toml(g)
    assert q["outer_defect.width_m"] == 4e-3 and q["rub.enabled"]
    bad = tmp_path / "c.toml"
    bad.write_text("[rub\n")
    with pytest.raises(InputError, match="not valid TOML"):
        Params.from_toml(bad)
    with pytest.raises(InputError, match="no such file"):
        Params.from_toml(tmp_path / "missing.toml")


def test_parse_set_and_json():
    d = parse_set(["rub.friction=0.3", "inner_defect.bearing=right", "rub.enabled=true"])
    p = Params(d)
    assert (
        p["rub.friction"] == 0.3
        and p["inner_defect.bearing"] == "right"
        and p["rub.enabled"] is True
    )
    assert Params.from_json(p.to_json()) == p
    with pytest.raises(InputError, match="expected key=value"):
        parse_set(["rub.friction"])


def test_every_spec_default_is_valid_and_documented():
    for s in SCHEMA:
        assert s.coerce(s.default) == s.default
        assert s.doc
