"""The paper's equations as printed: an independent reference, not the simulator.

Liu et al. (2026) integrate a nondimensional form of their model (eqs. 12-18). This module
integrates that form *exactly as printed* — its eq. 12 scaling ``K = k/(m_b1 ω)``,
``K_bb = k_b γ/(m_b1 ω)``, the clearance written as ``- γ`` inside the nondimensional ball
deflection, the ``E cos τ`` forcing of the y equation — with scipy's ``solve_ivp``, and
converts the displacements back to metres the way the paper appears to (``x = X γ``; the
text of section 2.1 also names ``e`` as the length scale, so ``X e`` is reported too).

Where the print leaves a choice open it is made here and named in :data:`CHOICES`: the
signs (lost in the text extraction: restoring bearing and contact forces, gravity along
-y), the nondimensional rub force (eq. 16 scaled like eq. 12: ``K_c = k_c/(m_r ω)``,
``Δ = δ/γ``), the stator at the origin (as in the paper) and the bearing clearance
γ = 5 µm (unstated; model.md's choice).

``scaling="consistent"`` integrates the same system with the dimensionally consistent
groups (``K = k/(m ω²)``, ``K_b = k_b γ^0.5/(m ω²)``, clearance 1, ``E sin τ``), which is
the dimensional model of model.md written in units of γ and 1/ω: the difference between the
two runs is the effect of the printed scaling alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from rotor_twin.errors import InputError

#: What this reference had to choose where the paper's print is silent or garbled.
CHOICES = (
    "signs lost in the text extraction restored as restoring forces "
    "(bearing: -K_bb [.]_+^1.5 (cos, sin); rub: -(R - Δ) K_c / R [[1, -f], [f, 1]] (X, Y)); "
    "gravity along -y",
    "nondimensional rub force (not printed): eq. 16 with K_c = k_c/(m_r ω) (the pattern of eq. 12) "
    "and Δ = δ/γ",
    "stator at the origin, as in the paper; the run starts from rest at the origin",
    "bearing radial clearance γ = 5 µm (the paper gives none; model.md's choice); "
    "k_b = 1.60e10 N/m^1.5 (model.md's Hertz value)",
    "displacements back to metres as x = X γ (eq. 12); X e also reported",
)


@dataclass(frozen=True)
class PaperTable:
    """The paper's parameter table (nomenclature, SI) plus the values model.md chose."""

    m_r_kg: float = 32.1
    m_b1_kg: float = 4.0
    m_b2_kg: float = 4.0
    k_n_per_m: float = 2.5e7
    c_r_n_s_per_m: float = 2100.0
    c_b1_n_s_per_m: float = 1050.0
    c_b2_n_s_per_m: float = 1050.0
    n_balls: int = 8
    inner_race_d_m: float = 80.2e-3
    outer_race_d_m: float = 127.8e-3
    delta_m: float = 9.5e-6  # rub clearance
    friction: float = 0.1
    e_m: float = 5.0e-5
    speed_hz: float = 59.94
    g_m_per_s2: float = 9.81
    gamma_m: float = 5.0e-6  # bearing clearance: unstated in the paper (model.md)
    k_b_n_per_m1_5: float = 1.60187e10  # Hertz constant (model.md, groove curvature 0.52)
    k_c_n_per_m: float = 0.0


@dataclass(frozen=True)
class Groups:
    """The nondimensional groups of eq. 12 for one parameter set."""

    omega: float
    C_r: float
    C_b1: float
    C_b2: float
    K: float
    K_bb1: float
    K_bb2: float
    G: float
    E: float
    K_c: float
    Delta: float
    clearance: float  # the constant subtracted inside the ball deflection
    mb1_mr: float
    mb2_mr: float
    y_forcing: str  # "cos" (printed) or "sin"


