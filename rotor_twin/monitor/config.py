"""Configuration of the streaming monitor (dataclasses, validated on construction).

All thresholds are documented, with their rationale, in ``docs/monitor.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from rotor_twin.errors import ParameterError
from rotor_twin.validate import Rule, boolean, choice, integer, number, text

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


_UNIT = choice(*UNITS)
_ROLE = choice(*ROLES)
_FLAG = boolean()


def unit_scale(unit: object) -> float | None:
    """Factor that converts a channel in ``unit`` to m/s^2 (None for an unknown unit)."""
    if unit is None:
        return None
    try:
        return UNITS[_UNIT.check("unit", str(unit).replace(" ", ""))]
    except ParameterError:
        raise ParameterError("unit", unit, _UNIT.allowed() + " or None (unknown)") from None


def _check(obj: object, prefix: str, name: str, rule: Rule, optional: bool = False) -> None:
    """Validate ``obj.<name>`` with ``rule`` (keyed ``prefix + name`` in the message) and
    store the converted value; ``optional``: None is kept."""
    v = getattr(obj, name)
    if not (optional and v is None):
        setattr(obj, name, rule.check(prefix + name, v))


def _numbers(key: str, value: Any, n: int, allowed: str) -> tuple[float, ...]:
    """``value`` as a tuple of ``n`` finite numbers, or a ParameterError (``allowed``)."""
    try:
        out = tuple(number().check(key, v) for v in value)
    except (TypeError, ParameterError):
        raise ParameterError(key, value, allowed) from None
    if len(out) != n:
        raise ParameterError(key, value, allowed)
    return out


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
        if not text().check("channel.name", self.name):
            raise ParameterError("channel.name", self.name, "allowed: a non-empty string")
        self.role = _ROLE.check(f"channel[{self.name}].role", self.role)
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
                    "allowed: a pair of channel names (x, y) or None",
                )
            if self.role != "disk":
                raise ParameterError(
                    f"channel[{self.name}].displacement",
                    d,
                    "allowed: only for a channel with role 'disk'",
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
        _check(self, p, "line_warn_db", number(0.0, 100.0, lo_open=True, unit="dB"))
        _check(self, p, "line_error_db", number(self.line_warn_db, 100.0, unit="dB"))
        _check(self, p, "modulation_warn", number(0.0, 2.0))
        _check(self, p, "modulation_error", number(self.modulation_warn, 2.0))
        _check(self, p, "sideband_db", number(0.0, 100.0, unit="dB"))
        _check(self, p, "hysteresis_db", number(0.0, self.line_warn_db, unit="dB"))
        _check(self, p, "hysteresis_modulation", number(0.0, 1.0, lo_open=True))
        _check(self, p, "harmonic_tol", number(0.0, 0.2, lo_open=True))
        _check(self, p, "n_harmonics", integer(2))
        _check(self, p, "floor_bins", integer(5))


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
        _check(self, p, "kurtosis_warn", number(3.0, 1e6, lo_open=True))
        _check(self, p, "kurtosis_error", number(self.kurtosis_warn, 1e6))
        _check(self, p, "sync_min", number(0.0, 1.0))
        _check(self, p, "impact_sigma", number(1.0, 100.0))
        _check(self, p, "orbit_warn", number(0.0, 1.0, lo_open=True))
        _check(self, p, "orbit_error", number(self.orbit_warn, 1.0))
        _check(self, p, "orbit_tolerance", number(0.0, 0.5))
        _check(self, p, "subharmonic_warn_db", number(-200.0, 100.0, unit="dB"))
        _check(self, p, "subharmonic_error_db", number(self.subharmonic_warn_db, 100.0, unit="dB"))
        _check(self, p, "subharmonic_growth_db", number(0.0, 200.0, lo_open=True, unit="dB"))
        _check(self, p, "drop_1x_db", number(0.0, 100.0, lo_open=True, unit="dB"))
        _check(self, p, "growth_db", number(0.0, 100.0, lo_open=True, unit="dB"))
        _check(self, p, "hysteresis", number(0.0, 1.0, lo_open=True))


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
        zones = "allowed: three increasing positive numbers (A/B, B/C, C/D in mm/s)"
        z = _numbers(p + "zones_mm_s", self.zones_mm_s, 3, zones)
        if not 0 < z[0] < z[1] < z[2]:
            raise ParameterError(p + "zones_mm_s", self.zones_mm_s, zones)
        self.zones_mm_s = z
        band = "allowed: a pair (lo_hz, hi_hz), 0 < lo < hi"
        lo, hi = _numbers(p + "band_hz", self.band_hz, 2, band)
        if not 0 < lo < hi:
            raise ParameterError(p + "band_hz", self.band_hz, band)
        self.band_hz = (lo, hi)
        _check(self, p, "hysteresis", number(0.0, 1.0, lo_open=True))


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
        _check(self, "monitor.", "fs", number(0.0, 1e8, lo_open=True, unit="Hz"))
        chans = self.channels
        if isinstance(chans, (str, ChannelConfig, dict)) or not hasattr(chans, "__iter__"):
            raise ParameterError(
                "monitor.channels", chans, "allowed: a non-empty list of ChannelConfig / names"
            )
        out = []
        for c in chans:
            if isinstance(c, str):
                c = ChannelConfig(c)
            elif isinstance(c, dict):
                allowed = {f.name for f in fields(ChannelConfig)}
                bad = set(c) - allowed
                if bad:
                    raise ParameterError(
                        "channel", sorted(bad)[0], f"allowed: one of {sorted(allowed)}"
                    )
                c = ChannelConfig(**c)
            elif not isinstance(c, ChannelConfig):
                raise ParameterError(
                    "monitor.channels", c, "allowed: ChannelConfig, dict or channel name"
                )
            out.append(c)
        if not out:
            raise ParameterError("monitor.channels", chans, "allowed: at least one channel")
        names = [c.name for c in out]
        if len(set(names)) != len(names):
            raise ParameterError("monitor.channels", names, "allowed: unique channel names")
        for c in out:
            if c.displacement and set(c.displacement) & set(names):
                raise ParameterError(
                    f"channel[{c.name}].displacement",
                    c.displacement,
                    "allowed: names different from the acceleration channels",
                )
        self.channels = out
        _check(self, "monitor.", "window_s", number(0.0, 3600.0, lo_open=True, unit="s"))
        _check(self, "monitor.", "update_s", number(0.0, self.window_s, lo_open=True, unit="s"))
        ratio = self.window_s / self.update_s
        if abs(ratio - round(ratio)) > 1e-6:
            raise ParameterError(
                "monitor.update_s",
                self.update_s,
                f"allowed: a divisor of window_s = {self.window_s:g} s "
                "(window_s / update_s an integer)",
            )
        _check(self, "monitor.", "segment_s", number(0.0, self.window_s, lo_open=True, unit="s"))
        if self.update_s * self.fs < 1:
            raise ParameterError(
                "monitor.update_s",
                self.update_s,
                f"allowed: at least one sample (1/fs = {1 / self.fs:g} s)",
            )
        _check(self, "monitor.", "persistence", integer(1))
        _check(self, "monitor.", "clear_persistence", integer(1))
        _check(
            self, "monitor.", "speed_hz", number(0.0, 1e5, lo_open=True, unit="Hz"), optional=True
        )
        _check(
            self,
            "monitor.",
            "max_speed_hz",
            number(0.0, 1e5, lo_open=True, unit="Hz"),
            optional=True,
        )
        _check(self, "monitor.", "min_speed_hz", number(0.0, 1e5, unit="Hz"))
        for key in ("detect_ball", "detect_cage", "learn_baseline"):
            _check(self, "monitor.", key, _FLAG)
        _check(
            self,
            "monitor.",
            "clearance_m",
            number(0.0, 10.0, lo_open=True, unit="m"),
            optional=True,
        )
        self.stator_center_m = _numbers(
            "monitor.stator_center_m", self.stator_center_m, 2, "allowed: a pair (x_m, y_m)"
        )
        _check(self, "monitor.", "baseline_windows", integer(1))
        if self.rub_baseline is not None and not isinstance(self.rub_baseline, dict):
            raise ParameterError(
                "monitor.rub_baseline",
                self.rub_baseline,
                "allowed: a dict per disk channel or None",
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
                        f"{key}.{sorted(bad)[0]}",
                        v[sorted(bad)[0]],
                        f"allowed: one of {sorted(allowed)}",
                    )
                setattr(self, key, cls(**v))
            elif not isinstance(v, cls):
                raise ParameterError(f"monitor.{key}", v, f"allowed: a {cls.__name__} or dict")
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
        raise ParameterError("channel", name, f"allowed: one of {[c.name for c in self.channels]}")
