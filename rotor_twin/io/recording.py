"""The in-memory form of a recording, whatever file it came from."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rotor_twin.errors import InputError, ParameterError

__all__ = ["Recording", "G0", "check_fs"]

#: standard gravity: 1 g in m/s^2 (scale of CWRU accelerometer channels)
G0 = 9.80665


def check_fs(fs, key="fs"):
    """A sample rate in Hz (> 0, finite) or ParameterError."""
    if isinstance(fs, bool):
        raise ParameterError(key, fs, "a sample rate in Hz > 0")
    try:
        v = float(fs)
    except (TypeError, ValueError):
        raise ParameterError(key, fs, "a sample rate in Hz > 0") from None
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(key, fs, "a sample rate in Hz > 0")
    return v


@dataclass
class Recording:
    """Signals read from a file.

    Attributes
    ----------
    path : str
    format : str
        ``"mat"``, ``"csv"``, ``"wav"``, ``"npz"`` or the name of a registered reader.
    fs : float or None
        Sample rate (Hz); None if the file does not say (the caller must supply it).
    channels : dict
        ``{name: 1-D float64 array}``: the vibration channels (equal lengths).
    units : dict
        ``{name: unit or None}``; ``"g"`` converts with :data:`G0`, ``"m/s^2"`` is SI, None
        is unknown.
    rpm : float or None
        Shaft speed stored in the file (rev/min).
    shaft_angle, speed_hz : 1-D arrays or None
        Per-sample shaft angle (rad, unwrapped) / speed (Hz) when the file has them.
    extra : dict
        Other signals (displacements in m, contact flags, ...), same length.
    roles : dict
        Suggested monitor role per channel (``"bearing"`` / ``"disk"``).
    displacement : dict
        ``{disk channel: (x name, y name)}`` in ``extra`` for the orbit rub indicator.
    bearing : object
        Bearing suggested by the file (catalog name or geometry) or None.
    default_channels : list
        Channels analysed when the user names none.
    meta : dict
        Anything else (e.g. ``clearance_m``, ``stator_center_m``, the run parameters).
    """

    path: str
    format: str
    fs: float | None
    channels: dict
    units: dict = field(default_factory=dict)
    rpm: float | None = None
    shaft_angle: np.ndarray | None = None
    speed_hz: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    roles: dict = field(default_factory=dict)
    displacement: dict = field(default_factory=dict)
    bearing: object = None
    default_channels: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        if not self.channels:
            raise InputError(f"{self.path}: no signal channels found")
        n = None
        for k, v in list(self.channels.items()):
            a = np.asarray(v, dtype=np.float64).reshape(-1)
            if n is None:
                n = a.shape[0]
            elif a.shape[0] != n:
                raise InputError(f"{self.path}: channel {k!r} has {a.shape[0]} samples, others {n}")
            self.channels[k] = a
            self.units.setdefault(k, None)
        if n < 2:
            raise InputError(f"{self.path}: only {n} sample(s)")
        if not self.default_channels:
            self.default_channels = list(self.channels)

    @property
    def n_samples(self) -> int:
        return next(iter(self.channels.values())).shape[0]

    @property
    def duration_s(self) -> float | None:
        return None if not self.fs else self.n_samples / self.fs

    def channel(self, name: str) -> np.ndarray:
        if name not in self.channels:
            raise ParameterError("channel", name, f"one of {list(self.channels)} (in {self.path})")
        return self.channels[name]
