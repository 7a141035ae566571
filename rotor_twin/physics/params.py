"""Model parameters: one schema, dotted keys, validated at construction.

The same dotted keys are used in TOML files (``[rub] stiffness_n_per_m = 1e10``),
on the command line (``--set rub.stiffness_n_per_m=1e10``) and as ROS parameters.

>>> p = load_preset("rub_inner").with_updates({"rub.friction": 0.2})
>>> p["rub.friction"]
0.2
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any
from collections.abc import Callable, Iterator, Mapping
from importlib.resources.abc import Traversable

from rotor_twin.errors import InputError, ParameterError
from rotor_twin.validate import Rule


@dataclass(frozen=True)
class Spec:
    """One parameter: key, type, default, unit, admissible range and a description."""

    key: str
    kind: type  # float, int, bool or str
    default: Any
    unit: str
    doc: str
    lo: float | None = None  # inclusive lower bound unless lo_open
    hi: float | None = None  # inclusive upper bound
    lo_open: bool = False
    choices: tuple[str, ...] | None = None
    why_not_live: str = ""  # when not live: the reason given when a live change is refused
    live: bool = True  # may change while running (applied at the next block boundary)

    @property
    def rule(self) -> Rule:
        """The :class:`rotor_twin.validate.Rule` this parameter's values must satisfy."""
        return Rule(self.kind, self.lo, self.hi, self.lo_open, False, self.unit, self.choices)

    def allowed(self) -> str:
        """``"allowed: ..."``: what the error message says a value may be."""
        return self.rule.allowed()

    def coerce(self, value: Any) -> Any:
        """Return ``value`` converted to this parameter's type, or raise ParameterError."""
        return self.rule.check(self.key, value)


def _s(key: str, kind: type, default: Any, unit: str, doc: str, **kw: Any) -> Spec:
    return Spec(key, kind, default, unit, doc, **kw)


_PI = math.pi

