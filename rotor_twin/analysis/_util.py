"""Small validation helpers shared by the analysis modules (private)."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from rotor_twin.errors import InputError, ParameterError


def check_fs(fs) -> float:
    try:
        v = float(fs)
    except (TypeError, ValueError):
        raise ParameterError("fs", fs, "a positive, finite sample rate in Hz") from None
    if not (math.isfinite(v) and v > 0):
        raise ParameterError("fs", fs, "a positive, finite sample rate in Hz")
    return v


def as_signal(x, name="x", min_len=2, ndim1=False) -> np.ndarray:
    a = np.asarray(x)
    if a.dtype.kind not in "biuf":
        if a.dtype.kind == "c":
            raise InputError(f"{name}: complex input is not supported (got dtype {a.dtype})")
        try:
            a = a.astype(float)
        except (TypeError, ValueError):
            raise InputError(f"{name}: expected a numeric array, got dtype {a.dtype}") from None
    a = a.astype(float, copy=False)
    if a.ndim == 0:
        raise InputError(f"{name}: expected an array of samples, got a scalar")
    if ndim1 and a.ndim != 1:
        raise InputError(f"{name}: expected a 1-D array, got shape {a.shape}")
    if a.shape[-1] < min_len:
        raise InputError(f"{name}: need at least {min_len} samples, got {a.shape[-1]}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: contains NaN or infinite samples")
    return a


def check_angle(shaft_angle, n=None, name="shaft_angle") -> np.ndarray:
    a = as_signal(shaft_angle, name, ndim1=True)
    if n is not None and a.shape[0] != n:
        raise InputError(f"{name}: length {a.shape[0]} differs from the signal length {n}")
    d = np.diff(a)
    if np.any(d < 0):
        if np.all(d <= 0):
            raise InputError(
                f"{name}: decreasing; pass the unwrapped angle of the rotation "
                "direction (e.g. -shaft_angle)"
            )
        raise InputError(f"{name}: must be unwrapped and non-decreasing (rad)")
    return a


@lru_cache(maxsize=256)
def _butter_sos_cached(order, wn, btype, fs):
    import scipy.signal as sig

    return sig.butter(order, wn, btype, fs=fs, output="sos")


def butter_sos(order, wn, btype, fs=None) -> np.ndarray:
    """``scipy.signal.butter(order, wn, btype, fs=fs, output="sos")``, memoised (a copy of
    the cached design is returned): designing the filter (zpk2sos) costs more than filtering
    a few seconds of data, and a sweep designs the same few filters for every run."""
    wn = tuple(float(v) for v in wn) if np.ndim(wn) else float(wn)
    return _butter_sos_cached(int(order), wn, str(btype), None if fs is None else float(fs)).copy()
