"""One validator for every user-facing value: model parameters, monitor and viewer settings,
command-line numbers.

A :class:`Rule` says what a value may be (a number with bounds and a unit, an integer, a
boolean, one of a few strings, any string); :meth:`Rule.check` converts a value (or its text,
as it comes from TOML, ``--set`` or a ROS parameter) or raises
:class:`rotor_twin.errors.ParameterError`, whose message is one line naming the field, the
value and what is allowed::

    >>> speed = number(lo=0.0, hi=1000.0, unit="Hz")
    >>> speed.check("speed_hz", "59.94")
    59.94
    >>> speed.check("speed_hz", -1)
    Traceback (most recent call last):
    ...
    rotor_twin.errors.ParameterError: speed_hz = -1.0: allowed: a finite number in [0, 1000] Hz
    >>> positive(unit="s").check("--duration", "0")
    Traceback (most recent call last):
    ...
    rotor_twin.errors.ParameterError: --duration = 0.0: allowed: a finite number > 0 s

The shorthands :func:`number`, :func:`positive`, :func:`integer`, :func:`boolean`,
:func:`choice` and :func:`text` build rules; :func:`check` validates one value in one call.
This module imports only :mod:`rotor_twin.errors` (physics may use it); command-line
``type=`` callables wrap a rule in ``rotor_twin.cli._common.arg`` (argparse lives in
``cli/``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rotor_twin.errors import ParameterError

__all__ = [
    "Rule",
    "boolean",
    "check",
    "choice",
    "integer",
    "number",
    "positive",
    "text",
]

_TRUE = ("true", "1", "yes", "on")
_FALSE = ("false", "0", "no", "off")


@dataclass(frozen=True)
class Rule:
    """What a value may be.

    ``kind``: ``float`` (a finite number), ``int``, ``bool`` or ``str``. Numbers: inclusive
    bounds ``lo`` / ``hi`` (``None``: unbounded), ``lo_open`` / ``hi_open`` make them
    exclusive; ``unit`` is shown in the message (``""`` and ``"-"`` are not). Strings:
    ``choices`` (compared lower-cased and stripped; the canonical choice is returned) or any
    string.
    """

    kind: type = float
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    choices: tuple[str, ...] | None = None

    def allowed(self) -> str:
        """``"allowed: ..."``, the part of the error message after the value."""
        if self.kind is bool:
            return "allowed: true or false"
        if self.choices:
            return "allowed: " + ", ".join(repr(c) for c in self.choices)
        if self.kind is str:
            return "allowed: a string"
        what = "an integer" if self.kind is int else "a finite number"
        unit = f" {self.unit}" if self.unit not in ("", "-") else ""
        if self.lo is not None and self.hi is not None:
            left = "(" if self.lo_open else "["
            right = ")" if self.hi_open else "]"
            return f"allowed: {what} in {left}{self.lo:g}, {self.hi:g}{right}{unit}"
        if self.lo is not None:
            return f"allowed: {what} {'>' if self.lo_open else '>='} {self.lo:g}{unit}"
        if self.hi is not None:
            return f"allowed: {what} {'<' if self.hi_open else '<='} {self.hi:g}{unit}"
        return f"allowed: {what}{unit}"

    def error(self, key: str, value: Any) -> ParameterError:
        """The ParameterError for a bad ``value`` of ``key``."""
        return ParameterError(key, value, self.allowed())

    def check(self, key: str, value: Any) -> Any:
        """``value`` converted to this rule's type (from itself or its text), or raise
        ParameterError naming ``key``, the value and what is allowed (a number out of range
        is named as converted: ``"-3"`` reports ``-3.0``)."""
        if self.kind is bool:
            return self._bool(key, value)
        if self.kind is str:
            return self._str(key, value)
        v = self._int(key, value) if self.kind is int else self._float(key, value)
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            raise self.error(key, v)
        if self.hi is not None and (v > self.hi or (self.hi_open and v == self.hi)):
            raise self.error(key, v)
        return v

    def _bool(self, key: str, value: Any) -> bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str):
            v = value.strip().lower()
            if v in _TRUE or v in _FALSE:
                return v in _TRUE
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        raise self.error(key, value)

    def _str(self, key: str, value: Any) -> str:
        if not isinstance(value, str):
            raise self.error(key, value)
        if not self.choices:
            return value
        v = value.strip().lower()
        if v not in self.choices:
            raise self.error(key, value)
        return v

    def _int(self, key: str, value: Any) -> int:
        if isinstance(value, bool):
            raise self.error(key, value)
        if isinstance(value, str):
            try:
                value = int(value.strip(), 0)
            except ValueError:
                raise self.error(key, value) from None
        if isinstance(value, float):
            if not math.isfinite(value) or value != int(value):
                raise self.error(key, value)
            value = int(value)
        if not isinstance(value, int):
            raise self.error(key, value)
        return value

    def _float(self, key: str, value: Any) -> float:
        if isinstance(value, bool):
            raise self.error(key, value)
        if isinstance(value, str):
            try:
                value = float(value.strip())
            except ValueError:
                raise self.error(key, value) from None
        if not isinstance(value, (int, float)):
            raise self.error(key, value)
        v = float(value)
        if not math.isfinite(v):
            raise self.error(key, v)
        return v


def number(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> Rule:
    """A finite number in [lo, hi] (open ends with ``lo_open`` / ``hi_open``)."""
    return Rule(float, lo, hi, lo_open, hi_open, unit)


def positive(unit: str = "", hi: float | None = None) -> Rule:
    """A finite number > 0 (at most ``hi``)."""
    return Rule(float, 0.0, hi, True, False, unit)


def integer(
    lo: float | None = None, hi: float | None = None, *, lo_open: bool = False, unit: str = ""
) -> Rule:
    """An integer in [lo, hi] (``"0x10"`` and ``3.0`` are accepted, ``3.5`` and ``True`` not)."""
    return Rule(int, lo, hi, lo_open, False, unit)


def boolean() -> Rule:
    """true / false (also 1 / 0, yes / no, on / off, as text or numbers 0 and 1)."""
    return Rule(bool)


def choice(*choices: str) -> Rule:
    """One of ``choices`` (case and surrounding blanks ignored)."""
    return Rule(str, choices=tuple(choices))


def text() -> Rule:
    """Any string."""
    return Rule(str)


def check(key: str, value: Any, rule: Rule) -> Any:
    """``rule.check(key, value)``."""
    return rule.check(key, value)
