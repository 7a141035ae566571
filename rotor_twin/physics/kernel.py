# mypy: disallow-untyped-defs=False
# (numba kernels: every argument is a float64 / int8 array or a scalar, as each docstring says;
# numba ignores annotations and mypy cannot check compiled code)
"""Compiled equations of motion and integrator (numba).

State ``y`` (13): positions x_b1, y_b1, x_r, y_r, x_b2, y_b2; their velocities; shaft angle phi.

Integrator: classical fixed-step RK4 with ``sim.substeps`` steps per output sample and
event location for every discontinuity of the right-hand side:

* defect edges (a ball entering or leaving a defect makes the contact force jump): the
  ball and defect angles are known functions of time (phi(t) is exactly quadratic within a
  step for a linear speed profile), so their crossing instants are found by Illinois
  root-finding on the kinematics alone, including a ball that would cross a narrow defect
  within one step;
* rub contact (r = delta, a kink in the force): detected after a trial step and located on
  the cubic Hermite interpolant of the disk position (positions and velocities at both ends
  of the step, error O(h^4)).

The contact / in-defect state ("modes") is frozen over a step, the step is cut at the
earliest event, the mode flipped, and integration resumes. Substeps never straddle an
output sample, and sample times are computed from integer indices, so advancing in blocks
gives bit-identical samples to one long call. See docs/convergence.md for the step study.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from rotor_twin.physics._jit import INLINE, JIT

from rotor_twin.physics.bearing import bearing_force
from rotor_twin.physics.defects import defect_gap, wrap_angle
from rotor_twin.physics.randomness import std_normal
from rotor_twin.physics.rub import rub_force, rub_gap

# ------------------------------------------------------------- layout of the parameter vector P
(
    I_MB,
    I_MR,
    I_K,
    I_CR,
    I_CB,
    I_G,
    I_E,
    I_UPH,
    I_KB,
    I_GAM,
    I_NB,
    I_RHO,
    I_CD,
    I_SD,
    I_RUB,
    I_KC,
    I_DELTA,
    I_FRIC,
    I_XS,
    I_YS,
    I_IN_ON,
    I_IN_B,
    I_IN_TE,
    I_IN_DH,
    I_IN_A0,
    I_OUT_ON,
    I_OUT_B,
    I_OUT_TE,
    I_OUT_DH,
    I_OUT_A0,
    I_SLIP_SIG,
    I_SLIP_SEED,
    I_TA,
    I_OMA,
    I_ALPHA,
    I_FS,
    I_NSUB,
    I_BOUND,
    I_EQ,
) = range(39)
I_PHIA = I_EQ + 6  # shaft angle at the start of the current speed segment (rad)
I_LIN = I_PHIA + 1  # 1: bearings replaced by their linearisation at the static equilibrium
I_KLIN = I_LIN + 1  # 2 x (2x2) stiffness matrices, row-major, left then right (N/m)
I_F0 = I_KLIN + 8  # static bearing forces at equilibrium (fx1, fy1, fx2, fy2) (N)
I_NSUBF = I_F0 + 4  # steps per sample while the disk is clear of the stator (0: always I_NSUB)
N_P = I_NSUBF + 1

# output columns of advance()
N_OUT = 21
COL_POS, COL_VEL, COL_ACC, COL_PHI, COL_OMEGA, COL_CONTACT = 0, 6, 12, 18, 19, 20

STATUS_OK, STATUS_NONFINITE, STATUS_BOUND = 0, 1, 2
MAX_EVENTS_PER_STEP = 64

N_STATE = 13


MAX_SUBSTEPS = 256
# rows of the scratch array S (see scratch_arrays)
R_GRID_T = 4  # times of the half-step grid of the current sample
R_GRID = 5  # cos(phi+u), sin(phi+u), cos(theta_c), sin(theta_c) on that grid (4 rows)
R_ROT = 9  # rotations by the grid offsets: cos/sin of omega*dt, cos/sin of rho*omega*dt (4 rows)
R_BALL = 13  # cos, sin of the ball offsets 2 pi i / N_b (2 rows)
R_ROT_F = 15  # the rotations of R_ROT for the free-flight step count P[I_NSUBF] (4 rows)
R_META = (
    19  # [steps per sample of the current sample, coarse contact onsets, fine samples, all samples]
)
N_ROWS_S = 20
#: a sample runs at the contact step when the disk is in contact at its start or could reach
#: the stator within it; the acceleration bound of that estimate is multiplied by this (see
#: _near_contact)
CONTACT_REACH_SAFETY = 2.0


def scratch_arrays(n_balls: int):
    """Work arrays for the kernel:
    S (15, max(3 + 4 n, 2 * 256 + 1)): rows 0-1 extra clearance per ball (left, right), rows
    2-3 a two-slot cache of the kinematics at one time [t, cos(phi+u), sin(phi+u), cos/sin of
    every ball angle, left then right (without cage slip: left only, read for both)], rows
    4-12 the unbalance and cage angles on the half-step grid of the current sample and the
    rotations that produce them (see _fill_grid), rows 13-14 cos/sin of the ball offsets
    2 pi i / N_b (set here), rows 15-18 the rotations for the free-flight step count, row 19
    step counters (see step_stats; everything else is cache and work space); W the cage-slip
    random-walk state (see slip_reset); B step buffers; E event list."""
    S = np.zeros((N_ROWS_S, max(3 + 4 * n_balls, 2 * MAX_SUBSTEPS + 1)))
    S[2:4, 0] = np.nan
    S[R_GRID_T, 0] = np.nan
    off = 2.0 * np.pi * np.arange(n_balls) / n_balls
    S[R_BALL, :n_balls] = np.cos(off)
    S[R_BALL + 1, :n_balls] = np.sin(off)
    W = np.zeros(8)
    B = np.zeros((7, N_STATE))
    E = np.zeros((2, 2 * n_balls + 1))
    return S, W, B, E


# numba compiles a separate specialisation of a function for every distinct literal int or
# bool argument it is called with from compiled code (``f(x, True)``, ``f(x, 0)`` and
# ``f(x, flag)`` are three compilations). Constants passed to compiled functions are therefore
# numpy scalars, which numba types as plain int64 / bool: one compilation of each function
# (the cold compile time, issue 13). tests/test_physics_warmup.py checks it.
_TRUE, _FALSE = np.True_, np.False_
_ZERO, _MINUS_ONE = np.int64(0), np.int64(-1)
_R_ROT, _R_ROT_F = np.int64(R_ROT), np.int64(R_ROT_F)

_KNOT_OFFSET = 1 << 40  # keeps knot indices of a shaft turning backwards non-negative


@njit(**JIT)
def _slip_increment(k, P, b):
    """Cage-slip increment between knots k and k+1 of bearing b (rad)."""
    return P[I_SLIP_SIG] * std_normal(int(P[I_SLIP_SEED]), b, k + _KNOT_OFFSET)


@njit(**JIT)
def slip_reset(P, W):
    """Start both bearings' cage-slip random walks at knot 0 with zero slip."""
    for b in range(2):
        W[4 * b] = 0.0
        W[4 * b + 1] = 0.0
        W[4 * b + 2] = _slip_increment(_ZERO, P, b)
        W[4 * b + 3] = -_slip_increment(_MINUS_ONE, P, b)


