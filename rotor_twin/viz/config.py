"""What the viewer needs to know about the twin besides the streamed samples.

The topics carry positions, accelerations, the shaft angle, envelope spectra and alarms, but
not the stator geometry or the bearing geometry. :class:`VizConfig` holds those; build it
with :meth:`VizConfig.from_params` from the twin's parameter set (the twin node's ROS
parameters, a preset, a config file, or a bag's recorded parameters) or leave them ``None``
(no clearance circle, no contact points, no defect-frequency marks).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rotor_twin.errors import ParameterError
from rotor_twin.validate import Rule, choice, integer, positive

__all__ = ["VizConfig", "SENSORS", "SPECTRUM_CHANNELS"]

SENSORS = ("disk", "bearing_left", "bearing_right")
SPECTRUM_CHANNELS = ("ax", "ay")
ENVELOPE_SOURCES = ("auto", "topic", "compute")


_POSITIVE = positive()


def _check(key: str, value: Any, rule: Rule = _POSITIVE) -> Any:
    """``rule.check`` for a setting given as a number (text is refused, not converted)."""
    if isinstance(value, str):
        raise rule.error(key, value)
    return rule.check(key, value)


@dataclass(frozen=True)
class VizConfig:
    """Viewer settings and the twin geometry the topics do not carry.

    Geometry (all optional):

    ``clearance_m``, ``stator_center_m``
        rotor-stator clearance and the stator centre (absolute x, y in m, the frame of the
        disk displacements); draw the circle and mark contact (radius >= clearance).
    ``fault_orders``
        ``{"ftf", "bpfo", "bpfi", "bsf"}`` per unit shaft speed (from the bearing geometry);
        marks the defect lines on the spectra.
    ``speed_hz``
        nominal shaft speed, used until the stream gives one.
    ``equilibrium_m``, ``bearing_clearance_m``
        static equilibrium ``{body: (x, y)}`` and the bearing radial clearance: the initial
        view of the bearing orbits (equilibrium +- 2.5 clearances).

    Display settings: ``orbit_revs`` revolutions in the orbit, at most ``orbit_max_points``
    points (decimated by a stride); spectra of ``spectrum_channel`` every
    ``spectrum_period_s`` of simulation time over the last ``spectrum_window_s``, up to
    ``spectrum_max_orders`` x the shaft speed; the local envelope spectrum (when the monitor
    publishes none) every ``envelope_period_s`` over ``envelope_window_s``, up to
    ``envelope_max_orders`` x BPFI (or x the shaft speed without a geometry).
    ``envelope_source``: ``"auto"`` (the monitor's topic when it publishes one for the
    sensor, else computed here), ``"topic"`` or ``"compute"``. ``waveform_stride``: keep
    every n-th acceleration sample (1 = all).
    """

    sensors: tuple = SENSORS
    fs_hz: float | None = None
    clearance_m: float | None = None
    stator_center_m: tuple | None = None
    fault_orders: dict | None = None
    speed_hz: float | None = None
    equilibrium_m: dict | None = None
    bearing_clearance_m: float | None = None
    geometry_source: str = "none"
    orbit_revs: float = 5.0
    orbit_max_points: int = 1200
    spectrum_channel: str = "ay"
    spectrum_period_s: float = 0.5
    spectrum_window_s: float = 0.5
    spectrum_max_orders: float = 12.0
    envelope_source: str = "auto"
    envelope_period_s: float = 2.0
    envelope_window_s: float = 1.0
    envelope_max_orders: float = 4.5
    waveform_stride: int = 1
    waveform_view_s: float = 0.1
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for key in (
            "orbit_revs",
            "spectrum_period_s",
            "spectrum_window_s",
            "spectrum_max_orders",
            "envelope_period_s",
            "envelope_window_s",
            "envelope_max_orders",
            "waveform_view_s",
        ):
            _check(key, getattr(self, key))
        _check("orbit_max_points", self.orbit_max_points, integer(1, lo_open=True))
        _check("waveform_stride", self.waveform_stride, integer(0, lo_open=True))
        if self.spectrum_channel not in SPECTRUM_CHANNELS:
            raise choice(*SPECTRUM_CHANNELS).error("spectrum_channel", self.spectrum_channel)
        if self.envelope_source not in ENVELOPE_SOURCES:
            raise choice(*ENVELOPE_SOURCES).error("envelope_source", self.envelope_source)
        bad = [s for s in self.sensors if s not in SENSORS]
        if bad or not self.sensors:
            raise ParameterError(
                "sensors",
                list(self.sensors),
                "allowed: a non-empty subset of " + ", ".join(SENSORS),
            )
        if self.clearance_m is not None:
            _check("clearance_m", self.clearance_m)
        if self.stator_center_m is not None and len(self.stator_center_m) != 2:
            raise ParameterError("stator_center_m", self.stator_center_m, "allowed: [x, y] in m")

    @property
    def has_stator(self) -> bool:
        return self.clearance_m is not None and self.stator_center_m is not None

    @classmethod
    def from_params(cls, params, source: str = "params", **settings) -> VizConfig:
        """Geometry from a twin parameter set (``Params`` or a mapping of dotted keys).

        The stator centre is computed by the physics model (the disk's static equilibrium
        with healthy bearings plus ``rub.stator_offset_*``), exactly as the twin does; the
        clearance is ``rub.clearance_m`` (drawn only when ``rub.enabled``).
        """
        from rotor_twin.analysis import BearingGeometry, fault_orders
        from rotor_twin.physics.params import Params
        from rotor_twin.physics.rotor import Rotor

        p = params if isinstance(params, Params) else Params(dict(params))
        rotor = Rotor(p)
        geom = BearingGeometry(
            p["bearing.n_balls"], p["bearing.ball_diameter_m"], p["bearing.pitch_diameter_m"]
        )
        rub = bool(p["rub.enabled"])
        return cls(
            fs_hz=float(p["sim.fs_hz"]),
            clearance_m=float(p["rub.clearance_m"]) if rub else None,
            stator_center_m=tuple(float(v) for v in rotor.stator_center) if rub else None,
            fault_orders={k: float(v) for k, v in fault_orders(geom).items()},
            speed_hz=float(p["speed_hz"]),
            equilibrium_m={
                b: (float(rotor.equilibrium[2 * i]), float(rotor.equilibrium[2 * i + 1]))
                for i, b in enumerate(("bearing_left", "disk", "bearing_right"))
            },
            bearing_clearance_m=float(p["bearing.clearance_m"]),
            geometry_source=source,
            **settings,
        )
