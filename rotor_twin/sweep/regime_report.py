"""The report section "Where the paper's claims hold": regime maps and the printed equations.

Typed results (:class:`PrintedSummary`, :class:`Where`) are computed from a
:class:`~rotor_twin.sweep.regime.RegimeResult` and the :mod:`~rotor_twin.sweep.printed`
runs; :func:`render_section` turns them into markdown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rotor_twin.sweep.regime import DELTA, PAPER_POINT, RegimeResult, at_paper_point

PAPER_HEALTHY_M, PAPER_RUB_M = 1.20e-4, 3.20e-4


def _um(v: float, nd: int = 1) -> str:
    return "n/a" if v is None or not np.isfinite(v) else f"{v * 1e6:.{nd}f} µm"


@dataclass(frozen=True)
class PrintedSummary:
    """What the printed equations give, per paper case and scaling (``summary`` dicts)."""

    cases: dict  # (case id, scaling) -> run_case result
    cpu_s: float

    def s(self, cid: str, scaling: str = "printed") -> dict[str, Any] | None:
        r = self.cases.get((cid, scaling))
        return r["summary"] if r and r["status"] == "ok" and r["summary"] else None

    def status(self, cid: str, scaling: str = "printed") -> str:
        r = self.cases.get((cid, scaling))
        return "missing" if r is None else f"{r['status']} {r['message']}".strip()

    def one_x_change(self, scaling: str = "printed") -> float:
        a, b = self.s("k1", scaling), self.s("k3", scaling)
        if not a or not b or not a["X_1x"] > 0:
            return math.nan
        return (b["X_1x"] - a["X_1x"]) / a["X_1x"]


def printed_summary(results: list[dict[str, Any]]) -> PrintedSummary:
    return PrintedSummary(
        {(r["id"], r["scaling"]): r for r in results},
        float(sum(r.get("cpu_s", 0.0) for r in results)),
    )


def printed_text(ps: PrintedSummary, cid: str) -> str:
    """One cell for the claims table: what the printed equations give for claim ``cid``."""
    h, k1 = ps.s("k0"), ps.s("k1")
    if h is None or k1 is None:
        return f"n/a ({ps.status('k0')}; {ps.status('k1')})"
    if cid == "2":
        d = ps.cases[("k1", "printed")]["groups"]["Delta"]
        touch = "no contact" if k1["contact_fraction"] == 0 else "contact"
        return f"{ps.one_x_change() * 100:+.2f} % ({touch}: R ≤ {k1['R_peak']:.2f}, Δ = {d:.3g})"
    if cid == "2b":
        e1, e3 = ps.s("e1"), ps.s("e3")
        if not e1 or not e3:
            return "n/a"
        v = [e1["x_1x_gamma_m"], k1["x_1x_gamma_m"], e3["x_1x_gamma_m"]]
        trend = (
            "falls" if v[0] > v[1] > v[2] else "grows" if v[0] < v[1] < v[2] else "is not monotonic"
        )
        return (
            f"1x {trend} with e: {v[0] * 1e6:.2f} / {v[1] * 1e6:.2f} / {v[2] * 1e6:.2f} µm "
            "(x = X γ) at e = 0.047 / 0.05 / 0.06 mm"
        )
    if cid == "4a":
        return (
            f"{h['x_peak_gamma_m'] * 1e6:.2f} µm (X γ) or {h['x_peak_e_m'] * 1e6:.1f} µm (X e), "
            f"not 120 µm"
        )
    if cid in ("4b", "4c"):
        e1, e3 = ps.s("e1"), ps.s("e3")
        extra = (
            f"; e1/e3 {e1['x_peak_gamma_m'] * 1e6:.2f} / {e3['x_peak_gamma_m'] * 1e6:.2f} µm"
            if e1 and e3 and cid == "4c"
            else ""
        )
        return (
            f"{k1['x_peak_gamma_m'] * 1e6:.2f} µm (X γ) or {k1['x_peak_e_m'] * 1e6:.1f} µm (X e), "
            f"not 320 µm{extra}"
        )
    if cid == "5a":
        d = ps.cases[("k0", "printed")]["groups"]["Delta"]
        inside = "inside" if h["R_peak"] < d else "not inside"
        cf = k1["contact_fraction"]
        return (
            f"healthy ellipse {inside} the clearance (R ≤ {h['R_peak']:.2f}, Δ = {d:.3g}; axes "
            f"{h['ellipse_major']:.2f} × {h['ellipse_minor']:.2g}, both forcings cos τ); with "
            f"k_c = 1e10 N/m contact fraction {cf:.2f}, "
            + ("no petals" if cf == 0 else f"{k1['contacts_per_rev']:.2f} contacts per revolution")
        )
    if cid == "5c":
        same = abs(k1["half_over_1x"] - h["half_over_1x"]) <= 0.01 * max(h["half_over_1x"], 1e-12)
        return (
            f"0.5x / 1x {k1['half_over_1x']:.3f} with k_c = 1e10 vs {h['half_over_1x']:.3f} "
            f"healthy (contact fraction {k1['contact_fraction']:.2f}"
            + ("; no change" if same else "")
            + ")"
        )
    return "not evaluated (no defect / study not run with the printed equations)"


@dataclass(frozen=True)
class Where:
    """Per claim: where it holds in the regime maps, and at the paper's point."""

    region: str
    at_paper: str  # "holds" / "does not hold" / "n/a"


