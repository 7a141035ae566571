"""Streaming condition monitor: bearing faults, rotor-stator rub and overall severity.

A library class fed numpy blocks (no ROS); the ROS monitor node and ``rotor-twin diagnose``
both wrap :class:`Monitor`. See ``docs/monitor.md`` for the method, the thresholds and
their rationale.
"""

from rotor_twin.monitor.alarm import ERROR, LEVELS, OK, WARN, AlarmTracker
from rotor_twin.monitor.config import (
    ChannelConfig,
    BearingThresholds,
    MonitorConfig,
    RubThresholds,
    SeverityThresholds,
    unit_scale,
)
from rotor_twin.monitor.monitor import (
    BEARING_FAULTS,
    FAULTS,
    AlarmState,
    EnvelopeSpectrum,
    Monitor,
    Verdict,
)
from rotor_twin.monitor.ringbuffer import RingBuffer

__all__ = [
    "Monitor",
    "MonitorConfig",
    "ChannelConfig",
    "BearingThresholds",
    "RubThresholds",
    "SeverityThresholds",
    "Verdict",
    "AlarmState",
    "EnvelopeSpectrum",
    "AlarmTracker",
    "RingBuffer",
    "FAULTS",
    "BEARING_FAULTS",
    "LEVELS",
    "OK",
    "WARN",
    "ERROR",
    "unit_scale",
]
