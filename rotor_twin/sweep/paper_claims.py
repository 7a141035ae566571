"""The paper's claims, measured: typed results (:class:`ClaimRow`, :class:`Section`,
:class:`ClaimsResult`) computed from the study digests by :class:`Claims`.

Verdicts are computed from the measured numbers with the criteria stated in each row's note;
nothing is tuned towards the paper's values. The markdown document is assembled by
:mod:`rotor_twin.sweep.paper_render`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


from rotor_twin.sweep.paper import KC, Settings
from rotor_twin.sweep.paper_claims_more import MoreClaims
from rotor_twin.sweep.paper_fmt import (
    PAPER_T3,
    _linear_transmissibility,
    _mean_std,
    _pct,
    _um,
)


@dataclass(frozen=True)
class ClaimRow:
    """One row of the claims table."""

    id: str
    claim: str
    paper: str
    ours: str
    reproduced: str  # "yes" / "partly" / "no" / "n/a"
    note: str

    def cells(self) -> list[str]:
        return [self.id, self.claim, self.paper, self.ours, self.reproduced, self.note]


@dataclass(frozen=True)
class Section:
    """A detail section: its ``###`` title and its markdown body lines."""

    title: str
    lines: tuple


@dataclass
class ClaimsResult:
    rows: list = field(default_factory=list)  # [ClaimRow]
    sections: list = field(default_factory=list)  # [Section]
    critical_hz: float = math.nan  # healthy run-up: speed of the largest 1x
    speed_120_hz: float = math.nan  # healthy run-up: where the 1x reaches 120 um

    def row(self, cid: str) -> ClaimRow | None:
        return next((r for r in self.rows if r.id == cid), None)


def _sections(lines: list[str]) -> list[Section]:
    out: list[Section] = []
    title, body = "", []
    for ln in lines:
        if ln.startswith("### "):
            if title or body:
                out.append(Section(title, tuple(body)))
            title, body = ln[4:], []
        else:
            body.append(ln)
    if title or body:
        out.append(Section(title, tuple(body)))
    return out


# ------------------------------------------------------------------ claims


