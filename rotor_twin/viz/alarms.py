"""The ``/alarms/...`` text logs: /diagnostics statuses logged when their level changes.

:class:`AlarmLog` keeps the last level logged per (sensor, fault) or (node, what) and logs a
rerun ``TextLog`` for the first status of each and for every change of level.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from typing import Any

import rerun as rr

from rotor_twin import contract as C
from rotor_twin.viz import paths as P

__all__ = ["AlarmLog", "level_of"]

# DiagnosticStatus levels -> rerun TextLog levels
_LEVELS = {0: ("ok", "INFO"), 1: ("warn", "WARN"), 2: ("error", "ERROR"), 3: ("stale", "DEBUG")}

_OTHER_STATUS = re.compile(r"^(?P<ns>/\S*)/(?P<node>\w+): (?P<what>.+)$")


def level_of(level: Any) -> int:
    """A DiagnosticStatus level as an int (rclpy gives ``bytes`` of length 1)."""
    if isinstance(level, (bytes, bytearray)):
        return level[0] if level else 0
    return int(level)


class AlarmLog:
    """Level changes of /diagnostics statuses, as text logs on ``/alarms/<sensor|node>``."""

    def __init__(self) -> None:
        self._alarm: dict[str, tuple[int, str]] = {}

    def log(
        self,
        rec: rr.RecordingStream,
        t: float | None,
        statuses: Iterable[Sequence[Any]],
        namespace: str | None,
        offset: float,
    ) -> int:
        """Log the statuses whose level changed (see ``TwinLogger.diagnostics``) at their
        time plus ``offset``; returns the number of lines logged."""
        logged = 0
        ns = None if namespace is None else C.normalize_namespace(namespace)
        for item in statuses:
            name, level, message = item[0], item[1], item[2]
            values = item[3] if len(item) > 3 and item[3] else {}
            parsed = C.parse_monitor_status_name(name)
            if parsed is not None:
                sns, sensor, fault = parsed
                path, label = P.alarms(sensor), f"{sensor}/{fault}"
            else:
                m = _OTHER_STATUS.match(name or "")
                if m is None:
                    continue
                sns, node, what = m["ns"], m["node"], m["what"]
                path, label = P.alarms(node), f"{node} {what}"
            if ns is not None and sns != ns:
                continue
            lv = level_of(level)
            prev = self._alarm.get(label)
            if prev is not None and prev[0] == lv:
                continue
            ts = t
            try:
                if "t_s" in values and values["t_s"] not in ("", None):
                    ts = float(values["t_s"])
            except (TypeError, ValueError):
                pass
            if ts is None:
                continue  # no time for it yet (no waveform seen): try again with the next array
            self._alarm[label] = (lv, message)
            word, rr_level = _LEVELS.get(lv, (str(lv), "INFO"))
            change = (
                word if prev is None else f"{_LEVELS.get(prev[0], (str(prev[0]),))[0]} -> {word}"
            )
            text = f"{label}: {change}" + (f" - {message}" if message else "")
            rec.set_time(P.TIMELINE, duration=float(ts) + offset)
            rec.log(path, rr.TextLog(text, level=rr_level))
            logged += 1
        return logged

    def levels(self) -> dict[str, int]:
        """Current level per (sensor, fault) as logged."""
        return {k: v[0] for k, v in self._alarm.items()}
