"""Rotor-stator rub-impact at the disk: piecewise-linear normal force and Coulomb friction
(paper eqs. 15-16).

With (dx, dy) the disk centre relative to the stator centre, r = |(dx, dy)| and delta the
radial clearance, the normal force is P_N = k_c (r - delta) for r >= delta (else 0) and the
friction force P_T = f P_N. In components

    P_x = -(r - delta) k_c / r * (dx - f dy)
    P_y = -(r - delta) k_c / r * (f dx + dy)

The printed model fixes the friction direction for a shaft spinning counter-clockwise
(positive Omega). rotor_twin multiplies the friction term by sign(Omega), so that a shaft
turning the other way, or standing still, is handled physically (no friction at rest).

Stator centre: the paper puts it at the origin, but gravity sags the disk by more than the
9.5 um clearance, which would put the disk into permanent, frictionally unstable contact.
rotor_twin puts the stator centre at the disk's static equilibrium under gravity (a stator
aligned with the running rotor) plus a user offset (``rub.stator_offset_x_m/_y_m``).
"""

from __future__ import annotations

import math

from numba import njit

from rotor_twin.physics._jit import INLINE, JIT


@njit(**JIT)
def rub_gap(dx: float, dy: float, delta: float) -> float:
    """Signed gap function r - delta (m): positive in contact."""
    return math.sqrt(dx * dx + dy * dy) - delta


@njit(**INLINE)
def rub_force(
    dx: float, dy: float, kc: float, delta: float, friction_signed: float
) -> tuple[float, float]:
    """Contact force (P_x, P_y) on the disk, evaluated as if in contact.

    The caller decides contact (the integrator freezes the contact state over a step and
    locates the instants where r crosses delta); here the linear law is extended smoothly.
    """
    r = math.sqrt(dx * dx + dy * dy)
    if r <= 0.0:
        return 0.0, 0.0
    a = -(r - delta) * kc / r
    return a * (dx - friction_signed * dy), a * (friction_signed * dx + dy)