class Claims(MoreClaims):
    """Builds the summary rows and the detail sections from the digests."""

    def __init__(self, studies_, digests, keys, params_of, divergence, st: Settings, runup=()):
        self.runup = [r for r in runup if r and r.get("status") == "ok"]
        self.studies = {s.id: s for s in studies_}
        self.d = digests
        self.keys = keys
        self.params_of = params_of
        self.div = divergence
        self.st = st
        self.rows: list[tuple] = []
        self.details: list[str] = []

    def m(self, study, label):
        r = self.d.get(self.keys[(study, label)])
        if r is None or r.get("status") != "ok":
            return None
        return r["metrics"]

    def err(self, study, label):
        r = self.d.get(self.keys[(study, label)])
        return "missing" if r is None else r.get("error", "")

    def case_labels(self, study):
        return [c.label for c in self.studies[study].cases]

    # -- 1: Table 3
    def table3(self):
        src = {
            "bpfo": ("rub_outer_vs_rub", "rub + outer race 2 mm"),
            "bpfi": ("rub_inner_vs_rub", "rub + inner race 2 mm"),
        }
        clean = {"bpfo": "outer race 2 mm, no rub", "bpfi": "inner race 2 mm, no rub"}
        lines = [
            "### Claim 1 — Table 3: defect lines in the left bearing's envelope spectrum",
            "",
            "Envelope spectrum of the left bearing's x acceleration (band chosen by the "
            "kurtogram, at least 4 x BPFI wide), "
            "one Hann segment over the whole record, so the bin spacing is Δf = 1/T; lines read "
            "with two-bin Hann "
            "interpolation (`peak_near`). Theory = kinematic BPFO/BPFI at the measured mean "
            "shaft speed. "
            "Compound-fault cases (rub + 2 mm defect), as in the paper; the defect-only runs in "
            "brackets.",
            "",
            "| line | paper theory [Hz] | paper numerical [Hz] | paper error | our theory [Hz] | "
            "ours (rub + defect) [Hz] | our error "
            "(interpolated) | our error of the nearest bin | line / background | [defect only: "
            "ours, error] |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        verdicts = {}
        for name in ("bpfo", "bpfi"):
            m = self.m(*src[name])
            mc = self.m("extra", clean[name])
            if m is None:
                verdicts[name] = None
                continue
            errs = []
            f0 = m[f"{name}_hz"]
            df = m["env_df_hz"]
            for k in range(4):
                th, nu = PAPER_T3[name][0][k], PAPER_T3[name][1][k]
                ln = m["table3"][name][k]
                ours_th = (k + 1) * f0
                e = (ln["f_hz"] - ours_th) / ours_th
                ebin = (round(ln["f_hz"] / df) * df - ours_th) / ours_th
                errs.append(abs(e))
                snr = ln["amp"] / ln["background"] if ln["background"] > 0 else math.nan
                clean_txt = ""
                if mc is not None:
                    lc = mc["table3"][name][k]
                    ec = (lc['f_hz'] - ours_th) / ours_th
                    clean_txt = f"{lc['f_hz']:.3f}, {ec * 1e6:+.2g} ppm"
                lab = name.upper() if k == 0 else f"{k + 1} x {name.upper()}"
                lines.append(
                    f"| {lab} | {th:.2f} | {nu:.2f} | {_pct((nu - th) / th, 3)} | {ours_th:.3f} "
                    f"| {ln['f_hz']:.4f} | "
                    f"{e * 1e6:+.2g} ppm | {_pct(ebin, 3)} | {snr:.0f} | {clean_txt} |"
                )
            verdicts[name] = (max(errs), f0, m)
        lines += [
            "",
            f"Resolution: Δf = {self._df():.3g} Hz (T = {self.st.duration_s:g} s); "
            "interpolated frequencies are good to a small fraction of a bin for a line well "
            "above the background. "
            "The paper's numerical lines sit 0.07–0.11 % *above* its theory at every harmonic; a "
            "model with the "
            "kinematic cage speed (pure rolling, no slip, as in model.md) puts the lines exactly "
            "on the kinematic "
            "frequencies, so our agreement is set by the spectral resolution, not by the "
            "integrator.",
            "",
        ]
        self.details += lines
        for name, title, paper in (
            ("bpfo", "outer race", "185.10 / 370.21 / 555.31 / 740.22 Hz, error < 0.12 %"),
            ("bpfi", "inner race", "294.99 / 589.80 / 884.79 / 1179.60 Hz, error < 0.12 %"),
        ):
            v = verdicts.get(name)
            rid = "1a" if name == "bpfo" else "1b"
            if v is None:
                self.rows.append(
                    (
                        rid,
                        f"Table 3 {title} lines",
                        paper,
                        "n/a (run failed)",
                        "n/a",
                        self.err(*src[name]),
                    )
                )
                continue
            e, f0, m = v
            lines_ = " / ".join(f"{ln['f_hz']:.2f}" for ln in m["table3"][name])
            ok = e < 0.0012
            self.rows.append(
                (
                    rid,
                    f"Table 3 {title} lines (harmonics 1-4)",
                    paper,
                    f"{lines_} Hz (theory {f0:.2f} x k); max error {e * 100:.4f} % "
                    f"({e * 1e6:.2g} ppm) at Δf = {self._df():.3g} Hz",
                    "yes" if ok else "no",
                    "lines are on the kinematic frequencies by construction (no ball slip); the "
                    "paper's systematic "
                    "+0.1 % offset is not reproduced, and should not be"
                    if ok
                    else "a line was not found within tolerance: see Table 3 detail",
                )
            )

    def _df(self):
        return 1.0 / self.st.duration_s

    # -- 2: 1x vs k_c and e
    def one_x(self):
        lines = [
            "### Claim 2 — 1x amplitude of the disk (x) versus k_c and versus e",
            "",
            "Order amplitude of the disk's x displacement about the stator centre (angular "
            "resampling over the whole "
            f"record); ± is the standard deviation over {self.st.n_windows} consecutive windows "
            "(the rub response is "
            "chaotic, so this spread is the statistical uncertainty).",
            "",
            "| study | case | 1x [µm] | ± [µm] | vs first rub case | 0.5x [µm] | 1/3x [µm] | 2x "
            "[µm] | 3x [µm] | contact fraction |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        res = {}
        for sid in ("rub_kc", "rub_inner_kc", "rub_outer_kc", "rub_ecc"):
            ref = None
            for lab in self.case_labels(sid):
                m = self.m(sid, lab)
                if m is None:
                    lines.append(
                        f"| {sid} | {lab} | failed: {self.err(sid, lab)[:80]} | | | | | | | |"
                    )
                    continue
                a1 = m["disk_x_orders"][1.0]
                mu, sd = _mean_std(m["disk_x_1x_windows"])
                rub_on = (
                    self.params_of[self.keys[(sid, lab)]]["rub.enabled"]
                    and self.params_of[self.keys[(sid, lab)]][KC] > 0
                )
                if ref is None and rub_on:
                    ref = a1
                rel = (a1 - ref) / ref if (ref and rub_on) else math.nan
                o = m["disk_x_orders"]
                lines.append(
                    f"| {sid} | {lab} | {a1 * 1e6:.3f} | {sd * 1e6:.3f} | {_pct(rel, 1)} | "
                    f"{o[0.5] * 1e6:.4f} | "
                    f"{o[1 / 3] * 1e6:.4f} | {o[2.0] * 1e6:.3f} | {o[3.0] * 1e6:.3f} | "
                    f"{m['contact_fraction']:.3f} |"
                )
                res[(sid, lab)] = (a1, sd)
        self.details += lines + [""]
        # summary rows
        k1, k3 = (
            res.get(("rub_kc", "k1: k_c = 1e10 N/m")),
            res.get(("rub_kc", "k3: k_c = 3e10 N/m")),
        )
        if k1 and k3:
            red = (k3[0] - k1[0]) / k1[0]
            unc = math.hypot(k1[1], k3[1]) / k1[0]
            m1 = self.m("rub_kc", "k1: k_c = 1e10 N/m")
            pen = (
                m1["disk_peak_radius_m"]
                - self.params_of[self.keys[("rub_kc", "k1: k_c = 1e10 N/m")]]["rub.clearance_m"]
            )
            others = []
            for sid, a, b in (
                ("rub_inner_kc", "k_c1 = 1e10 N/m", "k_c3 = 3e10 N/m"),
                ("rub_outer_kc", "k_c1 = 1e10 N/m", "k_c3 = 3e10 N/m"),
            ):
                if res.get((sid, a)) and res.get((sid, b)):
                    others.append(
                        f"{sid}: "
                        f"{_pct((res[(sid, b)][0] - res[(sid, a)][0]) / res[(sid, a)][0], 1)}"
                    )
            ok = abs(red - (-0.20)) <= max(0.05, 2 * unc)
            self.rows.append(
                (
                    "2",
                    "1x amplitude of the disk falls by 20.0 % from k_c = 1e10 to 3e10 N/m",
                    "−20.0 %",
                    f"{_pct(red, 2)} ± {unc * 100:.2f} % (1x {k1[0] * 1e6:.3f} → "
                    f"{k3[0] * 1e6:.3f} µm); " + "; ".join(others),
                    "yes" if ok else "no",
                    ""
                    if ok
                    else f"the free 1x orbit ({_um(self._healthy_1x())}) is larger than the "
                    "clearance δ = 9.5 µm, so the stator "
                    "clamps the orbit at about δ for any k_c ≥ 1e10 N/m; the peak penetration "
                    f"is only {_um(pen, 2)} at "
                    "k_c = 1e10, and tripling k_c changes the 1x by a fraction of that. A −20 % "
                    "change needs a free orbit "
                    "many clearances large (the paper's 320 µm peaks), which these parameters do "
                    "not produce",
                )
            )
        e1, e2, e3 = (
            res.get(("rub_ecc", lab))
            for lab in ("e1: e = 0.047 mm", "e2: e = 0.05 mm", "e3: e = 0.06 mm")
        )
        if e1 and e2 and e3:
            dec = e1[0] > e2[0] > e3[0]
            self.rows.append(
                (
                    "2b",
                    "1x amplitude of the disk decreases as e grows (Fig 11)",
                    "decreasing (no numbers given)",
                    f"{e1[0] * 1e6:.3f} / {e2[0] * 1e6:.3f} / {e3[0] * 1e6:.3f} µm at e = 0.047 "
                    "/ 0.05 / 0.06 mm",
                    "yes" if dec else "no",
                    ""
                    if dec
                    else "the unbalance force m e Ω² grows with e and the 1x grows with it; the "
                    "contact "
                    "lengthens (contact fraction rises) but does not remove the synchronous "
                    "response",
                )
            )

    def _healthy_1x(self):
        m = self.m("rub_ecc", "e0: no rub, e = 0.05 mm")
        return m["disk_x_orders"][1.0] if m else math.nan

    # -- 3: transmission bearing -> disk
    def transmission(self):
        lines = [
            "### Claim 3 — BPFI line at the disk relative to the left bearing",
            "",
            "Left-bearing and disk x accelerations. *Raw*: amplitude spectrum (one Hann block, "
            "whole record), line at BPFI. "
            "*Envelope*: envelope (not squared, so the unit stays m/s²) in the band the "
            "kurtogram picks at the bearing, "
            "applied to both channels; line at BPFI. Ratio = disk / bearing; *relative* = the "
            "same with each line divided "
            "by its channel's RMS (relative intensity). SNR = disk line / median of the disk's "
            "envelope spectrum within "
            "±50 % of BPFI (≈1 means the disk shows no line). Linear estimate of the shaft's "
            "transmissibility at BPFI: "
            f"|k / (2k − m_r ω² + i c_r ω)| = {self._lin_T():.2f}.",
            "",
            "| case | raw bearing [m/s²] | raw disk [m/s²] | raw ratio | raw relative | env "
            "bearing [m/s²] | env disk [m/s²] | "
            "env ratio | env relative | disk env SNR |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        cases = (
            [("extra", "inner race 2 mm, no rub")]
            + [("rub_inner_vs_rub", "rub + inner race 2 mm")]
            + [("rub_inner_width", lab) for lab in self.case_labels("rub_inner_width")]
            + [("rub_inner_kc", lab) for lab in self.case_labels("rub_inner_kc")[1:]]
        )
        got = {}
        for sid, lab in cases:
            m = self.m(sid, lab)
            if m is None:
                lines.append(f"| {lab} | failed | | | | | | | | |")
                continue
            t = m["transmission"]["bpfi"]
            rb, rd, eb, ed = (
                t[k]["amp"] for k in ("raw_bearing", "raw_disk", "env_bearing", "env_disk")
            )
            rr = rd / rb
            er = ed / eb
            rrel = (rd / m["disk_ax_rms"]) / (rb / m["bearing_left_ax_rms"])
            erel = (ed / m["disk_ax_rms"]) / (eb / m["bearing_left_ax_rms"])
            snr = ed / t["env_disk"]["background"] if t["env_disk"]["background"] > 0 else math.nan
            name = lab if sid != "rub_inner_width" else f"rub + inner race, {lab}"
            if sid == "rub_inner_kc":
                name = f"rub + inner race 2 mm, {lab}"
            lines.append(
                f"| {name} | {rb:.3g} | {rd:.3g} | {rr:.3g} | {rrel:.3g} | {eb:.3g} | {ed:.3g} | "
                f"{er:.3g} | {erel:.3g} | {snr:.3g} |"
            )
            got[(sid, lab)] = (rr, er, rrel, erel, snr)
        self.details += lines + [""]
        c = got.get(("rub_inner_vs_rub", "rub + inner race 2 mm"))
        c0 = got.get(("extra", "inner race 2 mm, no rub"))
        c3 = got.get(("rub_inner_width", "L_di1 = 3 mm"))
        if c and c0:
            w3 = f"; 3 mm + rub: {c3[0]:.3g}" if c3 else ""
            ok_raw = c[0] < 0.01
            self.rows.append(
                (
                    "3a",
                    "BPFI line loses > 99 % on the way from the bearing to the disk — raw spectrum",
                    "disk/bearing < 0.01",
                    f"disk/bearing {c[0]:.3g} (rub + 2 mm){w3}; {c0[0]:.3g} without rub",
                    "yes" if ok_raw else "no",
                    ""
                    if ok_raw
                    else f"the shaft passes a {self._bpfi():.0f} Hz line almost unattenuated "
                    "(linear "
                    f"transmissibility {self._lin_T():.2f}: the disk–shaft mode sits below "
                    "BPFI); with rub the disk's own "
                    "impacts add broadband content at BPFI too",
                )
            )
            ok_env = c[1] < 0.01
            ok_env0 = c0[1] < 0.01
            w3e = f"; 3 mm + rub: {c3[1]:.3g}" if c3 else ""
            self.rows.append(
                (
                    "3b",
                    "BPFI line loses > 99 % on the way from the bearing to the disk — envelope "
                    "spectrum",
                    "disk/bearing < 0.01",
                    f"disk/bearing {c[1]:.3g} (rub + 2 mm){w3e}; {c0[1]:.3g} without rub",
                    "yes" if ok_env else ("partly" if ok_env0 else "no"),
                    ""
                    if ok_env
                    else (
                        "without rub the kHz impact content of the defect is filtered by the "
                        "shaft–disk "
                        "(transmissibility ~ k/(m_r ω²) ≪ 1 at kHz), so the envelope line "
                        "vanishes at the disk (>99 % "
                        "loss, as claimed); with rub the disk's own kHz impact content is "
                        "modulated by the bearing's "
                        "defect-driven motion and carries a BPFI line of its own (disk envelope "
                        "SNR "
                        f"{c[4]:.3g})"
                        if ok_env0
                        else "see the transmission table"
                    ),
                )
            )

    def _lin_T(self):
        p = self.params_of[self.keys[("rub_inner_vs_rub", "rub + inner race 2 mm")]]
        return _linear_transmissibility(p, self._bpfi())

    def _bpfi(self):
        m = self.m("rub_inner_vs_rub", "rub + inner race 2 mm") or self.m(
            "extra", "inner race 2 mm, no rub"
        )
        return m["bpfi_hz"] if m else 294.63

    # -- 4: peaks
    def build(self) -> ClaimsResult:
        self._runup_stats()
        self.table3()
        self.one_x()
        self.transmission()
        self.runup_section()
        self.peaks()
        self.qualitative()
        self.chaos()
        return ClaimsResult(
            [ClaimRow(*r) for r in self.rows],
            _sections(self.details),
            self.critical_hz,
            self.speed_120,
        )
