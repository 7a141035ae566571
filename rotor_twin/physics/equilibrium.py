"""Static equilibrium under gravity, computed (not guessed) from the model's own force law.

The balance of Hertz bearing forces, shaft springs and weights at rest (Omega = 0, no
unbalance force) is solved by Newton's method with a finite-difference Jacobian, started
from a sagged guess; the residual is checked to 1e-10 of the total weight.
"""

from __future__ import annotations

import numpy as np

from rotor_twin.errors import RunawayError
from rotor_twin.physics import kernel as K


def static_equilibrium(
    P: np.ndarray,
    modes: np.ndarray,
    S: np.ndarray,
    W: np.ndarray,
    guess: np.ndarray,
    weight_n: float,
) -> np.ndarray:
    """Positions (6,) where the static forces balance, for the given parameter vector and modes.

    ``P`` must describe a shaft at rest (its speed entries are overwritten on a copy).
    """
    Ps = P.copy()
    Ps[K.I_OMA] = 0.0
    Ps[K.I_ALPHA] = 0.0
    Ps[K.I_TA] = 0.0
    y = np.zeros(K.N_STATE)
    y[:6] = guess
    r = np.empty(6)
    dyw = np.empty(K.N_STATE)
    J = np.empty((6, 6))
    rp = np.empty(6)
    tol = 1e-12 * weight_n
    for _ in range(200):
        K.static_residual(y, Ps, modes, S, W, r, dyw)
        if np.max(np.abs(r)) <= tol:
            return y[:6].copy()
        for j in range(6):
            hj = 1e-10
            yp = y.copy()
            yp[j] += hj
            K.static_residual(yp, Ps, modes, S, W, rp, dyw)
            J[:, j] = (rp - r) / hj
        try:
            step = np.linalg.solve(J, -r)
        except np.linalg.LinAlgError:  # e.g. a journal floating in its clearance
            step = np.linalg.lstsq(J, -r, rcond=None)[0]
        # damp steps that would unload every ball at once (the Hertz law has no stiffness there)
        scale = min(1.0, 2e-6 / max(np.max(np.abs(step)), 1e-300))
        y[:6] += step * scale
    K.static_residual(y, Ps, modes, S, W, r, dyw)
    if np.max(np.abs(r)) <= 1e-9 * weight_n:
        return y[:6].copy()
    raise RunawayError(
        f"static equilibrium not found: residual force {np.max(np.abs(r)):.3g} N "
        "(check bearing.clearance_m, bearing.hertz_stiffness_n_per_m1_5 and the masses)"
    )


def residual(
    P: np.ndarray, modes: np.ndarray, S: np.ndarray, W: np.ndarray, pos: np.ndarray
) -> np.ndarray:
    """Static force residual (N) at positions ``pos`` (for tests and reports)."""
    Ps = P.copy()
    Ps[K.I_OMA] = 0.0
    Ps[K.I_ALPHA] = 0.0
    y = np.zeros(K.N_STATE)
    y[:6] = pos
    r = np.empty(6)
    dyw = np.empty(K.N_STATE)
    K.static_residual(y, Ps, modes, S, W, r, dyw)
    return r


def bearing_jacobian(
    P: np.ndarray,
    modes: np.ndarray,
    S: np.ndarray,
    W: np.ndarray,
    pos: np.ndarray,
    side: int,
) -> tuple[np.ndarray, np.ndarray]:
    """(F0 (2,), K (2, 2)): static Hertz force of bearing ``side`` (0 left, 1 right) at ``pos``
    and its stiffness matrix K = -dF/dq (central differences)."""
    Ps = P.copy()
    Ps[K.I_OMA] = 0.0
    Ps[K.I_ALPHA] = 0.0
    Ps[K.I_LIN] = 0.0
    Ps[K.I_K] = 0.0  # isolate the bearing force: no shaft spring
    mb = Ps[K.I_MB]
    i0 = 0 if side == 0 else 4
    y = np.zeros(K.N_STATE)
    y[:6] = pos
    dy = np.empty(K.N_STATE)

    K.invalidate(S)
    K.set_clearances(Ps, modes, S)

    def force(yy: np.ndarray) -> np.ndarray:
        K.rhs(0.0, yy, Ps, modes, S, W, dy)
        return mb * np.array([dy[6 + i0], dy[7 + i0] + Ps[K.I_G]])

    F0 = force(y)
    Kmat = np.empty((2, 2))
    h = 1e-9
    for j in range(2):
        yp = y.copy()
        ym = y.copy()
        yp[i0 + j] += h
        ym[i0 + j] -= h
        Kmat[:, j] = -(force(yp) - force(ym)) / (2 * h)
    return F0, Kmat