#: Every parameter of the model, in display order. Defaults: ../shared/design/model.md.
SCHEMA: tuple[Spec, ...] = (
    # operating point
    _s(
        "speed_hz",
        float,
        59.94,
        "Hz",
        "shaft speed (constant, or the start of a ramp)",
        lo=0.0,
        hi=1000.0,
    ),
    _s(
        "speed.ramp_to_hz",
        float,
        0.0,
        "Hz",
        "speed at the end of the linear ramp (used when speed.ramp_duration_s > 0)",
        lo=0.0,
        hi=1000.0,
    ),
    _s(
        "speed.ramp_start_s",
        float,
        0.0,
        "s",
        "simulation time at which the ramp starts",
        lo=0.0,
        hi=1e7,
    ),
    _s(
        "speed.ramp_duration_s",
        float,
        0.0,
        "s",
        "ramp duration; 0 = constant speed",
        lo=0.0,
        hi=1e7,
    ),
    _s(
        "unbalance.eccentricity_m",
        float,
        5.0e-5,
        "m",
        "mass eccentricity of the disk",
        lo=0.0,
        hi=1e-2,
    ),
    _s(
        "unbalance.phase_rad",
        float,
        0.0,
        "rad",
        "angle of the unbalance relative to the shaft angle",
        lo=-10.0,
        hi=10.0,
    ),
    _s(
        "gravity_m_per_s2",
        float,
        9.81,
        "m/s^2",
        "gravitational acceleration (acts along -y)",
        lo=0.0,
        hi=100.0,
        live=False,
    ),
    # rotor
    _s("disk.mass_kg", float, 32.1, "kg", "disk mass m_r", lo=1e-3, hi=1e5, live=False),
    _s(
        "disk.damping_n_s_per_m", float, 2100.0, "N s/m", "disk viscous damping c_r", lo=0.0, hi=1e8
    ),
    _s(
        "shaft.stiffness_n_per_m",
        float,
        2.5e7,
        "N/m",
        "shaft stiffness k between the disk and each bearing",
        lo=1.0,
        hi=1e12,
        live=False,
    ),
    # bearings (both sides alike, as in the paper)
    _s(
        "bearing.mass_kg",
        float,
        4.0,
        "kg",
        "bearing journal mass m_b1 = m_b2",
        lo=1e-3,
        hi=1e5,
        live=False,
    ),
    _s(
        "bearing.damping_n_s_per_m",
        float,
        1050.0,
        "N s/m",
        "bearing viscous damping c_b1 = c_b2",
        lo=0.0,
        hi=1e8,
    ),
    _s("bearing.n_balls", int, 8, "-", "number of balls N_b", lo=3, hi=64, live=False),
    _s(
        "bearing.ball_diameter_m",
        float,
        23.8e-3,
        "m",
        "ball diameter d",
        lo=0.0,
        lo_open=True,
        hi=1.0,
        live=False,
    ),
    _s(
        "bearing.pitch_diameter_m",
        float,
        104.0e-3,
        "m",
        "pitch diameter D",
        lo=0.0,
        lo_open=True,
        hi=5.0,
        live=False,
    ),
    _s(
        "bearing.inner_race_diameter_m",
        float,
        80.2e-3,
        "m",
        "inner raceway diameter 2 R_i",
        lo=0.0,
        lo_open=True,
        hi=5.0,
        live=False,
    ),
    _s(
        "bearing.outer_race_diameter_m",
        float,
        127.8e-3,
        "m",
        "outer raceway diameter 2 R_o",
        lo=0.0,
        lo_open=True,
        hi=5.0,
        live=False,
    ),
    _s(
        "bearing.clearance_m",
        float,
        5.0e-6,
        "m",
        "radial clearance gamma",
        lo=0.0,
        lo_open=True,
        hi=1e-3,
        live=False,
    ),
    _s(
        "bearing.groove_curvature",
        float,
        0.52,
        "-",
        "groove radius / ball diameter, both races (Hertz stiffness)",
        lo=0.5,
        lo_open=True,
        hi=0.7,
        live=False,
    ),
    _s(
        "bearing.youngs_modulus_pa",
        float,
        2.07e11,
        "Pa",
        "Young's modulus of balls and races",
        lo=1e9,
        hi=1e13,
        live=False,
    ),
    _s(
        "bearing.poisson_ratio",
        float,
        0.3,
        "-",
        "Poisson ratio of balls and races",
        lo=0.0,
        hi=0.49,
        live=False,
    ),
    _s(
        "bearing.model",
        str,
        "hertz",
        "",
        (
            "bearing force law: 'hertz' (nonlinear, the model) or 'linear' (linearised at the "
            "static equilibrium, for validation)"
        ),
        choices=("hertz", "linear"),
        live=False,
    ),
    _s(
        "bearing.hertz_stiffness_n_per_m1_5",
        float,
        0.0,
        "N/m^1.5",
        "ball load-deflection constant k_b; 0 = computed from geometry by Hertz theory",
        lo=0.0,
        hi=1e14,
        live=False,
    ),
    # rub
    _s("rub.enabled", bool, False, "", "rotor-stator rub-impact at the disk"),
    _s(
        "rub.stiffness_n_per_m",
        float,
        1.0e10,
        "N/m",
        "stator contact stiffness k_c",
        lo=0.0,
        hi=1e13,
    ),
    _s(
        "rub.clearance_m",
        float,
        9.5e-6,
        "m",
        "radial rotor-stator clearance delta",
        lo=0.0,
        lo_open=True,
        hi=1e-2,
    ),
    _s("rub.friction", float, 0.1, "-", "Coulomb friction coefficient f", lo=0.0, hi=2.0),
    _s(
        "rub.stator_offset_x_m",
        float,
        0.0,
        "m",
        "stator centre minus the disk's static equilibrium, x (misalignment)",
        lo=-1e-2,
        hi=1e-2,
        live=False,
        why_not_live="the stator centre is fixed when the model is built",
    ),
    _s(
        "rub.stator_offset_y_m",
        float,
        0.0,
        "m",
        "stator centre minus the disk's static equilibrium, y (misalignment)",
        lo=-1e-2,
        hi=1e-2,
        live=False,
        why_not_live="the stator centre is fixed when the model is built",
    ),
    # local race defects
    _s("inner_defect.enabled", bool, False, "", "local defect on the inner race"),
    _s(
        "inner_defect.bearing",
        str,
        "left",
        "",
        "bearing carrying the inner-race defect",
        choices=("left", "right"),
    ),
    _s(
        "inner_defect.width_m",
        float,
        2.0e-3,
        "m",
        "defect width L along the race",
        lo=0.0,
        lo_open=True,
        hi=0.05,
    ),
    _s(
        "inner_defect.depth_m",
        float,
        1.0e-3,
        "m",
        "defect depth h_d (extra clearance is capped by the ball geometry)",
        lo=0.0,
        lo_open=True,
        hi=0.05,
    ),
    _s(
        "inner_defect.angle_rad",
        float,
        0.0,
        "rad",
        "defect centre angle at shaft angle 0 (turns with the shaft)",
        lo=-2 * _PI,
        hi=2 * _PI,
    ),
    _s("outer_defect.enabled", bool, False, "", "local defect on the outer race"),
    _s(
        "outer_defect.bearing",
        str,
        "left",
        "",
        "bearing carrying the outer-race defect",
        choices=("left", "right"),
    ),
    _s(
        "outer_defect.width_m",
        float,
        2.0e-3,
        "m",
        "defect width L along the race",
        lo=0.0,
        lo_open=True,
        hi=0.05,
    ),
    _s(
        "outer_defect.depth_m",
        float,
        1.0e-3,
        "m",
        "defect depth h_d (extra clearance is capped by the ball geometry)",
        lo=0.0,
        lo_open=True,
        hi=0.05,
    ),
    _s(
        "outer_defect.angle_rad",
        float,
        -_PI / 2,
        "rad",
        "defect centre angle (fixed; -pi/2 = bottom, the load zone)",
        lo=-2 * _PI,
        hi=2 * _PI,
    ),
    # beyond the paper
    _s(
        "slip.fraction",
        float,
        0.0,
        "-",
        (
            "random cage slip: RMS jitter of the interval between successive ball passes, as a "
            "fraction (a random walk of the cage angle; 0 = off; real bearings 0.01-0.02)"
        ),
        lo=0.0,
        hi=0.1,
    ),
    _s("slip.seed", int, 1, "-", "seed of the cage-slip random walk", lo=0, hi=2**31 - 1),
    _s(
        "noise.accel_rms_m_per_s2",
        float,
        0.0,
        "m/s^2",
        "additive white sensor noise on every acceleration channel (0 = off)",
        lo=0.0,
        hi=1e6,
    ),
    _s(
        "noise.disp_rms_m",
        float,
        0.0,
        "m",
        "additive white sensor noise on every displacement channel (0 = off)",
        lo=0.0,
        hi=1e-2,
    ),
    _s("noise.seed", int, 2, "-", "seed of the sensor noise", lo=0, hi=2**31 - 1),
    # numerics and output
    _s("sim.fs_hz", float, 25600.0, "Hz", "output sample rate", lo=1000.0, hi=1e6, live=False),
    _s(
        "sim.substeps",
        int,
        0,
        "-",
        (
            "RK4 steps per output sample (with rub on: in the samples where the disk touches or "
            "can reach the stator, see sim.substeps_free); 0 = auto: the stiffest active mode gets "
            "omega*h <= 0.2, at least 2 (docs/convergence.md)"
        ),
        lo=0,
        hi=256,
        live=False,
    ),
    _s(
        "sim.substeps_free",
        int,
        0,
        "-",
        (
            "RK4 steps per sample while the disk is clear of the stator (rub on) and cannot reach "
            "it within the sample; 0 = auto: the modes except the rub contact's get omega*h <= "
            "0.2, at least 2 (with a fixed sim.substeps: the same number, one step everywhere); at "
            "most sim.substeps (docs/convergence.md)"
        ),
        lo=0,
        hi=256,
        live=False,
    ),
    _s(
        "sim.settle_s",
        float,
        0.5,
        "s",
        "transient dropped from the start of simulate() (from the static equilibrium)",
        lo=0.0,
        hi=1e4,
        live=False,
    ),
    _s(
        "sim.runaway_clearances",
        float,
        300.0,
        "-",
        (
            "a displacement beyond this many rub (or bearing) clearances from equilibrium stops "
            "the run"
        ),
        lo=2.0,
        hi=1e6,
    ),
)

