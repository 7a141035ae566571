"""Configuration of the streaming monitor (dataclasses, validated on construction).

All thresholds are documented, with their rationale, in ``docs/monitor.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from rotor_twin.errors import ParameterError

__all__ = [
    "ROLES",
    "UNITS",
    "unit_scale",
    "ChannelConfig",
    "BearingThresholds",
    "RubThresholds",
    "SeverityThresholds",
    "MonitorConfig",
]

ROLES = ("bearing", "disk")
#: accepted acceleration units -> factor to m/s^2 (None = unknown: no severity zone)
UNITS = {"m/s^2": 1.0, "m/s2": 1.0, "g": 9.80665, "mm/s^2": 1e-3, "mm/s2": 1e-3}


def unit_scale(unit: object) -> float | None:
    """Factor that converts a channel in ``unit`` to m/s^2 (None for an unknown unit)."""
    if unit is None:
        return None
    try:
        return UNITS[str(unit).strip().lower().replace(" ", "")]
    except KeyError:
        raise ParameterError(
            "unit", unit, f"one of {sorted(set(UNITS))} or None (unknown)"
        ) from None


def _num(
    key: str,
    v: Any,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    allow_none: bool = False,
) -> Any:
    if v is None and allow_none:
        return None
    if isinstance(v, bool):
        raise ParameterError(key, v, "a finite number")
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ParameterError(key, v, "a finite number") from None
    if not math.isfinite(f):
        raise ParameterError(key, v, "a finite number")
    bad = (lo is not None and (f <= lo if lo_open else f < lo)) or (hi is not None and f > hi)
    if bad:
        rng = f"{'>' if lo_open else '>='} {lo:g}" if lo is not None else ""
        if hi is not None:
            rng = f"{rng} and <= {hi:g}" if rng else f"<= {hi:g}"
        raise ParameterError(key, v, f"a finite number {rng}")
    return f


def _int(key: str, v: Any, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ParameterError(key, v, f"an integer >= {lo}")
    return v


@dataclass
class ChannelConfig:
    """One input channel.

    Attributes
    ----------
    name : str
        Key of the channel in the blocks passed to :meth:`Monitor.feed`.
    role : {"bearing", "disk"}
        ``bearing``: bearing-fault detection (envelope analysis) + severity.
        ``disk``: rub detection (+ severity). A channel has one role.
    unit : str or None
        Unit of the samples: ``"m/s^2"`` (default), ``"g"`` (x 9.80665), ``"mm/s^2"``, or
        None (unknown: bearing and rub scores are relative and still work; the severity
        RMS is reported in channel units and gets no ISO zone).
    bearing : str or BearingGeometry, optional
        Bearing seen by this sensor (default: :attr:`MonitorConfig.bearing`).
    displacement : (str, str), optional
        ``disk`` role only: names of the x and y displacement blocks (m) fed alongside, for
        the orbit-at-clearance rub indicator (needs :attr:`MonitorConfig.clearance_m`).
    """

    name: str
    role: str = "bearing"
    unit: str | None = "m/s^2"
    bearing: object = None
    displacement: tuple | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError("channel.name", self.name, "a non-empty string")
        if self.role not in ROLES:
            raise ParameterError(f"channel[{self.name}].role", self.role, f"one of {list(ROLES)}")
        unit_scale(self.unit)
        if self.displacement is not None:
            d = self.displacement
            if (
                not isinstance(d, (tuple, list))
                or len(d) != 2
                or not all(isinstance(s, str) and s for s in d)
            ):
                raise ParameterError(
                    f"channel[{self.name}].displacement",
                    d,
                    "a pair of channel names (x, y) or None",
                )
            if self.role != "disk":
                raise ParameterError(
                    f"channel[{self.name}].displacement", d, "only for a channel with role 'disk'"
                )
            self.displacement = (d[0], d[1])

    @property
    def scale_to_si(self) -> float | None:
        return unit_scale(self.unit)


@dataclass
class BearingThresholds:
    """Bearing-fault decision thresholds (see docs/monitor.md, "Bearing faults").

    A fault line's *score* is ``10 log10(P_line / floor)`` in the Welch-averaged squared
    envelope spectrum, with ``floor`` the moving median of that spectrum; its *modulation*
    is the line's amplitude over the mean squared envelope (0 .. 2; ~2 x the fraction of the
    band's power that repeats at the fault period).
    """

    line_warn_db: float = 8.0
    line_error_db: float = 12.0
    modulation_warn: float = 0.25
    modulation_error: float = 0.4
    sideband_db: float = 6.0
    hysteresis_db: float = 3.0
    hysteresis_modulation: float = 0.8
    harmonic_tol: float = 0.02
    n_harmonics: int = 3
    floor_bins: int = 31

    def __post_init__(self) -> None:
        p = "bearing_thresholds."
        self.line_warn_db = _num(p + "line_warn_db", self.line_warn_db, 0.0, 100.0, lo_open=True)
        self.line_error_db = _num(p + "line_error_db", self.line_error_db, self.line_warn_db, 100.0)
        self.modulation_warn = _num(p + "modulation_warn", self.modulation_warn, 0.0, 2.0)
        self.modulation_error = _num(
            p + "modulation_error", self.modulation_error, self.modulation_warn, 2.0
        )
        self.sideband_db = _num(p + "sideband_db", self.sideband_db, 0.0, 100.0)
        self.hysteresis_db = _num(p + "hysteresis_db", self.hysteresis_db, 0.0, self.line_warn_db)
        self.hysteresis_modulation = _num(
            p + "hysteresis_modulation", self.hysteresis_modulation, 0.0, 1.0, lo_open=True
        )
        self.harmonic_tol = _num(p + "harmonic_tol", self.harmonic_tol, 0.0, 0.2, lo_open=True)
        self.n_harmonics = _int(p + "n_harmonics", self.n_harmonics, 2)
        self.floor_bins = _int(p + "floor_bins", self.floor_bins, 5)


@dataclass
class RubThresholds:
    """Rub indicators on the disk channel (see docs/monitor.md, "Rub")."""

    kurtosis_warn: float = 6.0
    kurtosis_error: float = 10.0
    sync_min: float = 0.5
    impact_sigma: float = 4.0
    orbit_warn: float = 0.01
    orbit_error: float = 0.05
    orbit_tolerance: float = 0.02
    subharmonic_warn_db: float = -20.0
    subharmonic_error_db: float = -10.0
    subharmonic_growth_db: float = 10.0
    drop_1x_db: float = 1.5
    growth_db: float = 6.0
    hysteresis: float = 0.8

    def __post_init__(self) -> None:
        p = "rub_thresholds."
        self.kurtosis_warn = _num(p + "kurtosis_warn", self.kurtosis_warn, 3.0, 1e6, lo_open=True)
        self.kurtosis_error = _num(
            p + "kurtosis_error", self.kurtosis_error, self.kurtosis_warn, 1e6
        )
        self.sync_min = _num(p + "sync_min", self.sync_min, 0.0, 1.0)
        self.impact_sigma = _num(p + "impact_sigma", self.impact_sigma, 1.0, 100.0)
        self.orbit_warn = _num(p + "orbit_warn", self.orbit_warn, 0.0, 1.0, lo_open=True)
        self.orbit_error = _num(p + "orbit_error", self.orbit_error, self.orbit_warn, 1.0)
        self.orbit_tolerance = _num(p + "orbit_tolerance", self.orbit_tolerance, 0.0, 0.5)
        self.subharmonic_warn_db = _num(
            p + "subharmonic_warn_db", self.subharmonic_warn_db, -200.0, 100.0
        )
        self.subharmonic_error_db = _num(
            p + "subharmonic_error_db", self.subharmonic_error_db, self.subharmonic_warn_db, 100.0
        )
        self.subharmonic_growth_db = _num(
            p + "subharmonic_growth_db", self.subharmonic_growth_db, 0.0, 200.0, lo_open=True
        )
        self.drop_1x_db = _num(p + "drop_1x_db", self.drop_1x_db, 0.0, 100.0, lo_open=True)
        self.growth_db = _num(p + "growth_db", self.growth_db, 0.0, 100.0, lo_open=True)
        self.hysteresis = _num(p + "hysteresis", self.hysteresis, 0.0, 1.0, lo_open=True)


@dataclass
class SeverityThresholds:
    """Broadband RMS velocity zones (ISO 10816-3 / ISO 20816-3 style).

    Defaults: group 2 machines (15 kW .. 300 kW, shaft height 160 .. 315 mm), rigid
    foundation -- zone boundaries A/B 1.4, B/C 2.8, C/D 4.5 mm/s RMS, band 10 .. 1000 Hz.
    Zone C raises ``warn``, zone D ``error``.
    """

    zones_mm_s: tuple = (1.4, 2.8, 4.5)
    band_hz: tuple = (10.0, 1000.0)
    hysteresis: float = 0.9

    def __post_init__(self) -> None:
        p = "severity_thresholds."
        z = self.zones_mm_s
        try:
            z = tuple(float(v) for v in z)
        except (TypeError, ValueError):
            raise ParameterError(
                p + "zones_mm_s", self.zones_mm_s, "three increasing positive numbers"
            ) from None
        if len(z) != 3 or not (0 < z[0] < z[1] < z[2]) or not all(math.isfinite(v) for v in z):
            raise ParameterError(
                p + "zones_mm_s",
                self.zones_mm_s,
                "three increasing positive numbers (A/B, B/C, C/D in mm/s)",
            )
        self.zones_mm_s = z
        try:
            lo, hi = (float(v) for v in self.band_hz)
        except (TypeError, ValueError):
            raise ParameterError(
                p + "band_hz", self.band_hz, "a pair (lo_hz, hi_hz), 0 < lo < hi"
            ) from None
        if not (0 < lo < hi and math.isfinite(hi)):
            raise ParameterError(p + "band_hz", self.band_hz, "a pair (lo_hz, hi_hz), 0 < lo < hi")
        self.band_hz = (lo, hi)
        self.hysteresis = _num(p + "hysteresis", self.hysteresis, 0.0, 1.0, lo_open=True)


@dataclass
class MonitorConfig:
    """Configuration of :class:`rotor_twin.monitor.Monitor`.

    Attributes
    ----------
    fs : float
        Sample rate of every channel (Hz).
    channels : list of ChannelConfig (or dicts / names)
        A bare string is a ``bearing`` channel in m/s^2.
    bearing : str or BearingGeometry
        Bearing (catalog name or geometry) for channels that do not set their own.
    window_s, update_s, segment_s : float
        Analysis window (default 4 s), evaluation period (0.5 s; ``window_s / update_s``
        must be an integer), Welch segment (1 s, 50 % overlap -> 1 Hz resolution, 7 averages).
    persistence, clear_persistence : int
        Consecutive windows to raise / clear an alarm (3 and 3: 1.5 s at 0.5 s updates).
    speed_hz : float, optional
        Constant shaft speed used when :meth:`Monitor.feed` gets neither ``shaft_angle`` nor
        ``speed_hz``.
    max_speed_hz : float, optional
        Highest expected shaft speed; sets the envelope bandwidth. Default: 1.25 x the first
        speed seen (the envelope filters are rebuilt if the speed later exceeds it).
    min_speed_hz : float
        Below this the machine is considered stopped and nothing is evaluated.
    detect_ball, detect_cage : bool
        Optional ball (2 x BSF, FTF sidebands) and cage (FTF) detection.
    clearance_m : float, optional
        Radial rotor-stator clearance for the orbit rub indicator.
    stator_center_m : (float, float)
        Stator centre in the displacement frame (default (0, 0)).
    rub_baseline : dict, optional
        ``{channel: {"1x": a, "2x": a, "3x": a, "0.5x": a, "0.333x": a, "speed_hz": f}}`` order
        amplitudes of the healthy machine (channel units). Default: learned from the first
        ``baseline_windows`` windows when ``learn_baseline``.
    """

    fs: float
    channels: list
    bearing: object = "paper"
    window_s: float = 4.0
    update_s: float = 0.5
    segment_s: float = 1.0
    persistence: int = 3
    clear_persistence: int = 3
    speed_hz: float | None = None
    max_speed_hz: float | None = None
    min_speed_hz: float = 1.0
    detect_ball: bool = True
    detect_cage: bool = False
    clearance_m: float | None = None
    stator_center_m: tuple = (0.0, 0.0)
    rub_baseline: dict | None = None
    learn_baseline: bool = True
    baseline_windows: int = 4
    bearing_thresholds: BearingThresholds = field(default_factory=BearingThresholds)
    rub_thresholds: RubThresholds = field(default_factory=RubThresholds)
    severity_thresholds: SeverityThresholds = field(default_factory=SeverityThresholds)

    def __post_init__(self) -> None:
        self.fs = _num("monitor.fs", self.fs, 0.0, 1e8, lo_open=True)
        chans = self.channels
        if isinstance(chans, (str, ChannelConfig, dict)) or not hasattr(chans, "__iter__"):
            raise ParameterError(
                "monitor.channels", chans, "a non-empty list of ChannelConfig / names"
            )
        out = []
        for c in chans:
            if isinstance(c, str):
                c = ChannelConfig(c)
            elif isinstance(c, dict):
                allowed = {f.name for f in fields(ChannelConfig)}
                bad = set(c) - allowed
                if bad:
                    raise ParameterError("channel", sorted(bad)[0], f"one of {sorted(allowed)}")
                c = ChannelConfig(**c)
            elif not isinstance(c, ChannelConfig):
                raise ParameterError("monitor.channels", c, "ChannelConfig, dict or channel name")
            out.append(c)
        if not out:
            raise ParameterError("monitor.channels", chans, "at least one channel")
        names = [c.name for c in out]
        if len(set(names)) != len(names):
            raise ParameterError("monitor.channels", names, "unique channel names")
        for c in out:
            if c.displacement and set(c.displacement) & set(names):
                raise ParameterError(
                    f"channel[{c.name}].displacement",
                    c.displacement,
                    "names different from the acceleration channels",
                )
        self.channels = out
        self.window_s = _num("monitor.window_s", self.window_s, 0.0, 3600.0, lo_open=True)
        self.update_s = _num("monitor.update_s", self.update_s, 0.0, self.window_s, lo_open=True)
        ratio = self.window_s / self.update_s
        if abs(ratio - round(ratio)) > 1e-6:
            raise ParameterError(
                "monitor.update_s",
                self.update_s,
                f"a divisor of window_s = {self.window_s:g} s (window_s / update_s an integer)",
            )
        self.segment_s = _num("monitor.segment_s", self.segment_s, 0.0, self.window_s, lo_open=True)
        if self.update_s * self.fs < 1:
            raise ParameterError(
                "monitor.update_s", self.update_s, f"at least one sample (1/fs = {1 / self.fs:g} s)"
            )
        self.persistence = _int("monitor.persistence", self.persistence, 1)
        self.clear_persistence = _int("monitor.clear_persistence", self.clear_persistence, 1)
        self.speed_hz = _num(
            "monitor.speed_hz", self.speed_hz, 0.0, 1e5, lo_open=True, allow_none=True
        )
        self.max_speed_hz = _num(
            "monitor.max_speed_hz", self.max_speed_hz, 0.0, 1e5, lo_open=True, allow_none=True
        )
        self.min_speed_hz = _num("monitor.min_speed_hz", self.min_speed_hz, 0.0, 1e5)
        for key in ("detect_ball", "detect_cage", "learn_baseline"):
            if not isinstance(getattr(self, key), bool):
                raise ParameterError(f"monitor.{key}", getattr(self, key), "True or False")
        self.clearance_m = _num(
            "monitor.clearance_m", self.clearance_m, 0.0, 10.0, lo_open=True, allow_none=True
        )
        try:
            sc = tuple(float(v) for v in self.stator_center_m)
            if len(sc) != 2 or not all(math.isfinite(v) for v in sc):
                raise ValueError
        except (TypeError, ValueError):
            raise ParameterError(
                "monitor.stator_center_m", self.stator_center_m, "a pair (x_m, y_m)"
            ) from None
        self.stator_center_m = sc
        self.baseline_windows = _int("monitor.baseline_windows", self.baseline_windows, 1)
        if self.rub_baseline is not None and not isinstance(self.rub_baseline, dict):
            raise ParameterError(
                "monitor.rub_baseline", self.rub_baseline, "a dict per disk channel or None"
            )
        for key, cls in (
            ("bearing_thresholds", BearingThresholds),
            ("rub_thresholds", RubThresholds),
            ("severity_thresholds", SeverityThresholds),
        ):
            v = getattr(self, key)
            if isinstance(v, dict):
                allowed = {f.name for f in fields(cls)}
                bad = set(v) - allowed
                if bad:
                    raise ParameterError(
                        f"{key}.{sorted(bad)[0]}", v[sorted(bad)[0]], f"one of {sorted(allowed)}"
                    )
                setattr(self, key, cls(**v))
            elif not isinstance(v, cls):
                raise ParameterError(f"monitor.{key}", v, f"a {cls.__name__} or dict")
        # resolve bearings now so that a bad name fails at construction
        from rotor_twin.analysis.bearing_frequencies import get_bearing

        self.bearing = get_bearing(self.bearing)
        for c in self.channels:
            if c.bearing is not None:
                c.bearing = get_bearing(c.bearing)

    @property
    def n_periods(self) -> int:
        """Evaluation periods per analysis window (``window_s / update_s``)."""
        return int(round(self.window_s / self.update_s))

    @property
    def n_window(self) -> int:
        """Samples per analysis window (``n_periods * n_update``)."""
        return self.n_periods * self.n_update

    @property
    def n_update(self) -> int:
        """Samples per evaluation period."""
        return int(round(self.update_s * self.fs))

    def channel(self, name: str) -> ChannelConfig:
        for c in self.channels:
            if c.name == name:
                return c
        raise ParameterError("channel", name, f"one of {[c.name for c in self.channels]}")