def groups(p: PaperTable, scaling: str = "printed") -> Groups:
    """Eq. 12 as printed (``scaling="printed"``) or dimensionally consistent."""
    if scaling not in ("printed", "consistent"):
        raise InputError(f"scaling = {scaling!r}: allowed: printed, consistent")
    w = 2 * math.pi * p.speed_hz
    g, mr, m1, m2 = p.gamma_m, p.m_r_kg, p.m_b1_kg, p.m_b2_kg
    common = dict(
        omega=w,
        C_r=p.c_r_n_s_per_m / (mr * w),
        C_b1=p.c_b1_n_s_per_m / (m1 * w),
        C_b2=p.c_b2_n_s_per_m / (m2 * w),
        G=p.g_m_per_s2 / (g * w * w),
        E=p.e_m / g,
        Delta=p.delta_m / g,
        mb1_mr=m1 / mr,
        mb2_mr=m2 / mr,
    )
    if scaling == "printed":
        return Groups(
            K=p.k_n_per_m / (m1 * w),
            K_bb1=p.k_b_n_per_m1_5 * g / (m1 * w),
            K_bb2=p.k_b_n_per_m1_5 * g / (m2 * w),
            K_c=p.k_c_n_per_m / (mr * w),
            clearance=g,  # "(X cos θ + Y sin θ) - γ" with X already divided by γ
            y_forcing="cos",
            **common,
        )
    return Groups(
        K=p.k_n_per_m / (m1 * w * w),
        K_bb1=p.k_b_n_per_m1_5 * math.sqrt(g) / (m1 * w * w),
        K_bb2=p.k_b_n_per_m1_5 * math.sqrt(g) / (m2 * w * w),
        K_c=p.k_c_n_per_m / (mr * w * w),
        clearance=1.0,
        y_forcing="sin",
        **common,
    )


def _rhs_factory(gr: Groups, p: PaperTable):
    ri, ro = p.inner_race_d_m / 2, p.outer_race_d_m / 2
    cage = ri / (ri + ro)
    ball = 2 * math.pi * np.arange(p.n_balls) / p.n_balls
    f = p.friction
    ysin = gr.y_forcing == "sin"

    def bearing(x: float, y: float, kbb: float, th: np.ndarray) -> tuple[float, float]:
        c, s = np.cos(th), np.sin(th)
        d = x * c + y * s - gr.clearance
        q = np.where(d > 0, d, 0.0) ** 1.5
        return -kbb * float(q @ c), -kbb * float(q @ s)

    def rhs(tau: float, u: np.ndarray) -> np.ndarray:
        xb1, yb1, xr, yr, xb2, yb2 = u[:6]
        v = u[6:]
        th = cage * tau + ball
        fx1, fy1 = bearing(xb1, yb1, gr.K_bb1, th)
        fx2, fy2 = bearing(xb2, yb2, gr.K_bb2, th)
        px = py = 0.0
        r = math.hypot(xr, yr)
        if gr.K_c > 0 and r >= gr.Delta and r > 0:
            a = (r - gr.Delta) * gr.K_c / r
            px, py = -a * (xr - f * yr), -a * (f * xr + yr)
        a = np.empty(6)
        a[0] = fx1 - gr.C_b1 * v[0] - gr.K * (xb1 - xr)
        a[1] = fy1 - gr.G - gr.C_b1 * v[1] - gr.K * (yb1 - yr)
        a[2] = (
            gr.E * math.cos(tau)
            + px
            - gr.C_r * v[2]
            - gr.K * gr.mb2_mr * (xr - xb2)
            - gr.K * gr.mb1_mr * (xr - xb1)
        )
        a[3] = (
            gr.E * (math.sin(tau) if ysin else math.cos(tau))
            + py
            - gr.G
            - gr.C_r * v[3]
            - gr.K * gr.mb2_mr * (yr - yb2)
            - gr.K * gr.mb1_mr * (yr - yb1)
        )
        a[4] = fx2 - gr.C_b2 * v[4] - gr.K * (xb2 - xr)
        a[5] = fy2 - gr.G - gr.C_b2 * v[5] - gr.K * (yb2 - yr)
        return np.concatenate([v, a])

    return rhs