def where(reg: RegimeResult, cid: str) -> Where:
    if cid in ("1a", "1b"):
        return Where("not part of the regime study (kinematic; holds by construction)", "n/a")
    key = {"4c": "4b"}.get(cid, cid)
    vals = []
    for name in ("speed", "kc", "ecc"):
        s = reg.slice(name)
        if key in s.holds:
            v = at_paper_point(s.holds[key], s, reg.grid)
            if np.isfinite(v):
                vals.append(v)
    if cid == "4a":
        h = reg.healthy
        try:
            v = h.holds_4a[list(h.eccs_m).index(5e-5), list(h.speeds_hz).index(59.94)]
            vals = [v] if np.isfinite(v) else []
        except ValueError:
            vals = []
    at = "n/a" if not vals else ("holds" if max(vals) == 1 else "does not hold")
    return Where(reg.region(cid), at)


# ------------------------------------------------------------------ figures


def regime_figures(reg: RegimeResult, out: Path, dpi: int = 80) -> dict[str, str]:
    """Write the maps; returns {slice name: file name}."""
    from rotor_twin.plotting import save_figure
    from rotor_twin.plotting.maps import regime_figure

    files: dict[str, str] = {}
    d_um = [d * 1e6 for d in reg.grid.deltas_m]
    for s in reg.slices:
        M, H = s.metrics, s.holds
        mark = (PAPER_POINT[s.x_key] * s.x_scale, PAPER_POINT[DELTA] * 1e6)
        panels = [
            dict(z=M["healthy_over_delta"], title="healthy peak radius / δ (white: = 1)",
                 log_color=True, contour=1.0),
            dict(z=M["class"], title="contact class at k_c (grey none, orange partial, red full)",
                 kind="class"),
            dict(z=M["one_x_change"] * 100, title="1x change k_c → 3 k_c [%]", cmap="coolwarm_r",
                 fmt="{:.0f}"),
            dict(z=M["sub_rel"] * 100, title="max(0.5x, 1/3x) / 1x at k_c [%]", log_color=True),
        ]  # fmt: skip
        if s.name == "speed":
            panels.append(
                dict(
                    z=M["env_ratio"],
                    title="BPFI envelope line disk / bearing (rub + inner)",
                    log_color=True,
                    contour=0.01,
                )  # fmt: skip
            )
        claims = {"speed": ("2", "3b", "5a", "5a_petals", "5c", "5d"),
                  "kc": ("2", "5a", "5a_petals", "5c", "5d"),
                  "ecc": ("2", "2b", "5a_petals", "5b", "5c")}[s.name]  # fmt: skip
        for cid in claims:
            label = "petals (partial, ≥ 2 contacts/rev)" if cid == "5a_petals" else cid
            panels.append(dict(z=H[cid], title=f"claim {label} holds (green)", kind="holds"))
        fig = regime_figure(
            [v * s.x_scale for v in s.x_values], d_um, panels, s.x_label, x_log=s.x_log,
            mark=mark, title=f"Regime map {s.title} — ★ the paper's point",
        )  # fmt: skip
        name = f"regime_{s.name}.png"
        save_figure(fig, out / name, dpi=dpi)
        files[s.name] = name
    h = reg.healthy
    fig = regime_figure(
        list(h.speeds_hz),
        [e * 1e6 for e in h.eccs_m],
        [
            dict(
                z=h.x_peak_m * 1e6,
                title="healthy peak |x| [µm] (white: 120 µm)",
                log_color=True,
                contour=120.0,
                fmt="{:.0f}",
            ),
            dict(z=h.holds_4a, title="claim 4a holds (peak within 10 % of 120 µm)", kind="holds"),
        ],  # fmt: skip
        "speed [Hz]",
        mark=(59.94, 50.0),
        title="Healthy rotor: speed × e — ★ the paper's point",
    )
    for ax in fig.axes:
        if ax.get_ylabel().startswith("clearance"):
            ax.set_ylabel("eccentricity e [µm]", fontsize=8)
    save_figure(fig, out / "regime_healthy.png", dpi=dpi)
    files["healthy"] = "regime_healthy.png"
    return files


