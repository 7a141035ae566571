"""Rolling-element bearing geometry and kinematic defect frequencies.

The four characteristic frequencies of a bearing with ``n`` balls of diameter
``d`` on a pitch diameter ``D`` and contact angle ``a``, for a stationary outer
race and an inner race turning at the shaft frequency ``f_r`` (Hz), are

================  ==============================================
``ftf``           ``f_r / 2 * (1 - d/D cos a)``   (cage)
``bpfo``          ``n f_r / 2 * (1 - d/D cos a)`` (outer-race defect)
``bpfi``          ``n f_r / 2 * (1 + d/D cos a)`` (inner-race defect)
``bsf``           ``D f_r / (2 d) * (1 - (d/D cos a)^2)`` (ball spin)
================  ==============================================

BSF convention
--------------
``bsf`` is the *ball spin* frequency (one ball revolution about its own axis),
not the rate at which a ball defect strikes the races (which is ``2 * bsf``).
This is the convention of the physics note and of the CWRU bearing data
sheet: for the SKF 6205 it reproduces the tabulated 2.3568 f_r (the ``2 *``
convention would give 4.71 f_r).  Callers looking for a ball-defect line in an
envelope spectrum should search ``2 * bsf`` as well.

The CWRU tables were computed from slightly different (rounded) dimensions;
the kinematic formulas with the catalog dimensions below agree with them to
better than 0.05 %.
"""

from __future__ import annotations

import math

# the one bearing geometry (shared with the simulator) and the order formulas above
from rotor_twin.bearing_geometry import BearingGeometry, fault_orders
from rotor_twin.errors import ParameterError

__all__ = ["BearingGeometry", "fault_frequencies", "fault_orders", "CATALOG", "get_bearing"]

_INCH = 0.0254


def fault_frequencies(geometry: BearingGeometry, shaft_hz) -> dict:
    """Kinematic defect frequencies in Hz.

    Parameters
    ----------
    geometry : BearingGeometry
    shaft_hz : float or array_like
        Shaft (inner-race) rotation frequency in Hz. Arrays broadcast.

    Returns
    -------
    dict
        ``{"ftf", "bpfo", "bpfi", "bsf"}`` in Hz (float, or ndarray if
        ``shaft_hz`` is an array).

    Examples
    --------
    >>> f = fault_frequencies(get_bearing("6205"), 29.95)
    >>> round(f["bpfi"], 1)
    162.2
    """
    import numpy as np

    if np.ndim(shaft_hz) == 0:
        fr = float(shaft_hz)
        if not math.isfinite(fr):
            raise ParameterError("shaft_hz", shaft_hz, "a finite frequency in Hz")
    else:
        fr = np.asarray(shaft_hz, dtype=float)
    return {k: v * fr for k, v in fault_orders(geometry).items()}


CATALOG: dict[str, BearingGeometry] = {
    # bearing of the reference paper: BPFO 3.0846 f_r, BPFI 4.9154 f_r
    "paper": BearingGeometry(8, 23.8e-3, 104e-3, 0.0, "paper"),
    # CWRU drive-end bearing: BPFI 5.4152, BPFO 3.5848, BSF 2.3568, FTF 0.39828 f_r
    "skf6205": BearingGeometry(9, 0.3126 * _INCH, 1.537 * _INCH, 0.0, "skf6205"),
    # CWRU fan-end bearing: BPFI 4.9469, BPFO 3.0530, BSF 1.9943, FTF 0.3817 f_r
    "skf6203": BearingGeometry(8, 0.2656 * _INCH, 1.122 * _INCH, 0.0, "skf6203"),
}


def _norm(name: str) -> str:
    return "".join(ch for ch in name.lower() if ch.isalnum())


_ALIASES = {
    "paper": "paper",
    "skf6205": "skf6205",
    "6205": "skf6205",
    "6205rs": "skf6205",
    "6205jem": "skf6205",
    "6205rsjem": "skf6205",
    "skf62052rsjem": "skf6205",
    "62052rs": "skf6205",
    "cwrude": "skf6205",
    "driveend": "skf6205",
    "de": "skf6205",
    "skf6203": "skf6203",
    "6203": "skf6203",
    "6203rs": "skf6203",
    "62032rs": "skf6203",
    "6203jem": "skf6203",
    "6203rsjem": "skf6203",
    "skf62032rsjem": "skf6203",
    "cwrufe": "skf6203",
    "fanend": "skf6203",
    "fe": "skf6203",
}


def get_bearing(name) -> BearingGeometry:
    """Look up a catalog bearing by name.

    Matching ignores case, spaces, dashes and underscores, so ``"6205"``,
    ``"SKF 6205"``, ``"skf-6205"`` and ``"6205-2RS JEM"`` all return the SKF 6205.
    A :class:`BearingGeometry` passed in is returned unchanged.

    Parameters
    ----------
    name : str or BearingGeometry

    Returns
    -------
    BearingGeometry

    Raises
    ------
    rotor_twin.errors.ParameterError
        Unknown name; the message lists the known names.

    Examples
    --------
    >>> get_bearing("SKF 6203").n_balls
    8
    """
    if isinstance(name, BearingGeometry):
        return name
    if not isinstance(name, str):
        raise ParameterError("bearing", name, f"one of {sorted(CATALOG)}")
    key = _norm(name)
    for cat_name in CATALOG:  # names added to CATALOG at run time
        if _norm(cat_name) == key:
            return CATALOG[cat_name]
    if key in _ALIASES and _ALIASES[key] in CATALOG:
        return CATALOG[_ALIASES[key]]
    raise ParameterError(
        "bearing", name, f"one of {sorted(CATALOG)} (aliases: '6205', 'SKF 6205', '6203', ...)"
    )
