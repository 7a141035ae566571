"""The one ball-bearing geometry of rotor_twin, and its kinematic defect frequencies.

A leaf module (it imports only :mod:`rotor_twin.errors`), shared by the simulator
(:mod:`rotor_twin.physics`: the Hertz contact needs the race diameters, groove curvature and
material) and the diagnosis (:mod:`rotor_twin.analysis`, :mod:`rotor_twin.monitor`: the
defect frequencies need balls, ball and pitch diameters, contact angle), so that neither of
those packages imports the other. :class:`BearingGeometry` holds both; the contact fields are
optional (``None``) for a bearing known only by its kinematics, e.g. a catalog entry.

The four characteristic frequencies of a bearing with ``n`` balls of diameter ``d`` on a pitch
diameter ``D`` and contact angle ``a``, outer race fixed, inner race turning at ``f_r``:
``ftf = f_r/2 (1 - d/D cos a)`` (cage), ``bpfo = n f_r/2 (1 - d/D cos a)``, ``bpfi = n f_r/2
(1 + d/D cos a)``, ``bsf = D f_r/(2 d) (1 - (d/D cos a)^2)`` (ball spin; see
:mod:`rotor_twin.analysis.bearing_frequencies` for the convention).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rotor_twin.errors import ParameterError

__all__ = ["BearingGeometry", "fault_orders"]


@dataclass(frozen=True)
class BearingGeometry:
    """Geometry of a deep-groove / angular-contact ball bearing, SI units.

    Parameters
    ----------
    n_balls : int
        Number of rolling elements (>= 3).
    ball_diameter_m : float
        Ball diameter ``d`` in m (> 0, < ``pitch_diameter_m``).
    pitch_diameter_m : float
        Pitch (cage) diameter ``D`` in m.
    contact_angle_rad : float, optional
        Contact angle ``a`` in rad, ``0 <= a < pi/2``. Default 0 (radial).
    name : str, optional
        Label, e.g. ``"skf6205"``.
    inner_race_diameter_m, outer_race_diameter_m, groove_curvature, youngs_modulus_pa, \
poisson_ratio : float, optional
        Raceway diameters, groove radius / ball diameter (both races), Young's modulus and
        Poisson ratio of balls and races: what the Hertz contact model needs (``None``: not
        known).

    Raises
    ------
    rotor_twin.errors.ParameterError
        If a kinematic field is out of range.

    Examples
    --------
    >>> g = BearingGeometry(9, 0.3126 * 0.0254, 1.537 * 0.0254, name="skf6205")
    >>> round(fault_orders(g)["bpfo"], 4)
    3.5848
    """

    n_balls: int
    ball_diameter_m: float
    pitch_diameter_m: float
    contact_angle_rad: float = 0.0
    name: str = ""
    inner_race_diameter_m: float | None = None
    outer_race_diameter_m: float | None = None
    groove_curvature: float | None = None
    youngs_modulus_pa: float | None = None
    poisson_ratio: float | None = None

    def __post_init__(self) -> None:
        n = self.n_balls
        try:
            if isinstance(n, bool):
                raise TypeError
            n_int = operator.index(n)
        except TypeError:
            raise ParameterError("bearing.n_balls", n, "an integer >= 3") from None
        if n_int < 3:
            raise ParameterError("bearing.n_balls", n, "an integer >= 3")
        d, D, a = self.ball_diameter_m, self.pitch_diameter_m, self.contact_angle_rad
        for key, v in (
            ("bearing.ball_diameter_m", d),
            ("bearing.pitch_diameter_m", D),
            ("bearing.contact_angle_rad", a),
        ):
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ParameterError(key, v, "a finite real number") from None
            if not math.isfinite(fv):
                raise ParameterError(key, v, "a finite real number")
        if not d > 0:
            raise ParameterError("bearing.ball_diameter_m", d, "a positive length in m")
        if not D > 0:
            raise ParameterError("bearing.pitch_diameter_m", D, "a positive length in m")
        if not d < D:
            raise ParameterError(
                "bearing.ball_diameter_m", d, f"smaller than pitch_diameter_m = {D!r}"
            )
        if not 0.0 <= a < math.pi / 2:
            raise ParameterError("bearing.contact_angle_rad", a, "0 <= angle < pi/2 (rad)")
        if not isinstance(self.name, str):
            raise ParameterError("bearing.name", self.name, "a string")

    @classmethod
    def from_params(cls, p: Mapping[str, Any]) -> BearingGeometry:
        """The bearings of a twin parameter set (``Params`` or a mapping of dotted keys)."""
        return cls(
            n_balls=p["bearing.n_balls"],
            ball_diameter_m=p["bearing.ball_diameter_m"],
            pitch_diameter_m=p["bearing.pitch_diameter_m"],
            inner_race_diameter_m=p["bearing.inner_race_diameter_m"],
            outer_race_diameter_m=p["bearing.outer_race_diameter_m"],
            groove_curvature=p["bearing.groove_curvature"],
            youngs_modulus_pa=p["bearing.youngs_modulus_pa"],
            poisson_ratio=p["bearing.poisson_ratio"],
        )

    @property
    def cage_ratio(self) -> float:
        """theta_c' / Omega = R_i / (R_i + R_o) (pure rolling, outer ring fixed; needs the
        raceway diameters)."""
        if self.inner_race_diameter_m is None or self.outer_race_diameter_m is None:
            raise ParameterError(
                "bearing.inner_race_diameter_m", None, "the raceway diameters are needed"
            )
        ri, ro = self.inner_race_diameter_m / 2, self.outer_race_diameter_m / 2
        return ri / (ri + ro)


def fault_orders(geometry: BearingGeometry) -> dict[str, float]:
    """Defect frequencies per unit shaft speed (orders, dimensionless):
    ``{"ftf", "bpfo", "bpfi", "bsf"}`` in multiples of the shaft frequency.

    >>> o = fault_orders(BearingGeometry(8, 23.8e-3, 104e-3))
    >>> round(o["bpfo"], 4), round(o["bpfi"], 4)
    (3.0846, 4.9154)
    """
    n = int(geometry.n_balls)
    r = geometry.ball_diameter_m / geometry.pitch_diameter_m * math.cos(geometry.contact_angle_rad)
    return {
        "ftf": 0.5 * (1.0 - r),
        "bpfo": 0.5 * n * (1.0 - r),
        "bpfi": 0.5 * n * (1.0 + r),
        "bsf": geometry.pitch_diameter_m / (2.0 * geometry.ball_diameter_m) * (1.0 - r * r),
    }
