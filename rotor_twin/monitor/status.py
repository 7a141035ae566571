"""What the monitor node reports in its diagnostics, without ROS: the level, message and
key/value pairs of one (sensor, fault) status and of the stream status (the node wraps them in
``diagnostic_msgs/DiagnosticStatus``; names and hardware ids come from the topic contract)."""

from __future__ import annotations

import json
import math
from typing import Any

from rotor_twin.monitor.monitor import Monitor
from rotor_twin.monitor.stream import BlockStream
from rotor_twin.monitor.verdict import AlarmState

__all__ = ["fault_status", "stream_status", "fmt", "GAP_WARN_S", "STALE_S", "SCORE_UNIT"]

#: the stream status warns this long after a gap (s)
GAP_WARN_S = 10.0
#: the stream status is STALE after this long without a block (s)
STALE_S = 2.0

SCORE_UNIT = {
    "inner_race": "dB",
    "outer_race": "dB",
    "ball": "dB",
    "cage": "dB",
    "rub": "points",
    "severity": "mm/s",
}
_FREQ_KEY = {
    "inner_race": ("bpfi", 1.0),
    "outer_race": ("bpfo", 1.0),
    "ball": ("bsf", 2.0),
    "cage": ("ftf", 1.0),
}

Status = tuple[str, str, dict[str, str]]  # (level, message, values)


def fmt(v: Any, nd: int = 4) -> str:
    """A value for a diagnostics pair: floats to ``nd`` significant digits, '' for None/NaN."""
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.{nd}g}" if math.isfinite(v) else ""
    return str(v)


def fault_status(sensor: str, fault: str, state: AlarmState | None, mon: Monitor | None) -> Status:
    """``(level, message, values)`` of the (``sensor``, ``fault``) status; level ``ok`` /
    ``warn`` / ``error``; ``state`` is the monitor's alarm state of the pair (None before
    the monitor exists)."""
    vals: dict[str, Any] = {"fault": fault, "sensor": sensor}
    if state is None or state.verdict is None:
        vals.update({"level": "ok", "raw_level": "", "score": "", "score_unit": SCORE_UNIT[fault]})
        msg = "no evaluation yet (warming up)" if mon is not None else "waiting for data"
        return "ok", msg, {k: str(x) for k, x in vals.items()}
    v = state.verdict
    level = state.level
    exp = ""
    shaft = v.evidence.get("shaft_hz") if isinstance(v.evidence, dict) else None
    if fault in _FREQ_KEY and shaft and mon is not None:
        key, mult = _FREQ_KEY[fault]
        exp = fmt(mult * mon.fault_frequencies(sensor, shaft)[key], 6)
    if v.score is None:
        why = v.evidence.get("skipped") or v.evidence.get("note") or "not evaluated"
        msg = f"{level}: {why}"
    elif fault == "severity":
        msg = (
            f"{level}: {v.score:.2f} mm/s RMS, zone {v.evidence.get('zone')} "
            f"(warn >= {v.threshold_warn:g}, error >= {v.threshold_error:g})"
        )
    elif fault == "rub":
        msg = (
            f"{level}: {v.score:g} indicator points "
            f"(warn >= {v.threshold_warn:g}, error >= {v.threshold_error:g})"
        )
    else:
        f = f" at {v.frequency_hz:.2f} Hz" if v.frequency_hz else ""
        msg = (
            f"{level}: line{f} {v.score:.1f} dB over the floor "
            f"(expected {exp} Hz; "
            f"warn >= {v.threshold_warn:g}, error >= {v.threshold_error:g} dB)"
        )
    vals.update(
        {
            "level": level,
            "raw_level": v.raw_level,
            "score": fmt(v.score, 5),
            "score_unit": SCORE_UNIT[fault],
            "threshold_warn": fmt(v.threshold_warn),
            "threshold_error": fmt(v.threshold_error),
            "frequency_hz": fmt(v.frequency_hz, 6),
            "expected_frequency_hz": exp,
            "t_s": f"{v.t:.3f}",
            "since_t_s": "" if state.since_t is None else f"{state.since_t:.3f}",
            "evidence": json.dumps(v.evidence, separators=(",", ":"), default=str),
        }
    )
    return level, msg, {k: str(x) for k, x in vals.items()}


def stream_status(
    stream: BlockStream,
    now_s: float,
    *,
    speed_hz: float | None,
    bearing: str,
    waiting_for: str,
) -> Status:
    """``(level, message, values)`` of the stream status at clock time ``now_s``; level
    ``ok`` / ``warn`` (a gap, or another publisher's blocks, in the last :data:`GAP_WARN_S`) /
    ``stale`` (no block for
    :data:`STALE_S`, or none yet: then the message names ``waiting_for``)."""
    last_rx = stream.last_rx_s
    if last_rx is None or now_s - last_rx > STALE_S:
        state = "stale" if last_rx is not None else "waiting"
        level = "stale"
        msg = (
            ("no waveform for %.1f s" % (now_s - last_rx))
            if last_rx is not None
            else f"waiting for {waiting_for}"
        )
    else:
        state = "warming_up" if stream.evaluations == 0 else "monitoring"
        gap_s = stream.last_gap_s
        foreign_s = stream.last_foreign_s
        if gap_s is not None and now_s - gap_s < GAP_WARN_S:
            level = "warn"
            msg = f"gap in the stream ({stream.last_gap}); analysis restarted"
        elif foreign_s is not None and now_s - foreign_s < GAP_WARN_S:
            level = "warn"
            msg = (
                f"{stream.stats['foreign']} blocks of another publisher on the waveform "
                "topics ignored (a second twin in this namespace?)"
            )
        else:
            level = "ok"
            msg = state.replace("_", " ")
    st = stream.stats
    vals = {
        "state": state,
        "fs_hz": fmt(stream.fs, 8),
        "stream_time_s": fmt(stream.stream_t, 8),
        "samples": str(st["samples"]),
        "gaps": str(st["gaps"]),
        "missing_samples": str(st["missing_samples"]),
        "last_gap": stream.last_gap,
        "restarts": str(st["restarts"]),
        "dropped": str(st["dropped"]),
        "foreign": str(st["foreign"]),
        "lag_s": fmt(stream.lag_s, 3),
        "speed_hz": fmt(speed_hz, 6),
        "bearing": bearing,
        "evaluations": str(stream.evaluations),
    }
    return level, msg, vals
