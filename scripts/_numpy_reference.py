"""The same equations of motion as rotor_twin's compiled kernel, written the way such papers
are usually solved: a plain numpy right-hand side for scipy's solve_ivp, with the defect and
rub switching evaluated inside the RHS (no event location). Used only by the benchmark and
the convergence study, as an independent check of the kernel.
"""

from __future__ import annotations

import math

import numpy as np


def make_rhs(rotor):
    p = rotor.params
    g = rotor.geometry
    n = g.n_balls
    mb, mr, k = p["bearing.mass_kg"], p["disk.mass_kg"], p["shaft.stiffness_n_per_m"]
    cb, cr, grav = (
        p["bearing.damping_n_s_per_m"],
        p["disk.damping_n_s_per_m"],
        p["gravity_m_per_s2"],
    )
    kb, gam = rotor.hertz_stiffness, p["bearing.clearance_m"]
    rho = g.cage_ratio
    om = 2 * math.pi * p["speed_hz"]
    me = mr * p["unbalance.eccentricity_m"]
    offs = 2 * math.pi * np.arange(n) / n
    info = rotor.info()
    defects = []
    for part, key in (("inner_defect", "inner"), ("outer_defect", "outer")):
        if p[f"{part}.enabled"]:
            defects.append(
                (
                    key,
                    0 if p[f"{part}.bearing"] == "left" else 1,
                    info[f"{part}_half_angle_rad"],
                    info[f"{part}_extra_clearance_m"],
                    p[f"{part}.angle_rad"],
                )
            )
    rub = p["rub.enabled"] and p["rub.stiffness_n_per_m"] > 0
    kc, dlt, fr = p["rub.stiffness_n_per_m"], p["rub.clearance_m"], p["rub.friction"]
    xs, ys = rotor.stator_center

    def rhs(t, y):
        phi = om * t
        th = rho * phi + offs
        c, s = np.cos(th), np.sin(th)
        dh = np.zeros((2, n))
        for kind, b, te, h, a0 in defects:
            ad = a0 + phi if kind == "inner" else a0
            w = (th - ad + np.pi) % (2 * np.pi) - np.pi
            dh[b] += np.where(np.abs(w) <= te, h, 0.0)
        F = []
        for b, (ix, iy) in enumerate(((0, 1), (4, 5))):
            d = y[ix] * c + y[iy] * s - gam - dh[b]
            q = kb * np.where(d > 0, d, 0.0) ** 1.5
            F.append((-np.sum(q * c), -np.sum(q * s)))
        px = py = 0.0
        if rub:
            dx, dy = y[2] - xs, y[3] - ys
            r = math.hypot(dx, dy)
            if r >= dlt:
                a = -(r - dlt) * kc / r
                px, py = a * (dx - fr * dy), a * (fr * dx + dy)
        out = np.empty(12)
        out[:6] = y[6:]
        out[6] = (F[0][0] - cb * y[6] - k * (y[0] - y[2])) / mb
        out[7] = (F[0][1] - cb * y[7] - k * (y[1] - y[3])) / mb - grav
        out[8] = (me * om**2 * math.cos(phi) + px - cr * y[8] - k * (2 * y[2] - y[0] - y[4])) / mr
        out[9] = (
            me * om**2 * math.sin(phi) + py - cr * y[9] - k * (2 * y[3] - y[1] - y[5])
        ) / mr - grav
        out[10] = (F[1][0] - cb * y[10] - k * (y[4] - y[2])) / mb
        out[11] = (F[1][1] - cb * y[11] - k * (y[5] - y[3])) / mb - grav
        return out

    y0 = np.zeros(12)
    y0[:6] = rotor.equilibrium
    return rhs, y0


def solve(rotor, duration_s, rtol, atol_m=1e-12):
    """solve_ivp(RK45) from the static equilibrium; returns (t, y (12, N), rhs) at the rotor's
    sample instants."""
    from scipy.integrate import solve_ivp

    rhs, y0 = make_rhs(rotor)
    fs = rotor.params["sim.fs_hz"]
    t_eval = np.arange(int(round(duration_s * fs))) / fs
    atol = np.r_[np.full(6, atol_m), np.full(6, atol_m * 2 * math.pi * 500)]
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), y0, method="RK45", t_eval=t_eval, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol.t, sol.y, rhs