@dataclass
class PrintedRun:
    """One integration: nondimensional disk trajectory on a uniform τ grid + its summary."""

    table: PaperTable
    scaling: str
    groups: Groups
    tau: np.ndarray
    X_r: np.ndarray
    Y_r: np.ndarray
    status: str = "ok"
    message: str = ""
    nfev: int = 0
    summary: dict[str, Any] = field(default_factory=dict)


def _one_x(tau: np.ndarray, x: np.ndarray) -> float:
    """Amplitude of the cos τ / sin τ component (least squares, mean removed)."""
    a = np.column_stack([np.cos(tau), np.sin(tau), np.ones_like(tau)])
    c, *_ = np.linalg.lstsq(a, x, rcond=None)
    return float(math.hypot(c[0], c[1]))


def _ellipse_axes(tau: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Semi-axes (major, minor) of the 1x ellipse of (x, y)."""
    a = np.column_stack([np.cos(tau), np.sin(tau), np.ones_like(tau)])
    cx, *_ = np.linalg.lstsq(a, x, rcond=None)
    cy, *_ = np.linalg.lstsq(a, y, rcond=None)
    sv = np.linalg.svd(np.array([[cx[0], cx[1]], [cy[0], cy[1]]]), compute_uv=False)
    return float(sv[0]), float(sv[1])


def _order(tau: np.ndarray, x: np.ndarray, order: float) -> float:
    a = np.column_stack([np.cos(order * tau), np.sin(order * tau), np.ones_like(tau)])
    c, *_ = np.linalg.lstsq(a, x, rcond=None)
    return float(math.hypot(c[0], c[1]))


def summarize(run: PrintedRun) -> dict[str, Any]:
    """Peaks (nondimensional and in metres), 1x, sub-harmonics, contact statistics."""
    p, gr = run.table, run.groups
    x, y, tau = run.X_r, run.Y_r, run.tau
    r = np.hypot(x, y)
    peak = float(np.max(np.abs(x))) if x.size else math.nan
    a1 = _one_x(tau, x) if x.size > 8 else math.nan
    contact = r >= gr.Delta if gr.K_c > 0 else np.zeros(r.size, bool)
    revs = (tau[-1] - tau[0]) / (2 * math.pi) if tau.size > 1 else math.nan
    major, minor = _ellipse_axes(tau, x, y) if x.size > 8 else (math.nan, math.nan)
    starts = int(np.count_nonzero(contact[1:] & ~contact[:-1])) if contact.size > 1 else 0
    return {
        "X_peak": peak,
        "X_1x": a1,
        "R_peak": float(np.max(r)) if r.size else math.nan,
        "ellipse_major": major,
        "ellipse_minor": minor,
        "x_peak_gamma_m": peak * p.gamma_m,
        "x_peak_e_m": peak * p.e_m,
        "x_1x_gamma_m": a1 * p.gamma_m,
        "r_peak_gamma_m": float(np.max(r)) * p.gamma_m if r.size else math.nan,
        "half_over_1x": _order(tau, x, 0.5) / a1 if a1 > 0 else math.nan,
        "third_over_1x": _order(tau, x, 1 / 3) / a1 if a1 > 0 else math.nan,
        "contact_fraction": float(np.mean(contact)) if contact.size else math.nan,
        "contacts_per_rev": starts / revs if revs and revs > 0 else math.nan,
        "revs": revs,
    }


def integrate(
    table: PaperTable | None = None,
    scaling: str = "printed",
    revs: float = 40.0,
    keep_revs: float = 10.0,
    points_per_rev: int = 256,
    rtol: float = 1e-6,
    method: str = "LSODA",
    max_nfev: int = 3_000_000,
) -> PrintedRun:
    """Integrate the printed system from rest at the origin for ``revs`` revolutions (τ = 2π
    each) and keep the last ``keep_revs`` on a uniform grid of ``points_per_rev`` per rev.

    A run that diverges (non-finite state, or a solver failure) comes back with ``status``
    ``"diverged"`` / ``"failed"`` and the message, not as an exception.
    """
    from scipy.integrate import solve_ivp

    p = table or PaperTable()
    if not (revs > 0 and 0 < keep_revs <= revs):
        raise InputError(f"revs = {revs!r}, keep_revs = {keep_revs!r}: need 0 < keep_revs <= revs")
    gr = groups(p, scaling)
    rhs = _rhs_factory(gr, p)
    t_end = 2 * math.pi * revs
    t_keep = 2 * math.pi * (revs - keep_revs)
    n = int(round(keep_revs * points_per_rev)) + 1
    t_eval = np.linspace(t_keep, t_end, n)
    calls = [0]

    def guarded(t: float, u: np.ndarray) -> np.ndarray:
        calls[0] += 1
        if calls[0] > max_nfev:
            raise _Budget()
        return rhs(t, u)

    try:
        sol = solve_ivp(
            guarded,
            (0.0, t_end),
            np.zeros(12),
            method=method,
            t_eval=t_eval,
            rtol=rtol,
            atol=1e-9,
        )
    except _Budget:
        return PrintedRun(
            p, scaling, gr, np.zeros(0), np.zeros(0), np.zeros(0), "failed",
            f"more than {max_nfev} right-hand-side calls", calls[0],
        )  # fmt: skip
    ok = sol.success and sol.y.shape[1] == n and np.all(np.isfinite(sol.y))
    run = PrintedRun(
        p,
        scaling,
        gr,
        sol.t,
        sol.y[2] if sol.y.size else np.zeros(0),
        sol.y[3] if sol.y.size else np.zeros(0),
        "ok" if ok else ("diverged" if sol.success else "failed"),
        "" if ok else str(sol.message),
        int(sol.nfev),
    )
    run.summary = summarize(run) if run.X_r.size else {}
    return run


class _Budget(Exception):
    pass


#: The paper's cases this reference is run on (label, updates of :class:`PaperTable`).
PAPER_CASES = (
    ("k0", "k_c = 0 (healthy)", {"k_c_n_per_m": 0.0}),
    ("k1", "k_c = 1e10 N/m", {"k_c_n_per_m": 1e10}),
    ("k3", "k_c = 3e10 N/m", {"k_c_n_per_m": 3e10}),
    ("e1", "e = 0.047 mm, k_c = 1e10 N/m", {"k_c_n_per_m": 1e10, "e_m": 4.7e-5}),
    ("e3", "e = 0.06 mm, k_c = 1e10 N/m", {"k_c_n_per_m": 1e10, "e_m": 6e-5}),
)


def case_tasks(revs: float, keep_revs: float, points_per_rev: int = 256) -> list[dict[str, Any]]:
    """One task per (case, scaling) for :func:`run_case`."""
    return [
        {
            "key": f"printed:{cid}:{sc}",
            "id": cid,
            "label": label,
            "updates": upd,
            "scaling": sc,
            "revs": revs,
            "keep_revs": keep_revs,
            "points_per_rev": points_per_rev,
        }
        for cid, label, upd in PAPER_CASES
        for sc in ("printed", "consistent")
    ]


def run_case(task: dict[str, Any]) -> dict[str, Any]:
    """Worker (picklable dict in, dict out): one case of :data:`PAPER_CASES` in one scaling."""
    import time

    c0 = time.process_time()
    p = replace(PaperTable(), **task["updates"])
    ppr = int(task.get("points_per_rev", 256))
    run = integrate(p, task["scaling"], revs=task["revs"], keep_revs=task["keep_revs"],
                    points_per_rev=ppr)  # fmt: skip
    return {
        "key": task["key"],
        "id": task["id"],
        "label": task["label"],
        "scaling": task["scaling"],
        "status": run.status,
        "message": run.message,
        "nfev": run.nfev,
        "groups": dict(run.groups.__dict__),
        "summary": run.summary,
        "orbit": (run.X_r[-3 * ppr :].copy(), run.Y_r[-3 * ppr :].copy()),
        "cpu_s": time.process_time() - c0,
    }
