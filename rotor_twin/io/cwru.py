"""The CWRU bearing data set: record metadata from its file names, and facts of its rig.

File names ``<rate>_<end>_<fault><size>[@<clock>]_<load>_<record>.mat`` (``normal_*`` =
healthy) give the sample rate, the faulty end (``DE`` / ``FE``), the fault class, its size in
inches, the clock position of outer-race faults, the motor load and the record number; the
rig's bearings and nominal speeds are those of the data set's README.
"""

from __future__ import annotations

import re

__all__ = ["BEARINGS", "NOMINAL_RPM", "parse_name"]

#: bearings of the CWRU rig (README of the data set): balls, ball and pitch diameter in inches
BEARINGS = {"DE": ("skf6205", 9, 0.3126, 1.537), "FE": ("skf6203", 8, 0.2656, 1.122)}
#: nominal speed (rpm) per motor load (hp), for files that store none
NOMINAL_RPM = {0: 1797.0, 1: 1772.0, 2: 1750.0, 3: 1730.0}
_NAME = re.compile(
    r"^(?P<rate>12|48)k_(?P<end>Drive|Fan)_End_(?P<fault>IR|OR|B)(?P<size>\d{3})"
    r"(?:@(?P<clock>\d+))?_(?P<load>\d)_(?P<record>\d+)\.mat$"
)
_NORMAL = re.compile(r"^normal_(?P<load>\d)_(?P<record>\d+)(?:_.*)?\.mat$")
_FAULT = {"IR": "inner_race", "OR": "outer_race", "B": "ball"}


def parse_name(name: str) -> dict | None:
    """Record metadata from a CWRU file name, or None if the name is not a CWRU one."""
    m = _NAME.match(name)
    if m:
        end = "DE" if m["end"] == "Drive" else "FE"
        return {
            "rate_khz": int(m["rate"]),
            "end": end,
            "fault": _FAULT[m["fault"]],
            "size_in": int(m["size"]) / 1000.0,
            "clock": None if m["clock"] is None else int(m["clock"]),
            "load_hp": int(m["load"]),
            "record": int(m["record"]),
        }
    m = _NORMAL.match(name)
    if m:
        return {
            "rate_khz": 12,
            "end": "DE",
            "fault": "healthy",
            "size_in": 0.0,
            "clock": None,
            "load_hp": int(m["load"]),
            "record": int(m["record"]),
        }
    return None