@njit(**JIT)
def _slip_psi(thc, P, W, n, b):
    """Accumulated cage slip psi_b of bearing b at nominal cage angle thc.

    psi is a random walk over knots one ball spacing apart (increments of RMS P[I_SLIP_SIG]),
    linear between knots, so the interval between successive ball passes jitters by
    slip.fraction while the phase error accumulates, as real cage slip does. The walk is
    state (W[4b:4b+4] = knot, psi_k, psi_k+1, psi_k-1), advanced knot by knot.
    """
    u = thc / (2.0 * math.pi / n)
    kf = math.floor(u)
    fr = u - kf
    k = int(kf)
    o = 4 * b
    kc = int(W[o])
    while kc < k:
        prev = W[o + 1]
        W[o + 1] = W[o + 2]
        W[o + 3] = prev
        kc += 1
        W[o + 2] = W[o + 1] + _slip_increment(kc, P, b)
    while kc > k:
        W[o + 2] = W[o + 1]
        W[o + 1] = W[o + 3]
        kc -= 1
        W[o + 3] = W[o + 1] - _slip_increment(kc - 1, P, b)
    W[o] = kc
    return W[o + 1] + fr * (W[o + 2] - W[o + 1])


@njit(**JIT)
def _ball_angle(thc, P, W, n, b, i):
    a = thc + i * (2.0 * math.pi / n)
    if P[I_SLIP_SIG] > 0.0:
        a += _slip_psi(thc, P, W, n, b)
    return a


@njit(**JIT)
def shaft_angle(t, P):
    """phi(t): exact integral of the (linear within a segment) speed."""
    tau = t - P[I_TA]
    return P[I_PHIA] + P[I_OMA] * tau + 0.5 * P[I_ALPHA] * tau * tau


