"""Regime study: where in (speed, e, δ, k_c) do the paper's claims hold?

Three 2-D slices through the paper's operating point, each with the rub clearance δ on the
y axis, plus a healthy map:

* ``speed``: speed × δ at e = 0.05 mm, k_c = 1e10 N/m (rub; rub + 2 mm inner race for the
  BPFI transmission);
* ``kc``: k_c × δ at 59.94 Hz, e = 0.05 mm;
* ``ecc``: e × δ at 59.94 Hz, k_c = 1e10 N/m;
* ``healthy``: speed × e without rub (the healthy orbit, independent of δ and k_c).

Every rub point is simulated at its k_c and at 3 k_c (the paper's 1e10 -> 3e10 step), so the
k_c axis takes the base values 1e6 ... 1e10 N/m and its runs span 1e6 ... 3e10 N/m. Runs go
through :func:`rotor_twin.sweep.runner.run_tasks` (local process pool or a Dask cluster),
each reduced in the worker by :func:`rotor_twin.sweep.paper.measure`. The claim criteria are
those of the claims table (:mod:`rotor_twin.sweep.paper_claims`), evaluated point by point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rotor_twin.sweep.paper import ECC, KC, Settings

DELTA = "rub.clearance_m"
SPEED = "speed_hz"
PAPER_POINT = {SPEED: 59.94, ECC: 5.0e-5, DELTA: 9.5e-6, KC: 1e10}
CLASS_CODE = {"none": 0, "partial": 1, "full_annular": 2}


@dataclass(frozen=True)
class RegimeGrid:
    """The values explored (SI). Each k_c base value is also run at 3x."""

    speeds_hz: tuple
    deltas_m: tuple
    kc_bases: tuple
    eccs_m: tuple
    revs: float = 40.0
    min_duration_s: float = 0.5
    settle_s: float = 0.5


FULL_GRID = RegimeGrid(
    speeds_hz=(
        20.0,
        30.0,
        45.0,
        59.94,
        80.0,
        100.0,
        120.0,
        140.0,
        160.0,
        180.0,
        200.0,
        225.0,
        250.0,
    ),
    deltas_m=(1e-6, 2e-6, 4e-6, 6.5e-6, 9.5e-6, 15e-6, 25e-6, 50e-6),
    kc_bases=(1e6, 1e7, 1e8, 1e9, 1e10),
    eccs_m=(2e-5, 3.5e-5, 4.7e-5, 5e-5, 6e-5, 8e-5, 1e-4),
)
QUICK_GRID = RegimeGrid(
    speeds_hz=(59.94, 150.0),
    deltas_m=(9.5e-6, 50e-6),
    kc_bases=(1e8, 1e10),
    eccs_m=(5e-5, 6e-5),
    revs=12.0,
    min_duration_s=0.2,
    settle_s=0.3,
)


@dataclass
class Slice:
    """One 2-D map: ``x`` values along ``x_key`` against δ; per point the run keys by role."""

    name: str
    title: str
    x_key: str
    x_values: tuple
    x_label: str
    x_scale: float  # display factor (e.g. 1e3 for mm)
    x_log: bool
    fixed: dict
    roles: dict = field(default_factory=dict)  # (j, i) -> {role: run key}
    metrics: dict = field(default_factory=dict)  # name -> (n_delta, n_x) array
    holds: dict = field(default_factory=dict)  # claim id -> (n_delta, n_x) float array (1/0/nan)


def _params(preset: str, updates: dict):
    from rotor_twin.physics.params import load_preset

    return load_preset(preset).with_updates(updates)


def plan(grid: RegimeGrid) -> tuple[dict[str, dict], list[Slice], dict]:
    """-> (tasks by key, slices, healthy roles {(speed, e): key}). Keys are the parameter JSON,
    so a run shared by two slices (the paper's point) is simulated once."""
    tasks: dict[str, dict] = {}

    def add(preset: str, upd: dict) -> str:
        p = _params(preset, upd)
        key = p.to_json()
        if key not in tasks:
            speed = float(p[SPEED])
            tasks[key] = {
                "key": key,
                "params_json": key,
                "duration_s": max(grid.min_duration_s, grid.revs / speed),
                "settle_s": grid.settle_s,
            }
        return key

    healthy: dict = {}

    def h(speed: float, e: float) -> str:
        if (speed, e) not in healthy:
            healthy[(speed, e)] = add("healthy", {SPEED: speed, ECC: e})
        return healthy[(speed, e)]

    e0, s0, k0 = PAPER_POINT[ECC], PAPER_POINT[SPEED], PAPER_POINT[KC]
    slices = [
        Slice("speed", "speed × δ (e = 0.05 mm, k_c = 1e10 N/m)", SPEED, grid.speeds_hz,
              "speed [Hz]", 1.0, False, {ECC: e0, KC: k0}),
        Slice("kc", "k_c × δ (59.94 Hz, e = 0.05 mm; each point also at 3 k_c)", KC,
              grid.kc_bases, "k_c [N/m]", 1.0, True, {SPEED: s0, ECC: e0}),
        Slice("ecc", "e × δ (59.94 Hz, k_c = 1e10 N/m)", ECC, grid.eccs_m, "e [mm]", 1e3,
              False, {SPEED: s0, KC: k0}),
    ]  # fmt: skip
    for s in slices:
        for i, xv in enumerate(s.x_values):
            for j, d in enumerate(grid.deltas_m):
                pt = {**s.fixed, s.x_key: float(xv), DELTA: float(d)}
                kc = pt[KC]
                base = {SPEED: pt[SPEED], ECC: pt[ECC], DELTA: pt[DELTA]}
                r = {
                    "k": add("rub", {**base, KC: kc}),
                    "k3": add("rub", {**base, KC: 3 * kc}),
                    "healthy": h(pt[SPEED], pt[ECC]),
                }
                if s.name == "speed":
                    r["inner"] = add("rub_inner", {**base, KC: kc})
                s.roles[(j, i)] = r
    for sp in grid.speeds_hz:
        for e in grid.eccs_m:
            h(float(sp), float(e))
    return tasks, slices, healthy


def regime_task(task: dict) -> dict[str, Any]:
    """Worker: simulate one regime point and keep the scalar metrics the criteria need."""
    from rotor_twin.errors import RotorTwinError, RunawayError
    from rotor_twin.physics.params import Params
    from rotor_twin.physics.rotor import Rotor
    from rotor_twin.sweep.paper import measure

    import time

    c0 = time.process_time()
    out: dict[str, Any] = {"key": task["key"], "status": "ok", "error": "", "cpu_s": 0.0}
    st = Settings(duration_s=task["duration_s"], settle_s=task["settle_s"], divergence_s=0.0)
    try:
        run = Rotor(Params.from_json(task["params_json"])).simulate(
            task["duration_s"], settle_s=task["settle_s"]
        )
        m = measure(run, st)
    except RunawayError as err:
        out.update(status="runaway", error=str(err), cpu_s=time.process_time() - c0)
        return out
    except RotorTwinError as err:
        out.update(status="error", error=str(err), cpu_s=time.process_time() - c0)
        return out
    out["cpu_s"] = time.process_time() - c0
    f = m["features"]
    t = m["transmission"]["bpfi"]
    out["m"] = {
        "peak_radius_m": m["disk_peak_radius_m"],
        "x_peak_m": m["disk_x_peak_m"],
        "one_x_m": m["disk_x_orders"][1.0],
        "half_m": m["disk_x_orders"][0.5],
        "third_m": m["disk_x_orders"][1 / 3],
        "disk_3x_m": m["disk_x_orders"][3.0],
        "disk_4x_m": m["disk_x_orders"][4.0],
        "bear_3x": m["bearing_left_ax_orders"][3.0],
        "bear_4x": m["bearing_left_ax_orders"][4.0],
        "bear_5x": m["bearing_left_ax_orders"][5.0],
        "nonsync": m["disk_x_nonsync_fraction"],
        "contact_fraction": m["contact_fraction"],
        "arcs": f["contact_arcs_per_rev"],
        "rub_class": f["rub_class"],
        "raw_ratio": t["raw_disk"]["amp"] / t["raw_bearing"]["amp"],
        "env_ratio": t["env_disk"]["amp"] / t["env_bearing"]["amp"],
    }
    return out


# ------------------------------------------------------------------ criteria


def _get(res: dict, key: str, name: str) -> float:
    r = res.get(key)
    if r is None or r.get("status") != "ok":
        return math.nan
    v = r["m"][name]
    if name == "rub_class":
        return float(CLASS_CODE.get(v, math.nan)) if v is not None else math.nan
    return float(v)


def _b(cond: bool, *vals: float) -> float:
    return math.nan if any(not np.isfinite(v) for v in vals) else float(bool(cond))


def evaluate(slices: list[Slice], res: dict, grid: RegimeGrid) -> None:
    """Fill every slice's ``metrics`` and ``holds`` (1 holds, 0 not, nan failed / n/a)."""
    nd = len(grid.deltas_m)
    for s in slices:
        nx = len(s.x_values)
        M: dict[str, np.ndarray] = {}
        H: dict[str, np.ndarray] = {}

        def arr(nx: int = nx) -> np.ndarray:
            return np.full((nd, nx), np.nan)

        for name in (
            "healthy_over_delta",
            "class",
            "arcs",
            "contact_fraction",
            "one_x_change",
            "nonsync_ratio",
            "sub_rel",
            "x_peak_m",
            "env_ratio",
            "raw_ratio",
            "one_x_m",
        ):
            M[name] = arr()  # fmt: skip
        for cid in ("2", "2b", "3a", "3b", "4b", "5a", "5a_petals", "5b", "5c", "5d"):
            H[cid] = arr()
        for (j, i), r in s.roles.items():
            d = grid.deltas_m[j]
            hp = _get(res, r["healthy"], "peak_radius_m")
            a1, a3 = _get(res, r["k"], "one_x_m"), _get(res, r["k3"], "one_x_m")
            cls = _get(res, r["k"], "rub_class")
            arcs = _get(res, r["k"], "arcs")
            ns, ns_h = _get(res, r["k"], "nonsync"), _get(res, r["healthy"], "nonsync")
            ns3 = _get(res, r["k3"], "nonsync")
            M["healthy_over_delta"][j, i] = hp / d
            M["class"][j, i] = cls
            M["arcs"][j, i] = arcs
            M["contact_fraction"][j, i] = _get(res, r["k"], "contact_fraction")
            M["one_x_m"][j, i] = a1
            chg = (a3 - a1) / a1 if a1 > 0 else math.nan
            M["one_x_change"][j, i] = chg
            M["nonsync_ratio"][j, i] = ns / ns_h if ns_h > 0 else math.nan
            sub = max(_get(res, r["k"], "half_m"), _get(res, r["k"], "third_m"))
            M["sub_rel"][j, i] = sub / a1 if a1 > 0 else math.nan
            M["x_peak_m"][j, i] = _get(res, r["k"], "x_peak_m")
            # claim 2: 1x falls by 20 % (criterion of the table: within 5 points of -20 %)
            H["2"][j, i] = _b(abs(chg + 0.20) <= 0.05, chg)
            # claim 4b: the rub peak within 10 % of the paper's 320 um
            H["4b"][j, i] = _b(abs(M["x_peak_m"][j, i] / 3.2e-4 - 1) < 0.1, M["x_peak_m"][j, i])
            # claim 5a: partial rub with >= 2 contacts per rev, from a healthy orbit inside delta
            petals = cls == 1 and arcs >= 2
            H["5a_petals"][j, i] = _b(petals, cls, arcs)
            H["5a"][j, i] = _b(petals and hp < d, cls, arcs, hp)
            # claim 5c: non-synchronous share > 3x healthy, at k_c and at 3 k_c
            H["5c"][j, i] = _b(ns > 3 * ns_h and ns3 > 3 * ns_h, ns, ns3, ns_h)
            # claim 5d: 4x grows by > 10 % from k_c to 3 k_c and stands above its neighbours
            b4, b4_3 = _get(res, r["k"], "bear_4x"), _get(res, r["k3"], "bear_4x")
            d4, d4_3 = _get(res, r["k"], "disk_4x_m"), _get(res, r["k3"], "disk_4x_m")
            b3, b5 = _get(res, r["k3"], "bear_3x"), _get(res, r["k3"], "bear_5x")
            d3 = _get(res, r["k3"], "disk_3x_m")
            grows = b4_3 > 1.1 * b4 or d4_3 > 1.1 * d4
            prom = (b4_3 > b3 and b4_3 > b5) or d4_3 > d3
            H["5d"][j, i] = _b(grows and prom, b4, b4_3, d4, d4_3, b3, b5, d3)
            if "inner" in r:
                er, rr = _get(res, r["inner"], "env_ratio"), _get(res, r["inner"], "raw_ratio")
                M["env_ratio"][j, i], M["raw_ratio"][j, i] = er, rr
                H["3a"][j, i] = _b(rr < 0.01, rr)
                H["3b"][j, i] = _b(er < 0.01, er)
        if s.name == "ecc":  # trends along e, at each delta: compare with the previous e
            for j in range(nd):
                for i in range(1, nx):
                    a_prev, a_now = M["one_x_m"][j, i - 1], M["one_x_m"][j, i]
                    H["2b"][j, i] = _b(a_now < a_prev, a_prev, a_now)
                    c_prev, c_now = M["contact_fraction"][j, i - 1], M["contact_fraction"][j, i]
                    full = M["class"][j, i] == 2
                    H["5b"][j, i] = _b(c_now > c_prev and full, c_prev, c_now, M["class"][j, i])
        s.metrics, s.holds = M, H


@dataclass
class Healthy:
    """The healthy map: speed × e; the disk's peak |x| and peak radius."""

    speeds_hz: tuple
    eccs_m: tuple
    x_peak_m: np.ndarray
    peak_radius_m: np.ndarray
    holds_4a: np.ndarray  # within 10 % of the paper's 120 um


def healthy_map(grid: RegimeGrid, hroles: dict, res: dict) -> Healthy:
    ns, ne = len(grid.speeds_hz), len(grid.eccs_m)
    xp, pr = np.full((ne, ns), np.nan), np.full((ne, ns), np.nan)
    for i, sp in enumerate(grid.speeds_hz):
        for j, e in enumerate(grid.eccs_m):
            k = hroles[(float(sp), float(e))]
            xp[j, i] = _get(res, k, "x_peak_m")
            pr[j, i] = _get(res, k, "peak_radius_m")
    h4 = np.where(np.isfinite(xp), (np.abs(xp / 1.2e-4 - 1) < 0.1).astype(float), np.nan)
    return Healthy(tuple(grid.speeds_hz), tuple(grid.eccs_m), xp, pr, h4)


# ------------------------------------------------------------------ regions in words

#: claim id -> (slice name, what the map shows)
CLAIM_SLICES = {
    "2": ("speed", "kc", "ecc"),
    "2b": ("ecc",),
    "3a": ("speed",),
    "3b": ("speed",),
    "4a": ("healthy",),
    "4b": ("speed", "kc"),
    "4c": ("ecc",),
    "5a": ("speed", "kc", "ecc"),
    "5b": ("ecc",),
    "5c": ("speed", "kc", "ecc"),
    "5d": ("kc", "speed"),
}


def _fmt_axis(s_name: str, v: float) -> str:
    if s_name in ("speed", "healthy_speed"):
        return f"{v:g} Hz"
    if s_name == "kc":
        return f"{v:.0e} N/m"
    if s_name == "ecc":
        return f"{v * 1e3:g} mm"
    return f"{v:g}"


def _range(vals: list[float], fmt) -> str:
    vals = sorted(set(vals))
    return fmt(vals[0]) if len(vals) == 1 else f"{fmt(vals[0])}–{fmt(vals[-1])}"


def describe_region(mask: np.ndarray, s: Slice, grid: RegimeGrid) -> str:
    """'N of M points: speed a–b Hz, δ c–d µm' (or 'nowhere')."""
    ok = np.isfinite(mask)
    n, tot = int(np.nansum(mask)), int(ok.sum())
    if tot == 0:
        return f"{s.name}: no valid points"
    if n == 0:
        return f"{s.name}: nowhere ({tot} points)"
    jj, ii = np.nonzero(mask == 1)
    xs = [s.x_values[i] for i in ii]
    ds = [grid.deltas_m[j] for j in jj]
    return (
        f"{s.name}: {n} of {tot} points, {s.x_label.split(' [')[0]} "
        f"{_range(xs, lambda v: _fmt_axis(s.name, v))} × δ "
        f"{_range(ds, lambda v: f'{v * 1e6:g}')} µm"
    )


def at_paper_point(mask: np.ndarray, s: Slice, grid: RegimeGrid) -> float:
    """The mask's value at the paper's operating point in this slice (nan if not on the grid)."""
    try:
        i = list(s.x_values).index(PAPER_POINT[s.x_key])
        j = list(grid.deltas_m).index(PAPER_POINT[DELTA])
    except ValueError:
        return math.nan
    return float(mask[j, i])


@dataclass
class RegimeResult:
    grid: RegimeGrid
    slices: list
    healthy: Healthy
    n_runs: int
    n_failed: int
    cpu_s: float
    wall_s: float

    def slice(self, name: str) -> Slice:
        return next(s for s in self.slices if s.name == name)

    def region(self, cid: str) -> str:
        """Where claim ``cid`` holds, over every slice that measures it."""
        parts = []
        for name in CLAIM_SLICES.get(cid, ()):
            if name == "healthy":
                m = self.healthy.holds_4a
                n = int(np.nansum(m))
                if n == 0:
                    parts.append(f"healthy: nowhere ({int(np.isfinite(m).sum())} points)")
                else:
                    jj, ii = np.nonzero(m == 1)
                    sp = _range([self.healthy.speeds_hz[i] for i in ii], lambda v: f"{v:g}")
                    ec = _range([self.healthy.eccs_m[j] for j in jj], lambda v: f"{v * 1e3:g}")
                    parts.append(f"healthy: {n} points, speed {sp} Hz × e {ec} mm")
                continue
            s = self.slice(name)
            key = "4b" if cid == "4c" else cid
            parts.append(describe_region(s.holds[key], s, self.grid))
        if parts and all("nowhere" in p or "no valid" in p for p in parts):
            return "nowhere in the explored ranges (" + "; ".join(parts) + ")"
        return "; ".join(parts) if parts else "not part of the regime study"


def finish(
    grid: RegimeGrid, slices: list[Slice], hroles: dict, results: list[dict], wall_s: float
) -> RegimeResult:
    """Evaluate finished :func:`regime_task` results (any order) into a :class:`RegimeResult`."""
    res = {r["key"]: r for r in results}
    evaluate(slices, res, grid)
    hm = healthy_map(grid, hroles, res)
    failed = sum(1 for r in results if r["status"] != "ok")
    cpu = float(sum(r.get("cpu_s", 0.0) for r in results))
    return RegimeResult(grid, slices, hm, len(results), failed, cpu, wall_s)


def ordered_tasks(tasks: dict[str, dict]) -> list[dict]:
    """The tasks, longest records first (the pool then finishes evenly)."""
    return sorted(tasks.values(), key=lambda t: -t["duration_s"])


def run_regime(
    grid: RegimeGrid,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    executor: Any = None,
) -> RegimeResult:
    """Plan, simulate (in parallel: local processes or ``scheduler``, a Dask address) and
    evaluate the regime study."""
    import time

    from rotor_twin.sweep.runner import run_tasks

    tasks, slices, hroles = plan(grid)
    t0 = time.perf_counter()
    out = run_tasks(
        regime_task,
        ordered_tasks(tasks),
        jobs=jobs,
        scheduler=scheduler,
        progress=progress,
        desc="regime map",
        executor=executor,
    )
    return finish(grid, slices, hroles, out, time.perf_counter() - t0)
