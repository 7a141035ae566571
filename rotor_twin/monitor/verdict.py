"""What the monitor reports: one :class:`Verdict` per (sensor, fault) and window, the current
:class:`AlarmState` of each pair, and the :class:`EnvelopeSpectrum` it publishes."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rotor_twin.monitor.bearing import FAMILY_ORDER

__all__ = ["Verdict", "AlarmState", "EnvelopeSpectrum", "BEARING_FAULTS", "FAULTS"]

BEARING_FAULTS = FAMILY_ORDER  # outer_race, inner_race, ball, cage
FAULTS = BEARING_FAULTS + ("rub", "severity")


@dataclass
class Verdict:
    """One evaluation of one (sensor, fault) on one window.

    Attributes
    ----------
    t : float
        Time of the last sample of the window (s, the stream's clock).
    sensor, fault : str
    level : str
        Alarm state *after* this window (``ok`` / ``warn`` / ``error``).
    raw_level : str
        What this window alone supports (before persistence / hysteresis).
    previous : str
        State before this window; ``changed`` is ``level != previous``.
    score : float or None
        Bearing: series score in dB over the noise floor; rub: indicator points;
        severity: RMS velocity in mm/s (channel units x s if the unit is unknown).
    threshold_warn, threshold_error : float
        The thresholds ``score`` is compared with.
    frequency_hz : float or None
        Bearing: the fundamental found; rub: the shaft speed; severity: None.
    evidence : dict
        Everything the decision used (lines, sidebands, modulation, band, indicators...).
    """

    t: float
    sensor: str
    fault: str
    level: str
    raw_level: str
    previous: str
    score: float | None
    threshold_warn: float | None
    threshold_error: float | None
    frequency_hz: float | None
    evidence: dict = field(default_factory=dict)

    @property
    def changed(self) -> bool:
        return self.level != self.previous

    def as_dict(self) -> dict:
        return {
            "t": round(self.t, 6),
            "sensor": self.sensor,
            "fault": self.fault,
            "level": self.level,
            "raw_level": self.raw_level,
            "previous": self.previous,
            "changed": self.changed,
            "score": _r(self.score),
            "threshold_warn": self.threshold_warn,
            "threshold_error": self.threshold_error,
            "frequency_hz": _r(self.frequency_hz),
            "evidence": self.evidence,
        }


@dataclass
class AlarmState:
    """Current alarm of one (sensor, fault): level, since when, and the latest verdict."""

    sensor: str
    fault: str
    level: str
    since_t: float | None
    verdict: Verdict | None


@dataclass
class EnvelopeSpectrum:
    """Squared-envelope spectrum of one channel over the latest window (for publishing)."""

    channel: str
    t: float
    freqs_hz: np.ndarray
    amplitude: np.ndarray  # amplitude of the squared envelope (channel unit ** 2)
    floor: np.ndarray  # noise floor, same unit
    band_hz: tuple
    shaft_hz: float
    n_segments: int
    mean_envelope: float
    fault_frequencies_hz: dict


def _r(v: Any, nd: int = 4) -> float | None:
    if v is None:
        return None
    v = float(v)
    return round(v, nd) if math.isfinite(v) else None