@njit(**INLINE)
def _balls(S, row, col, c, sn, n):
    """cos/sin of the n ball angles theta_c + 2 pi i / n into S[row, col:col + 2n], from
    cos/sin of theta_c by angle addition with the tabulated offsets (independent products,
    no recurrence along the balls)."""
    for i in range(n):
        co = S[R_BALL, i]
        so = S[R_BALL + 1, i]
        S[row, col + i] = c * co - sn * so
        S[row, col + n + i] = sn * co + c * so


@njit(**INLINE)
def _kinematics(t, P, S, W):
    """Row of S holding cos/sin of the unbalance angle and of every ball angle at time t
    (computed once per distinct time: RK4 stages share t + h/2, and a step's end is the next
    step's start). Times on the current sample's half-step grid take the unbalance and cage
    angles from the grid (no trigonometric calls, see _fill_grid); other times (steps cut at
    an event, speed ramps, cage slip) evaluate them directly."""
    if S[2, 0] == t:
        return 2
    if S[3, 0] == t:
        return 3
    row = 2 if S[2, 0] < S[3, 0] or S[2, 0] != S[2, 0] else 3
    n = int(P[I_NB])
    t0 = S[R_GRID_T, 0]
    if t0 == t0:  # grid valid (not nan): constant speed, no slip
        nsub = S[R_META, 0]
        j = int(round((t - t0) * (2.0 * P[I_FS] * nsub)))
        if 0 <= j <= 2 * int(nsub) and S[R_GRID_T, j] == t:
            S[row, 1] = S[R_GRID, j]
            S[row, 2] = S[R_GRID + 1, j]
            _balls(S, row, 3, S[R_GRID + 2, j], S[R_GRID + 3, j], n)
            S[row, 0] = t
            return row
    phi = shaft_angle(t, P)
    ph = phi + P[I_UPH]
    S[row, 1] = math.cos(ph)
    S[row, 2] = math.sin(ph)
    thc = P[I_RHO] * phi
    if P[I_SLIP_SIG] > 0.0:
        for b in range(2):
            a = thc + _slip_psi(thc, P, W, n, b)
            _balls(S, row, 3 + 2 * b * n, math.cos(a), math.sin(a), n)
    else:
        _balls(S, row, 3, math.cos(thc), math.sin(thc), n)
    S[row, 0] = t
    return row


@njit(**JIT)
def _grid_rotations(P, S, nsub, rot):
    """Rotations from a sample instant to its half-step grid (advance() at constant speed
    without cage slip) for ``nsub`` steps per sample, into rows rot .. rot+3 of S: cos/sin of
    omega j h/2 and of rho omega j h/2, j = 0 .. 2 nsub."""
    dt = 0.5 / (P[I_FS] * nsub)
    om = P[I_OMA]
    for j in range(2 * nsub + 1):
        a = om * (j * dt)
        S[rot, j] = math.cos(a)
        S[rot + 1, j] = math.sin(a)
        a = P[I_RHO] * a
        S[rot + 2, j] = math.cos(a)
        S[rot + 3, j] = math.sin(a)


@njit(**JIT)
def _fill_grid(k, P, S, nsub, rot):
    """Unbalance and cage angles (cos, sin) at the half-step grid times of sample k with
    ``nsub`` steps (rotations in rows rot .. rot+3) -- the instants _substep and _rk4 evaluate
    for steps without events: one direct evaluation at the sample instant, rotated by the
    tabulated offsets. The grid is a function of the sample index and its step count alone,
    so blocks give the same values as one call."""
    fsn = P[I_FS] * nsub
    phi = shaft_angle(k / P[I_FS], P)
    cu = math.cos(phi + P[I_UPH])
    su = math.sin(phi + P[I_UPH])
    thc = P[I_RHO] * phi
    cc = math.cos(thc)
    sc = math.sin(thc)
    for j in range(2 * nsub + 1):
        m = j // 2
        ts = (k * nsub + m) / fsn
        if j % 2:  # the midpoint exactly as _rk4 forms it
            te = (k * nsub + m + 1) / fsn
            ts = ts + 0.5 * (te - ts)
        S[R_GRID_T, j] = ts
        r1 = S[rot, j]
        r2 = S[rot + 1, j]
        S[R_GRID, j] = cu * r1 - su * r2
        S[R_GRID + 1, j] = su * r1 + cu * r2
        r1 = S[rot + 2, j]
        r2 = S[rot + 3, j]
        S[R_GRID + 2, j] = cc * r1 - sc * r2
        S[R_GRID + 3, j] = sc * r1 + cc * r2


@njit(**JIT)
def invalidate(S):
    """Forget the cached kinematics and the grid (call whenever P changes)."""
    S[2, 0] = np.nan
    S[3, 0] = np.nan
    S[R_GRID_T, 0] = np.nan


