"""Entity paths and the timeline of the rotor_twin recordings (one place, used by the
logger, the blueprint, the tests and docs/viewer.md).

Positions are logged in micrometres (``UM_PER_M``), accelerations in m/s^2, frequencies
in Hz. Every time-varying entity is on the ``sim_time`` timeline (the simulation time of
the samples, seconds), so a live session and a replayed bag look the same.
"""

from __future__ import annotations

TIMELINE = "sim_time"
UM_PER_M = 1e6
APP_ID = "rotor_twin"

SHAFT_SPEED = "/shaft/speed_hz"
ALARMS = "/alarms"


def accel(sensor: str) -> str:
    """Scalars [ax, ay] (m/s^2), one row per sample."""
    return f"/{sensor}/accel"


def orbit(sensor: str) -> str:
    """Root (view origin) of the orbit view of ``sensor``."""
    return f"/{sensor}/orbit"


def orbit_xy(sensor: str) -> str:
    """The physical x-y frame of the orbit (static Transform3D flipping y, so y is up)."""
    return f"/{sensor}/orbit/xy"


def orbit_path(sensor: str) -> str:
    """LineStrips2D: the shaft-centre path over the last few revolutions (um)."""
    return f"/{sensor}/orbit/xy/path"


def orbit_now(sensor: str) -> str:
    """Points2D: the latest position (um)."""
    return f"/{sensor}/orbit/xy/now"


def contact(sensor: str = "disk") -> str:
    """Points2D: samples of the orbit window in contact with the stator (um)."""
    return f"/{sensor}/orbit/xy/contact"


def stator(sensor: str = "disk") -> str:
    """Static: the clearance circle (LineStrips2D) and ``center`` (Points2D child)."""
    return f"/{sensor}/orbit/xy/stator"


def poincare(sensor: str) -> str:
    """Root (view origin) of the Poincaré view of ``sensor``."""
    return f"/{sensor}/poincare"


def poincare_xy(sensor: str) -> str:
    """The physical x-y frame of the Poincaré view (static Transform3D flipping y)."""
    return f"/{sensor}/poincare/xy"


def poincare_points(sensor: str) -> str:
    """Points2D: position at each shaft-angle crossing of 0 (mod 2 pi), one row per
    revolution (um)."""
    return f"/{sensor}/poincare/xy/points"


def spectrum(sensor: str) -> str:
    """Root of the spectrum view: ``amplitude`` (BarChart) + mark families."""
    return f"/{sensor}/spectrum"


def envelope(sensor: str) -> str:
    """Root of the envelope-spectrum view: ``amplitude`` (BarChart) + mark families."""
    return f"/{sensor}/envelope"


def alarms(sensor: str) -> str:
    """TextLog of the monitor's alarm changes for ``sensor`` (``/alarms/other`` for the rest)."""
    return f"{ALARMS}/{sensor}"


MARKS = ("1x", "bpfo", "bpfi")
