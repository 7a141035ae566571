"""Run the paper's studies and write ``REPORT.md`` with figures, the claims table and details.

The pieces: :mod:`~rotor_twin.sweep.paper` (cases and measurements),
:mod:`~rotor_twin.sweep.paper_claims` (typed claim results),
:mod:`~rotor_twin.sweep.paper_render` (the markdown), :mod:`~rotor_twin.sweep.regime` and
:mod:`~rotor_twin.sweep.printed` (where the claims hold; the printed equations). The rub
response is chaotic, so the report compares statistics (order amplitudes with their spread
over windows, spectra, contact statistics), never waveforms.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

from rotor_twin.sweep.paper import (
    EXTRA_CASES,
    Settings,
    digest_task,
    divergence_task,
    studies,
)
from rotor_twin.sweep.paper_claims import Claims
from rotor_twin.sweep.paper_fmt import _git_commit
from rotor_twin.sweep.paper_render import ReportData, claims_records, render_markdown
from rotor_twin.sweep.runner import local_cores, local_pool, run_tasks

DISK_PANELS = ("time", "zoom", "phase", "poincare", "orbit", "spectrum")
BEARING_PANELS = ("time", "zoom", "phase", "poincare", "orbit", "spectrum", "envelope")


# ------------------------------------------------------------------ running


def _render_task(task):
    from rotor_twin.plotting import comparison_figure, save_figure

    fig = comparison_figure(task["cases"], panels=task["panels"], title=task["title"])
    save_figure(fig, task["path"], dpi=task["dpi"])
    return str(task["path"])


def run_studies(st: Settings, jobs=None, progress=None, executor=None):
    """Simulate every distinct case once, plus the chaos check and a healthy run-up.

    Returns (study list, {params_json: digest}, {(study, label): params_json},
    {params_json: Params},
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
    """Measure the claims, render ``REPORT.md`` and write it with ``claims.json``."""
    claims = Claims(all_studies, digests, keys, params_of, divergence, st, runup).build()
    data = ReportData(
        st, all_studies, digests, keys, claims, figures, timing, jobs, _git_commit(repo_root),
        sag_m, regime, printed,
    )  # fmt: skip
    path = out_dir / "REPORT.md"
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(render_markdown(data))
    tmp.replace(path)
    (out_dir / "claims.json").write_text(
        json.dumps(claims_records(data), indent=1, ensure_ascii=False)
    )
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
    """Run everything and write ``out_dir/REPORT.md`` (+ figures, claims.json).

    Returns the report path. ``scheduler``: a Dask address for the regime study."""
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
                    "title": f"{s.title} ({s.figures}) — "
                    f"{'disk' if body == 'disk' else 'left bearing'}",
                    "path": out / name,
                    "dpi": dpi,
                }
            )
            figs[(s.id, body)] = name
    run_tasks(_render_task, tasks, jobs=jobs, progress=progress, desc="figures", executor=pool)
    return figs
