"""The streaming monitor: feed it numpy blocks, read alarm states and envelope spectra.

>>> from rotor_twin.monitor import Monitor, MonitorConfig, ChannelConfig
>>> mon = Monitor(MonitorConfig(fs=25600.0, bearing="paper", channels=[
...     ChannelConfig("bearing_left_ay"), ChannelConfig("disk_ay", role="disk")]))
>>> verdicts = mon.feed({"bearing_left_ay": a1, "disk_ay": a2}, shaft_angle=phi)  # doctest: +SKIP
>>> mon.state()[("bearing_left_ay", "outer_race")].level                          # doctest: +SKIP
'ok'

Blocks may have any length (all channels of one call the same); evaluations happen every
``update_s`` of signal, on the last ``window_s``, once the first full window has arrived.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rotor_twin.analysis.bearing_frequencies import BearingGeometry, fault_orders
from rotor_twin.errors import InputError, ParameterError
from rotor_twin.monitor.alarm import OK, AlarmTracker, level_name
from rotor_twin.monitor.bearing import (
    FAMILY_ORDER,
    FamilyResult,
    analyze_spectrum,
    noise_floor,
)
from rotor_twin.monitor.config import ChannelConfig, MonitorConfig
from rotor_twin.monitor.frontend import DiskStats, EnvelopeBank, VelocityRMS
from rotor_twin.monitor.rub import OFF_ORDERS, ORDERS, order_key, phase_concentration, rub_evaluate
from rotor_twin.monitor.severity import severity_levels, zone

__all__ = ["Monitor", "Verdict", "AlarmState", "EnvelopeSpectrum", "BEARING_FAULTS", "FAULTS"]

BEARING_FAULTS = FAMILY_ORDER  # outer_race, inner_race, ball, cage
FAULTS = BEARING_FAULTS + ("rub", "severity")


@dataclass
class Verdict:
    """One evaluation of one (sensor, fault) on one window.

    Attributes
    ----------
    t : float
        Time of the last sample of the window (s, the stream's clock).
    sensor, fault : str
    level : str
        Alarm state *after* this window (``ok`` / ``warn`` / ``error``).
    raw_level : str
        What this window alone supports (before persistence / hysteresis).
    previous : str
        State before this window; ``changed`` is ``level != previous``.
    score : float or None
        Bearing: series score in dB over the noise floor; rub: indicator points;
        severity: RMS velocity in mm/s (channel units x s if the unit is unknown).
    threshold_warn, threshold_error : float
        The thresholds ``score`` is compared with.
    frequency_hz : float or None
        Bearing: the fundamental found; rub: the shaft speed; severity: None.
    evidence : dict
        Everything the decision used (lines, sidebands, modulation, band, indicators...).
    """

    t: float
    sensor: str
    fault: str
    level: str
    raw_level: str
    previous: str
    score: float | None
    threshold_warn: float | None
    threshold_error: float | None
    frequency_hz: float | None
    evidence: dict = field(default_factory=dict)

    @property
    def changed(self) -> bool:
        return self.level != self.previous

    def as_dict(self) -> dict:
        return {
            "t": round(self.t, 6),
            "sensor": self.sensor,
            "fault": self.fault,
            "level": self.level,
            "raw_level": self.raw_level,
            "previous": self.previous,
            "changed": self.changed,
            "score": _r(self.score),
            "threshold_warn": self.threshold_warn,
            "threshold_error": self.threshold_error,
            "frequency_hz": _r(self.frequency_hz),
            "evidence": self.evidence,
        }


@dataclass
class AlarmState:
    """Current alarm of one (sensor, fault): level, since when, and the latest verdict."""

    sensor: str
    fault: str
    level: str
    since_t: float | None
    verdict: Verdict | None


@dataclass
class EnvelopeSpectrum:
    """Squared-envelope spectrum of one channel over the latest window (for publishing)."""

    channel: str
    t: float
    freqs_hz: np.ndarray
    amplitude: np.ndarray  # amplitude of the squared envelope (channel unit ** 2)
    floor: np.ndarray  # noise floor, same unit
    band_hz: tuple
    shaft_hz: float
    n_segments: int
    mean_envelope: float
    fault_frequencies_hz: dict


def _r(v: Any, nd: int = 4) -> float | None:
    if v is None:
        return None
    v = float(v)
    return round(v, nd) if math.isfinite(v) else None


class _Channel:
    """Per-channel state of the monitor."""

    def __init__(self, cfg: ChannelConfig, mon_cfg: MonitorConfig) -> None:
        self.cfg = cfg
        self.name = cfg.name
        self.role = cfg.role
        self.geometry: BearingGeometry = (
            cfg.bearing if cfg.bearing is not None else mon_cfg.bearing  # type: ignore[assignment]
        )
        self.orders = fault_orders(self.geometry)
        self.scale = cfg.scale_to_si
        self.bank: EnvelopeBank | None = None
        self.disk: DiskStats | None = None
        self.vel = VelocityRMS(mon_cfg.fs, mon_cfg.severity_thresholds.band_hz)
        n = mon_cfg.n_periods
        self.vel_periods: deque[tuple[float, int]] = deque(maxlen=n)
        self.disk_periods: deque[dict] = deque(maxlen=n)
        self.orbit_periods: deque[tuple[int, int]] = deque(maxlen=n)
        self.orbit_acc = [0, 0]
        self.spectrum: EnvelopeSpectrum | None = None
        self.segment_s = mon_cfg.segment_s
        self.baseline: dict | None = None
        self.baseline_acc: list[tuple[float, dict]] = []


class Monitor:
    """Streaming bearing-fault, rub and severity monitor.

    Parameters
    ----------
    config : MonitorConfig
    """

    def __init__(self, config: MonitorConfig) -> None:
        if not isinstance(config, MonitorConfig):
            raise ParameterError("config", type(config).__name__, "a MonitorConfig")
        self.config = config
        self._channels = {c.name: _Channel(c, config) for c in config.channels}
        self._disp: dict[str, None] = {}
        for c in config.channels:
            if c.displacement:
                for d in c.displacement:
                    self._disp[d] = None
        self.reset()

    # ------------------------------------------------------------------ public API
    def reset(self) -> None:
        """Forget all data and alarms (keeps the configuration)."""
        cfg = self.config
        self._channels = {n: _Channel(ch.cfg, cfg) for n, ch in self._channels.items()}
        self._trackers: dict[tuple[str, str], AlarmTracker] = {}
        self._states: dict[tuple[str, str], AlarmState] = {}
        for ch in self._channels.values():
            faults = self._faults_of(ch)
            for f in faults:
                self._trackers[(ch.name, f)] = AlarmTracker(cfg.persistence, cfg.clear_persistence)
                self._states[(ch.name, f)] = AlarmState(ch.name, f, "ok", None, None)
        self.events: list[Verdict] = []  # verdicts that changed a state (the alarm timeline)
        self.n_samples = 0  # samples fed per channel
        self.n_evaluations = 0
        self._t_start: float | None = None
        self._fill = 0  # samples in the current period
        self._phi_last: float | None = None  # shaft angle of the last sample fed
        self._phi_period_end: deque[float] = deque(maxlen=cfg.n_periods + 1)
        self._period_speed: deque[float] = deque(maxlen=cfg.n_periods)
        self._fr_design: float | None = None
        self._built_at: int | None = None  # n_samples when the front ends were (re)built
        self._notes: deque[str] = deque(maxlen=50)

    @property
    def t(self) -> float | None:
        """Stream time of the last sample fed (s)."""
        if self._t_start is None:
            return None
        return self._t_start + (self.n_samples - 1) / self.config.fs

    def feed(
        self,
        blocks: Mapping[str, Any],
        shaft_angle: np.ndarray | None = None,
        speed_hz: float | np.ndarray | None = None,
        t0: float | None = None,
    ) -> list:
        """Feed one block per configured channel; returns the verdicts of the windows that
        completed during the block (possibly none).

        Parameters
        ----------
        blocks : mapping ``{channel name: 1-D array}``
            Every configured channel (and displacement channel) exactly once, same length.
        shaft_angle : 1-D array, optional
            Unwrapped shaft angle (rad) at each sample.
        speed_hz : float or 1-D array, optional
            Shaft speed (Hz), used when ``shaft_angle`` is not given.
        t0 : float, optional
            Time of the block's first sample; only the first call's value is used (the
            stream is assumed gapless afterwards).
        """
        cfg = self.config
        if not hasattr(blocks, "keys"):
            raise InputError("feed: blocks must be a mapping {channel name: array}")
        need = set(self._channels) | set(self._disp)
        got = set(blocks)
        if got != need:
            missing, extra = sorted(need - got), sorted(got - need)
            if extra:
                raise ParameterError("channel", extra[0], f"one of {sorted(need)}")
            raise InputError(
                f"feed: missing block for channel {missing[0]!r} (need all of {sorted(need)})"
            )
        arrs: dict[str, np.ndarray] = {}
        n: int | None = None
        for k in sorted(need):
            a = np.asarray(blocks[k], dtype=np.float64)
            if a.ndim != 1:
                raise InputError(f"feed: block {k!r} must be 1-D, got shape {a.shape}")
            if n is None:
                n = a.shape[0]
            elif a.shape[0] != n:
                raise InputError(f"feed: block {k!r} has {a.shape[0]} samples, others {n}")
            if not np.all(np.isfinite(a)):
                raise InputError(f"feed: block {k!r} contains NaN or infinite samples")
            arrs[k] = a
        if not n:
            return []
        phi = self._angles(n, shaft_angle, speed_hz)
        if self._t_start is None:
            self._t_start = 0.0 if t0 is None else float(t0)
        out = []
        pos = 0
        while pos < n:
            m = min(n - pos, cfg.n_update - self._fill)
            sl = slice(pos, pos + m)
            self._ingest({k: v[sl] for k, v in arrs.items()}, phi[sl])
            self._fill += m
            pos += m
            if self._fill == cfg.n_update:
                self._fill = 0
                out.extend(self._end_period())
        return out

    def state(self) -> dict:
        """``{(sensor, fault): AlarmState}`` -- the current alarm of every pair."""
        return dict(self._states)

    def latest_spectra(self) -> dict:
        """``{channel: EnvelopeSpectrum}`` of the bearing channels at the last evaluation
        (the band that carried the strongest evidence, else the widest band)."""
        return {n: ch.spectrum for n, ch in self._channels.items() if ch.spectrum is not None}

    def fault_frequencies(self, channel: str, shaft_hz: float) -> dict:
        """Kinematic fault frequencies (Hz) of the bearing of ``channel`` at ``shaft_hz``."""
        ch = self._channels.get(channel)
        if ch is None:
            raise ParameterError("channel", channel, f"one of {sorted(self._channels)}")
        return {k: v * shaft_hz for k, v in ch.orders.items()}

    def resolution_hz(self, channel: str) -> float | None:
        """Envelope-spectrum resolution (Hz) of a bearing channel (None before the first
        speed is known or for a disk channel); see :func:`segment_for`."""
        ch = self._channels.get(channel)
        if ch is None:
            raise ParameterError("channel", channel, f"one of {sorted(self._channels)}")
        return None if ch.bank is None else float(ch.bank.df)

    @property
    def notes(self) -> list:
        """Operational notes (front-end rebuilds, skipped evaluations...)."""
        return list(self._notes)

    def summary(self) -> dict:
        """Worst current state per fault over all sensors, with the deciding verdict."""
        out = {}
        for f in FAULTS:
            best = None
            for (_s, ff), st in self._states.items():
                if ff != f:
                    continue
                key = (
                    ("ok", "warn", "error").index(st.level),
                    -math.inf
                    if st.verdict is None or st.verdict.score is None
                    else st.verdict.score,
                )
                if best is None or key > best[0]:
                    best = (key, st)
            if best is not None:
                out[f] = best[1]
        return out

    # ------------------------------------------------------------------ internals
    def _faults_of(self, ch: _Channel) -> list[str]:
        cfg = self.config
        if ch.role == "bearing":
            f = ["outer_race", "inner_race"]
            if cfg.detect_ball:
                f.append("ball")
            if cfg.detect_cage:
                f.append("cage")
            return f + ["severity"]
        return ["rub"]

    def _angles(self, n: int, shaft_angle: Any, speed_hz: Any) -> np.ndarray:
        fs = self.config.fs
        if shaft_angle is not None:
            phi = np.asarray(shaft_angle, dtype=np.float64)
            if phi.ndim != 1 or phi.shape[0] != n:
                raise InputError(
                    f"feed: shaft_angle must be 1-D with {n} samples, got shape {phi.shape}"
                )
            if not np.all(np.isfinite(phi)):
                raise InputError("feed: shaft_angle contains NaN or infinite samples")
            if (n > 1 and np.any(np.diff(phi) < 0)) or (
                self._phi_last is not None and phi[0] < self._phi_last
            ):
                raise InputError(
                    "feed: shaft_angle must be unwrapped and non-decreasing (rad); for the other "
                    "direction of rotation pass -shaft_angle"
                )
        else:
            if speed_hz is None:
                speed_hz = self.config.speed_hz
            if speed_hz is None:
                raise ParameterError(
                    "speed_hz",
                    None,
                    "a shaft speed in Hz, or shaft_angle (rad), in feed() "
                    "or MonitorConfig.speed_hz",
                )
            sp = np.asarray(speed_hz, dtype=np.float64)
            if sp.ndim == 0:
                sp = np.full(n, float(sp))
            if sp.shape != (n,) or not np.all(np.isfinite(sp)) or np.any(sp < 0):
                raise ParameterError(
                    "speed_hz",
                    speed_hz if np.ndim(speed_hz) == 0 else f"array{sp.shape}",
                    f"a finite speed >= 0 Hz (scalar or {n} samples)",
                )
            start = 0.0 if self._phi_last is None else self._phi_last
            phi = start + np.cumsum(sp) * (2 * math.pi / fs)
            if self._phi_last is None:
                phi -= phi[0] - start
        return phi

    def _build(self, fr_hint: float) -> None:
        """(Re)build the speed-dependent front ends for shaft speeds up to ``fr_design``."""
        cfg = self.config
        fr_design = cfg.max_speed_hz or 1.25 * fr_hint
        self._fr_design = fr_design
        K = cfg.bearing_thresholds.n_harmonics
        for ch in self._channels.values():
            if ch.role == "bearing":
                o = ch.orders
                top = max(o["bpfo"], o["bpfi"], 2 * o["bsf"] if cfg.detect_ball else 0.0)
                sb = max(1.0, o["ftf"])
                f_env_max = 1.2 * (K * top + 2 * sb) * fr_design
                ch.segment_s = segment_for(o, fr_hint, cfg)
                ch.bank = EnvelopeBank(cfg.fs, f_env_max, ch.segment_s, cfg.window_s)
                ch.spectrum = None
            else:
                ch.disk = DiskStats(
                    cfg.fs, cfg.n_window, 5.0 * fr_design, cfg.rub_thresholds.impact_sigma
                )
                ch.disk_periods.clear()
        self._built_at = self.n_samples
        self._notes.append(f"front ends built for shaft speeds up to {fr_design:.3g} Hz")

    def _ingest(self, blocks: dict[str, np.ndarray], phi: np.ndarray) -> None:
        cfg = self.config
        m = phi.shape[0]
        if self._phi_last is None:
            self._phi_period_end.append(phi[0])  # the first sample starts the clock
        if self._fr_design is None:
            if m >= 2:
                fr = (phi[-1] - phi[0]) / (2 * math.pi * (m - 1) / cfg.fs)
            elif self._phi_last is not None:
                fr = (phi[-1] - self._phi_last) * cfg.fs / (2 * math.pi)
            else:
                fr = 0.0
            if cfg.max_speed_hz or fr >= cfg.min_speed_hz:
                self._build(fr)
        self._phi_last = float(phi[-1])
        for name, ch in self._channels.items():
            x = blocks[name]
            if ch.bank is not None:
                ch.bank.process(x)
            if ch.disk is not None:
                ch.disk.process(x, phi)
            ch.vel.process(x)
            if ch.cfg.displacement and cfg.clearance_m:
                dx = blocks[ch.cfg.displacement[0]] - cfg.stator_center_m[0]
                dy = blocks[ch.cfg.displacement[1]] - cfg.stator_center_m[1]
                lim = (1.0 - cfg.rub_thresholds.orbit_tolerance) * cfg.clearance_m
                ch.orbit_acc[0] += int(np.count_nonzero(dx * dx + dy * dy >= lim * lim))
                ch.orbit_acc[1] += m
        self.n_samples += m

    def _end_period(self) -> list[Verdict]:
        cfg = self.config
        n_up = cfg.n_update
        # shaft speed over this period
        prev = self._phi_period_end[-1]
        phi_last = self._phi_last
        assert phi_last is not None  # a period ends after samples were fed
        intervals = n_up if len(self._phi_period_end) > 1 or self.n_samples > n_up else n_up - 1
        self._phi_period_end.append(phi_last)
        sp = (phi_last - prev) / (2 * math.pi * max(intervals, 1) / cfg.fs)
        self._period_speed.append(sp)
        for ch in self._channels.values():
            ch.vel_periods.append(ch.vel.take())
            if ch.disk is not None:
                ch.disk_periods.append(ch.disk.take())
            if ch.cfg.displacement and cfg.clearance_m:
                ch.orbit_periods.append((ch.orbit_acc[0], ch.orbit_acc[1]))
                ch.orbit_acc = [0, 0]
        if self.n_samples < cfg.n_window or self._built_at is None:
            return []
        if self.n_samples - self._built_at < cfg.n_window:
            return []
        speeds = list(self._period_speed)
        fr = float(np.mean(speeds))
        t = self.t
        fr_design = self._fr_design
        assert t is not None and fr_design is not None  # samples fed, front ends built
        if fr < cfg.min_speed_hz:
            self._notes.append(
                f"t={t:.2f} s: shaft speed {fr:.3g} Hz below min_speed_hz; not evaluated"
            )
            return []
        if fr > 1.02 * fr_design:
            self._notes.append(
                f"t={t:.2f} s: shaft speed {fr:.3g} Hz above the design speed; rebuilding"
            )
            self._build(fr)
            return []
        spread = (max(speeds) - min(speeds)) / fr if fr > 0 else 0.0
        self.n_evaluations += 1
        out = []
        for ch in self._channels.values():
            if ch.role == "bearing":
                out.extend(self._eval_bearing(ch, fr, spread, t))
                out.append(self._eval_severity(ch, t))
            else:
                out.extend(self._eval_rub(ch, fr, t))
        return out

    # -- verdict plumbing
    def _verdict(
        self,
        ch: _Channel,
        fault: str,
        t: float,
        raise_lv: int,
        hold_lv: int,
        score: float | None,
        thr_w: float | None,
        thr_e: float | None,
        freq: float | None,
        evidence: dict,
    ) -> Verdict:
        tr = self._trackers[(ch.name, fault)]
        prev = tr.level
        changed = tr.update(raise_lv, hold_lv, t)
        v = Verdict(
            t=t,
            sensor=ch.name,
            fault=fault,
            level=level_name(tr.level),
            raw_level=level_name(raise_lv),
            previous=level_name(prev),
            score=score,
            threshold_warn=thr_w,
            threshold_error=thr_e,
            frequency_hz=freq,
            evidence=evidence,
        )
        st = self._states[(ch.name, fault)]
        st.level = v.level
        if changed:
            st.since_t = t
            self.events.append(v)
        st.verdict = v
        return v

    def _eval_bearing(self, ch: _Channel, fr: float, spread: float, t: float) -> list[Verdict]:
        cfg = self.config
        th = cfg.bearing_thresholds
        o = ch.orders
        fams = {"outer_race": (o["bpfo"] * fr, fr), "inner_race": (o["bpfi"] * fr, fr)}
        if cfg.detect_ball:
            fams["ball"] = (2 * o["bsf"] * fr, o["ftf"] * fr)
        if cfg.detect_cage:
            fams["cage"] = (o["ftf"] * fr, None)  # type: ignore[assignment]
        bank = ch.bank
        assert bank is not None  # built before the first evaluation
        best: dict[str, tuple[FamilyResult, int, int] | None] = {f: None for f in fams}
        best_band: tuple[tuple, int] | None = None
        specs = bank.spectra()
        if spread > th.harmonic_tol:
            # the lines would smear over more than the search window: hold the states
            self._notes.append(
                f"t={t:.2f} s: speed varied by {100 * spread:.1f} % in the window; bearing faults "
                "not evaluated"
            )
            out = []
            for f in fams:
                tr = self._trackers[(ch.name, f)]
                out.append(
                    self._verdict(
                        ch,
                        f,
                        t,
                        tr.level,
                        tr.level,
                        None,
                        th.line_warn_db,
                        th.line_error_db,
                        None,
                        {
                            "skipped": f"speed varied by {100 * spread:.1f} % in the window",
                            "shaft_hz": fr,
                        },
                    )
                )
            return out
        # only the bins the searches can reach (plus the floor's half width) are analysed
        top = max(
            F * (1 + th.harmonic_tol) * th.n_harmonics + (sb or 0.0) for F, sb in fams.values()
        )
        n_use = min(bank.n_bins, int(math.ceil(top / bank.df)) + th.floor_bins + 4)
        for b, sp in enumerate(specs):
            if sp is None:
                continue
            P, mean_e, nseg = sp
            res = analyze_spectrum(P[:n_use], mean_e, bank.df, fr, fams, th, band=bank.bands[b])
            for f, r in res.items():
                cur = best[f]
                if cur is None or r.level_rank() > cur[0].level_rank():
                    best[f] = (r, b, nseg)
            rk = max(r.level_rank() for r in res.values())
            if best_band is None or rk > best_band[0]:
                best_band = (rk, b)
        out = []
        for f in fams:
            bf = best[f]
            if bf is None:
                continue
            r, b, nseg = bf
            ev = r.as_dict()
            ev.update(
                {
                    "shaft_hz": round(fr, 4),
                    "n_segments": nseg,
                    "resolution_hz": round(bank.df, 4),
                    "thresholds": {
                        "line_warn_db": th.line_warn_db,
                        "line_error_db": th.line_error_db,
                        "modulation_warn": th.modulation_warn,
                        "modulation_error": th.modulation_error,
                        "sideband_db": th.sideband_db,
                    },
                    "bearing": getattr(ch.geometry, "name", "") or "custom",
                }
            )
            out.append(
                self._verdict(
                    ch,
                    f,
                    t,
                    r.raise_level,
                    r.hold_level,
                    r.score_db,
                    th.line_warn_db,
                    th.line_error_db,
                    r.frequency_hz,
                    ev,
                )
            )
        # spectrum for publishing: the band with the strongest evidence (widest if all quiet)
        if best_band is not None:
            b = (
                best_band[1]
                if best_band[0][0] > OK or best_band[0][1] > OK
                else len(bank.bands) - 1
            )
            sp = specs[b] if specs[b] is not None else specs[best_band[1]]
            assert sp is not None
            P, mean_e, nseg = sp
            ch.spectrum = EnvelopeSpectrum(
                channel=ch.name,
                t=t,
                freqs_hz=bank.freqs.copy(),
                amplitude=np.sqrt(P),
                floor=np.sqrt(noise_floor(P, th.floor_bins)),
                band_hz=bank.bands[b],
                shaft_hz=fr,
                n_segments=nseg,
                mean_envelope=mean_e,
                fault_frequencies_hz={k: v * fr for k, v in o.items()},
            )
        return out

    def _eval_severity(self, ch: _Channel, t: float) -> Verdict:
        cfg = self.config
        th = cfg.severity_thresholds
        ss = sum(a for a, _ in ch.vel_periods)
        nn = sum(n for _, n in ch.vel_periods)
        v_rms = math.sqrt(ss / nn) if nn else 0.0
        if ch.scale is None:
            ev = {
                "v_rms_channel_unit_s": v_rms,
                "zone": None,
                "band_hz": list(th.band_hz),
                "note": "channel unit unknown: no ISO zone (give the unit, e.g. g or m/s^2)",
            }
            return self._verdict(
                ch, "severity", t, OK, OK, None, th.zones_mm_s[1], th.zones_mm_s[2], None, ev
            )
        v_mm = v_rms * ch.scale * 1e3
        r, h = severity_levels(v_mm, th)
        ev = {
            "v_rms_mm_s": round(v_mm, 4),
            "zone": zone(v_mm, th.zones_mm_s),
            "band_hz": list(th.band_hz),
            "zones_mm_s": list(th.zones_mm_s),
            "unit": ch.cfg.unit,
        }
        return self._verdict(
            ch, "severity", t, r, h, v_mm, th.zones_mm_s[1], th.zones_mm_s[2], None, ev
        )

    def _eval_rub(self, ch: _Channel, fr: float, t: float) -> list[Verdict]:
        cfg = self.config
        th = cfg.rub_thresholds
        d = ch.disk
        assert d is not None  # built before the first evaluation
        per = list(ch.disk_periods)
        n = sum(p["n"] for p in per)
        s2 = sum(p["s2"] for p in per)
        s4 = sum(p["s4"] for p in per)
        ms = s2 / n if n else 0.0
        kurt = (s4 / n) / (ms * ms) if ms > 0 else None
        rms = math.sqrt(ms)
        crest = max(p["peak"] for p in per) / rms if rms > 0 else None
        hist = np.sum([p["hist"] for p in per], axis=0)
        n_imp = int(hist.sum())
        sync = phase_concentration(hist) if n_imp >= 20 else None
        d.ref_rms = rms if rms > 0 else None
        amps = d.order_amplitudes(ORDERS + OFF_ORDERS, cfg.n_window // d.D)
        orders = {order_key(k): amps[k] for k in ORDERS}
        orders["floor"] = float(np.median([amps[k] for k in OFF_ORDERS]))
        orbit = None
        if ch.cfg.displacement and cfg.clearance_m and ch.orbit_periods:
            hit = sum(a for a, _ in ch.orbit_periods)
            tot = sum(b for _, b in ch.orbit_periods)
            orbit = hit / tot if tot else None
        base = self._baseline_for(ch, fr)
        stats = {"kurtosis": kurt, "crest": crest, "sync": sync, "n_impacts": n_imp}
        res = rub_evaluate(stats, orders, th, base, orbit)
        hold = rub_evaluate(stats, orders, th, base, orbit, hysteresis=True)
        if (
            base is None
            and cfg.learn_baseline
            and res["strong_points"] == 0
            and hold["strong_points"] == 0
        ):
            ch.baseline_acc.append((fr, orders))
            if len(ch.baseline_acc) >= cfg.baseline_windows:
                f0 = float(np.mean([f for f, _ in ch.baseline_acc]))
                ch.baseline = {
                    "speed_hz": f0,
                    **{
                        k: float(np.mean([o[k] for _, o in ch.baseline_acc]))
                        for k in orders
                        if k != "floor"
                    },
                }
                ch.baseline_acc = []
                self._notes.append(f"t={t:.2f} s: rub baseline of {ch.name} learned at {f0:.3g} Hz")
        ev = {
            "shaft_hz": round(fr, 4),
            "orders": {k: float(f"{v:.6g}") for k, v in orders.items()},
            "baseline": None if base is None else {k: float(f"{v:.6g}") for k, v in base.items()},
            "indicators": _round_tree(res["indicators"]),
            "points": res["points"],
            "strong_points": res["strong_points"],
        }
        return [
            self._verdict(
                ch,
                "rub",
                t,
                res["level"],
                max(res["level"], hold["level"]),
                float(res["points"]),
                1.0,
                2.0,
                fr,
                ev,
            )
        ]

    def _baseline_for(self, ch: _Channel, fr: float) -> dict | None:
        cfg = self.config
        base = None
        if cfg.rub_baseline and ch.name in cfg.rub_baseline:
            base = cfg.rub_baseline[ch.name]
        elif ch.baseline is not None:
            base = ch.baseline
        if base is None:
            return None
        f0 = base.get("speed_hz")
        if f0 and abs(fr - f0) > 0.05 * f0:
            return None
        return base


#: the fundamental must lie >= this many bins from the nearest shaft harmonic (line searches skip
#: +-1.5 bins around shaft harmonics; a Hann line is ~2 bins wide)
SEPARATION_BINS = 3.0
#: fault orders closer than this (relative) to a shaft harmonic are not resolvable in a window
UNRESOLVABLE_REL = 0.005


def segment_for(orders: dict, fr_hz: float, cfg: MonitorConfig) -> float:
    """Welch segment (s) that resolves every fault fundamental from its nearest shaft harmonic.

    ``cfg.segment_s`` (1 s, 1 Hz) unless a fault order lies within ``SEPARATION_BINS`` bins of
    an integer order: e.g. the SKF 6203's BPFO / BPFI (3.053x / 4.947x) sit 0.053x = 1.6 Hz from
    3x / 5x at 30 Hz, so 1 Hz bins put them inside the shaft-harmonic guard of the line search.
    Longer segments, capped at half the window (>= 3 averages); orders within 0.5 % of a
    harmonic are ignored (not separable in any window: documented limitation).
    """
    seg = cfg.segment_s
    if fr_hz <= 0:
        return seg
    keys = ["bpfo", "bpfi"] + (["2bsf"] if cfg.detect_ball else [])
    for k in keys:
        f = 2 * orders["bsf"] if k == "2bsf" else orders[k]
        d = abs(f - round(f))
        if round(f) < 1 or d / f < UNRESOLVABLE_REL:
            continue
        seg = max(seg, SEPARATION_BINS / (d * fr_hz))
    return float(min(seg, cfg.window_s / 2.0)) if seg > cfg.segment_s else float(seg)


def _round_tree(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _round_tree(v) for k, v in d.items()}
    if isinstance(d, float):
        return float(f"{d:.5g}") if math.isfinite(d) else None
    return d
