"""Overall vibration severity: broadband RMS velocity in ISO 10816-3 / 20816-3 style zones.

Default zone boundaries (mm/s RMS, 10 .. 1000 Hz), ISO 10816-3:2009 Annex A / ISO 20816-3:2022
(same values) for **group 2** machines (rated power 15 kW .. 300 kW, or electrical machines with
shaft height 160 mm .. 315 mm) on a **rigid** foundation:

====  ===========  ==============================================================
zone  v_rms        meaning (ISO wording, abridged)
====  ===========  ==============================================================
A     < 1.4        newly commissioned machines
B     1.4 .. 2.8   acceptable for unrestricted long-term operation
C     2.8 .. 4.5   unsatisfactory for long-term continuous operation   -> ``warn``
D     >= 4.5       severe enough to cause damage                        -> ``error``
====  ===========  ==============================================================

Other classes (group 1 rigid 2.3 / 4.5 / 7.1, group 1 flexible 3.5 / 7.1 / 11, group 2
flexible 2.3 / 4.5 / 7.1 mm/s) are set through ``SeverityThresholds(zones_mm_s=...)``.
The standard measures on bearing housings; the monitor applies it to every acceleration
channel with a known unit.
"""

from __future__ import annotations

from typing import Any

from rotor_twin.monitor.alarm import ERROR, OK, WARN

__all__ = ["ZONES", "zone", "severity_levels"]

ZONES = ("A", "B", "C", "D")


def zone(v_mm_s: float, zones_mm_s: tuple = (1.4, 2.8, 4.5)) -> str:
    """ISO zone letter of an RMS velocity in mm/s."""
    ab, bc, cd = zones_mm_s
    if v_mm_s < ab:
        return "A"
    if v_mm_s < bc:
        return "B"
    if v_mm_s < cd:
        return "C"
    return "D"


def _level(v: float, zones: tuple) -> int:
    z = zone(v, zones)
    return ERROR if z == "D" else WARN if z == "C" else OK


def severity_levels(v_mm_s: float, th: Any) -> tuple:
    """(raise_level, hold_level) for an RMS velocity; hold uses boundaries x ``th.hysteresis``."""
    r = _level(v_mm_s, th.zones_mm_s)
    h = _level(v_mm_s, tuple(z * th.hysteresis for z in th.zones_mm_s))
    return r, max(r, h)
