"""Orbit metrics and rotor-stator rub classification.

Rub classification (thresholds are keyword arguments):

* ``"none"``: contact fraction <= ``min_contact_fraction`` (default 0, i.e.
  not a single contact sample).
* ``"full_annular"``: with a shaft angle, at least ``full_revs_fraction``
  (default 0.8) of the whole revolutions are in contact for at least
  ``full_fraction`` (default 0.95) of their samples; without a shaft angle,
  the overall contact fraction is >= ``full_fraction``.
* ``"partial"``: anything in between (intermittent contact, typically one
  or a few contact arcs per revolution).
* ``None``: neither ``clearance`` nor ``contact`` given -- cannot classify.
"""

from __future__ import annotations

import math

import numpy as np

from rotor_twin.analysis._util import as_signal, check_angle
from rotor_twin.errors import InputError, ParameterError

__all__ = ["orbit_metrics", "contact_arcs_per_rev", "per_rev_contact_fraction"]

_TWO_PI = 2.0 * math.pi


def _rev_slices(shaft_angle):
    """Index ranges [start, stop) of whole revolutions counted from shaft_angle[0]."""
    phi = shaft_angle
    n_rev = int(np.floor((phi[-1] - phi[0]) / _TWO_PI + 1e-9))
    if n_rev < 1:
        return []
    edges = np.searchsorted(phi, phi[0] + _TWO_PI * np.arange(n_rev + 1), side="left")
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def _contact_flags(contact, n):
    c = np.asarray(contact)
    if c.shape != (n,):
        raise InputError(f"contact: expected shape ({n},), got {c.shape}")
    if c.dtype.kind == "f" and not np.all(np.isfinite(c)):
        raise InputError("contact: contains NaN")
    return c.astype(float) > 0.5


def per_rev_contact_fraction(contact, shaft_angle):
    """Fraction of the samples of each whole revolution that are in contact.

    Parameters
    ----------
    contact : array_like of bool or 0/1, ``(N,)``
    shaft_angle : array_like, ``(N,)``
        Unwrapped, non-decreasing shaft angle in rad; revolutions are counted
        from ``shaft_angle[0]``.

    Returns
    -------
    ndarray
        One value in [0, 1] per whole revolution (empty if < 1 revolution).

    Examples
    --------
    >>> phi = np.linspace(0, 4 * np.pi, 401)
    >>> per_rev_contact_fraction(np.sin(phi) > 0, phi).round(2)
    array([0.5, 0.5])
    """
    phi = check_angle(shaft_angle)
    c = _contact_flags(contact, phi.size)
    return np.array([c[a:b].mean() for a, b in _rev_slices(phi)], dtype=float)


def contact_arcs_per_rev(contact, shaft_angle):
    """Mean number of separate contact arcs per whole revolution.

    Each revolution is treated as circular (an arc running over the
    revolution boundary counts once); a revolution entirely in contact has 1
    arc, one without contact 0.

    Parameters
    ----------
    contact : array_like of bool or 0/1, ``(N,)``
    shaft_angle : array_like, ``(N,)``
        Unwrapped shaft angle in rad.

    Returns
    -------
    float
        Mean arcs per revolution (``nan`` if the record has < 1 revolution).

    Examples
    --------
    >>> phi = np.linspace(0, 6 * np.pi, 3001)
    >>> contact_arcs_per_rev(np.cos(3 * phi) > 0.5, phi)   # 3 impacts per rev
    3.0
    """
    phi = check_angle(shaft_angle)
    c = _contact_flags(contact, phi.size)
    counts = []
    for a, b in _rev_slices(phi):
        seg = c[a:b]
        if seg.all():
            counts.append(1)
            continue
        rises = int(np.count_nonzero(seg[1:] & ~seg[:-1]))
        if seg[0] and not seg[-1]:
            rises += 1  # arc starting at the revolution start (circular)
        counts.append(rises)
    return float(np.mean(counts)) if counts else float("nan")