SPECS: dict[str, Spec] = {s.key: s for s in SCHEMA}
DEFAULTS: dict[str, Any] = {s.key: s.default for s in SCHEMA}


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in tree.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _unknown(key: str, value: Any = None) -> ParameterError:
    import difflib

    near = difflib.get_close_matches(key, SPECS, n=3)
    hint = (
        ("did you mean " + ", ".join(near) + "?")
        if near
        else "see `rotor-twin params healthy` for the list"
    )
    return ParameterError(key, value, f"unknown parameter; {hint}")


class Params(Mapping[str, Any]):
    """An immutable, validated parameter set (flat mapping of dotted keys to values).

    Construct from any subset of keys (the rest take their defaults); every value is
    type-checked and range-checked, then cross-checked (e.g. ball smaller than the
    pitch diameter). Errors name the key, the value and what is allowed.
    """

    __slots__ = ("_v",)

    def __init__(self, values: Mapping[str, Any] | None = None):
        v = dict(DEFAULTS)
        for key, value in _flatten(values or {}).items():
            spec = SPECS.get(key)
            if spec is None:
                raise _unknown(key, value)
            v[key] = spec.coerce(value)
        _cross_check(v)
        object.__setattr__(self, "_v", v)

    _v: dict[str, Any]

    def __getitem__(self, key: str) -> Any:
        return self._v[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._v)

    def __len__(self) -> int:
        return len(self._v)

    def __repr__(self) -> str:
        changed = {k: v for k, v in self._v.items() if v != DEFAULTS[k]}
        return f"Params({changed!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Params) and self._v == other._v

    def __hash__(self) -> int:
        return hash(tuple(sorted(self._v.items())))

    def with_updates(self, updates: Mapping[str, Any]) -> Params:
        """A new Params with ``updates`` (dotted or nested keys) applied and validated."""
        merged = dict(self._v)
        for key, value in _flatten(updates).items():
            if key not in SPECS:
                raise _unknown(key, value)
            merged[key] = value
        return Params(merged)

    def to_dict(self) -> dict[str, Any]:
        return dict(self._v)

    def to_json(self) -> str:
        return json.dumps(self._v, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Params:
        return cls(json.loads(text))

    def to_toml(self) -> str:
        import tomli_w

        tree: dict[str, Any] = {}
        for key, value in self._v.items():
            node = tree
            *parents, leaf = key.split(".")
            for p in parents:
                node = node.setdefault(p, {})
            node[leaf] = value
        top = {k: v for k, v in tree.items() if not isinstance(v, dict)}
        return tomli_w.dumps({**top, **{k: v for k, v in tree.items() if isinstance(v, dict)}})

    @classmethod
    def from_toml(cls, path: str | Path) -> Params:
        """Read a TOML file. A ``preset = "NAME"`` key starts from that preset."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise InputError(f"--config {str(path)!r}: no such file") from None
        except (OSError, UnicodeDecodeError) as err:
            raise InputError(
                f"--config {str(path)!r}: cannot read ({err.__class__.__name__})"
            ) from None
        except tomllib.TOMLDecodeError as err:
            raise InputError(f"--config {str(path)!r}: not valid TOML ({err})") from None
        base = data.pop("preset", None)
        start = load_preset(base) if base is not None else cls()
        return start.with_updates(data)


def _cross_check(v: dict[str, Any]) -> None:
    d, D = v["bearing.ball_diameter_m"], v["bearing.pitch_diameter_m"]
    di, do = v["bearing.inner_race_diameter_m"], v["bearing.outer_race_diameter_m"]
    if not d < D:
        raise ParameterError(
            "bearing.ball_diameter_m", d, f"must be smaller than bearing.pitch_diameter_m = {D:g} m"
        )
    if not di < D < do:
        raise ParameterError(
            "bearing.pitch_diameter_m",
            D,
            f"must lie between the inner ({di:g} m) and outer ({do:g} m) raceway diameters",
        )
    if abs((do - di) / 2 - d) > 0.25 * d:
        raise ParameterError(
            "bearing.outer_race_diameter_m",
            do,
            (
                f"(outer - inner raceway diameter)/2 must be close to the ball diameter {d:g} m "
                "(within 25 %)"
            ),
        )
    n = v["bearing.n_balls"]
    if n * d >= math.pi * D:
        raise ParameterError(
            "bearing.n_balls", n, f"{n} balls of {d:g} m do not fit on a pitch circle of {D:g} m"
        )
    for part in ("inner_defect", "outer_defect"):
        race_d = di if part == "inner_defect" else do
        w = v[f"{part}.width_m"]
        if w >= min(d, race_d):
            raise ParameterError(
                f"{part}.width_m", w, f"must be smaller than the ball diameter {d:g} m"
            )
    if v["bearing.model"] == "linear":
        for part in ("inner_defect", "outer_defect"):
            if v[f"{part}.enabled"]:
                raise ParameterError(
                    f"{part}.enabled",
                    True,
                    (
                        "a race defect acts through the Hertz contact: it needs bearing.model = "
                        "'hertz'"
                    ),
                )
    if v["sim.substeps"] and v["sim.substeps_free"] > v["sim.substeps"]:
        raise ParameterError(
            "sim.substeps_free",
            v["sim.substeps_free"],
            f"allowed: 0 (auto) or at most sim.substeps = {v['sim.substeps']}",
        )
    if v["sim.settle_s"] * v["sim.fs_hz"] > 1e9:
        raise ParameterError(
            "sim.settle_s",
            v["sim.settle_s"],
            "settling time times sample rate must stay below 1e9 samples",
        )


# ---------------------------------------------------------------------------- presets

PRESETS: dict[str, str] = {
    "healthy": "healthy rotor: unbalance, Hertzian bearings with clearance, no fault",
    "rub": "rotor-stator rub-impact at the disk (k_c 1e10 N/m, clearance 9.5 um, f 0.1)",
    "inner": "2 mm inner-race defect on the left bearing",
    "outer": "2 mm outer-race defect on the left bearing (bottom of the load zone)",
    "rub_inner": "rub-impact and a 2 mm inner-race defect on the left bearing",
    "rub_outer": "rub-impact and a 2 mm outer-race defect on the left bearing",
    "paper_regime": "the paper's rub picture: 150 Hz, clearance 70 um, k_c 2e8 N/m (flower orbit)",
    "paper_regime_runup": "110 -> 150 Hz run-up: healthy ellipse inside the clearance -> petals",
}


def preset_path(name: str) -> Traversable:
    return resources.files("rotor_twin").joinpath("presets", f"{name}.toml")


def load_preset(name: str) -> Params:
    """The validated parameter set of preset ``name`` (see ``PRESETS``)."""
    if not isinstance(name, str) or name not in PRESETS:
        raise ParameterError("preset", name, "allowed: " + ", ".join(PRESETS))
    data = tomllib.loads(preset_path(name).read_text())
    data.pop("preset", None)
    return Params(data)


def parse_set(items: list[str] | None) -> dict[str, Any]:
    """Parse ``--set key=value`` items into a dict (values are validated by Params)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise InputError(f"--set {item!r}: expected key=value, e.g. rub.friction=0.2")
        if key not in SPECS:
            raise _unknown(key, value)
        out[key] = value
    return out


def describe(params: Params) -> list[tuple[str, Any, str, str]]:
    """Rows (key, value, unit, description) for display."""
    return [(s.key, params[s.key], s.unit, s.doc) for s in SCHEMA]


def coerce_one(key: str, value: Any) -> Any:
    """Validate one value for ``key`` (used by the ROS node for live updates)."""
    spec = SPECS.get(key)
    if spec is None:
        raise _unknown(key, value)
    return spec.coerce(value)


ValidatorFn = Callable[[str, Any], Any]
