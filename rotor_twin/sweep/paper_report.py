"""Run the paper's studies and write ``REPORT.md`` with figures, the claims table and details.

Verdicts are computed from the measured numbers with the criteria printed next to them;
nothing is tuned towards the paper's values. The rub response is chaotic, so the report
compares statistics (order amplitudes with their spread over windows, spectra, contact
statistics), never waveforms.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

from rotor_twin.sweep.paper import (
    ECC,
    EXTRA_CASES,
    KC,
    Settings,
    digest_task,
    divergence_task,
    studies,
)
from rotor_twin.sweep.runner import local_cores, local_pool, run_tasks

PAPER_T3 = {  # Table 3 of the paper: theory, numerical (Hz), harmonics 1..4
    "bpfo": ([184.90, 369.79, 554.68, 739.58], [185.10, 370.21, 555.31, 740.22]),
    "bpfi": ([294.64, 589.27, 883.91, 1178.54], [294.99, 589.80, 884.79, 1179.60]),
}
PAPER_PEAKS = {"healthy": 0.000120, "k1": 0.000320, "e1": 0.000328, "e2": 0.000335, "e3": 0.000343}
DISK_PANELS = ("time", "zoom", "phase", "poincare", "orbit", "spectrum")
BEARING_PANELS = ("time", "zoom", "phase", "poincare", "orbit", "spectrum", "envelope")


# ------------------------------------------------------------------ formatting helpers


def _um(v, nd=3):
    return "n/a" if v is None or not np.isfinite(v) else f"{v * 1e6:.{nd}f} µm"


def _pct(v, nd=2):
    return "n/a" if v is None or not np.isfinite(v) else f"{v * 100:+.{nd}f} %"


def _g(v, nd=3):
    return "n/a" if v is None or not np.isfinite(v) else f"{v:.{nd}g}"


def _mean_std(vals):
    v = np.asarray([x for x in vals if np.isfinite(x)], dtype=float)
    if v.size == 0:
        return math.nan, math.nan
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0


def _git_commit(root: Path) -> str:
    try:
        h = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
        return (h or "unknown") + (" (+ uncommitted changes)" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _linear_transmissibility(params, f_hz):
    """|X_disk / X_bearing| of the disk equation driven by one bearing's motion at f_hz (linear)."""
    k, m, c = (
        params["shaft.stiffness_n_per_m"],
        params["disk.mass_kg"],
        params["disk.damping_n_s_per_m"],
    )
    w = 2 * math.pi * f_hz
    return abs(k / complex(2 * k - m * w * w, c * w))


# ------------------------------------------------------------------ running


def _render_task(task):
    from rotor_twin.plotting import comparison_figure, save_figure

    fig = comparison_figure(task["cases"], panels=task["panels"], title=task["title"])
    save_figure(fig, task["path"], dpi=task["dpi"])
    return str(task["path"])


def run_studies(st: Settings, jobs=None, progress=None, executor=None):
    """Simulate every distinct case once, plus the chaos check and a healthy run-up.

    Returns (study list, {params_json: digest}, {(study, label): params_json}, {params_json: Params},
    divergence result, run-up rows).
    """
    from rotor_twin.physics.params import load_preset
    from rotor_twin.sweep.paper import Case
    from rotor_twin.sweep.worker import make_task

    all_studies = studies()
    keys: dict = {}
    params_of: dict[str, Any] = {}
    for s in all_studies:
        for c in s.cases:
            p = c.params(st.common)
            keys[(s.id, c.label)] = p.to_json()
            params_of[p.to_json()] = p
    for c in EXTRA_CASES:
        p = c.params(st.common)
        keys[("extra", c.label)] = p.to_json()
        params_of[p.to_json()] = p
    uniq = list(dict.fromkeys(keys.values()))
    tasks = [{"fn": "digest", "key": k, "params_json": k, "settings": st} for k in uniq]
    rub = Case("rub", "rub").params(st.common)
    tasks.append(
        {
            "fn": "divergence",
            "key": "divergence",
            "params_json": rub.to_json(),
            "settings": st,
            "rel": 1e-9,
        }
    )
    healthy = load_preset("healthy").with_updates(dict(st.common))
    for i, f in enumerate(st.runup_speeds_hz):
        tasks.append(
            {
                "fn": "features",
                **make_task(
                    i,
                    healthy.with_updates({"speed_hz": float(f)}),
                    {"speed_hz": float(f)},
                    duration_s=st.runup_duration_s,
                    settle_s=st.runup_settle_s,
                ),
            }
        )
    # longest first: the pool then finishes evenly
    order = sorted(
        range(len(tasks)), key=lambda i: 0 if tasks[i]["fn"] == "features" else 1, reverse=True
    )
    res = run_tasks(
        _dispatch,
        [tasks[i] for i in order],
        jobs=jobs,
        progress=progress,
        desc="paper studies",
        executor=executor,
    )
    results = [None] * len(tasks)
    for j, i in enumerate(order):
        results[i] = res[j]
    n = len(uniq)
    digests = {r["key"]: r for r in results[:n]}
    return all_studies, digests, keys, params_of, results[n], results[n + 1 :]


