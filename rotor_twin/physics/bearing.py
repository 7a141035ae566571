"""Ball-bearing geometry and Hertzian contact stiffness (paper eqs. 1-11).

The journal force of a radial ball bearing (outer ring fixed, inner ring on the shaft) is

    F = -k_b * sum_i [x cos(theta_i) + y sin(theta_i) - gamma - dh_i]_+^1.5
        * (cos theta_i, sin theta_i)

with ball angles theta_i = theta_c + 2 pi (i-1)/N_b and cage angle theta_c' = Omega R_i/(R_i + R_o)
(pure rolling). The force itself is evaluated in the compiled kernel (:mod:`.kernel`); this module
holds the geometry and the load-deflection constant k_b.

k_b follows Harris (Rolling Bearing Analysis, point contact of a ball on a grooved raceway):
for each race the curvature sum and difference give the contact ellipticity kappa (solved
exactly with complete elliptic integrals), the dimensionless deflection delta* and the
constant K in Q = K delta^1.5; the inner and outer contacts act in series,
K_b = (K_i^(-2/3) + K_o^(-2/3))^(-3/2).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rotor_twin.bearing_geometry import BearingGeometry
from rotor_twin.errors import ParameterError

__all__ = ["BearingGeometry", "bearing_force", "hertz_point_contact_constant", "hertz_stiffness"]

#: hertz_stiffness() of the presets' bearing, as scipy computes it (tests/test_physics_static.py
#: recomputes it): a Rotor of the common case skips the 50 ms solve (issue 13). Keys: (n_balls,
#: d, D, inner, outer race diameter, groove curvature, Young's modulus, Poisson ratio).
_KNOWN_STIFFNESS: dict[tuple[Any, ...], dict[str, float]] = {
    (8, 0.0238, 0.104, 0.0802, 0.1278, 0.52, 207000000000.0, 0.3): {
        "inner": np.float64(43864809912.31313),
        "outer": np.float64(46831622220.29741),
        "ball": np.float64(16018717074.645443),
    },
}


def _kappa_from_curvature_difference(f_rho: float) -> float:
    """Solve F(rho) = ((kappa^2 + 1) E(e) - 2 K(e)) / ((kappa^2 - 1) E(e)) for kappa = a/b > 1."""
    from scipy.optimize import brentq  # only for an untabulated geometry (0.8 s of import)
    from scipy.special import ellipe, ellipk

    def resid(kappa: float) -> float:
        m = 1.0 - 1.0 / kappa**2  # scipy's parameter m = e^2
        E, K = ellipe(m), ellipk(m)
        return ((kappa**2 + 1) * E - 2 * K) / ((kappa**2 - 1) * E) - f_rho

    return brentq(resid, 1.0 + 1e-9, 1e3, xtol=1e-14, rtol=1e-14)


def hertz_point_contact_constant(sum_rho: float, f_rho: float, e_pa: float, nu: float) -> float:
    """K in Q = K * delta^1.5 (N/m^1.5) for one point contact of identical materials.

    Parameters
    ----------
    sum_rho : curvature sum of the two bodies (1/m), convex positive.
    f_rho : curvature difference F(rho) (-), 0 <= F < 1.
    e_pa, nu : Young's modulus (Pa) and Poisson ratio of both bodies.
    """
    from scipy.special import ellipe, ellipk

    kappa = _kappa_from_curvature_difference(f_rho)
    m = 1.0 - 1.0 / kappa**2
    E, K = ellipe(m), ellipk(m)
    delta_star = (2 * K / math.pi) * (math.pi / (2 * kappa**2 * E)) ** (1 / 3)
    # Harris: delta = delta* * (3 Q / (2 sum_rho) * 2 (1 - nu^2)/E)^(2/3) * sum_rho / 2
    c = delta_star * (sum_rho / 2) * (3 / (2 * sum_rho) * 2 * (1 - nu**2) / e_pa) ** (2 / 3)
    return c**-1.5


def hertz_stiffness(geom: BearingGeometry, known: bool = True) -> dict[str, float]:
    """Load-deflection constants of a ball on the inner race, on the outer race, and in series.

    Returns a dict with ``inner``, ``outer`` and ``ball`` (= k_b), all in N/m^1.5.
    ``known``: take the presets' bearing from the table of computed values.
    """
    key = (
        geom.n_balls,
        geom.ball_diameter_m,
        geom.pitch_diameter_m,
        geom.inner_race_diameter_m,
        geom.outer_race_diameter_m,
        geom.groove_curvature,
        geom.youngs_modulus_pa,
        geom.poisson_ratio,
    )
    if known and key in _KNOWN_STIFFNESS:
        return dict(_KNOWN_STIFFNESS[key])
    di, do, fi = geom.inner_race_diameter_m, geom.outer_race_diameter_m, geom.groove_curvature
    e_pa, nu = geom.youngs_modulus_pa, geom.poisson_ratio
    if di is None or do is None or fi is None or e_pa is None or nu is None:
        raise ParameterError("bearing", geom.name, "the Hertz contact needs the race geometry")
    d = geom.ball_diameter_m
    fo = fi
    rho_ball = 2.0 / d
    r_in = di / 2  # raceway radius in the rolling direction
    r_out = do / 2
    out: dict[str, float] = {}
    for race, rho_roll, f in (("inner", 1.0 / r_in, fi), ("outer", -1.0 / r_out, fo)):
        rho_groove = -1.0 / (f * d)  # concave groove
        sum_rho = 2 * rho_ball + rho_roll + rho_groove
        f_rho = abs(rho_roll - rho_groove) / sum_rho
        out[race] = hertz_point_contact_constant(sum_rho, f_rho, e_pa, nu)
    out["ball"] = (out["inner"] ** (-2 / 3) + out["outer"] ** (-2 / 3)) ** -1.5
    return out


# ----------------------------------------------------------------------------- compiled force
from numba import njit  # noqa: E402

from rotor_twin.physics._jit import INLINE  # noqa: E402


@njit(**INLINE)
def bearing_force(
    x: float,
    y: float,
    S: np.ndarray,
    row: int,
    ic: int,
    is_: int,
    n_balls: int,
    kb: float,
    gamma: float,
    dh_row: int,
) -> tuple[float, float]:
    """Hertz force (fx, fy) on a journal at (x, y), restoring.

    ``S[row, ic + i]`` and ``S[row, is_ + i]`` are cos and sin of ball i's angle (computed
    once per time by the kernel, by angle addition from the cage angle); ``S[dh_row, i]`` is the
    extra clearance of ball i (in a defect). Only loaded balls (positive deflection) carry
    load. (Indices rather than array views keep the compiled loop free of reference counting.)
    """
    fx = 0.0
    fy = 0.0
    for i in range(n_balls):
        cb = S[row, ic + i]
        sb = S[row, is_ + i]
        d = x * cb + y * sb - gamma - S[dh_row, i]
        if d > 0.0:
            q = kb * d * math.sqrt(d)
            fx -= q * cb
            fy -= q * sb
    return fx, fy
