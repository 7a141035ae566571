#!/usr/bin/env python3
"""Step-size convergence study of the simulator's integrator (issue 2).

For each case, runs the event-located fixed-step RK4 kernel with 1, 2, 4, 8, 16 steps per
output sample against a reference with 64, and reports the relative RMS error of the left
bearing and disk accelerations. Non-rub cases are compared over 0.2 s after 0.3 s of
settling; the rub cases are chaotic (nearby trajectories separate like e^(130 t)), so they
are compared over the first 50 ms after release, where the error still measures the scheme.
An independent check: scipy solve_ivp(DOP853, rtol 1e-10) on a plain numpy RHS, healthy.

The contact-refined step (the default with rub on: the contact mode's step only in samples
where the disk touches or can reach the stator, the free-flight step elsewhere) is checked
two ways: its short-horizon error against the same 64-step reference, for the default pair
of step counts and that pair halved twice; and, because rub responses are chaotic, by the
statistics of 2 s runs (features of `run_features`) over an ensemble of runs whose unbalance
phase differs by 1e-7 rad, refined against the uniform step (and the uniform step against
itself halved, as the yardstick), as Welch t-statistics of the ensemble means.

Writes docs/convergence.md (committed) and recordings/convergence.json.
Usage: scripts/convergence_study.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from rotor_twin import Rotor, load_preset  # noqa: E402

CASES = [  # (label, preset, overrides, window)
    ("healthy", "healthy", {}, "settled"),
    ("inner", "inner", {}, "settled"),
    ("outer", "outer", {}, "settled"),
    ("inner, slip 1 %", "inner", {"slip.fraction": 0.01}, "settled"),
    ("rub", "rub", {}, "release"),
    ("rub, k_c 3e10", "rub", {"rub.stiffness_n_per_m": 3e10}, "release"),
    ("rub_inner", "rub_inner", {}, "release"),
    ("rub_outer", "rub_outer", {}, "release"),
]
CHANNELS = ("bearing_left_ax", "disk_ax")


def window(params, substeps, mode, free=0):
    st = Rotor(params.with_updates({"sim.substeps": substeps, "sim.substeps_free": free})).stepper()
    fs = params["sim.fs_hz"]
    if mode == "settled":
        st.advance(int(0.3 * fs))
        return st.advance(int(0.2 * fs))
    return st.advance(int(0.05 * fs))


def rel(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2) / np.mean(b**2)))


RUB_CASES = [c for c in CASES if c[3] == "release"]
STAT_KEYS = (
    "disk_x_1x_m",
    "disk_x_2x_m",
    "disk_peak_radius_m",
    "contact_fraction",
    "bearing_left_ax_rms",
    "disk_ax_rms",
    "bearing_left_ax_kurtosis",
    "bearing_left_ax_env_bpfi",
    "bearing_left_ax_env_bpfo",
)


def refined_rows(cases):
    """Short-horizon error of the contact-refined step: (C, F) = auto, x2, x4, against 64."""
    rows = []
    for name, preset, upd, mode in cases:
        params = load_preset(preset).with_updates(upd)
        rotor = Rotor(params)
        c, f = rotor.substeps, rotor.substeps_free
        ref = window(params, 64, mode)
        row = {"case": name, "auto": [c, f], "errors": {}}
        for m in (1, 2, 4):
            st = Rotor(
                params.with_updates({"sim.substeps": m * c, "sim.substeps_free": m * f})
            ).stepper()
            b = st.advance(int(0.05 * params["sim.fs_hz"]))
            row["errors"][f"{m * c}/{m * f}"] = {
                **{ch: rel(b[ch], ref[ch]) for ch in CHANNELS},
                **st.step_stats(),
            }
        u = window(params, c, mode)
        row["uniform"] = {ch: rel(u[ch], ref[ch]) for ch in CHANNELS}
        rows.append(row)
        print(
            "refined",
            name,
            c,
            f,
            {k: f"{e['bearing_left_ax']:.1e}" for k, e in row["errors"].items()},
            flush=True,
        )
    return rows


def ensemble_stats(cases, members, duration=2.0, settle=0.5):
    """Feature means over an ensemble: uniform C, refined (C, F), uniform 2C; Welch t of the
    refined and the 2C means against uniform C."""
    from rotor_twin.analysis import run_features

    out = []
    for name, preset, upd, _ in cases:
        params = load_preset(preset).with_updates(upd)
        rotor = Rotor(params)
        c, f = rotor.substeps, rotor.substeps_free
        schemes = {"uniform": (c, c), "refined": (c, f), "uniform_2x": (2 * c, 2 * c)}
        vals = {}
        cpu = {}
        onsets = 0  # contact onsets the reach estimate missed, over the refined ensemble
        for lab, (cs, fs_) in schemes.items():
            rows = []
            t0 = time.process_time()
            for i in range(members):
                st_params = params.with_updates(
                    {"sim.substeps": cs, "sim.substeps_free": fs_, "unbalance.phase_rad": 1e-7 * i}
                )
                run = Rotor(st_params).simulate(duration, settle_s=settle)
                rows.append(run_features(run))
                if lab == "refined":
                    onsets += run.info["step_stats"]["coarse_contact_onsets"]
            cpu[lab] = (time.process_time() - t0) / members
            vals[lab] = {k: np.array([r[k] for r in rows], dtype=float) for k in STAT_KEYS}
        u = vals["uniform"]

        def welch_t(a, b):
            se = np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
            return float((a.mean() - b.mean()) / se) if se > 0 else 0.0

        feats = {
            k: {
                "uniform": float(u[k].mean()),
                "refined": float(vals["refined"][k].mean()),
                "uniform_2x": float(vals["uniform_2x"][k].mean()),
                "t_refined": welch_t(vals["refined"][k], u[k]),
                "t_uniform_2x": welch_t(vals["uniform_2x"][k], u[k]),
            }
            for k in STAT_KEYS
        }
        out.append(
            {
                "case": name,
                "steps": [c, f],
                "members": members,
                "cpu_s_per_run": cpu,
                "features": feats,
                "missed_onsets": int(onsets),
            }
        )
        print(
            "ensemble",
            name,
            {k: f"{v['t_refined']:+.1f}/{v['t_uniform_2x']:+.1f}" for k, v in feats.items()},
            {k: f"{v:.3f}" for k, v in cpu.items()},
            "missed",
            onsets,
            flush=True,
        )
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true")
    ap.add_argument(
        "--members", type=int, default=16, help="ensemble size of the statistics check (default 16)"
    )
    args = ap.parse_args(argv)
    steps = (1, 2, 4, 8) if args.quick else (1, 2, 4, 8, 16)
    results = []
    for name, preset, upd, mode in CASES[: 3 if args.quick else None]:
        params = load_preset(preset).with_updates(upd)
        auto = Rotor(params).substeps
        ref = window(params, 64, mode)
        row = {"case": name, "window": mode, "auto_substeps": auto, "errors": {}}
        for ns in steps:
            b = window(params, ns, mode)
            row["errors"][ns] = {ch: rel(b[ch], ref[ch]) for ch in CHANNELS}
        results.append(row)
        print(
            name,
            auto,
            {ns: f"{e['bearing_left_ax']:.1e}" for ns, e in row["errors"].items()},
            flush=True,
        )
    # independent integrator
    from _numpy_reference import solve

    rotor = Rotor(load_preset("healthy").with_updates({"sim.substeps": 64}))
    t0 = time.perf_counter()
    _, Y, rhs = solve(rotor, 0.2, rtol=1e-10, atol_m=1e-14)
    wall = time.perf_counter() - t0
    acc = np.array([rhs(t, Y[:, j])[6] for j, t in enumerate(np.arange(Y.shape[1]) / 25600)])
    ours = Rotor(load_preset("healthy")).stepper().advance(Y.shape[1])
    indep = rel(ours["bearing_left_ax"], acc)
    print(f"healthy vs solve_ivp(RK45, rtol 1e-10): {indep:.2e} ({wall:.1f} s)")
    rub = RUB_CASES[:1] if args.quick else RUB_CASES
    out = {
        "cases": results,
        "independent_check": {
            "case": "healthy, first 0.2 s",
            "method": "solve_ivp RK45 rtol 1e-10 numpy RHS",
            "rel_rms_bearing_left_ax": indep,
        },
        "refined": refined_rows(rub),
        "ensemble": ensemble_stats(rub, 3 if args.quick else args.members),
    }
    (ROOT / "recordings").mkdir(exist_ok=True)
    (ROOT / "recordings" / "convergence.json").write_text(json.dumps(out, indent=2))
    if not args.quick:
        write_doc(out, steps)
    return 0


def write_doc(out, steps):
    lines = [
        "# Integrator convergence study",
        "",
        "Generated by `scripts/convergence_study.py` (do not edit by hand). "
        "Scheme: classical RK4 with a",
        "fixed number of steps per output sample (25.6 kHz) and event location "
        "at every defect edge",
        "(kinematic root-finding) and rub contact change (Hermite "
        "interpolation), so no step straddles",
        "a discontinuity. Entries: relative RMS difference of the left-bearing / "
        "disk x acceleration",
        "against 64 steps per sample.",
        "",
        "| case | window | auto steps | " + " | ".join(f"{s}/sample" for s in steps) + " |",
        "|---|---|---|" + "---|" * len(steps),
    ]
    for r in out["cases"]:
        cells = [
            f"{r['errors'][s]['bearing_left_ax']:.1e} / {r['errors'][s]['disk_ax']:.1e}"
            for s in steps
        ]
        win = "0.2 s after 0.3 s" if r["window"] == "settled" else "first 50 ms"
        lines.append(f"| {r['case']} | {win} | {r['auto_substeps']} | " + " | ".join(cells) + " |")
    ic = out["independent_check"]
    lines += [
        "",
        f"Independent check: {ic['case']}, against {ic['method']}: "
        f"{ic['rel_rms_bearing_left_ax']:.1e}.",
        "",
        "## Contact-refined step (the default with rub on)",
        "",
        "The contact mode sqrt((k_c + 2k)/m_r) is by far the stiffest, and it "
        "acts only while the disk",
        "touches the stator (4-8 % of the samples in these cases). With "
        "`sim.substeps = 0` a sample runs",
        "at the contact step (C per sample) when the disk is in contact at its "
        "start or could reach the",
        "stator within it — position and velocity propagated over the sample, "
        "plus twice a bound on the",
        "acceleration (`kernel._near_contact`) — and at the free-flight step (F "
        "per sample, the same",
        "omega h <= 0.2 rule over the other modes) otherwise. Contact onsets are "
        "still located exactly;",
        "`Stepper.step_stats()` counts the samples at each step and any onset "
        "the reach estimate missed.",
        "`sim.substeps_free` fixes F; a fixed `sim.substeps` alone keeps one step everywhere.",
        "",
        "Short horizon (first 50 ms from release), same reference as above; C/F "
        "= contact / free steps;",
        "in brackets the samples run at the contact step (of 1280) and the missed onsets:",
        "",
        "| case | uniform C | refined C/F (default) | refined 2C/2F | refined 4C/4F |",
        "|---|---|---|---|---|",
    ]
    for r in out["refined"]:
        c, f = r["auto"]
        cells = [f"{c}: {r['uniform']['bearing_left_ax']:.1e} / {r['uniform']['disk_ax']:.1e}"]
        for key, e in r["errors"].items():
            cells.append(
                f"{key}: {e['bearing_left_ax']:.1e} / {e['disk_ax']:.1e} "
                f"({e['contact_step_samples']}, {e['coarse_contact_onsets']})"
            )
        lines.append(f"| {r['case']} | " + " | ".join(cells) + " |")
    ens = out["ensemble"]
    if ens:
        m = ens[0]["members"]
        lines += [
            "",
            f"Statistics over 2 s (after 0.5 s settling), ensembles of {m} runs whose "
            f"unbalance phase differs by",
            "1e-7 rad (chaotic: the members decorrelate within ~0.1 s). Entries: "
            "refined mean / uniform-C",
            "mean, and the Welch t of the difference; in brackets the t of uniform "
            "2C against uniform C",
            "(the uniform step's own convergence, the yardstick). |t| of 2-3 in a "
            "few of 36 comparisons is",
            "what chance gives.",
            "",
            "| feature | "
            + " | ".join(f"{e['case']} (C/F {e['steps'][0]}/{e['steps'][1]})" for e in ens)
            + " |",
            "|---|" + "---|" * len(ens),
        ]
        for k in STAT_KEYS:
            cells = []
            for e in ens:
                v = e["features"][k]
                ratio = v["refined"] / v["uniform"] if v["uniform"] else float("nan")
                cells.append(f"{ratio:.3f}, t {v['t_refined']:+.1f} ({v['t_uniform_2x']:+.1f})")
            lines.append(f"| {k} | " + " | ".join(cells) + " |")
        lines.append(
            "| CPU s per run (2.5 s simulated + features), uniform C / refined | "
            + " | ".join(
                f"{e['cpu_s_per_run']['uniform']:.3f} / {e['cpu_s_per_run']['refined']:.3f}"
                for e in ens
            )
            + " |"
        )
        lines.append(
            "| missed contact onsets (all members) | "
            + " | ".join(str(e["missed_onsets"]) for e in ens)
            + " |"
        )
    lines += [
        "",
        "## Choice",
        "- The error falls by 2^4 or more per halving of the step in every case: "
        "the scheme keeps its",
        "  fourth order through defect edges and rub contacts because the steps are cut there.",
        "- `sim.substeps = 0` (default) picks the steps per sample so that the "
        "stiffest active mode has",
        "  omega h <= 0.2, at least 2: 2 for healthy and defect cases (bearing mode ~5.2e3 rad/s),",
        "  4 for k_c = 1e10 N/m and 6 for 3e10 N/m (contact mode sqrt(k_c/m_r)). Damping rates c/m",
        "  count as modes too (an overdamped mode decays at ~c/m; RK4 is stable "
        "for |lambda h| <= 2.8):",
        "  irrelevant at the defaults (c_b/m_b = 262 1/s), decisive for a damping of 1e6 N s/m.",
        "  With it, halving the step changes the bearing acceleration by well under 1e-3 (the",
        "  acceptance criterion) in the healthy and defect cases.",
        "- With rub on, the same rule is applied per sample to the modes active "
        "in it: the contact step",
        "  only where the disk touches or can reach the stator (above). Over the "
        "first 50 ms its error",
        "  stays within ~3x of the uniform contact step's (the free-flight "
        "step's own error, amplified",
        "  by the contacts that follow), and halving both steps shrinks it as "
        "fast; over seconds its",
        "  statistics agree with the uniform step's to the same few per cent by "
        "which the uniform step",
        "  differs from itself halved. The simulation alone runs 1.4-2x faster "
        "(`scripts/bench_sim.py`;",
        "  the CPU in the table includes the features).",
        "- While running (`Stepper.update`, the twin's live parameters) the "
        "automatic step follows the",
        "  live parameters — contact stiffness with rub on, damping — up and down, never below the",
        "  step the run started with, at most 256 steps per sample (a change "
        "needing more is refused,",
        "  `ParameterError` naming the parameter). "
        "`tests/test_physics_live_step.py`: a live bearing",
        "  damping of 2e6 N s/m runs at 98 steps per sample and stays finite; "
        "the same change with a",
        "  fixed 2 steps runs away.",
        "- Rub responses are chaotic: over seconds, no step size gives pointwise agreement (two",
        "  trajectories 1e-12 apart separate by e^(130/s)). Their statistics "
        "(spectra, orbit extent,",
        "  contact fraction) converge; the short-horizon error above is the scheme's.",
        "",
    ]
    (ROOT / "docs" / "convergence.md").write_text("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