def orbit_metrics(
    x,
    y,
    center=(0.0, 0.0),
    clearance=None,
    contact=None,
    shaft_angle=None,
    min_contact_fraction=0.0,
    full_fraction=0.95,
    full_revs_fraction=0.8,
):
    """Radius statistics, contact fraction and rub class of an orbit.

    Parameters
    ----------
    x, y : array_like
        Orbit coordinates in m, ``(N,)``.
    center : (float, float) or "mean", optional
        Reference point in m (e.g. the stator centre); ``"mean"`` uses the
        mean position. Default ``(0, 0)``.
    clearance : float, optional
        Radial clearance in m; samples with ``radius >= clearance`` are in
        contact (used when ``contact`` is None).
    contact : array_like of bool or 0/1, optional
        Contact flag per sample (e.g. the run file's ``disk_contact``);
        takes precedence over ``clearance``.
    shaft_angle : array_like, optional
        Unwrapped shaft angle in rad; enables per-revolution statistics.
    min_contact_fraction, full_fraction, full_revs_fraction : float, optional
        Classification thresholds (see module notes).

    Returns
    -------
    dict
        ``peak_radius_m``, ``mean_radius_m``, ``min_radius_m``,
        ``rms_radius_m``, ``center_m`` ``(cx, cy)``, ``contact_fraction``
        (``nan`` if not determinable), ``rub`` (``"none"``, ``"partial"``,
        ``"full_annular"`` or None), and, with ``shaft_angle``:
        ``n_revs``, ``contact_arcs_per_rev``, ``full_contact_revs_fraction``
        (fraction of revolutions in contact >= ``full_fraction`` of the time).
        With ``clearance``: ``peak_penetration_m`` = max(peak radius -
        clearance, 0).

    Examples
    --------
    >>> a = np.linspace(0, 20 * np.pi, 2001)
    >>> m = orbit_metrics(1e-4 * np.cos(a), 1e-4 * np.sin(a), clearance=0.8e-4)
    >>> m["rub"], round(m["contact_fraction"], 3)
    ('full_annular', 1.0)
    """
    x = as_signal(x, "x", min_len=1, ndim1=True)
    y = as_signal(y, "y", min_len=1, ndim1=True)
    if x.shape != y.shape:
        raise InputError(f"orbit_metrics: x has {x.size} samples, y has {y.size}")
    if isinstance(center, str):
        if center != "mean":
            raise ParameterError("center", center, "(cx, cy) in m or 'mean'")
        cx, cy = float(x.mean()), float(y.mean())
    else:
        try:
            cx, cy = (float(v) for v in center)
        except (TypeError, ValueError):
            raise ParameterError("center", center, "(cx, cy) in m or 'mean'") from None
    for key, v in (
        ("min_contact_fraction", min_contact_fraction),
        ("full_fraction", full_fraction),
        ("full_revs_fraction", full_revs_fraction),
    ):
        if not 0.0 <= float(v) <= 1.0:
            raise ParameterError(key, v, "a fraction in [0, 1]")
    r = np.hypot(x - cx, y - cy)
    out = {
        "center_m": (cx, cy),
        "peak_radius_m": float(r.max()),
        "mean_radius_m": float(r.mean()),
        "min_radius_m": float(r.min()),
        "rms_radius_m": float(np.sqrt(np.mean(r * r))),
    }
    if contact is not None:
        c = _contact_flags(contact, x.size)
    elif clearance is not None:
        cl = float(clearance)
        if not (math.isfinite(cl) and cl > 0):
            raise ParameterError("clearance", clearance, "a positive radial clearance in m")
        c = r >= cl
    else:
        c = None
    if clearance is not None:
        out["peak_penetration_m"] = max(out["peak_radius_m"] - float(clearance), 0.0)
    phi = None
    if shaft_angle is not None:
        phi = check_angle(shaft_angle, x.size)
        out["n_revs"] = len(_rev_slices(phi))
    if c is None:
        out["contact_fraction"] = float("nan")
        out["rub"] = None
        if phi is not None:
            out["contact_arcs_per_rev"] = float("nan")
            out["full_contact_revs_fraction"] = float("nan")
        return out
    frac = float(c.mean())
    out["contact_fraction"] = frac
    if phi is not None:
        per_rev = np.array([c[a:b].mean() for a, b in _rev_slices(phi)], dtype=float)
        out["contact_arcs_per_rev"] = contact_arcs_per_rev(c, phi)
        out["full_contact_revs_fraction"] = (
            float(np.mean(per_rev >= full_fraction)) if per_rev.size else float("nan")
        )
    if frac <= min_contact_fraction:
        rub = "none"
    elif phi is not None and out["n_revs"] >= 1:
        rub = (
            "full_annular" if out["full_contact_revs_fraction"] >= full_revs_fraction else "partial"
        )
    else:
        rub = "full_annular" if frac >= full_fraction else "partial"
    out["rub"] = rub
    return out
