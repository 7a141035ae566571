"""Offline diagnosis of a whole recording with the streaming monitor (``rotor-twin diagnose``).

>>> from rotor_twin.monitor.offline import DiagnoseConfig, diagnose
>>> d = diagnose(recording, DiagnoseConfig(bearing="skf6205"))  # doctest: +SKIP
>>> d.levels()["inner_race"], d.speed.estimated                  # doctest: +SKIP
('error', False)

The recording is any object with the attributes of :class:`RecordingLike` (the readers of
``rotor_twin.io`` return one; this module imports no reader). It is streamed through
:class:`~rotor_twin.monitor.Monitor` in blocks of one update period, exactly as the live monitor
sees it; the result is the final alarm state, the alarm timeline and the evidence.

* **Window**: the default 4 s window (1 s Welch segments, 1 Hz resolution) when the record holds
  at least 5 s; a shorter record gets the longest window that still allows 3 evaluations (the
  alarm persistence), down to a 1/3 s segment (3 Hz resolution); the resolution used is reported.
* **Speed**: ``rpm`` (given) > the file's shaft angle / speed / rpm > an estimate from the signal
  (:func:`rotor_twin.analysis.speed.estimate_shaft_speed`, near ``rpm_nominal``). A stored rpm
  is checked against the signal: when the signal's shaft comb is clear and disagrees by more
  than 1 %, the estimate is used and the report says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from rotor_twin.analysis.bearing_frequencies import CATALOG, BearingGeometry, get_bearing
from rotor_twin.analysis.speed import SpeedEstimate, estimate_shaft_speed
from rotor_twin.errors import InputError, ParameterError
from rotor_twin.monitor.config import ChannelConfig, MonitorConfig, unit_scale
from rotor_twin.monitor.monitor import Monitor, Verdict
from rotor_twin.monitor.report import FAULT_ORDER, build_report, format_summary
from rotor_twin.validate import positive

__all__ = [
    "RecordingLike",
    "DiagnoseConfig",
    "SpeedInfo",
    "WindowPlan",
    "Diagnosis",
    "diagnose",
    "plan_window",
    "format_summary",
    "FAULT_ORDER",
]

#: coarsest envelope resolution a short record may be analysed with (Hz)
MAX_RESOLUTION_HZ = 3.0
#: a stored speed that the signal contradicts by more than this is replaced by the estimate
SPEED_CHECK_TOL = 0.01
_RPM = positive(unit="rpm")


class RecordingLike(Protocol):
    """What :func:`diagnose` reads from a recording (``rotor_twin.io.Recording`` has it)."""

    path: str
    format: str
    fs: float | None
    channels: dict
    units: dict
    rpm: float | None
    shaft_angle: np.ndarray | None
    speed_hz: np.ndarray | None
    extra: dict
    roles: dict
    displacement: dict
    bearing: object
    default_channels: list
    meta: dict

    @property
    def n_samples(self) -> int: ...


@dataclass
class DiagnoseConfig:
    """Options of :func:`diagnose` (every field optional).

    Attributes
    ----------
    channels : list of str, optional
        Channels to analyse (default: the recording's default channels).
    bearing : str or BearingGeometry, optional
        Bearing (default: the one the recording names).
    rpm : float, optional
        Shaft speed (rev/min); overrides the file's.
    rpm_nominal : float, optional
        Nominal speed (rev/min) near which the speed is estimated from the signal when neither
        ``rpm`` nor the file gives one (search +-10 %).
    unit : str, optional
        Unit of the channels (default: the file's).
    window_s, update_s : float, optional
        Analysis window and update period (default: adapted to the record, see the module doc).
    detect_cage : bool
        Also detect cage (FTF) faults.
    """

    channels: list[str] | None = None
    bearing: str | BearingGeometry | None = None
    rpm: float | None = None
    rpm_nominal: float | None = None
    unit: str | None = None
    window_s: float | None = None
    update_s: float | None = None
    detect_cage: bool = False


@dataclass
class SpeedInfo:
    """The shaft speed the diagnosis used and where it came from."""

    source: str
    estimated: bool
    speed_hz: float | np.ndarray | None = None
    shaft_angle: np.ndarray | None = None
    estimate: SpeedEstimate | None = None
    stored_rpm: float | None = None

    def as_dict(self) -> dict:
        e = self.estimate
        return {
            "source": self.source,
            "estimated": self.estimated,
            "stored_rpm": self.stored_rpm,
            "estimate_rpm": None if e is None else round(e.rpm, 2),
            "estimate_snr_db": None if e is None else round(e.snr_db, 1),
            "estimate_lines": None if e is None else e.n_lines,
        }


@dataclass(frozen=True)
class WindowPlan:
    """Analysis window, update period and Welch segment (s) chosen for a record."""

    window_s: float
    update_s: float
    segment_s: float
    adapted: bool

    @property
    def resolution_hz(self) -> float:
        return 1.0 / self.segment_s


@dataclass
class Diagnosis:
    """Result of :func:`diagnose`.

    Attributes
    ----------
    report : dict
        The JSON-ready report (``rotor-twin diagnose --json``).
    faults : dict
        ``{fault: entry}`` -- the worst sensor per fault (``report["faults"]``).
    speed : SpeedInfo
    window : WindowPlan
    monitor : Monitor
        The monitor after the whole record (spectra, states, events).
    history : list of Verdict
        Every verdict of every window.
    """

    report: dict
    faults: dict
    speed: SpeedInfo
    window: WindowPlan
    monitor: Monitor
    history: list[Verdict] = field(default_factory=list)

    def levels(self) -> dict[str, str]:
        """``{fault: level}`` of the bearing families and rub."""
        return {f: str(e["level"]) for f, e in self.faults.items()}

    def as_dict(self) -> dict:
        return self.report


# ------------------------------------------------------------------ configuration
def plan_window(duration_s: float, window_s: float | None, update_s: float | None) -> WindowPlan:
    """Window / update / segment for a record of ``duration_s`` (see the module doc).

    >>> plan_window(10.0, None, None)
    WindowPlan(window_s=4.0, update_s=0.5, segment_s=1.0, adapted=False)
    >>> p = plan_window(1.3, None, None); (p.window_s, p.update_s, round(p.resolution_hz, 2))
    (1.0, 0.1, 2.0)
    """
    if window_s is not None:
        up = 0.5 if update_s is None else update_s
        if duration_s < window_s:
            raise InputError(
                f"{duration_s:.3g} s of signal is shorter than the analysis window "
                f"({window_s:g} s); leave --window out to adapt it to the record"
            )
        return WindowPlan(window_s, up, min(1.0, window_s), False)
    up = 0.5 if update_s is None else update_s
    if duration_s >= 4.0 + 2 * up:
        return WindowPlan(4.0, up, 1.0, False)
    # short record: 3 evaluations (persistence) at a finer update period
    up = 0.1 if update_s is None else update_s
    # 3 evaluations at period ends k, k+1, k+2 even when update_s * fs is rounded
    k = int(math.floor(duration_s / up + 1e-9)) - 3
    window = round(k * up, 9)
    seg = min(1.0, window / 2.0) if window / 2.0 >= 1.0 / MAX_RESOLUTION_HZ else window
    if window <= 0 or seg < 1.0 / MAX_RESOLUTION_HZ - 1e-9:
        need = 1.0 / MAX_RESOLUTION_HZ + 2 * up
        raise InputError(
            f"{duration_s:.3g} s of signal is shorter than the analysis window needs "
            f"(>= {need:.3g} s for {MAX_RESOLUTION_HZ:g} Hz resolution and 3 evaluations)"
        )
    return WindowPlan(window, up, seg, True)


def _bearing(cfg: DiagnoseConfig, rec: RecordingLike) -> BearingGeometry:
    if cfg.bearing is not None:
        if isinstance(cfg.bearing, BearingGeometry):
            return cfg.bearing
        try:
            return get_bearing(cfg.bearing)
        except ParameterError:
            raise ParameterError(
                "bearing",
                cfg.bearing,
                f"one of {sorted(CATALOG)} (or --balls/--ball-diameter/--pitch-diameter)",
            ) from None
    b = rec.bearing
    if isinstance(b, dict):
        return BearingGeometry(
            b["n_balls"],
            b["ball_diameter_m"],
            b["pitch_diameter_m"],
            b.get("contact_angle_rad", 0.0),
            name="from the run file",
        )
    if b is not None:
        return get_bearing(b)
    raise ParameterError(
        "bearing",
        None,
        f"a catalog bearing {sorted(CATALOG)} or --balls N --ball-diameter MM "
        "--pitch-diameter MM (the file names no bearing)",
    )


def _estimate(rec: RecordingLike, names: list[str], nominal_hz: float) -> SpeedEstimate | None:
    """Speed estimate from the analysed channels (the most confident one)."""
    best = None
    for nm in names:
        try:
            e = estimate_shaft_speed(rec.channels[nm], float(rec.fs or 0.0), nominal_hz=nominal_hz)
        except InputError:
            continue  # too short for this channel: try the next, else report no estimate
        if best is None or e.snr_db > best.snr_db:
            best = e
    return best


def _speed(cfg: DiagnoseConfig, rec: RecordingLike, names: list[str]) -> SpeedInfo:
    n = rec.n_samples
    if cfg.rpm is not None:
        rpm = _RPM.check("rpm", cfg.rpm)
        return SpeedInfo(f"{rpm:g} rpm (--rpm)", False, speed_hz=rpm / 60.0)
    if rec.shaft_angle is not None and len(rec.shaft_angle) == n:
        return SpeedInfo(
            "shaft angle in the file", False, shaft_angle=np.asarray(rec.shaft_angle, dtype=float)
        )
    if rec.speed_hz is not None and len(rec.speed_hz) == n:
        return SpeedInfo("speed in the file", False, speed_hz=np.asarray(rec.speed_hz, dtype=float))
    if cfg.rpm_nominal is not None:
        _RPM.check("rpm_nominal", cfg.rpm_nominal)
    if rec.rpm is not None and rec.rpm > 0:
        stored = float(rec.rpm)
        est = _estimate(rec, names, stored / 60.0)
        if (
            est is not None
            and est.n_lines >= 3
            and est.snr_db >= 10.0
            and abs(est.rpm / stored - 1.0) > SPEED_CHECK_TOL
        ):
            return SpeedInfo(
                f"{est.rpm:.1f} rpm estimated from the signal (the file's {stored:g} rpm "
                f"disagrees by {100 * (stored / est.rpm - 1):+.1f} %)",
                True,
                speed_hz=est.speed_hz,
                estimate=est,
                stored_rpm=stored,
            )
        return SpeedInfo(
            f"{stored:g} rpm (from the file)",
            False,
            speed_hz=stored / 60.0,
            estimate=est,
            stored_rpm=stored,
        )
    if cfg.rpm_nominal is None:
        raise ParameterError(
            "rpm",
            None,
            "the shaft speed in rev/min, > 0, or --rpm-nominal RPM to estimate it from the "
            "signal (the file stores none)",
        )
    est = _estimate(rec, names, cfg.rpm_nominal / 60.0)
    if est is None:
        raise ParameterError(
            "rpm", None, "the shaft speed in rev/min (the record is too short to estimate it)"
        )
    return SpeedInfo(
        f"{est.rpm:.1f} rpm estimated from the signal (near --rpm-nominal {cfg.rpm_nominal:g})",
        True,
        speed_hz=est.speed_hz,
        estimate=est,
    )


def _configure(
    rec: RecordingLike, cfg: DiagnoseConfig
) -> tuple[MonitorConfig, list[str], dict, SpeedInfo, WindowPlan]:
    if rec.fs is None:
        raise ParameterError(
            "fs",
            None,
            f"the sample rate in Hz, > 0 (not stored in this {rec.format} file"
            + (
                "; the CWRU data set uses 12000 or 48000"
                if rec.meta.get("layout") == "cwru"
                else ""
            )
            + ")",
        )
    names = list(cfg.channels or rec.default_channels)
    for nm in names:
        if nm not in rec.channels:
            raise ParameterError("channels", nm, f"one of {list(rec.channels)}")
    if len(set(names)) != len(names):
        raise ParameterError("channels", names, "each channel once")
    if cfg.unit is not None:
        try:
            unit_scale(cfg.unit)
        except ParameterError:
            raise ParameterError("unit", cfg.unit, "g, m/s^2 or mm/s^2") from None
    for key in ("window_s", "update_s"):
        v = getattr(cfg, key)
        if v is not None:
            positive(unit="s").check(key, v)
    geometry = _bearing(cfg, rec)
    duration = rec.n_samples / rec.fs
    speed = _speed(cfg, rec, names)
    plan = plan_window(duration, cfg.window_s, cfg.update_s)
    chans, extra = [], {}
    for nm in names:
        role = rec.roles.get(nm, "bearing")
        disp = rec.displacement.get(nm) if role == "disk" else None
        chans.append(
            ChannelConfig(nm, role=role, unit=cfg.unit or rec.units.get(nm), displacement=disp)
        )
        if disp:
            for d in disp:
                extra[d] = rec.extra[d]
    try:
        mcfg = MonitorConfig(
            fs=rec.fs,
            channels=chans,
            bearing=geometry,
            window_s=plan.window_s,
            update_s=plan.update_s,
            segment_s=plan.segment_s,
            detect_cage=bool(cfg.detect_cage),
            clearance_m=rec.meta.get("clearance_m"),
            stator_center_m=rec.meta.get("stator_center_m", (0.0, 0.0)),
        )
    except ParameterError as err:
        opt = {"monitor.window_s": "window_s", "monitor.update_s": "update_s"}.get(str(err.key))
        if opt:
            raise ParameterError(opt, err.value, err.allowed) from None
        raise
    return mcfg, names, extra, speed, plan


# ------------------------------------------------------------------ run
def diagnose(recording: RecordingLike, config: DiagnoseConfig | None = None) -> Diagnosis:
    """Diagnose a whole recording (see the module doc). Raises ParameterError / InputError
    (one line naming the option: ``rpm``, ``bearing``, ``window_s``...) on unusable input."""
    cfg = DiagnoseConfig() if config is None else config
    rec = recording
    mcfg, names, extra, speed, plan = _configure(rec, cfg)
    mon = Monitor(mcfg)
    n = rec.n_samples
    step = mcfg.n_update
    history: list[Verdict] = []
    sp_arr = speed.speed_hz if isinstance(speed.speed_hz, np.ndarray) else None
    for i in range(0, n, step):
        sl = slice(i, min(n, i + step))
        blocks = {nm: rec.channels[nm][sl] for nm in names}
        blocks.update({k: v[sl] for k, v in extra.items()})
        history.extend(
            mon.feed(
                blocks,
                shaft_angle=None if speed.shaft_angle is None else speed.shaft_angle[sl],
                speed_hz=sp_arr[sl] if sp_arr is not None else speed.speed_hz,
                t0=rec.meta.get("t0_s"),
            )
        )
    rep = build_report(rec, mcfg, mon, names, speed, plan)
    return Diagnosis(rep, rep["faults"], speed, plan, mon, history)
