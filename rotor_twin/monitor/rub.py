"""Rotor-stator rub indicators on a disk channel (pure functions over window aggregates).

Strong indicators (each worth 1 point at its warn threshold, 2 at its error threshold):

``impacts``
    kurtosis of the (high-passed) disk acceleration -- 3 for Gaussian noise, 1.5 for a
    sine, large for impacts -- counted only if the impacts are **synchronous with the
    rotation**: the samples beyond ``impact_sigma`` RMS cluster in shaft angle
    (mean resultant length of their phases >= ``sync_min``).
``orbit``
    fraction of the window's samples with the disk within ``orbit_tolerance`` of the
    clearance (or beyond), from the displacement channels (needs the clearance).
``subharmonic``
    the larger of the 1/2 x and 1/3 x amplitudes relative to 1 x (dB), counted only when it
    stands >= 10 dB above the order-analysis floor (median amplitude at non-synchronous
    orders 0.25 .. 0.75).

Support indicators (1 point each, only relative to a baseline of the healthy machine at
the same speed): drop of 1 x, growth of 2 x or 3 x, growth of a subharmonic (which must
also stand >= 10 dB above the order floor).

Level: ``ok`` without a strong point, otherwise ``warn`` at 1 point and ``error`` at 2 or
more. The verdict's score is the number of points.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rotor_twin.monitor.alarm import ERROR, OK, WARN

__all__ = ["ORDERS", "order_key", "rub_evaluate"]

ORDERS = (1.0 / 3.0, 0.5, 1.0, 2.0, 3.0)
#: non-synchronous orders whose median amplitude is the noise floor of the order analysis
OFF_ORDERS = tuple(
    k / 24.0 for k in (6, 7, 9, 10, 14, 15, 17, 18)
)  # 0.25 .. 0.75, multiples of 1/24
#: a subharmonic counts only this far above the order-analysis floor (dB)
SUB_ABOVE_FLOOR_DB = 10.0


def phase_concentration(hist: np.ndarray) -> float:
    """How concentrated impacts are in shaft angle: 0 uniform, 1 all in a quarter turn.

    ``(fraction of impacts in the fullest quarter of the bins - 0.25) / 0.75``.
    """
    import numpy as np

    h = np.sort(np.asarray(hist, dtype=float))[::-1]
    tot = h.sum()
    if tot <= 0:
        return 0.0
    q = max(1, h.size // 4)
    return float(max(0.0, (h[:q].sum() / tot - 0.25) / 0.75))


def order_key(o: float) -> str:
    return {1.0 / 3.0: "0.333x", 0.5: "0.5x", 1.0: "1x", 2.0: "2x", 3.0: "3x"}.get(o, f"{o:g}x")


def _db(a: float, b: float) -> float:
    if a <= 0 or b <= 0:
        return -math.inf
    return 20.0 * math.log10(a / b)


def _grade(value: float | None, warn: float, error: float) -> int:
    if value is None:
        return 0
    return 2 if value >= error else 1 if value >= warn else 0


def rub_evaluate(
    stats: dict,
    orders: dict,
    th: Any,
    baseline: dict | None = None,
    orbit_fraction: float | None = None,
    hysteresis: bool = False,
) -> dict:
    """Evaluate the rub indicators of one window.

    Parameters
    ----------
    stats : dict
        ``kurtosis``, ``crest``, ``sync`` (None if too few impacts), ``n_impacts``.
    orders : dict
        ``{order_key: amplitude}`` for 0.333x, 0.5x, 1x, 2x, 3x.
    th : RubThresholds
    baseline : dict, optional
        Order amplitudes of the healthy machine at this speed (same keys).
    orbit_fraction : float, optional
        Fraction of samples at the clearance (None: no displacement/clearance).
    hysteresis : bool
        Use the relaxed (hold) thresholds.

    Returns
    -------
    dict with ``level``, ``points``, ``strong_points`` and ``indicators`` (per indicator:
    value, thresholds, points).
    """
    k = th.hysteresis if hysteresis else 1.0
    d_db = 2.0 if hysteresis else 0.0
    ind = {}
    # impacts synchronous with rotation
    kurt, sync = stats.get("kurtosis"), stats.get("sync")
    synced = sync is not None and sync >= th.sync_min * k
    kw, ke = 3.0 + (th.kurtosis_warn - 3.0) * k, 3.0 + (th.kurtosis_error - 3.0) * k
    p_imp = _grade(kurt, kw, ke) if synced else 0
    ind["impacts"] = {
        "kurtosis": kurt,
        "crest": stats.get("crest"),
        "sync": sync,
        "n_impact_samples": stats.get("n_impacts"),
        "warn": th.kurtosis_warn,
        "error": th.kurtosis_error,
        "sync_min": th.sync_min,
        "points": p_imp,
        "strong": True,
    }
    # orbit at the clearance
    p_orb = (
        _grade(orbit_fraction, th.orbit_warn * k, th.orbit_error * k)
        if orbit_fraction is not None
        else 0
    )
    ind["orbit"] = {
        "fraction": orbit_fraction,
        "warn": th.orbit_warn,
        "error": th.orbit_error,
        "points": p_orb,
        "strong": True,
        "evaluated": orbit_fraction is not None,
    }
    # subharmonics relative to 1x
    a1 = orders.get("1x", 0.0)
    a_sub = max(orders.get("0.5x", 0.0), orders.get("0.333x", 0.0))
    sub = _db(a_sub, a1)
    sub_v = None if not math.isfinite(sub) else sub
    above = _db(a_sub, orders.get("floor", 0.0)) if orders.get("floor", 0.0) > 0 else math.inf
    p_sub = (
        _grade(sub_v, th.subharmonic_warn_db - d_db, th.subharmonic_error_db - d_db)
        if above >= SUB_ABOVE_FLOOR_DB - d_db
        else 0
    )
    ind["subharmonic"] = {
        "re_1x_db": sub_v,
        "above_floor_db": above if math.isfinite(above) else None,
        "warn": th.subharmonic_warn_db,
        "error": th.subharmonic_error_db,
        "min_above_floor_db": SUB_ABOVE_FLOOR_DB,
        "points": p_sub,
        "strong": True,
    }
    support = 0
    if baseline:
        drop = _db(baseline.get("1x", 0.0), a1)
        p_drop = 1 if math.isfinite(drop) and drop >= th.drop_1x_db - d_db / 2 else 0
        grow = max(
            _db(orders.get("2x", 0.0), baseline.get("2x", 0.0)),
            _db(orders.get("3x", 0.0), baseline.get("3x", 0.0)),
        )
        p_grow = 1 if math.isfinite(grow) and grow >= th.growth_db - d_db else 0
        sgrow = max(
            _db(orders.get("0.5x", 0.0), baseline.get("0.5x", 0.0)),
            _db(orders.get("0.333x", 0.0), baseline.get("0.333x", 0.0)),
        )
        # a subharmonic "grows" only if it now stands out of the order floor (else: noise vs noise)
        p_sg = (
            1
            if (
                math.isfinite(sgrow)
                and sgrow >= th.subharmonic_growth_db - d_db
                and above >= SUB_ABOVE_FLOOR_DB - d_db
            )
            else 0
        )
        ind["drop_1x"] = {
            "db": drop if math.isfinite(drop) else None,
            "threshold": th.drop_1x_db,
            "points": p_drop,
            "strong": False,
        }
        ind["growth_2x_3x"] = {
            "db": grow if math.isfinite(grow) else None,
            "threshold": th.growth_db,
            "points": p_grow,
            "strong": False,
        }
        ind["growth_subharmonic"] = {
            "db": sgrow if math.isfinite(sgrow) else None,
            "threshold": th.subharmonic_growth_db,
            "points": p_sg,
            "strong": False,
        }
        support = p_drop + p_grow + p_sg
    strong = p_imp + p_orb + p_sub
    points = strong + support
    level = OK if strong == 0 else (ERROR if points >= 2 else WARN)
    return {"level": level, "points": points, "strong_points": strong, "indicators": ind}
