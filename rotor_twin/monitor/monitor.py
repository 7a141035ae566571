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
from typing import Any

import numpy as np

from rotor_twin.errors import InputError, ParameterError
from rotor_twin.monitor.channel import ChannelState, segment_for
from rotor_twin.monitor.config import MonitorConfig
from rotor_twin.monitor.evaluate import Evaluator
from rotor_twin.monitor.frontend import DiskStats, EnvelopeBank
from rotor_twin.monitor.verdict import (
    BEARING_FAULTS,
    FAULTS,
    AlarmState,
    EnvelopeSpectrum,
    Verdict,
)

__all__ = [
    "Monitor",
    "Verdict",
    "AlarmState",
    "EnvelopeSpectrum",
    "BEARING_FAULTS",
    "FAULTS",
    "segment_for",
]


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
        self._channels = {c.name: ChannelState(c, config) for c in config.channels}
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
        self._channels = {n: ChannelState(ch.cfg, cfg) for n, ch in self._channels.items()}
        self._notes: deque[str] = deque(maxlen=50)
        self._eval = Evaluator(cfg, self._channels, self._notes)
        self._states = self._eval.states
        self.events: list[Verdict] = self._eval.events  # the alarm timeline (state changes)
        self.n_samples = 0  # samples fed per channel
        self.n_evaluations = 0
        self._t_start: float | None = None
        self._fill = 0  # samples in the current period
        self._phi_last: float | None = None  # shaft angle of the last sample fed
        self._phi_period_end: deque[float] = deque(maxlen=cfg.n_periods + 1)
        self._period_speed: deque[float] = deque(maxlen=cfg.n_periods)
        self._fr_design: float | None = None
        self._built_at: int | None = None  # n_samples when the front ends were (re)built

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
                out.extend(self._eval.bearing(ch, fr, spread, t))
                out.append(self._eval.severity(ch, t))
            else:
                out.extend(self._eval.rub(ch, fr, t))
        return out
