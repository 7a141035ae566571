"""CSV: one column per channel, optional header row.

Header names may carry a unit in brackets or parentheses (``DE [g]``, ``acc_x (m/s^2)``).
Special columns: ``t`` / ``time`` / ``time_s`` (s; gives the sample rate when ``--fs`` is not
given), ``rpm``, ``speed_hz``, ``shaft_angle`` (rad). Without a header the columns are
``ch0``, ``ch1``, ... Delimiter: comma, semicolon, tab or spaces (detected).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from rotor_twin.errors import InputError
from rotor_twin.io.recording import Recording

__all__ = ["read_csv"]

_UNIT = re.compile(r"^\s*(.*?)\s*[\[(]\s*([^\])]+?)\s*[\])]\s*$")
_TIME = ("t", "time", "time_s", "t_s")


def _split(line: str, delim):
    return [c.strip() for c in (line.split(delim) if delim else line.split())]


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def read_csv(path: Path, fs: float | None = None) -> Recording:  # noqa: ARG001
    # ``fs`` (the user's) is applied by read_recording after the reader (registry protocol)
    try:
        with open(path, encoding="utf-8-sig") as fh:
            lines = [ln for ln in fh if ln.strip() and not ln.lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: cannot read as text ({err})") from None
    if not lines:
        raise InputError(f"{path}: empty CSV file")
    first = lines[0]
    delim = next((d for d in (",", ";", "\t") if d in first), None)
    head = _split(first, delim)
    has_header = not all(_is_number(c) for c in head if c != "")
    body = lines[1:] if has_header else lines
    if not body:
        raise InputError(f"{path}: no data rows")
    try:
        data = np.array([[float(c) for c in _split(ln, delim)] for ln in body], dtype=np.float64)
    except ValueError:
        raise InputError(
            f"{path}: non-numeric value in the data rows (one header row at most)"
        ) from None
    if data.ndim != 2:
        raise InputError(f"{path}: rows have different numbers of columns")
    ncol = data.shape[1]
    if has_header:
        if len(head) != ncol:
            raise InputError(f"{path}: header has {len(head)} names but rows have {ncol} values")
        names, units = [], []
        for h in head:
            m = _UNIT.match(h)
            names.append((m.group(1) if m else h) or f"ch{len(names)}")
            units.append(m.group(2) if m else None)
    else:
        names, units = [f"ch{i}" for i in range(ncol)], [None] * ncol
    if len(set(names)) != len(names):
        raise InputError(f"{path}: duplicate column names {names}")
    chans, cu = {}, {}
    file_fs = rpm = None
    angle = speed = None
    for i, (nm, un) in enumerate(zip(names, units, strict=True)):
        col = data[:, i]
        low = nm.lower()
        if low in _TIME:
            dt = np.diff(col)
            if dt.size and np.all(dt > 0):
                file_fs = 1.0 / float(np.median(dt))
            continue
        if low == "rpm":
            rpm = float(np.mean(col))
            continue
        if low == "speed_hz":
            speed = col
            continue
        if low == "shaft_angle":
            angle = col
            continue
        chans[nm] = col
        cu[nm] = un
    if not np.all(np.isfinite(data)):
        raise InputError(f"{path}: contains NaN or infinite values")
    return Recording(
        path=str(path),
        format="csv",
        fs=file_fs,
        channels=chans,
        units=cu,
        rpm=rpm,
        shaft_angle=angle,
        speed_hz=speed,
        roles={k: "bearing" for k in chans},
    )
