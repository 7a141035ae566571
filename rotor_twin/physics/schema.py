"""The model's parameter schema: one :class:`Spec` per dotted key, in display order.

:data:`SCHEMA` is the table (type, default, unit, admissible range, whether it may change
live); :mod:`rotor_twin.physics.params` builds the validated ``Params`` sets and the presets
on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rotor_twin.errors import ParameterError
from rotor_twin.validate import Rule

__all__ = ["DEFAULTS", "SCHEMA", "SPECS", "Spec", "coerce_one", "unknown_key"]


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


def _race_defect(race: str, angle_rad: float, angle_doc: str) -> tuple[Spec, ...]:
    """The five keys of a local defect on the ``race`` ("inner" or "outer") race."""
    part = f"{race}_defect"
    size = dict(lo=0.0, lo_open=True, hi=0.05)
    return (
        _s(f"{part}.enabled", bool, False, "", f"local defect on the {race} race"),
        _s(
            f"{part}.bearing",
            str,
            "left",
            "",
            f"bearing carrying the {race}-race defect",
            choices=("left", "right"),
        ),
        _s(f"{part}.width_m", float, 2.0e-3, "m", "defect width L along the race", **size),
        _s(
            f"{part}.depth_m",
            float,
            1.0e-3,
            "m",
            "defect depth h_d (extra clearance is capped by the ball geometry)",
            **size,
        ),
        _s(f"{part}.angle_rad", float, angle_rad, "rad", angle_doc, lo=-2 * _PI, hi=2 * _PI),
    )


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
    *(
        _s(
            f"rub.stator_offset_{axis}_m",
            float,
            0.0,
            "m",
            f"stator centre minus the disk's static equilibrium, {axis} (misalignment)",
            lo=-1e-2,
            hi=1e-2,
            live=False,
            why_not_live="the stator centre is fixed when the model is built",
        )
        for axis in ("x", "y")
    ),
    # local race defects
    *_race_defect("inner", 0.0, "defect centre angle at shaft angle 0 (turns with the shaft)"),
    *_race_defect("outer", -_PI / 2, "defect centre angle (fixed; -pi/2 = bottom, the load zone)"),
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


def unknown_key(key: str, value: Any = None) -> ParameterError:
    """The error for a key that is not a model parameter, with the nearest keys."""
    import difflib

    near = difflib.get_close_matches(key, SPECS, n=3)
    hint = (
        ("did you mean " + ", ".join(near) + "?")
        if near
        else "see `rotor-twin params healthy` for the list"
    )
    return ParameterError(key, value, f"unknown parameter; {hint}")


def coerce_one(key: str, value: Any) -> Any:
    """Validate one value for ``key`` (used by the ROS node for live updates)."""
    spec = SPECS.get(key)
    if spec is None:
        raise unknown_key(key, value)
    return spec.coerce(value)