def _dispatch(task):
    from rotor_twin.sweep.worker import simulate_features

    task = dict(task)
    fn = task.pop("fn")
    if fn == "digest":
        return digest_task(task)
    if fn == "divergence":
        return divergence_task(task)
    if fn == "regime":
        from rotor_twin.sweep.regime import regime_task

        return regime_task(task)
    if fn == "printed":
        from rotor_twin.sweep.printed import run_case

        return run_case(task)
    return simulate_features(task)


# ------------------------------------------------------------------ claims


class Claims:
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
            "Envelope spectrum of the left bearing's x acceleration (band chosen by the kurtogram, at least 4 x BPFI wide), "
            "one Hann segment over the whole record, so the bin spacing is Δf = 1/T; lines read with two-bin Hann "
            "interpolation (`peak_near`). Theory = kinematic BPFO/BPFI at the measured mean shaft speed. "
            "Compound-fault cases (rub + 2 mm defect), as in the paper; the defect-only runs in brackets.",
            "",
            "| line | paper theory [Hz] | paper numerical [Hz] | paper error | our theory [Hz] | ours (rub + defect) [Hz] | our error "
            "(interpolated) | our error of the nearest bin | line / background | [defect only: ours, error] |",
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
                    f"| {lab} | {th:.2f} | {nu:.2f} | {_pct((nu - th) / th, 3)} | {ours_th:.3f} | {ln['f_hz']:.4f} | "
                    f"{e * 1e6:+.2g} ppm | {_pct(ebin, 3)} | {snr:.0f} | {clean_txt} |"
                )
            verdicts[name] = (max(errs), f0, m)
        lines += [
            "",
            f"Resolution: Δf = {self._df():.3g} Hz (T = {self.st.duration_s:g} s); "
            f"interpolated frequencies are good to a small fraction of a bin for a line well above the background. "
            "The paper's numerical lines sit 0.07–0.11 % *above* its theory at every harmonic; a model with the "
            "kinematic cage speed (pure rolling, no slip, as in model.md) puts the lines exactly on the kinematic "
            "frequencies, so our agreement is set by the spectral resolution, not by the integrator.",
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
                    f"{lines_} Hz (theory {f0:.2f} x k); max error {e * 100:.4f} % ({e * 1e6:.2g} ppm) at Δf = {self._df():.3g} Hz",
                    "yes" if ok else "no",
                    "lines are on the kinematic frequencies by construction (no ball slip); the paper's systematic "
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
            f"Order amplitude of the disk's x displacement about the stator centre (angular resampling over the whole "
            f"record); ± is the standard deviation over {self.st.n_windows} consecutive windows (the rub response is "
            "chaotic, so this spread is the statistical uncertainty).",
            "",
            "| study | case | 1x [µm] | ± [µm] | vs first rub case | 0.5x [µm] | 1/3x [µm] | 2x [µm] | 3x [µm] | contact fraction |",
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
                    f"| {sid} | {lab} | {a1 * 1e6:.3f} | {sd * 1e6:.3f} | {_pct(rel, 1)} | {o[0.5] * 1e6:.4f} | "
                    f"{o[1 / 3] * 1e6:.4f} | {o[2.0] * 1e6:.3f} | {o[3.0] * 1e6:.3f} | {m['contact_fraction']:.3f} |"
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
                        f"{sid}: {_pct((res[(sid, b)][0] - res[(sid, a)][0]) / res[(sid, a)][0], 1)}"
                    )
            ok = abs(red - (-0.20)) <= max(0.05, 2 * unc)
            self.rows.append(
                (
                    "2",
                    "1x amplitude of the disk falls by 20.0 % from k_c = 1e10 to 3e10 N/m",
                    "−20.0 %",
                    f"{_pct(red, 2)} ± {unc * 100:.2f} % (1x {k1[0] * 1e6:.3f} → {k3[0] * 1e6:.3f} µm); "
                    + "; ".join(others),
                    "yes" if ok else "no",
                    ""
                    if ok
                    else f"the free 1x orbit ({_um(self._healthy_1x())}) is larger than the clearance δ = 9.5 µm, so the stator "
                    f"clamps the orbit at about δ for any k_c ≥ 1e10 N/m; the peak penetration is only {_um(pen, 2)} at "
                    "k_c = 1e10, and tripling k_c changes the 1x by a fraction of that. A −20 % change needs a free orbit "
                    "many clearances large (the paper's 320 µm peaks), which these parameters do not produce",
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
                    f"{e1[0] * 1e6:.3f} / {e2[0] * 1e6:.3f} / {e3[0] * 1e6:.3f} µm at e = 0.047 / 0.05 / 0.06 mm",
                    "yes" if dec else "no",
                    ""
                    if dec
                    else "the unbalance force m e Ω² grows with e and the 1x grows with it; the contact "
                    "lengthens (contact fraction rises) but does not remove the synchronous response",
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
            "Left-bearing and disk x accelerations. *Raw*: amplitude spectrum (one Hann block, whole record), line at BPFI. "
            "*Envelope*: envelope (not squared, so the unit stays m/s²) in the band the kurtogram picks at the bearing, "
            "applied to both channels; line at BPFI. Ratio = disk / bearing; *relative* = the same with each line divided "
            "by its channel's RMS (relative intensity). SNR = disk line / median of the disk's envelope spectrum within "
            "±50 % of BPFI (≈1 means the disk shows no line). Linear estimate of the shaft's transmissibility at BPFI: "
            f"|k / (2k − m_r ω² + i c_r ω)| = {self._lin_T():.2f}.",
            "",
            "| case | raw bearing [m/s²] | raw disk [m/s²] | raw ratio | raw relative | env bearing [m/s²] | env disk [m/s²] | "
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
                f"| {name} | {rb:.3g} | {rd:.3g} | {rr:.3g} | {rrel:.3g} | {eb:.3g} | {ed:.3g} | {er:.3g} | {erel:.3g} | {snr:.3g} |"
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
                    else f"the shaft passes a {self._bpfi():.0f} Hz line almost unattenuated (linear "
                    f"transmissibility {self._lin_T():.2f}: the disk–shaft mode sits below BPFI); with rub the disk's own "
                    "impacts add broadband content at BPFI too",
                )
            )
            ok_env = c[1] < 0.01
            ok_env0 = c0[1] < 0.01
            w3e = f"; 3 mm + rub: {c3[1]:.3g}" if c3 else ""
            self.rows.append(
                (
                    "3b",
                    "BPFI line loses > 99 % on the way from the bearing to the disk — envelope spectrum",
                    "disk/bearing < 0.01",
                    f"disk/bearing {c[1]:.3g} (rub + 2 mm){w3e}; {c0[1]:.3g} without rub",
                    "yes" if ok_env else ("partly" if ok_env0 else "no"),
                    ""
                    if ok_env
                    else (
                        "without rub the kHz impact content of the defect is filtered by the shaft–disk "
                        "(transmissibility ~ k/(m_r ω²) ≪ 1 at kHz), so the envelope line vanishes at the disk (>99 % "
                        "loss, as claimed); with rub the disk's own kHz impact content is modulated by the bearing's "
                        "defect-driven motion and carries a BPFI line of its own (disk envelope SNR "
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
    def peaks(self):
        items = [
            ("4a", "healthy disk peak", "healthy", ("rub_ecc", "e0: no rub, e = 0.05 mm")),
            ("4b", "disk peak with rub (k_1 = 1e10 N/m)", "k1", ("rub_kc", "k1: k_c = 1e10 N/m")),
        ]
        lines = [
            "### Claim 4 — peak displacement of the disk (x)",
            "",
            "Largest |x − x_stator| over the recorded time (the paper's Y values of Figs 6 and 9), and the largest radius "
            "from the stator centre.",
            "",
            "| case | paper [m] | ours max abs(x) [m] | ours peak radius [m] | ratio ours/paper |",
            "|---|---|---|---|---|",
        ]
        vals = {}
        for key, (sid, lab) in [
            ("healthy", ("rub_ecc", "e0: no rub, e = 0.05 mm")),
            ("k1", ("rub_kc", "k1: k_c = 1e10 N/m")),
            ("e1", ("rub_ecc", "e1: e = 0.047 mm")),
            ("e2", ("rub_ecc", "e2: e = 0.05 mm")),
            ("e3", ("rub_ecc", "e3: e = 0.06 mm")),
        ]:
            m = self.m(sid, lab)
            if m is None:
                lines.append(f"| {lab} | {PAPER_PEAKS[key]:.6f} | failed | | |")
                continue
            vals[key] = m["disk_x_peak_m"]
            lines.append(
                f"| {sid}: {lab} | {PAPER_PEAKS[key]:.6f} | {m['disk_x_peak_m']:.7f} | {m['disk_peak_radius_m']:.7f} | "
                f"{m['disk_x_peak_m'] / PAPER_PEAKS[key]:.3f} |"
            )
        self.details += lines + [""]
        p = self.params_of[self.keys[("rub_kc", "k1: k_c = 1e10 N/m")]]
        w = 2 * math.pi * p["speed_hz"]
        f_unb = p["disk.mass_kg"] * p[ECC] * w * w
        need = p[KC] * (PAPER_PEAKS["k1"] - p["rub.clearance_m"])
        why = (
            f"at 59.94 Hz the rotor runs well below its first critical speed (≈ {self.critical_hz:.0f} Hz in our run-up), so the "
            f"healthy 1x orbit is about {_um(self._healthy_1x(), 1)} (x); 120 µm would need ≈ {self.speed_120:.0f} Hz. With rub, 320 µm at k_c = 1e10 N/m "
            f"would need a stator force of ~{need:.2g} N against an unbalance force of {f_unb:.0f} N; the clearance "
            "(9.5 µm) bounds our orbit. The paper's numbers are not consistent with its stated parameters (its Fig 7a "
            "k_0 orbit is said not to reach the 9.5 µm boundary while peaking at 120 µm); likely its nondimensional "
            "scaling (the dimensionally wrong K = k/(m_b1 ω) of eq. 12) or a different unit"
        )
        for rid, text, key, _ in items:
            if key in vals:
                ok = abs(vals[key] / PAPER_PEAKS[key] - 1) < 0.1
                self.rows.append(
                    (
                        rid,
                        text,
                        f"{PAPER_PEAKS[key]:.6f} m",
                        f"{vals[key]:.7f} m",
                        "yes" if ok else "no",
                        "" if ok else why,
                    )
                )
        if all(k in vals for k in ("e1", "e2", "e3")):
            ok = all(abs(vals[k] / PAPER_PEAKS[k] - 1) < 0.1 for k in ("e1", "e2", "e3"))
            trend = vals["e1"] < vals["e2"] < vals["e3"]
            self.rows.append(
                (
                    "4c",
                    "disk peaks with rub at e = 0.047 / 0.05 / 0.06 mm",
                    "0.000328 / 0.000335 / 0.000343 m",
                    " / ".join(f"{vals[k]:.7f}" for k in ("e1", "e2", "e3"))
                    + f" m (increasing: {'yes' if trend else 'no'})",
                    "yes" if ok else "no",
                    ""
                    if ok
                    else "as 4b: the clearance bounds the orbit; peaks stay at δ plus a fraction of a µm of penetration",
                )
            )

    # -- 5: qualitative
    def qualitative(self):
        h = self.m("rub_ecc", "e0: no rub, e = 0.05 mm")
        k1 = self.m("rub_kc", "k1: k_c = 1e10 N/m")
        if h is None or k1 is None:
            return
        f = k1["features"]
        ns_h = h["disk_x_nonsync_fraction"]
        petals = (
            f["rub_class"] == "partial"
            and np.isfinite(f["contact_arcs_per_rev"])
            and f["contact_arcs_per_rev"] >= 2
        )
        delta = self.params_of[self.keys[("rub_kc", "k1: k_c = 1e10 N/m")]]["rub.clearance_m"]
        inside = (
            h["disk_peak_radius_m"] < delta
        )  # the paper's Fig 7a: the healthy ellipse stays inside the clearance
        verdict = "yes" if (petals and inside) else ("partly" if petals else "no")
        self.rows.append(
            (
                "5a",
                "rub makes the orbit flower-shaped (ellipse → petals)",
                "flower-shaped orbit (Fig 7b)",
                f"rub class {f['rub_class']}, {f['contact_arcs_per_rev']:.2f} contact arcs per revolution, contact "
                f"fraction {k1['contact_fraction']:.3f}; healthy orbit peak radius {_um(h['disk_peak_radius_m'], 1)} "
                f"vs δ = {delta * 1e6:.1f} µm",
                verdict,
                "criterion: partial rub with ≥ 2 separate contacts per revolution (one petal tip each), starting from a "
                "healthy orbit inside the clearance. "
                + (
                    ""
                    if verdict == "yes"
                    else "The rub orbit does touch the stator several times per revolution, but our healthy orbit already "
                    "exceeds the clearance (the paper's Fig 7a ellipse does not), so the rub orbit is the clearance "
                    "circle with inward loops between impacts rather than petals grown out of a small ellipse"
                    if petals
                    else "fewer than 2 contacts per revolution"
                ),
            )
        )
        cf = [
            self.m("rub_ecc", lab)
            for lab in ("e1: e = 0.047 mm", "e2: e = 0.05 mm", "e3: e = 0.06 mm")
        ]
        if all(cf):
            c = [m["contact_fraction"] for m in cf]
            arcs = [m["features"]["contact_arcs_per_rev"] for m in cf]
            cls = [m["features"]["rub_class"] for m in cf]
            fuller = c[0] < c[1] < c[2]
            full = cls[2] == "full_annular"
            self.rows.append(
                (
                    "5b",
                    "the orbit gets fuller as e grows, towards full annular rub",
                    "fuller orbit, towards full annular rub (Fig 10)",
                    f"contact fraction {c[0]:.3f} / {c[1]:.3f} / {c[2]:.3f}, contact arcs per rev "
                    f"{arcs[0]:.1f} / {arcs[1]:.1f} / {arcs[2]:.1f}, class {cls[2]} at e = 0.06 mm",
                    "yes" if (fuller and full) else ("partly" if fuller else "no"),
                    ""
                    if (fuller and full)
                    else (
                        "contact grows with e, but no full annular rub within e ≤ 0.06 mm"
                        if fuller
                        else "contact fraction does not grow monotonically with e"
                    ),
                )
            )
        sub = [self.m("rub_kc", lab) for lab in self.case_labels("rub_kc")[1:]]
        if all(sub):
            half = [m["disk_x_orders"][0.5] for m in sub]
            third = [m["disk_x_orders"][1 / 3] for m in sub]
            ns = [m["disk_x_nonsync_fraction"] for m in sub]
            rel = max(half + third) / k1["disk_x_orders"][1.0]
            appear = min(ns) > 3 * ns_h
            self.rows.append(
                (
                    "5c",
                    "rub brings sidebands and sub-harmonics into the disk spectrum",
                    "sidebands and sub-harmonics appear (Fig 8)",
                    f"non-synchronous share of the x power {ns_h * 100:.2f} % healthy → {', '.join(f'{v * 100:.2f}' for v in ns)} % "
                    f"at k_c = 1/2/3e10; 0.5x {', '.join(f'{v * 1e9:.2g}' for v in half)} nm, 1/3x "
                    f"{', '.join(f'{v * 1e9:.2g}' for v in third)} nm (healthy 0.5x {h['disk_x_orders'][0.5] * 1e9:.2g}, "
                    f"1/3x {h['disk_x_orders'][1 / 3] * 1e9:.2g} nm)",
                    "yes" if appear else "no",
                    (
                        f"criterion: non-synchronous share (sidebands, sub-harmonics, broadband) > 3x healthy at every "
                        f"k_c. They appear but stay weak (largest sub-harmonic {rel * 100:.2f} % of 1x)"
                    )
                    if appear
                    else "criterion: non-synchronous share (sidebands, sub-harmonics, broadband) > 3x healthy at every k_c",
                )
            )
        oc = [self.m("rub_outer_kc", lab) for lab in self.case_labels("rub_outer_kc")]
        if all(oc):
            b4 = [m["bearing_left_ax_orders"][4.0] for m in oc]
            b3 = [m["bearing_left_ax_orders"][3.0] for m in oc]
            b5 = [m["bearing_left_ax_orders"][5.0] for m in oc]
            d4 = [m["disk_x_orders"][4.0] for m in oc]
            d3 = [m["disk_x_orders"][3.0] for m in oc]
            grows = b4[2] > 1.1 * b4[0] or d4[2] > 1.1 * d4[0]
            prominent = (b4[2] > b3[2] and b4[2] > b5[2]) or (d4[2] > d3[2])
            ok = grows and prominent
            self.rows.append(
                (
                    "5d",
                    "a 4 f_r line appears in the direct spectrum at high k_c (rub + outer race)",
                    "prominent 4 f_r at k_c = 3e10 (Fig 23)",
                    f"left-bearing acceleration 4x {', '.join(f'{v:.3f}' for v in b4)} m/s² at k_c = 1/2/3e10 (3x "
                    f"{b3[2]:.3f}, 5x {b5[2]:.3f} at 3e10); disk x 4x {', '.join(f'{v * 1e9:.0f}' for v in d4)} nm (3x {d3[2] * 1e9:.0f} nm)",
                    "yes" if ok else "no",
                    ""
                    if ok
                    else "criterion: 4x grows by > 10 % from k_c = 1e10 to 3e10 and stands above its neighbours; "
                    "here the 4x hardly changes with k_c and the 3x dominates — as for claim 2, the clearance, "
                    "not k_c, sets the impact geometry once k_c ≥ 1e10 N/m",
                )
            )

    def _runup_stats(self):
        self.critical_hz = self.speed_120 = math.nan
        if not self.runup:
            return
        sp = np.array([r["speed_hz"] for r in self.runup])
        ax = np.array([r["disk_x_1x_m"] for r in self.runup])
        ay = np.array([r["disk_y_1x_m"] for r in self.runup])
        self._ru = (sp, ax, ay)
        self.critical_hz = float(sp[int(np.nanargmax(ax))])
        over = np.nonzero(ax >= PAPER_PEAKS["healthy"])[0]
        if over.size and over[0] > 0:
            j = over[0]
            self.speed_120 = float(
                np.interp(PAPER_PEAKS["healthy"], ax[j - 1 : j + 1], sp[j - 1 : j + 1])
            )

    def runup_section(self):
        """Healthy 1x amplitude against speed: where the first critical speed is, and where 120 um would be reached."""
        lines = ["### Healthy run-up (context for claims 2 and 4)", ""]
        if not self.runup:
            self.details += lines + ["not available", ""]
            return
        sp, ax, ay = self._ru
        i = int(np.nanargmax(ax))
        lines += [
            f"Preset `healthy`, speed swept {sp[0]:g}–{sp[-1]:g} Hz ({len(sp)} runs of {self.st.runup_duration_s:g} s): the disk's "
            f"1x amplitude peaks at {ax[i] * 1e6:.0f} µm near {sp[i]:g} Hz (first critical speed, within the "
            f"{sp[1] - sp[0]:g} Hz grid), and reaches the paper's healthy 120 µm only at "
            f"≈ {self.speed_120:.0f} Hz, not at 59.94 Hz.",
            "",
            "| speed [Hz] | " + " | ".join(f"{v:g}" for v in sp) + " |",
            "|---|" + "---|" * len(sp),
            "| 1x x [µm] | " + " | ".join(f"{v * 1e6:.1f}" for v in ax) + " |",
            "| 1x y [µm] | " + " | ".join(f"{v * 1e6:.1f}" for v in ay) + " |",
            "",
        ]
        self.details += lines

    def chaos(self):
        d = self.div
        lines = ["### Chaos check", ""]
        if d.get("status") != "ok":
            lines.append(f"failed: {d.get('error')}")
        else:
            lam = d["lambda_per_s"]
            lines += [
                "Two rub runs (preset `rub`) from the same static equilibrium whose eccentricities differ by 1 part in "
                f"{1 / d['rel']:.0e}: per-revolution maximum of |x₁ − x₂| at the disk over {self.st.divergence_s:g} s.",
                "",
                "| t [s] | "
                + " | ".join(f"{t:.2f}" for t in d["t_rev"][:: max(1, len(d["t_rev"]) // 10)])
                + " |",
                "|---|" + "---|" * len(d["t_rev"][:: max(1, len(d["t_rev"]) // 10)]),
                "| separation [m] | "
                + " | ".join(f"{s:.1e}" for s in d["sep_rev"][:: max(1, len(d["sep_rev"]) // 10)])
                + " |",
                "",
            ]
            if lam is not None:
                f_r = (
                    d["t_rev"].size / max(d["t_rev"][-1] - d["t_rev"][0], 1e-9)
                    if d["t_rev"].size > 1
                    else math.nan
                )
                lines.append(
                    f"The separation grows exponentially at a finite-time rate λ ≈ {lam:.0f} 1/s "
                    f"(≈ {lam / f_r:.2f} per revolution, fitted between 1e-13 and 1e-8 m) and saturates at "
                    f"{d['max_sep_m'] * 1e6:.2f} µm, the size of the attractor: the rub response is chaotic, so only "
                    "statistics (order amplitudes, spectra, contact statistics) are compared, never waveforms."
                )
            else:
                lines.append(
                    f"No exponential divergence to 1e-8 m within the run (largest separation {d['max_sep_m']:.2g} m)."
                )
        self.details += lines + [""]

    def build(self):
        self._runup_stats()
        self.table3()
        self.one_x()
        self.transmission()
        self.runup_section()
        self.peaks()
        self.qualitative()
        self.chaos()
        return self.rows, self.details


# ------------------------------------------------------------------ study sections


def _study_table(study, digests, keys):
    lines = [
        "| case | 1x x [µm] | peak radius [µm] | contact fraction | contact arcs/rev | rub class | bearing x acc. RMS [m/s²] | "
        "bearing kurtosis | disk x acc. RMS [m/s²] | env BPFO / bg | env BPFI / bg |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in study.cases:
        r = digests.get(keys[(study.id, c.label)])
        if r is None or r.get("status") != "ok":
            lines.append(
                f"| {c.label} | {r.get('status') if r else 'missing'}: {(r or {}).get('error', '')[:120]} | | | | | | | | | |"
            )
            continue
        m = r["metrics"]
        f = m["features"]
        t3o, t3i = m["table3"]["bpfo"][0], m["table3"]["bpfi"][0]
        lines.append(
            f"| {c.label} | {m['disk_x_orders'][1.0] * 1e6:.3f} | {m['disk_peak_radius_m'] * 1e6:.2f} | {m['contact_fraction']:.3f} | "
            f"{_g(f['contact_arcs_per_rev'])} | {f['rub_class']} | {m['bearing_left_ax_rms']:.3g} | {m['bearing_left_ax_kurtosis']:.3g} | "
            f"{m['disk_ax_rms']:.3g} | {t3o['amp'] / t3o['background']:.3g} | {t3i['amp'] / t3i['background']:.3g} |"
        )
    return lines


def write_report(
    out_dir: Path,
    st: Settings,
    all_studies,
    digests,
    keys,
    params_of,
    divergence,
    figures: dict,
    timing: dict,
    jobs: int,
    repo_root: Path,
    sag_m: float = math.nan,
    runup=(),
    regime=None,
    printed=None,
) -> Path:
    from rotor_twin import __version__

    claims = Claims(all_studies, digests, keys, params_of, divergence, st, runup)
    rows, details = claims.build()
    any_m = next((r["metrics"] for r in digests.values() if r.get("status") == "ok"), None)
    steps = sorted(
        {
            r["metrics"]["step_s"]
            for r in digests.values()
            if r.get("status") == "ok" and r["metrics"].get("step_s")
        }
    )
    step_txt = (
        f", RK4 step {steps[0] * 1e6:.3g}–{steps[-1] * 1e6:.3g} µs (`sim.substeps` auto, by case)"
        if len(steps) > 1
        else f", RK4 step {steps[0] * 1e6:.3g} µs"
        if steps
        else ""
    )
    L = [
        f"# Reproduction of Liu et al. (2026), Materials 19, 2798 — rotor_twin {__version__}",
        "",
        f"Generated by `scripts/reproduce_paper.py{' --quick' if st.quick else ''}` on "
        f"{_dt.datetime.now().strftime('%Y-%m-%d %H:%M')}, git {_git_commit(repo_root)}.",
        "",
        f"**Settings.** Every case is a preset of `rotor_twin/presets/` plus the one parameter the paper varies (nothing tuned). "
        f"Recorded {st.duration_s:g} s after {st.settle_s:g} s of settling from the static equilibrium; sample rate "
        f"{any_m['fs_hz'] if any_m else float('nan'):g} Hz"
        + step_txt
        + f"; spectral resolution Δf = {1 / st.duration_s:.3g} Hz. Stator centre at the disk's static equilibrium "
        "(model.md), not at the origin as in the paper. "
        f"{len(digests)} distinct runs, 2 for the chaos check and {len(st.runup_speeds_hz)} for the healthy run-up on "
        f"{jobs} processes: simulation and analysis "
        f"{timing['runs_s']:.0f} s, regime study and printed equations {timing.get('regime_s', 0):.0f} s, "
        f"figures {timing['figures_s']:.0f} s, total {timing['total_s']:.0f} s.",
        "",
    ]
    if st.quick:
        L += [
            "> **Quick mode** (CI smoke run): records are short, so spreads are large and the lines are read at "
            f"Δf = {1 / st.duration_s:g} Hz. Run without `--quick` for the numbers to quote.",
            "",
        ]
    L += [
        "## The paper's quantitative claims",
        "",
        "| # | claim | paper | ours | reproduced | why not / note | where it holds (regime maps) | "
        "printed equations |",
        "|---|---|---|---|---|---|---|---|",
    ]
    extra = {}
    if regime is not None and printed is not None:
        from rotor_twin.sweep.regime_report import printed_text, where

        extra = {r[0]: (where(regime, r[0]).region, printed_text(printed, r[0])) for r in rows}
    for r in rows:
        cells = list(r) + list(extra.get(r[0], ("not run", "not run")))
        L.append("| " + " | ".join(str(x).replace("|", "\\|").replace("\n", " ") for x in cells) + " |")
    L += [
        "",
        "Verdicts are computed from the measured values with the criteria stated in the notes; “partly” means the "
        "claim holds in one of the configurations measured and not in the other.",
        "",
        "## Details",
        "",
    ]
    L += details
    if regime is not None and printed is not None:
        from rotor_twin.sweep.regime_report import render_section

        L += render_section(regime, printed, rows, figures.get("regime", {}))
    L += [
        "## Studies",
        "",
        "One figure per study and body; each row is a case, so each column compares one view across the cases: "
        "x acceleration (whole record, the yellow band is the zoom), the last revolutions zoomed, phase portrait (x, x') "
        "with the once-per-revolution Poincaré points in red, the Poincaré section of the whole record, the shaft-centre "
        "orbit about the stator (disk) or bearing (bearing) centre with the clearance circle, the direct spectrum (disk: "
        "x displacement, log scale; bearing: x acceleration) with 1x/2x/3x, and for the bearing the squared-envelope "
        "spectrum with BPFO/BPFI, their harmonics and ±1x sidebands.",
        "",
    ]
    for s in all_studies:
        L += [
            f"### {s.title} ({s.figures})",
            "",
            f"Paper: {s.what}." + (f" Note: {s.note}." if s.note else ""),
            "",
        ]
        L += _study_table(s, digests, keys) + [""]
        for body in s.bodies:
            p = figures.get((s.id, body))
            if p:
                L += [f"![{s.id} {body}]({p})", ""]
    L += [
        "## Model differences that matter for the comparison",
        "",
        "- **Stator centre.** The paper puts the stator at the origin; gravity sags the disk by "
        f"{_um(abs(sag_m), 1)}, more than the 9.5 µm clearance, which "
        "(with friction) makes the rub contact permanent and unstable. Here the stator is centred on the disk's static "
        "equilibrium (model.md).",
        "- **Nondimensional slips.** The paper's eq. 12 scalings (K = k/(m_b1 ω), K_bb = k_b γ/(m_b1 ω)) are dimensionally "
        "wrong and its y unbalance term is printed with cos instead of sin; we integrate the dimensional equations. "
        "Its displacement numbers (claim 4) are not consistent with its stated parameters.",
        "- **Unstated parameters.** Bearing clearance γ = 5 µm, groove curvature 0.52 (k_b ≈ 1.6e10 N/m^1.5) and defect "
        "depth 1 mm are our choices (model.md); the defect's extra clearance is capped by the ball geometry.",
        "- **Kinematics.** Balls roll without slip at the cage speed, so defect lines fall exactly on the kinematic "
        "frequencies (claim 1 is reproduced by construction, to the spectral resolution).",
        "",
    ]
    path = out_dir / "REPORT.md"
    tmp = path.with_name(path.name + ".part")
    tmp.write_text("\n".join(L) + "\n")
    tmp.replace(path)
    cj = []
    for r in rows:
        d = dict(zip(("id", "claim", "paper", "ours", "reproduced", "note"), r, strict=True))
        if r[0] in extra:
            d["where_it_holds"], d["printed_equations"] = extra[r[0]]
            d["at_paper_point_regime_grid"] = where(regime, r[0]).at_paper
        cj.append(d)
    (out_dir / "claims.json").write_text(json.dumps(cj, indent=1, ensure_ascii=False))
    return path


def run_regime_and_printed(st: Settings, jobs, progress, pool, scheduler=None):
    """The regime study and the printed-equations reference, in one pass over the pool."""
    import time as _time

    from rotor_twin.sweep.printed import case_tasks
    from rotor_twin.sweep.regime import FULL_GRID, QUICK_GRID, finish, ordered_tasks, plan
    from rotor_twin.sweep.regime_report import printed_summary

    if not st.regime:
        return None, None
    grid = QUICK_GRID if st.quick else FULL_GRID
    tasks, slices, hroles = plan(grid)
    ptasks = [{"fn": "printed", **t} for t in case_tasks(st.printed_revs, st.printed_keep_revs)]
    rtasks = [{"fn": "regime", **t} for t in ordered_tasks(tasks)]
    t0 = _time.perf_counter()
    res = run_tasks(
        _dispatch,
        ptasks + rtasks,  # the long scipy integrations first
        jobs=jobs,
        scheduler=scheduler,
        progress=progress,
        desc="regime map",
        executor=None if scheduler else pool,
    )
    wall = _time.perf_counter() - t0
    regime = finish(grid, slices, hroles, res[len(ptasks) :], wall)
    return regime, printed_summary(res[: len(ptasks)])


def reproduce(
    out_dir,
    st: Settings,
    jobs=None,
    figures=True,
    dpi=80,
    progress=None,
    repo_root=None,
    scheduler=None,
) -> Path:
    """Run everything and write ``out_dir/REPORT.md`` (+ figures, claims.json). Returns the report path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = local_cores() if jobs is None else jobs
    t0 = time.perf_counter()
    pool = local_pool(jobs) if jobs > 1 else None
    try:
        all_studies, digests, keys, params_of, div, runup = run_studies(
            st, jobs=jobs, progress=progress, executor=pool
        )
        t1 = time.perf_counter()
        regime, printed = run_regime_and_printed(st, jobs, progress, pool, scheduler)
        t1b = time.perf_counter()
        figs = (
            _figures(out, all_studies, digests, keys, dpi, jobs, progress, pool) if figures else {}
        )
        if figures and regime is not None:
            from rotor_twin.sweep.regime_report import regime_figures

            figs["regime"] = regime_figures(regime, out, dpi=dpi)
    finally:
        if pool is not None:
            pool.shutdown(wait=True)
    t2 = time.perf_counter()
    timing = {
        "runs_s": t1 - t0,
        "regime_s": t1b - t1,
        "figures_s": t2 - t1b,
        "total_s": t2 - t0,
    }
    root = Path(repo_root) if repo_root else Path(__file__).resolve().parents[2]
    sag = next(
        (r["bodies"]["disk"].orbit_center[1] for r in digests.values() if r.get("status") == "ok"),
        math.nan,
    )
    return write_report(
        out,
        st,
        all_studies,
        digests,
        keys,
        params_of,
        div,
        figs,
        timing,
        jobs,
        root,
        sag_m=sag,
        runup=runup,
        regime=regime,
        printed=printed,
    )


def _figures(out, all_studies, digests, keys, dpi, jobs, progress, pool):
    figs: dict = {}
    tasks = []
    for s in all_studies:
        for body in s.bodies:
            cases = []
            for c in s.cases:
                r = digests.get(keys[(s.id, c.label)])
                if r is not None and r.get("status") == "ok":
                    cases.append((c.label, r["bodies"][body]))
            if not cases:
                continue
            name = f"fig_{s.id}_{body}.png"
            tasks.append(
                {
                    "cases": cases,
                    "panels": DISK_PANELS if body == "disk" else BEARING_PANELS,
                    "title": f"{s.title} ({s.figures}) — {'disk' if body == 'disk' else 'left bearing'}",
                    "path": out / name,
                    "dpi": dpi,
                }
            )
            figs[(s.id, body)] = name
    run_tasks(_render_task, tasks, jobs=jobs, progress=progress, desc="figures", executor=pool)
    return figs