@njit(**JIT)
def set_clearances(P, modes, S):
    """Extra clearance of each ball of each bearing from the in-defect modes."""
    n = int(P[I_NB])
    for i in range(n):
        S[0, i] = 0.0
        S[1, i] = 0.0
    if P[I_IN_ON] > 0.0:
        b = int(P[I_IN_B])
        for i in range(n):
            if modes[i]:
                S[b, i] += P[I_IN_DH]
    if P[I_OUT_ON] > 0.0:
        b = int(P[I_OUT_B])
        for i in range(n):
            if modes[n + i]:
                S[b, i] += P[I_OUT_DH]


@njit(**JIT)
def rhs(t, y, P, modes, S, W, dy):
    """dy = f(t, y) with the modes frozen; S[0:2] must hold the clearances (set_clearances)."""
    n = int(P[I_NB])
    om = P[I_OMA] + P[I_ALPHA] * (t - P[I_TA])
    alpha = P[I_ALPHA]
    row = _kinematics(t, P, S, W)
    if P[I_LIN] > 0.0:
        d1x = y[0] - P[I_EQ]
        d1y = y[1] - P[I_EQ + 1]
        d2x = y[4] - P[I_EQ + 4]
        d2y = y[5] - P[I_EQ + 5]
        fbx1 = P[I_F0] - P[I_KLIN] * d1x - P[I_KLIN + 1] * d1y
        fby1 = P[I_F0 + 1] - P[I_KLIN + 2] * d1x - P[I_KLIN + 3] * d1y
        fbx2 = P[I_F0 + 2] - P[I_KLIN + 4] * d2x - P[I_KLIN + 5] * d2y
        fby2 = P[I_F0 + 3] - P[I_KLIN + 6] * d2x - P[I_KLIN + 7] * d2y
    else:
        fbx1, fby1 = bearing_force(y[0], y[1], S, row, 3, 3 + n, n, P[I_KB], P[I_GAM], 0)
        c2 = (
            3 + 2 * n if P[I_SLIP_SIG] > 0.0 else 3
        )  # without slip both bearings share the ball angles
        fbx2, fby2 = bearing_force(y[4], y[5], S, row, c2, c2 + n, n, P[I_KB], P[I_GAM], 1)
    cp = S[row, 1]
    sp = S[row, 2]
    me = P[I_MR] * P[I_E]
    fux = me * (om * om * cp + alpha * sp)
    fuy = me * (om * om * sp - alpha * cp)
    px = 0.0
    py = 0.0
    if P[I_RUB] > 0.0 and modes[2 * n]:
        sgn = 1.0 if om > 0.0 else (-1.0 if om < 0.0 else 0.0)
        px, py = rub_force(y[2] - P[I_XS], y[3] - P[I_YS], P[I_KC], P[I_DELTA], P[I_FRIC] * sgn)
    mb = P[I_MB]
    mr = P[I_MR]
    k = P[I_K]
    cb = P[I_CB]
    cr = P[I_CR]
    g = P[I_G]
    for j in range(6):
        dy[j] = y[6 + j]
    dy[6] = (fbx1 - cb * y[6] - k * (y[0] - y[2])) / mb
    dy[7] = (fby1 - cb * y[7] - k * (y[1] - y[3])) / mb - g
    dy[8] = (fux + px - cr * y[8] - k * (2.0 * y[2] - y[0] - y[4])) / mr
    dy[9] = (fuy + py - cr * y[9] - k * (2.0 * y[3] - y[1] - y[5])) / mr - g
    dy[10] = (fbx2 - cb * y[10] - k * (y[4] - y[2])) / mb
    dy[11] = (fby2 - cb * y[11] - k * (y[5] - y[3])) / mb - g
    dy[12] = om


# _rk4 calls rhs like any compiled function: LLVM inlines it into the stage loop all the same
# (the machine code is that of numba's inline="always" copy, bench_sim's speed too), while
# numba's own IR-level inlining of it cost a fifth of the cold compile (issue 13).


