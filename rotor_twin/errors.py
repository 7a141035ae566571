"""Exceptions shared by the library, the CLI and the ROS nodes.

Every user-facing error is one line naming the field, the value and what is allowed.
The CLI turns these into ``rotor-twin: error: <message>`` and exit code 2.
"""

from __future__ import annotations

from typing import Any


class RotorTwinError(Exception):
    """Base class of rotor_twin's user-facing errors."""


class ParameterError(RotorTwinError, ValueError):
    """A parameter has a bad name, type or value.

    ``str(err)`` is a single line: ``<key> = <value!r>: <what is allowed>``.
    """

    def __init__(self, key: str, value: Any, allowed: str) -> None:
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key} = {value!r}: {allowed}")


class InputError(RotorTwinError, ValueError):
    """A file, path or command-line argument cannot be used (one-line message)."""


class RunawayError(RotorTwinError, RuntimeError):
    """The simulation left the physically meaningful range (non-finite or huge state).

    ``t``: simulation time of the failure; ``block``: the valid samples of the block that
    failed (set by ``Stepper.advance``).
    """

    def __init__(self, message: str, t: float | None = None) -> None:
        self.t = t
        self.block: Any = None
        super().__init__(message)