# ------------------------------------------------------------------ markdown


def render_section(
    reg: RegimeResult,
    ps: PrintedSummary,
    rows: list,
    figures: dict[str, str],
) -> list[str]:
    """The markdown lines of "Where the paper's claims hold"."""
    g = reg.grid
    L = [
        "## Where the paper's claims hold",
        "",
        "Two questions: *under which conditions do the paper's phenomena appear in this model*, "
        "and *what do the "
        "paper's equations as printed give*. The regime study sweeps three 2-D slices through "
        "the paper's operating "
        "point (★ on every map), each against the rub clearance δ "
        f"({', '.join(f'{d * 1e6:g}' for d in g.deltas_m)} µm): speed "
        f"({', '.join(f'{v:g}' for v in g.speeds_hz)} Hz, through the first critical speed) at e "
        "= 0.05 mm and "
        f"k_c = 1e10 N/m; k_c ({', '.join(f'{v:.0e}' for v in g.kc_bases)} N/m, each point also "
        "at 3 k_c, so "
        f"the runs span {g.kc_bases[0]:.0e}–{3 * g.kc_bases[-1]:.0e} N/m) at 59.94 Hz; e "
        f"({', '.join(f'{v * 1e3:g}' for v in g.eccs_m)} mm) at 59.94 Hz and k_c = 1e10 N/m; "
        "plus the healthy "
        "rotor over speed × e. Presets `rub` (and `rub_inner` for the BPFI transmission, speed "
        "slice) plus the "
        f"swept values, friction 0.1; {g.revs:g} recorded revolutions per run (at least "
        f"{g.min_duration_s:g} s) "
        f"after {g.settle_s:g} s of settling. {reg.n_runs} runs ({reg.n_failed} ran away or "
        "failed; marked × "
        f"on the maps), {reg.cpu_s:.0f} CPU-s in the workers, {reg.wall_s:.0f} s wall.",
        "",
        "Criteria, per point, as in the claims table: **2** 1x of the disk changes by −20 % ± 5 "
        "points from k_c "
        "to 3 k_c; **2b** 1x lower than at the previous e; **3a/3b** BPFI line disk/bearing < "
        "0.01 in the raw / "
        "envelope spectrum (rub + 2 mm inner race); **4a** healthy peak |x| within 10 % of 120 "
        "µm; **4b/4c** rub "
        "peak |x| within 10 % of 320 µm; **5a** partial rub with ≥ 2 contacts per revolution "
        "*and* the healthy "
        "orbit (same speed and e) inside δ — the map also shows the petals alone; **5b** contact "
        "fraction higher "
        "than at the previous e and full annular rub; **5c** non-synchronous share of the disk's "
        "x power > 3x "
        "healthy at k_c and 3 k_c; **5d** the 4x line grows by > 10 % from k_c to 3 k_c and "
        "stands above its "
        "neighbours (rub without the outer-race defect here).",
        "",
        "| # | claim | verdict at the paper's point (studies) | at the paper's point (regime "
        "grid) | "
        "where it holds (regime maps) | the printed equations give |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        w = where(reg, r.id)
        L.append(
            f"| {r.id} | {r.claim} | {r.reproduced} | {w.at_paper} | {w.region} | "
            f"{printed_text(ps, r.id)} |"
        )
    L += [""]
    for name, title in (("speed", "speed × δ"), ("kc", "k_c × δ"), ("ecc", "e × δ"),
                        ("healthy", "healthy, speed × e")):  # fmt: skip
        if name in figures:
            L += [f"![regime {title}]({figures[name]})", ""]
    L += _reading(reg)
    L += _printed_section(ps)
    return L


def _reading(reg: RegimeResult) -> list[str]:
    """Measured statements that follow from the maps (computed from them, not hand-written)."""
    ratio_all, petal_ratio, c2_ratio, c2_kc = [], [], [], []
    n_inside = contact_inside = 0
    for s in reg.slices:
        hr, cls = s.metrics["healthy_over_delta"], s.metrics["class"]
        ok = np.isfinite(hr) & np.isfinite(cls)
        n_inside += int(np.sum(ok & (hr < 1)))
        contact_inside += int(np.sum(ok & (hr < 1) & (cls > 0)))
        ratio_all += list(hr[ok])
        petal_ratio += list(hr[s.holds["5a_petals"] == 1])
        c2_ratio += list(hr[s.holds["2"] == 1])
        if s.name == "kc":
            jj, ii = np.nonzero(s.holds["2"] == 1)
            c2_kc += [s.x_values[i] for i in ii]
    text = (
        f"**Reading the maps.** Over the three slices the healthy orbit lies inside the clearance "
        f"at {n_inside} points; at {contact_inside} of them the rub run touches the stator. With "
        "the stator centred on the rotor's equilibrium and nothing but unbalance to drive it, an "
        "orbit that fits inside δ does not reach the stator, so the paper's sequence *ellipse "
        "inside the clearance → petals under rub at the same δ* (claim 5a as stated) needs a "
        "change of operating point in this model (preset `paper_regime_runup` changes the speed)."
    )
    if petal_ratio:
        text += (
            f" Petals (partial rub, ≥ 2 contacts per revolution) appear at {len(petal_ratio)} "
            f"points, where the free orbit is {min(petal_ratio):.2g}–{max(petal_ratio):.2g} "
            "clearances large."
        )
    if c2_ratio:
        text += (
            f" The −20 % 1x step (claim 2) holds at {len(c2_ratio)} points, with free orbits of "
            f"{min(c2_ratio):.2g}–{max(c2_ratio):.2g} clearances"
            + (
                f"; in the k_c slice at k_c = {min(c2_kc):.0e}–{max(c2_kc):.0e} N/m (the shaft "
                "stiffness is 2.5e7 N/m), not at 1e10 N/m"
                if c2_kc
                else ""
            )
            + "."
        )
    return [text, ""]


def _printed_section(ps: PrintedSummary) -> list[str]:
    from rotor_twin.sweep.printed import CHOICES

    L = [
        "### The paper's equations as printed",
        "",
        "`rotor_twin/sweep/printed.py` integrates the nondimensional system of eqs. 12–18 as "
        "printed — "
        "K = k/(m_b1 ω), K_bb = k_b γ/(m_b1 ω), the clearance written as “− γ” inside the "
        "nondimensional ball "
        "deflection, E cos τ in the y equation — with scipy `solve_ivp` (LSODA), from rest at "
        "the origin, and "
        "converts back with x = X γ (the scale of eq. 12; the text also names e as the length "
        "scale, so X e is "
        "given too). Choices the print leaves open: "
        + "; ".join(CHOICES)
        + ". The same code with the "
        "dimensionally consistent groups (K = k/(m ω²), K_b = k_b γ^0.5/(m ω²), clearance 1, E "
        "sin τ) is the "
        f"dimensional model in other units, a check of the reference itself. {ps.cpu_s:.0f} CPU-s.",
        "",
        "| case | scaling | K | K_bb | status | peak X | peak x = X γ | peak X e | 1x x = X γ | "
        "peak radius R (Δ = δ/γ) | contact fraction | 0.5x / 1x |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (cid, sc), r in sorted(ps.cases.items()):
        s = r["summary"] if r["status"] == "ok" else None
        gr = r["groups"]
        if not s:
            L.append(f"| {cid}: {r['label']} | {sc} | {gr['K']:.4g} | {gr['K_bb1']:.4g} | "
                     f"{r['status']} {r['message'][:60]} | | | | | | | |")  # fmt: skip
            continue
        L.append(
            f"| {cid}: {r['label']} | {sc} | {gr['K']:.4g} | {gr['K_bb1']:.4g} | ok | "
            f"{s['X_peak']:.3g} | "
            f"{_um(s['x_peak_gamma_m'], 2)} | {_um(s['x_peak_e_m'], 1)} | "
            f"{_um(s['x_1x_gamma_m'], 2)} | "
            f"{s['R_peak']:.3g} ({gr['Delta']:.3g}) | {s['contact_fraction']:.3f} | "
            f"{s['half_over_1x']:.3g} |"
        )
    h, k1 = ps.s("k0"), ps.s("k1")
    hc = ps.s("k0", "consistent")
    L.append("")
    if h and k1:
        ok120 = any(abs(h[k] / PAPER_HEALTHY_M - 1) < 0.1 for k in ("x_peak_gamma_m", "x_peak_e_m"))
        ok320 = any(abs(k1[k] / PAPER_RUB_M - 1) < 0.1 for k in ("x_peak_gamma_m", "x_peak_e_m"))
        chg = ps.one_x_change()
        cf = k1["contact_fraction"]
        petals = "no" if cf == 0 else f"contact fraction {cf:.2f}"
        gp, gc = ps.cases[("k0", "printed")]["groups"], ps.cases.get(("k0", "consistent"))
        stiff = gp["K"] / gc["groups"]["K"] if gc else float("nan")
        delta = gp["Delta"]
        why = (
            f" — with the printed K the shaft is {stiff:.0f} times (ω) stiffer than with the "
            "consistent scaling and the ball deflection keeps almost no clearance (X − γ with X "
            "~ 1), "
            f"so the disk's orbit (nondimensional radius {h['R_peak']:.2f}) stays inside "
            f"Δ = {delta:.3g} and the stator is never touched. What *does* match is the "
            "qualitative "
            "picture of Fig 7a: an ellipse inside the clearance — but nothing changes when k_c is "
            "switched on."
            if cf == 0 and h["R_peak"] < delta
            else f" (healthy radius {h['R_peak']:.2f}, Δ = {delta:.3g})."
        )
        L += [
            "**What matched and what did not.** "
            f"Healthy peak: {_um(h['x_peak_gamma_m'], 2)} (X γ) / {_um(h['x_peak_e_m'], 1)} (X "
            "e) — the paper's "
            f"120 µm is {'reproduced' if ok120 else 'not reproduced'}. Rub peak at k_c = 1e10 N/m: "
            f"{_um(k1['x_peak_gamma_m'], 2)} / {_um(k1['x_peak_e_m'], 1)} — 320 µm "
            f"{'reproduced' if ok320 else 'not reproduced'}. 1x change 1e10 → 3e10 N/m: "
            f"{chg * 100:+.2f} % — the "
            f"−20 % {'reproduced' if abs(chg + 0.2) <= 0.05 else 'not reproduced'}. Petal orbits: "
            + petals
            + why
            + " Whether the paper's numbers follow from its printed scaling: "
            + ("yes" if ok120 and ok320 and abs(chg + 0.2) <= 0.05 else "no")
            + ".",
            "",
        ]
    if hc:
        L += [
            f"The consistent scaling gives a healthy 1x of {_um(hc['x_1x_gamma_m'], 2)} (x = X "
            "γ), "
            "to compare with the dimensional simulator's healthy 1x at the paper's point (the "
            "free 1x orbit in claim 2's note); where they agree, the reference integrates the "
            "same model and the difference above is the printed scaling alone.",
            "",
        ]
    return L