@njit(**JIT)
def _rk4(t, h, t_end, y, P, modes, S, W, B, yout, have_k1):
    """One classical RK4 step from t to t_end = t + h (t_end passed exactly so that the
    step's last stage shares its kinematics with the next step's first). The stages run in
    one loop, so the inlined right-hand side is compiled once. ``have_k1``: B[0] already
    holds f(t, y) with these modes (the output sample's evaluation, or the trial step's
    when a step is cut at an event), so the first stage is not evaluated again."""
    yt = B[4]
    tm = t + 0.5 * h
    for j in range(N_STATE):
        yt[j] = y[j]
    for st in range(4):
        ts = t if st == 0 else (t_end if st == 3 else tm)
        kk = B[st]
        if st > 0 or not have_k1:
            rhs(ts, yt, P, modes, S, W, kk)
        if st < 3:
            c = h if st == 2 else 0.5 * h
            for j in range(12):
                yt[j] = y[j] + c * kk[j]
    k1 = B[0]
    k2 = B[1]
    k3 = B[2]
    k4 = B[3]
    for j in range(12):
        yout[j] = y[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    yout[12] = shaft_angle(t_end, P)


@njit(**JIT)
def _defect_rel(s, H, t0, P, W, n, d, i):
    """Angle of ball i relative to defect d (0 inner, 1 outer) at time t0 + s*H."""
    phi = shaft_angle(t0 + s * H, P)
    thc = P[I_RHO] * phi
    if d == 0:
        b = int(P[I_IN_B])
        return _ball_angle(thc, P, W, n, b, i) - (P[I_IN_A0] + phi)
    b = int(P[I_OUT_B])
    return _ball_angle(thc, P, W, n, b, i) - P[I_OUT_A0]


@njit(**JIT)
def _rel_from_phi(phi, P, W, n, d):
    """Angle of ball 0 relative to defect d at shaft angle phi."""
    thc = P[I_RHO] * phi
    if d == 0:
        rel = thc - P[I_IN_A0] - phi
        b = int(P[I_IN_B])
    else:
        rel = thc - P[I_OUT_A0]
        b = int(P[I_OUT_B])
    if P[I_SLIP_SIG] > 0.0:
        rel += _slip_psi(thc, P, W, n, b)
    return rel


EV_DEFECT_GAP, EV_DEFECT_CENTRE, EV_RUB = np.int64(0), np.int64(1), np.int64(2)


@njit(**JIT)
def _event_g(kind, s, theta_e, H, t0, P, W, n, d, i, y0, y1):
    """Switching function at fraction s of the step: the defect gap theta_e - |wrap(rel)|,
    the wrapped angle to the defect centre, or the rub gap on the Hermite interpolant."""
    if kind == EV_RUB:
        return _rub_gap_hermite(s, H, y0, y1, P)
    w = wrap_angle(_defect_rel(s, H, t0, P, W, n, d, i))
    return w if kind == EV_DEFECT_CENTRE else theta_e - abs(w)


@njit(**JIT)
def _illinois(kind, lo, hi, glo, ghi, tol, theta_e, H, t0, P, W, n, d, i, y0, y1):
    """Illinois root of the switching function on [lo, hi]; returns the bracket end on the
    new side, the first instant at which the new mode holds."""
    side = 0
    for _ in range(100):
        s = (lo * ghi - hi * glo) / (ghi - glo)
        if not (lo < s < hi):
            s = 0.5 * (lo + hi)
        g = _event_g(kind, s, theta_e, H, t0, P, W, n, d, i, y0, y1)
        if (g > 0.0) == (ghi > 0.0):
            hi, ghi = s, g
            if side == 1:
                glo *= 0.5
            side = 1
        else:
            lo, glo = s, g
            if side == -1:
                ghi *= 0.5
            side = -1
        if hi - lo < tol or g == 0.0:
            break
    return hi


@njit(**JIT)
def _defect_root(lo, hi, glo, ghi, wrap_only, theta_e, H, t0, P, W, n, d, i, y):
    """Defect edge (or, with wrap_only, the defect centre) within the step."""
    kind = EV_DEFECT_CENTRE if wrap_only else EV_DEFECT_GAP
    return _illinois(kind, lo, hi, glo, ghi, 1e-13, theta_e, H, t0, P, W, n, d, i, y, y)


@njit(**JIT)
def _rub_gap_hermite(s, H, y0, y1, P):
    h00 = (1.0 + 2.0 * s) * (1.0 - s) * (1.0 - s)
    h10 = s * (1.0 - s) * (1.0 - s)
    h01 = s * s * (3.0 - 2.0 * s)
    h11 = s * s * (s - 1.0)
    x = h00 * y0[2] + h10 * H * y0[8] + h01 * y1[2] + h11 * H * y1[8]
    yy = h00 * y0[3] + h10 * H * y0[9] + h01 * y1[3] + h11 * H * y1[9]
    return rub_gap(x - P[I_XS], yy - P[I_YS], P[I_DELTA])


@njit(**JIT)
def _rub_root(H, y0, y1, P, W, g0, g1):
    """Rub contact change within the step, on the Hermite interpolant of the disk position."""
    return _illinois(
        EV_RUB, 0.0, 1.0, g0, g1, 1e-12, 0.0, H, 0.0, P, W, _ZERO, _ZERO, _ZERO, y0, y1
    )


@njit(**JIT)
def init_modes(y, P, modes, W):
    """Set the modes from the state y (used at the start, after a reset and a live change)."""
    n = int(P[I_NB])
    thc = P[I_RHO] * y[12]
    for i in range(2 * n + 1):
        modes[i] = 0
    for d in range(2):
        on = P[I_IN_ON] if d == 0 else P[I_OUT_ON]
        if on > 0.0:
            te = P[I_IN_TE] if d == 0 else P[I_OUT_TE]
            b = int(P[I_IN_B]) if d == 0 else int(P[I_OUT_B])
            a0 = P[I_IN_A0] + y[12] if d == 0 else P[I_OUT_A0]
            for i in range(n):
                if defect_gap(_ball_angle(thc, P, W, n, b, i), a0, te) > 0.0:
                    modes[d * n + i] = 1
    if P[I_RUB] > 0.0 and P[I_KC] > 0.0:
        if rub_gap(y[2] - P[I_XS], y[3] - P[I_YS], P[I_DELTA]) > 0.0:
            modes[2 * n] = 1


@njit(**JIT)
def _substep(t, t_end, y, P, modes, S, W, B, E, have_k1):
    """Advance y from t to t_end, cutting the step at every event (``have_k1``: B[0] holds
    f(t, y), see _rk4)."""
    n = int(P[I_NB])
    ytrial = B[5]
    h = t_end - t
    remaining = h
    tt = t
    for _ in range(MAX_EVENTS_PER_STEP):
        _rk4(tt, remaining, t_end, y, P, modes, S, W, B, ytrial, have_k1)
        n_ev = 0
        s_best = 2.0
        # --- defect edges (kinematic)
        for d in range(2):
            on = P[I_IN_ON] if d == 0 else P[I_OUT_ON]
            if on <= 0.0:
                continue
            te = P[I_IN_TE] if d == 0 else P[I_OUT_TE]
            spacing = 2.0 * math.pi / n
            # all balls of a bearing share the cage angle (and its slip): one evaluation each end
            # (the trial step ends at t_end, where ytrial[12] is the exact shaft angle)
            rel_end = _rel_from_phi(ytrial[12], P, W, n, d)
            rel_start = 0.0
            have_start = False
            # only the ball nearest the defect (and its neighbours) can cross an edge within a
            # step when the defect spans less than a quarter of the ball spacing
            if te < 0.25 * spacing:
                i_near = int(math.floor(-wrap_angle(rel_end) / spacing + 0.5)) % n
                i_lo, i_hi = i_near - 1, i_near + 2
            else:
                i_lo, i_hi = 0, n
            for ii in range(i_lo, i_hi):
                i = ii % n
                w1 = wrap_angle(rel_end + i * spacing)
                g1 = te - abs(w1)
                s = 2.0
                if modes[d * n + i]:
                    if g1 < 0.0:
                        if not have_start:
                            rel_start = _rel_from_phi(y[12], P, W, n, d)
                            have_start = True
                        g0 = te - abs(wrap_angle(rel_start + i * spacing))
                        s = _defect_root(
                            0.0, 1.0, g0, g1, _FALSE, te, remaining, tt, P, W, n, d, i, y
                        )
                elif g1 >= 0.0:
                    if not have_start:
                        rel_start = _rel_from_phi(y[12], P, W, n, d)
                        have_start = True
                    g0 = te - abs(wrap_angle(rel_start + i * spacing))
                    s = _defect_root(0.0, 1.0, g0, g1, _FALSE, te, remaining, tt, P, W, n, d, i, y)
                elif abs(w1) < 0.5 * math.pi:
                    if not have_start:
                        rel_start = _rel_from_phi(y[12], P, W, n, d)
                        have_start = True
                    w0 = wrap_angle(rel_start + i * spacing)
                    if abs(w0) < 0.5 * math.pi and (w0 > 0.0) != (w1 > 0.0):
                        # jumped over the whole defect within the step: find its centre,
                        # then the entry edge before it
                        sc = _defect_root(
                            0.0, 1.0, w0, w1, _TRUE, te, remaining, tt, P, W, n, d, i, y
                        )
                        g0 = te - abs(w0)
                        s = _defect_root(
                            0.0, sc, g0, te, _FALSE, te, remaining, tt, P, W, n, d, i, y
                        )
                if s <= 1.0:
                    E[0, n_ev] = d * n + i
                    E[1, n_ev] = s
                    n_ev += 1
                    if s < s_best:
                        s_best = s
        # --- rub contact (k_c = 0 exerts no force: nothing to locate, the step stays whole)
        if P[I_RUB] > 0.0 and P[I_KC] > 0.0:
            g1 = rub_gap(ytrial[2] - P[I_XS], ytrial[3] - P[I_YS], P[I_DELTA])
            inside = modes[2 * n] != 0
            if (inside and g1 < 0.0) or ((not inside) and g1 > 0.0):
                g0 = rub_gap(y[2] - P[I_XS], y[3] - P[I_YS], P[I_DELTA])
                if (g0 > 0.0) == (g1 > 0.0):  # mode and state disagree at the start: flip now
                    s = 0.0
                else:
                    s = _rub_root(remaining, y, ytrial, P, W, g0, g1)
                E[0, n_ev] = 2 * n
                E[1, n_ev] = s
                n_ev += 1
                if s < s_best:
                    s_best = s
        if n_ev == 0:
            for j in range(N_STATE):
                y[j] = ytrial[j]
            return
        hs = s_best * remaining
        if hs > 0.0:
            _rk4(tt, hs, tt + hs, y, P, modes, S, W, B, ytrial, _TRUE)  # same start as the trial
            for j in range(N_STATE):
                y[j] = ytrial[j]
        tol = 1e-9
        for e in range(n_ev):
            if E[1, e] <= s_best + tol:
                m = int(E[0, e])
                modes[m] = 1 - modes[m]
                if m == 2 * n and modes[m] and S[R_META, 0] < P[I_NSUB]:
                    S[R_META, 1] += 1.0  # contact began in a sample running at the free-flight step
        set_clearances(P, modes, S)
        have_k1 = False
        tt += hs
        remaining -= hs
        if remaining <= h * 1e-12:
            return
    # too many events in one step (chattering): finish the step with the modes as they are
    _rk4(tt, remaining, t_end, y, P, modes, S, W, B, ytrial, _FALSE)
    for j in range(N_STATE):
        y[j] = ytrial[j]


@njit(**INLINE)
def _near_contact(t, y, P, modes, n):
    """True if the disk is in contact with the stator, or could reach it within one sample.

    Over the sample (length T) the disk centre p(s) = p0 + v s + e(s) with |e(s)| <= A s^2 / 2,
    A the largest acceleration over the sample; |p0 + v s| is convex in s, so the disk stays
    clear if max(|p0|, |p0 + v T|) + A T^2 / 2 < delta. A is estimated from the free-flight
    acceleration a0 at the sample start and a bound J on its rate of change (shaft spring
    times relative velocities, unbalance, damping), times CONTACT_REACH_SAFETY:
    A = CONTACT_REACH_SAFETY * (|a0| + J T). A contact the estimate misses is still located
    exactly (it is counted, see step_stats); only the rest of that sample runs at the coarser
    step."""
    if P[I_RUB] <= 0.0 or P[I_KC] <= 0.0:
        return False
    if modes[2 * n]:
        return True
    T = 1.0 / P[I_FS]
    dx = y[2] - P[I_XS]
    dy = y[3] - P[I_YS]
    vx = y[8]
    vy = y[9]
    r0 = math.sqrt(dx * dx + dy * dy)
    ex = dx + vx * T
    ey = dy + vy * T
    r1 = math.sqrt(ex * ex + ey * ey)
    om = P[I_OMA] + P[I_ALPHA] * (t - P[I_TA])
    mr = P[I_MR]
    k = P[I_K]
    me = mr * P[I_E]
    ph = shaft_angle(t, P) + P[I_UPH]
    cp = math.cos(ph)
    sp = math.sin(ph)
    ax = (
        me * (om * om * cp + P[I_ALPHA] * sp) - P[I_CR] * vx - k * (2.0 * y[2] - y[0] - y[4])
    ) / mr
    ay = (
        me * (om * om * sp - P[I_ALPHA] * cp) - P[I_CR] * vy - k * (2.0 * y[3] - y[1] - y[5])
    ) / mr - P[I_G]
    a0 = math.sqrt(ax * ax + ay * ay)
    vr = math.sqrt(vx * vx + vy * vy)
    vrel = (
        2.0 * vr + math.sqrt(y[6] * y[6] + y[7] * y[7]) + math.sqrt(y[10] * y[10] + y[11] * y[11])
    )
    jerk = k / mr * vrel + P[I_E] * abs(om) * (om * om + 3.0 * abs(P[I_ALPHA])) + P[I_CR] / mr * a0
    A = CONTACT_REACH_SAFETY * (a0 + jerk * T)
    return max(r0, r1) + 0.5 * A * T * T >= P[I_DELTA]


@njit(**JIT)
def step_stats(S):
    """(contact onsets inside a sample at the free-flight step, samples in which the disk
    touched or could reach the stator -- run at the contact step --, samples) since the
    counters were last cleared (clear_step_stats)."""
    return S[R_META, 1], S[R_META, 2], S[R_META, 3]


@njit(**JIT)
def clear_step_stats(S):
    S[R_META, 1] = 0.0
    S[R_META, 2] = 0.0
    S[R_META, 3] = 0.0


@njit(nogil=True, **JIT)
def advance(y, modes, S, W, B, E, k0, n_samples, P, out, col):
    """Emit samples k0 .. k0+n_samples-1 into columns col .. col+n_samples-1 of ``out``
    (N_OUT, >= col+n_samples; always the whole, C-contiguous array: a column slice would be
    another array type, hence another compilation) and leave y at sample k0+n_samples.

    Steps per sample: P[I_NSUB], or P[I_NSUBF] (when > 0) for a sample whose start finds the
    disk clear of the stator and unable to reach it within the sample (_near_contact): the
    contact mode is the stiffest, and it acts only in contact. The choice is a function of
    the state at the sample, so blocks still give the same samples as one call.

    Returns (samples emitted, status). On a runaway (non-finite state, or a displacement
    farther than P[I_BOUND] from the static equilibrium) the offending sample is not emitted.
    """
    fs = P[I_FS]
    n = int(P[I_NB])
    nsub_c = int(P[I_NSUB])
    nsub_f = int(P[I_NSUBF]) if P[I_NSUBF] > 0.0 else nsub_c
    if nsub_f > nsub_c:
        nsub_f = nsub_c
    bound = P[I_BOUND]
    dy = B[0]  # f at the sample: output, and the first stage of the sample's first step
    invalidate(S)
    set_clearances(P, modes, S)
    grid = P[I_ALPHA] == 0.0 and P[I_SLIP_SIG] <= 0.0 and nsub_c <= MAX_SUBSTEPS
    if grid:
        _grid_rotations(P, S, nsub_c, _R_ROT)
        if nsub_f != nsub_c:
            _grid_rotations(P, S, nsub_f, _R_ROT_F)
    for j in range(n_samples):
        k = k0 + j
        t = k / fs
        for q in range(N_STATE):
            if not math.isfinite(y[q]):
                return j, STATUS_NONFINITE
        for q in range(6):
            if abs(y[q] - P[I_EQ + q]) > bound:
                return j, STATUS_BOUND
        nsub = nsub_f
        if _near_contact(t, y, P, modes, n):  # (counted also when both step counts are equal)
            nsub = nsub_c
            S[R_META, 2] += 1.0
        S[R_META, 3] += 1.0
        S[R_META, 0] = nsub
        if grid:
            # the cached end of the previous sample was rotated from that sample's instant:
            # drop it so that sample k depends on its own grid only (blocks == one call)
            _fill_grid(k, P, S, nsub, _R_ROT if nsub == nsub_c else _R_ROT_F)
            S[2, 0] = np.nan
            S[3, 0] = np.nan
        y[12] = shaft_angle(t, P)
        rhs(t, y, P, modes, S, W, dy)
        c = col + j
        for q in range(12):
            out[q, c] = y[q]
        for q in range(6):
            out[COL_ACC + q, c] = dy[6 + q]
        out[COL_PHI, c] = y[12]
        out[COL_OMEGA, c] = dy[12]
        contact = 0.0
        if P[I_RUB] > 0.0 and rub_gap(y[2] - P[I_XS], y[3] - P[I_YS], P[I_DELTA]) >= 0.0:
            contact = 1.0
        out[COL_CONTACT, c] = contact
        for m in range(nsub):
            ts = (k * nsub + m) / (fs * nsub)
            te = (k * nsub + m + 1) / (fs * nsub)
            _substep(ts, te, y, P, modes, S, W, B, E, m == 0)  # ts == t for m == 0
    return n_samples, STATUS_OK


@njit(**JIT)
def static_residual(y, P, modes, S, W, out, dy):
    """Net force on each body (N) at state y with the given modes; with zero velocities and
    P's speed set to 0 (no unbalance force) this is the static force balance (dy: work array)."""
    invalidate(S)
    set_clearances(P, modes, S)
    rhs(P[I_TA], y, P, modes, S, W, dy)
    out[0] = P[I_MB] * dy[6]
    out[1] = P[I_MB] * dy[7]
    out[2] = P[I_MR] * dy[8]
    out[3] = P[I_MR] * dy[9]
    out[4] = P[I_MB] * dy[10]
    out[5] = P[I_MB] * dy[11]
