"""High-level sweeps: a feature table over a parameter grid, and bifurcation data."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any
from collections.abc import Mapping, Sequence

import numpy as np

from rotor_twin.errors import InputError
from rotor_twin.sweep.grid import Vary, grid_points, validate_points
from rotor_twin.sweep.runner import run_tasks
from rotor_twin.sweep.worker import make_task, simulate_features, simulate_poincare


def base_params(
    preset: str | None = None, config: str | None = None, sets: Sequence[str] | None = None
):
    """The fixed part of a sweep: a preset (default ``healthy``) or TOML file, plus ``--set``
    items."""
    from rotor_twin.physics.params import Params, load_preset, parse_set

    base = Params.from_toml(config) if config else load_preset(preset or "healthy")
    return base.with_updates(parse_set(list(sets or [])))


def _check_duration(duration_s, revs, settle_s):
    if (duration_s is None) == (revs is None):
        raise InputError("give exactly one of --duration and --revs")
    for name, v, lo_open in (
        ("--duration", duration_s, True),
        ("--revs", revs, True),
        ("--settle", settle_s, False),
    ):
        if v is None:
            continue
        if not (
            isinstance(v, (int, float)) and math.isfinite(v) and (v > 0 if lo_open else v >= 0)
        ):
            raise InputError(
                f"{name} = {v!r}: allowed: a finite number {'>' if lo_open else '>='} 0"
            )


def _tasks(base, varies, duration_s, revs, settle_s, **extra):
    points = grid_points(varies)
    params = validate_points(base, points)
    return [
        make_task(i, p, pt, duration_s=duration_s, revs=revs, settle_s=settle_s, **extra)
        for i, (p, pt) in enumerate(zip(params, points, strict=True))
    ]


def sweep_meta(base, varies: Sequence[Vary], duration_s, revs, settle_s, **more) -> dict[str, Any]:
    from rotor_twin import __version__

    changed = {k: v for k, v in base.items() if v != _defaults()[k]}
    return {
        "rotor_twin_version": __version__,
        "vary": [{"key": v.key, "values": list(v.values), "spec": v.text} for v in varies],
        "duration_s": duration_s,
        "revs": revs,
        "settle_s": settle_s if settle_s is not None else base["sim.settle_s"],
        "base_changed_from_defaults": changed,
        "base_params": dict(base),
        **more,
    }


def _defaults():
    from rotor_twin.physics.params import DEFAULTS

    return DEFAULTS


def run_sweep(
    base,
    varies: Sequence[Vary],
    duration_s: float | None = 1.0,
    settle_s: float | None = None,
    revs: float | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    feature_kw: Mapping[str, Any] | None = None,
    connect_timeout_s: float = 20.0,
):
    """Simulate every grid point and return ``(rows, meta)``; one feature row per point, in
    grid order.

    Row keys: ``run_index``, the swept parameters (dotted keys), ``status`` (``ok`` /
    ``runaway`` / ``error``), ``error``, ``sim_duration_s``, ``sim_settle_s``,
    ``sim_wall_s``, ``feature_wall_s``, ``sim_cpu_s``, ``feature_cpu_s`` and every key of
    :data:`rotor_twin.analysis.FEATURE_KEYS`.
    """
    _check_duration(duration_s, revs, settle_s)
    tasks = _tasks(base, varies, duration_s, revs, settle_s, feature_kw=dict(feature_kw or {}))
    t0 = time.perf_counter()
    rows = run_tasks(
        simulate_features,
        tasks,
        jobs=jobs,
        scheduler=scheduler,
        progress=progress,
        desc="sweep",
        connect_timeout_s=connect_timeout_s,
    )
    meta = sweep_meta(
        base,
        varies,
        duration_s,
        revs,
        settle_s,
        wall_s=time.perf_counter() - t0,
        n_runs=len(rows),
        scheduler=scheduler or None,
        jobs=None if scheduler else jobs,
    )
    return rows, meta


def run_bifurcation(
    base,
    vary: Vary,
    duration_s: float | None = 1.0,
    settle_s: float | None = None,
    revs: float | None = None,
    angle0: float = 0.0,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    connect_timeout_s: float = 20.0,
) -> dict[str, Any]:
    """Poincaré points of the disk for every value of one swept parameter.

    Returns a dict of arrays: ``values`` (n,), ``status`` (n,), ``error`` (n,),
    ``n_points`` (n,), and, concatenated over the grid, ``index`` (M,) (grid position of each
    point), ``x_m``, ``y_m`` (about the stator centre) and ``vx_m_per_s``; plus ``key``,
    ``unit`` and ``meta``.
    """
    from rotor_twin.physics.params import SPECS

    _check_duration(duration_s, revs, settle_s)
    tasks = _tasks(base, [vary], duration_s, revs, settle_s, angle0=float(angle0))
    t0 = time.perf_counter()
    res = run_tasks(
        simulate_poincare,
        tasks,
        jobs=jobs,
        scheduler=scheduler,
        progress=progress,
        desc="bifurcation",
        connect_timeout_s=connect_timeout_s,
    )
    n_pts = np.array([r["x"].size for r in res], dtype=np.int64)
    meta = sweep_meta(
        base,
        [vary],
        duration_s,
        revs,
        settle_s,
        angle0_rad=float(angle0),
        wall_s=time.perf_counter() - t0,
        n_runs=len(res),
        scheduler=scheduler or None,
    )
    return {
        "key": vary.key,
        "unit": SPECS[vary.key].unit,
        "values": np.array([float(v) for v in vary.values]),
        "status": np.array([r["status"] for r in res], dtype=np.str_),
        "error": np.array([r["error"] for r in res], dtype=np.str_),
        "n_points": n_pts,
        "index": np.repeat(np.arange(len(res), dtype=np.int64), n_pts),
        "x_m": np.concatenate([r["x"] for r in res]) if res else np.zeros(0),
        "y_m": np.concatenate([r["y"] for r in res]) if res else np.zeros(0),
        "vx_m_per_s": np.concatenate([r["vx"] for r in res]) if res else np.zeros(0),
        "meta": meta,
    }


def save_bifurcation(
    result: Mapping[str, Any], png_path, coordinate: str = "x", dpi: int = 130
) -> tuple[Path, Path]:
    """Write the diagram (PNG) and its data (``.npz`` beside it, same stem)."""
    import os

    from rotor_twin.plotting import bifurcation_figure, save_figure

    png = Path(png_path)
    if png.suffix.lower() != ".png":
        raise InputError(
            f"--out {str(png)!r}: the diagram must end in .png (the data go beside it as .npz)"
        )
    npz = png.with_suffix(".npz")
    if coordinate not in ("x", "y"):
        raise InputError(f"--coordinate = {coordinate!r}: allowed: x, y")
    col = f"{coordinate}_m"
    fig = bifurcation_figure(
        result["values"],
        result["index"],
        result[col],
        result["key"],
        result["unit"],
        status=result["status"],
        coordinate=coordinate,
    )
    save_figure(fig, png, dpi=dpi)
    tmp = npz.with_name(npz.name + ".part")
    try:
        with open(tmp, "wb") as fh:
            np.savez(
                fh,
                key=np.str_(result["key"]),
                unit=np.str_(result["unit"]),
                values=result["values"],
                status=result["status"],
                error=result["error"],
                n_points=result["n_points"],
                index=result["index"],
                x_m=result["x_m"],
                y_m=result["y_m"],
                vx_m_per_s=result["vx_m_per_s"],
                meta_json=np.str_(json.dumps(result["meta"], sort_keys=True, default=str)),
            )
        os.replace(tmp, npz)
    except OSError as err:
        raise InputError(f"{str(npz)!r}: cannot write ({err.strerror or err})") from None
    return png, npz
