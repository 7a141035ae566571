"""Alarm state machine with hysteresis and persistence.

Each (sensor, fault) pair has an :class:`AlarmTracker`. Every evaluation window the
detector reports two levels:

``raise_level``
    the level the evidence supports against the *nominal* thresholds;
``hold_level``
    the level it supports against the *relaxed* thresholds (nominal minus the hysteresis),
    so ``hold_level >= raise_level`` always.

The state goes up only after ``persistence`` consecutive windows with
``raise_level > state`` (to the lowest level seen in that run), and down only after
``clear_persistence`` consecutive windows with ``hold_level < state`` (to the highest
level seen in that run). A single window therefore never changes the state (as long as
both counts are >= 2), and a score hovering around a threshold does not chatter.
"""

from __future__ import annotations

from rotor_twin.errors import ParameterError

__all__ = ["LEVELS", "OK", "WARN", "ERROR", "AlarmTracker", "level_name"]

OK, WARN, ERROR = 0, 1, 2
LEVELS = ("ok", "warn", "error")


def level_name(level: int) -> str:
    return LEVELS[int(level)]


class AlarmTracker:
    """Hysteresis + persistence for one (sensor, fault).

    Parameters
    ----------
    persistence : int
        Consecutive windows needed to raise the state (>= 1; >= 2 makes a single window
        unable to raise it).
    clear_persistence : int, optional
        Consecutive windows needed to lower it (default: ``persistence``).
    """

    __slots__ = (
        "persistence",
        "clear_persistence",
        "level",
        "since_t",
        "_up",
        "_up_target",
        "_down",
        "_down_target",
    )

    def __init__(self, persistence: int = 3, clear_persistence: int | None = None):
        for key, v in (("persistence", persistence), ("clear_persistence", clear_persistence)):
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParameterError(f"monitor.{key}", v, "an integer >= 1 (windows)")
        self.persistence = persistence
        self.clear_persistence = persistence if clear_persistence is None else clear_persistence
        self.level = OK
        self.since_t: float | None = None
        self._up = self._down = 0
        self._up_target = ERROR
        self._down_target = OK

    def reset(self) -> None:
        self.level = OK
        self.since_t = None
        self._up = self._down = 0
        self._up_target, self._down_target = ERROR, OK

    def update(
        self, raise_level: int, hold_level: int | None = None, t: float | None = None
    ) -> bool:
        """Feed one window's levels; returns True if the state changed."""
        if hold_level is None:
            hold_level = raise_level
        raise_level, hold_level = int(raise_level), int(hold_level)
        if not (OK <= raise_level <= ERROR and OK <= hold_level <= ERROR):
            raise ParameterError(
                "level", (raise_level, hold_level), "0 (ok), 1 (warn) or 2 (error)"
            )
        hold_level = max(hold_level, raise_level)
        if raise_level > self.level:
            self._down, self._down_target = 0, OK
            self._up += 1
            self._up_target = min(self._up_target, raise_level)
            if self._up >= self.persistence:
                return self._set(self._up_target, t)
        elif hold_level < self.level:
            self._up, self._up_target = 0, ERROR
            self._down += 1
            self._down_target = max(self._down_target, hold_level)
            if self._down >= self.clear_persistence:
                return self._set(self._down_target, t)
        else:
            self._up = self._down = 0
            self._up_target, self._down_target = ERROR, OK
        return False

    def _set(self, level: int, t: float | None) -> bool:
        changed = level != self.level
        self.level = level
        self.since_t = t
        self._up = self._down = 0
        self._up_target, self._down_target = ERROR, OK
        return changed
