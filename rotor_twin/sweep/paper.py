"""The parameter studies of Liu et al. (2026), Materials 19, 2798, and what to measure in them.

Studies follow ``../shared/design/model.md`` ("The paper's parameter studies"): rub only
(k_c, e), rub + inner race (vs pure rub, k_c, width), rub + outer race (vs pure rub, k_c,
width). :func:`digest_task` simulates one case and reduces it to plot data (for the figures)
and metrics (for the claims); :func:`divergence_task` runs the twin-trajectory chaos check.
The report itself is written by :mod:`rotor_twin.sweep.paper_report`.

Nothing here tunes the model: every case is a preset plus the one or two parameters the
paper varies.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rotor_twin.errors import RotorTwinError, RunawayError

KC = "rub.stiffness_n_per_m"
ECC = "unbalance.eccentricity_m"
W_IN = "inner_defect.width_m"
W_OUT = "outer_defect.width_m"


@dataclass(frozen=True)
class Case:
    label: str
    preset: str
    updates: tuple = ()  # ((key, value), ...)

    def params(self, common=None):
        from rotor_twin.physics.params import load_preset

        p = load_preset(self.preset)
        if common:
            p = p.with_updates(dict(common))
        return p.with_updates(dict(self.updates))


@dataclass(frozen=True)
class Study:
    id: str
    title: str
    figures: str
    cases: tuple
    what: str = ""  # what the paper says it shows
    bodies: tuple = ("disk", "bearing_left")
    note: str = ""  # about our cases


def studies() -> list[Study]:
    """The eight study families of the paper (Figs 6-26), in order."""
    k = lambda v: ((KC, v),)  # noqa: E731
    return [
        Study(
            "rub_kc",
            "Rub only: stator contact stiffness k_c",
            "Figs 6-8",
            (
                Case("k0: k_c = 0", "rub", k(0.0)),
                Case("k1: k_c = 1e10 N/m", "rub", k(1e10)),
                Case("k2: k_c = 2e10 N/m", "rub", k(2e10)),
                Case("k3: k_c = 3e10 N/m", "rub", k(3e10)),
            ),
            "time history, Poincaré section, orbit (ellipse -> flower), disk spectrum "
            "(sidebands, sub-harmonics, 1x falls with k_c)",
            note="k0 has rub enabled with k_c = 0: no contact force, identical to the healthy "
            "run; its contact fraction "
            "counts the time the free orbit spends outside the 9.5 um clearance circle",
        ),
        Study(
            "rub_ecc",
            "Rub only: eccentricity e",
            "Figs 9-11",
            (
                Case("e0: no rub, e = 0.05 mm", "healthy"),
                Case("e1: e = 0.047 mm", "rub", ((ECC, 4.7e-5),)),
                Case("e2: e = 0.05 mm", "rub", ((ECC, 5.0e-5),)),
                Case("e3: e = 0.06 mm", "rub", ((ECC, 6.0e-5),)),
            ),
            "peaks grow with e, orbit fills (towards full annular rub), 1x falls with e",
            note="e0 is the healthy preset (no rub) at e = 0.05 mm, the paper's non-rub reference",
        ),
        Study(
            "rub_inner_vs_rub",
            "Pure rub vs rub + 2 mm inner-race defect (left bearing)",
            "Figs 12-13",
            (Case("pure rub", "rub"), Case("rub + inner race 2 mm", "rub_inner")),
            "disk dominated by rub; bearing shows both; envelope shows f_r, f_i and sidebands",
        ),
        Study(
            "rub_inner_kc",
            "Rub + inner race (2 mm): contact stiffness k_c",
            "Figs 14-16",
            (
                Case("k_c1 = 1e10 N/m", "rub_inner", k(1e10)),
                Case("k_c2 = 2e10 N/m", "rub_inner", k(2e10)),
                Case("k_c3 = 3e10 N/m", "rub_inner", k(3e10)),
            ),
            "disk: more impacts; bearing: more complex but lower amplitude; envelope f_r, f_i, "
            "sidebands",
        ),
        Study(
            "rub_inner_width",
            "Rub + inner race: defect width",
            "Figs 17-19",
            (
                Case("L_di1 = 3 mm", "rub_inner", ((W_IN, 3e-3),)),
                Case("L_di2 = 4 mm", "rub_inner", ((W_IN, 4e-3),)),
                Case("L_di3 = 5 mm", "rub_inner", ((W_IN, 5e-3),)),
            ),
            "disk barely changes; bearing amplitude and f_i harmonics grow",
        ),
        Study(
            "rub_outer_vs_rub",
            "Pure rub vs rub + 2 mm outer-race defect (left bearing)",
            "Fig 20",
            (Case("pure rub", "rub"), Case("rub + outer race 2 mm", "rub_outer")),
            "disk dominated by rub; envelope spectra show f_o and sidebands",
        ),
        Study(
            "rub_outer_kc",
            "Rub + outer race (2 mm): contact stiffness k_c",
            "Figs 21-23",
            (
                Case("k_c1 = 1e10 N/m", "rub_outer", k(1e10)),
                Case("k_c2 = 2e10 N/m", "rub_outer", k(2e10)),
                Case("k_c3 = 3e10 N/m", "rub_outer", k(3e10)),
            ),
            "sharper impacts; a prominent 4 f_r line at high k_c; envelope keeps f_o",
        ),
        Study(
            "rub_outer_width",
            "Rub + outer race: defect width",
            "Figs 24-26",
            (
                Case("L_do1 = 3 mm", "rub_outer", ((W_OUT, 3e-3),)),
                Case("L_do2 = 4 mm", "rub_outer", ((W_OUT, 4e-3),)),
                Case("L_do3 = 5 mm", "rub_outer", ((W_OUT, 5e-3),)),
            ),
            "disk barely changes; bearing amplitude and f_o harmonics grow",
        ),
    ]


#: Extra cases for the claims (defects without rub, to separate transmission from rub).
EXTRA_CASES = (Case("inner race 2 mm, no rub", "inner"), Case("outer race 2 mm, no rub", "outer"))


@dataclass
class Settings:
    duration_s: float
    settle_s: float
    divergence_s: float
    zoom_revs: int = 5
    orbit_revs: int = 30
    n_windows: int = 4
    quick: bool = False
    common: dict = field(
        default_factory=dict
    )  # applied to every case (e.g. sim.fs_hz); empty = model defaults
    runup_speeds_hz: tuple = tuple(range(40, 321, 10))
    runup_duration_s: float = 1.0
    runup_settle_s: float = 0.5
    regime: bool = True  # run the regime study (FULL_GRID, or QUICK_GRID when quick)
    printed_revs: float = 40.0  # the printed-equations reference: revolutions integrated
    printed_keep_revs: float = 10.0  # ... and kept for the summary


FULL = Settings(duration_s=20.0, settle_s=1.0, divergence_s=1.5)
QUICK = Settings(
    duration_s=1.0,
    settle_s=0.3,
    divergence_s=0.6,
    orbit_revs=15,
    n_windows=2,
    quick=True,
    runup_speeds_hz=tuple(range(40, 321, 20)),
    runup_duration_s=0.3,
    runup_settle_s=0.3,
    printed_revs=6.0,
    printed_keep_revs=2.0,
)


# ------------------------------------------------------------------ measurements


def _orders(x, phi, fs, orders):
    from rotor_twin.analysis import order_amplitudes

    res = order_amplitudes(x, phi, fs, orders=tuple(orders))
    return {float(k): float(res[k]) for k in orders}, res.n_revs


def _windowed_1x(x, phi, fs, n_windows):
    """1x amplitude in ``n_windows`` consecutive pieces of the record (for the spread)."""
    from rotor_twin.analysis import order_amplitudes

    n = x.size
    out = []
    for w in range(n_windows):
        s = slice(w * n // n_windows, (w + 1) * n // n_windows)
        try:
            out.append(float(order_amplitudes(x[s], phi[s], fs, orders=(1,))[1]))
        except RotorTwinError:
            pass
    return out


def _nonsync_fraction(x, fs, f_r, kmax=20):
    """Share of the displacement power (0.2 f_r .. kmax f_r) not within +-2 bins of a
    harmonic of f_r."""
    from rotor_twin.analysis import amplitude_spectrum

    f, a = amplitude_spectrum(x - np.mean(x), fs)
    df = f[1] - f[0]
    sel = (f >= 0.2 * f_r) & (f <= kmax * f_r)
    p = a[sel] ** 2
    ff = f[sel]
    k = np.round(ff / f_r)
    sync = (k >= 1) & (np.abs(ff - k * f_r) <= 2.01 * df)
    tot = float(p.sum())
    return float(p[~sync].sum() / tot) if tot > 0 else math.nan


def _line(f, s, f0, df):
    from rotor_twin.analysis import peak_near

    fp, ap = peak_near(f, s, f0, tol_hz=max(3 * df, 0.005 * f0))
    sel = (f >= 0.5 * f0) & (f <= 1.5 * f0)
    bg = float(np.median(s[sel])) if np.any(sel) else math.nan
    return {"f_hz": float(fp), "amp": float(ap), "background": bg}


def measure(run, st: Settings) -> dict[str, Any]:
    """All numbers the claims need from one run (SI units)."""
    from rotor_twin.analysis import (
        amplitude_spectrum,
        envelope_spectrum,
        run_features,
        select_band,
        signal_stats,
    )

    fs = run.fs
    phi = np.asarray(run["shaft_angle"], dtype=float)
    n = phi.size
    dur = n / fs
    f_r = float((phi[-1] - phi[0]) / (2 * math.pi) / ((n - 1) / fs))
    xs, ys = run.info.get("stator_center_m", (0.0, 0.0))
    dx = np.asarray(run["disk_x"], dtype=float) - xs
    dy = np.asarray(run["disk_y"], dtype=float) - ys
    ff = run.info.get("fault_frequencies_hz", {})
    orders_ = (1 / 3, 0.5, 1, 2, 3, 4, 5)
    m: dict[str, Any] = {
        "f_r_hz": f_r,
        "duration_s": dur,
        "fs_hz": fs,
        "df_hz": fs / n,
        "step_s": run.info.get("step_s"),
        "substeps": run.info.get("substeps"),
        "bpfo_hz": float(ff.get("bpfo_hz", math.nan)) * f_r / run.params["speed_hz"],
        "bpfi_hz": float(ff.get("bpfi_hz", math.nan)) * f_r / run.params["speed_hz"],
    }
    m["features"] = run_features(run)
    m["disk_x_peak_m"] = float(np.max(np.abs(dx)))
    m["disk_x_max_m"] = float(np.max(dx))
    m["disk_x_min_m"] = float(np.min(dx))
    m["disk_peak_radius_m"] = float(np.max(np.hypot(dx, dy)))
    m["contact_fraction"] = float(np.mean(np.asarray(run["disk_contact"]) > 0))
    m["disk_x_orders"], m["n_revs"] = _orders(dx, phi, fs, orders_)
    m["disk_x_1x_windows"] = _windowed_1x(dx, phi, fs, st.n_windows)
    m["disk_x_nonsync_fraction"] = _nonsync_fraction(dx, fs, f_r)
    for ch in ("bearing_left_ax", "disk_ax"):
        a = np.asarray(run[ch], dtype=float)
        m[f"{ch}_orders"], _ = _orders(a, phi, fs, (1, 2, 3, 4, 5))
        m[f"{ch}_rms"], m[f"{ch}_kurtosis"] = signal_stats(a)
    # Table 3 and transmission: defect lines in the bearing's envelope (single segment -> df = 1/T)
    ab = np.asarray(run["bearing_left_ax"], dtype=float)
    ad = np.asarray(run["disk_ax"], dtype=float)
    bpfi, bpfo = m["bpfi_hz"], m["bpfo_hz"]
    band = select_band(ab, fs, min_bandwidth_hz=min(4 * bpfi, 0.24 * fs))
    m["env_band_hz"] = [float(band[0]), float(band[1])]
    fe, se = envelope_spectrum(ab, fs, band=band, nperseg=n, max_freq=5 * bpfi)
    dfe = fe[1] - fe[0]
    m["env_df_hz"] = float(dfe)
    m["table3"] = {
        name: [_line(fe, se, k * f0, dfe) for k in (1, 2, 3, 4)]
        for name, f0 in (("bpfo", bpfo), ("bpfi", bpfi))
    }
    # transmission bearing -> disk: raw acceleration spectrum and (non-squared) envelope,
    # the same band for both
    f, sb = amplitude_spectrum(ab - ab.mean(), fs)
    _, sd = amplitude_spectrum(ad - ad.mean(), fs)
    df = f[1] - f[0]
    fe_b, eb = envelope_spectrum(ab, fs, band=band, nperseg=n, max_freq=5 * bpfi, squared=False)
    _, ed = envelope_spectrum(ad, fs, band=band, nperseg=n, max_freq=5 * bpfi, squared=False)
    tr = {}
    for name, f0 in (("bpfi", bpfi), ("bpfo", bpfo)):
        tr[name] = {
            "raw_bearing": _line(f, sb, f0, df),
            "raw_disk": _line(f, sd, f0, df),
            "env_bearing": _line(fe_b, eb, f0, dfe),
            "env_disk": _line(fe_b, ed, f0, dfe),
        }
    m["transmission"] = tr
    return m


def digest_task(task: dict) -> dict[str, Any]:
    """Worker: simulate one case -> plot data of the disk and the left bearing + metrics."""
    from rotor_twin.physics.params import Params
    from rotor_twin.physics.rotor import Rotor
    from rotor_twin.plotting.data import body_data

    st: Settings = task["settings"]
    out = {"key": task["key"], "status": "ok", "error": ""}
    t0 = time.perf_counter()
    try:
        run = Rotor(Params.from_json(task["params_json"])).simulate(
            st.duration_s, settle_s=st.settle_s
        )
    except (RunawayError, RotorTwinError) as err:
        out.update(status="runaway" if isinstance(err, RunawayError) else "error", error=str(err))
        return out
    out["sim_wall_s"] = time.perf_counter() - t0
    out["bodies"] = {
        "disk": body_data(
            run, "disk", zoom_revs=st.zoom_revs, orbit_revs=st.orbit_revs, spectrum="displacement"
        ),
        "bearing_left": body_data(
            run,
            "bearing_left",
            zoom_revs=st.zoom_revs,
            orbit_revs=st.orbit_revs,
            spectrum="acceleration",
        ),
    }
    out["metrics"] = measure(run, st)
    out["wall_s"] = time.perf_counter() - t0
    return out


def divergence_task(task: dict) -> dict[str, Any]:
    """Worker: two rub runs whose eccentricity differs by 1 part in 1e9, from the same equilibrium.

    Returns the per-revolution maximum of |x_1 - x_2| at the disk, and a finite-time
    divergence rate fitted where the separation grows from 1e-13 m to 1e-8 m (None if it
    never gets there, i.e. no exponential sensitivity within the run).
    """
    from rotor_twin.physics.params import Params
    from rotor_twin.physics.rotor import Rotor

    st: Settings = task["settings"]
    p = Params.from_json(task["params_json"])
    rel = float(task.get("rel", 1e-9))
    runs = []
    for e in (p[ECC], p[ECC] * (1 + rel)):
        try:
            runs.append(Rotor(p.with_updates({ECC: e})).simulate(st.divergence_s, settle_s=0.0))
        except (RunawayError, RotorTwinError) as err:
            return {"key": task["key"], "status": "error", "error": str(err)}
    a, b = runs
    fs = a.fs
    sep = np.abs(a["disk_x"] - b["disk_x"])
    phi = a["shaft_angle"]
    rev = np.floor((phi - phi[0]) / (2 * math.pi)).astype(int)
    n_rev = int(rev[-1])
    t_rev = np.array([a["t"][rev == r][0] for r in range(n_rev)])
    s_rev = np.array([sep[rev == r].max() for r in range(n_rev)])
    lam = None
    lo, hi = 1e-13, 1e-8
    sel = (s_rev > lo) & (s_rev < hi)
    if np.any(s_rev >= hi) and sel.sum() >= 3:
        first_hi = int(np.argmax(s_rev >= hi))
        sel[first_hi:] = False
        if sel.sum() >= 3:
            lam = float(np.polyfit(t_rev[sel], np.log(s_rev[sel]), 1)[0])
    return {
        "key": task["key"],
        "status": "ok",
        "error": "",
        "rel": rel,
        "t_rev": t_rev,
        "sep_rev": s_rev,
        "lambda_per_s": lam,
        "fs": fs,
        "final_sep_m": float(s_rev[-1]) if n_rev else math.nan,
        "max_sep_m": float(s_rev.max()) if n_rev else math.nan,
    }
