"""What one worker does for one grid point: simulate, then reduce the run to a small result.

The functions take one plain ``dict`` task (picklable, JSON-able parameters) and return a
plain ``dict``, so the same code runs in-process, in a spawned ProcessPoolExecutor worker
or on a Dask worker. A simulation that runs away, or a parameter set the model refuses,
gives a row with ``status`` ``"runaway"`` / ``"error"`` and the message, not a crash of the
whole sweep.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from rotor_twin.errors import InputError, RotorTwinError, RunawayError


def make_task(
    index: int,
    params,
    point: dict,
    duration_s: float | None = None,
    revs: float | None = None,
    settle_s: float | None = None,
    **extra,
) -> dict[str, Any]:
    """A task for the worker functions. Exactly one of ``duration_s`` / ``revs`` (revolutions
    at the point's ``speed_hz``)."""
    if revs is not None:
        speed = float(params["speed_hz"])
        if not speed > 0:
            raise InputError(
                f"--revs needs speed_hz > 0 (the grid point {point} has speed_hz = {speed:g})"
            )
        duration_s = float(revs) / speed
    return {
        "index": int(index),
        "params_json": params.to_json(),
        "point": dict(point),
        "duration_s": float(duration_s),
        "settle_s": None if settle_s is None else float(settle_s),
        **extra,
    }


def _simulate(task):
    from rotor_twin.physics.params import Params
    from rotor_twin.physics.rotor import Rotor

    params = Params.from_json(task["params_json"])
    rotor = Rotor(params)
    return rotor.simulate(task["duration_s"], settle_s=task["settle_s"])


def _settle_of(task):
    if task["settle_s"] is not None:
        return task["settle_s"]
    import json

    return float(json.loads(task["params_json"])["sim.settle_s"])


def _base_row(task) -> dict[str, Any]:
    return {
        "run_index": task["index"],
        **task["point"],
        "status": "ok",
        "error": "",
        "sim_duration_s": task["duration_s"],
        "sim_settle_s": _settle_of(task),
    }


def simulate_features(task: dict) -> dict[str, Any]:
    """Simulate one grid point and return its feature row (``run_features`` + the point)."""
    from rotor_twin.analysis import FEATURE_KEYS, run_features

    row = _base_row(task)
    t0, c0 = time.perf_counter(), time.process_time()
    feats = {k: math.nan for k in FEATURE_KEYS}
    feats.update(rub_class=None, bearing=None, radius_reference=None)
    try:
        run = _simulate(task)
        t1, c1 = time.perf_counter(), time.process_time()
        row.update(sim_wall_s=t1 - t0, sim_cpu_s=c1 - c0)
        feats = run_features(run, **task.get("feature_kw", {}))
        row.update(feature_wall_s=time.perf_counter() - t1, feature_cpu_s=time.process_time() - c1)
    except RunawayError as err:
        row.update(
            status="runaway",
            error=str(err),
            sim_wall_s=time.perf_counter() - t0,
            sim_cpu_s=time.process_time() - c0,
            feature_wall_s=0.0,
            feature_cpu_s=0.0,
        )
    except RotorTwinError as err:
        row.update(
            status="error",
            error=str(err),
            sim_wall_s=time.perf_counter() - t0,
            sim_cpu_s=time.process_time() - c0,
            feature_wall_s=0.0,
            feature_cpu_s=0.0,
        )
    row.update(feats)
    return row


def simulate_poincare(task: dict) -> dict[str, Any]:
    """Simulate one grid point and return the disk's Poincaré points (about the stator centre).

    Result: ``index``, ``status``, ``error``, and arrays ``x``, ``y`` (m) and ``vx`` (m/s) at
    the crossings of shaft angle ``task["angle0"] + 2 pi n``.
    """
    from rotor_twin.analysis import poincare_section

    out = {"index": task["index"], "point": task["point"], "status": "ok", "error": ""}
    empty = np.zeros(0)
    try:
        run = _simulate(task)
        xs, ys = run.info.get("stator_center_m", (0.0, 0.0))
        ps = poincare_section(
            run["shaft_angle"],
            run["disk_x"] - xs,
            run["disk_y"] - ys,
            run["disk_vx"],
            angle0=float(task.get("angle0", 0.0)),
            interp="cubic",
        )
        pts = ps.points
        out.update(x=pts[:, 0].copy(), y=pts[:, 1].copy(), vx=pts[:, 2].copy())
    except RunawayError as err:
        out.update(status="runaway", error=str(err), x=empty, y=empty, vx=empty)
    except RotorTwinError as err:
        out.update(status="error", error=str(err), x=empty, y=empty, vx=empty)
    return out


def warm_up() -> float:
    """Load (or compile) the numba kernels in this process; returns the seconds it took."""
    t0 = time.perf_counter()
    from rotor_twin.physics.params import load_preset
    from rotor_twin.physics.rotor import Rotor

    p = load_preset("rub_inner").with_updates({"outer_defect.enabled": True})
    Rotor(p).simulate(0.01, settle_s=0.0)
    return time.perf_counter() - t0
