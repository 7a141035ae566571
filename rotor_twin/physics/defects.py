"""Local race defects (paper eqs. 19-26, with the geometry rules of docs/model.md).

A defect of width L on a raceway of radius R spans the half angle theta_e = arcsin(L / 2R).
Inner race: its centre turns with the shaft, theta_d = theta_d0 + phi. Outer race: fixed
(default at the bottom of the load zone, -pi/2). Ball i is in the defect when
|wrap(theta_i - theta_d)| <= theta_e (wrap to (-pi, pi]); while in it, the ball's contact
has the extra clearance dh = min(h_d, r_b - sqrt(r_b^2 - (L/2)^2)): a ball of radius r_b
cannot sink deeper than the chord of width L allows, nor deeper than the defect is.
"""

from __future__ import annotations

import math

from numba import njit

from rotor_twin.physics._jit import JIT


def half_angle(width_m: float, race_radius_m: float) -> float:
    """theta_e = arcsin(L / (2 R_race)) in rad."""
    return math.asin(width_m / (2.0 * race_radius_m))


def extra_clearance(width_m: float, depth_m: float, ball_radius_m: float) -> float:
    """dh = min(h_d, r_b - sqrt(r_b^2 - (L/2)^2)) in m."""
    return min(depth_m, ball_radius_m - math.sqrt(ball_radius_m**2 - (width_m / 2) ** 2))


@njit(**JIT)
def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    two_pi = 2.0 * math.pi
    w = a - two_pi * math.floor(a / two_pi)  # [0, 2pi)
    if w > math.pi:
        w -= two_pi
    return w


@njit(**JIT)
def defect_gap(ball_angle: float, defect_angle: float, theta_e: float) -> float:
    """theta_e - |wrap(theta_i - theta_d)|: positive while the ball is in the defect."""
    return theta_e - abs(wrap_angle(ball_angle - defect_angle))
