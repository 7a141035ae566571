"""Log the twin's numpy sample blocks to a rerun recording.

:class:`TwinLogger` is fed what the topics (or a bag) carry -- waveform blocks, joint
states, envelope spectra, monitor statuses -- as plain numpy arrays and numbers, and turns
them into the entities of :mod:`rotor_twin.viz.paths` on the ``sim_time`` timeline. It does
not import ROS; the bridge node and the bag converter both drive it.

High-rate data (the accelerations, every sample) goes through ``send_columns``; everything
derived (orbit strips, Poincaré points, spectra) is computed here with
:mod:`rotor_twin.analysis` and logged at a display rate (orbit every ``ORBIT_PERIOD_S``,
spectra every ``spectrum_period_s`` of simulation time). The static entities are
:mod:`rotor_twin.viz.static`, the bar charts :mod:`rotor_twin.viz.spectra`, the alarm text
logs :mod:`rotor_twin.viz.alarms`.
"""

from __future__ import annotations

import logging
import math
from collections import Counter, deque

import numpy as np
import rerun as rr

from rotor_twin.viz import paths as P
from rotor_twin.viz.alarms import AlarmLog, level_of
from rotor_twin.viz.config import VizConfig
from rotor_twin.viz.spectra import MAX_BARS, Marks, log_bars, maxpool, spectrum_fmax
from rotor_twin.viz.static import log_static

_log = logging.getLogger(__name__)

__all__ = ["TwinLogger", "level_of"]

ORBIT_PERIOD_S = 0.1
BAND_RESELECT_S = 10.0
BATCH_S = 0.25  # Poincaré points and shaft speed are sent in columns every BATCH_S of sim time
HISTORY_S = 2.0


class _Ring:
    """Last ``cap`` rows of a (n, k) float stream, contiguous (double-size buffer)."""

    def __init__(self, cap: int, k: int):
        self.cap = int(cap)
        self.buf = np.empty((2 * self.cap, k))
        self.n = 0

    def append(self, rows: np.ndarray) -> None:
        m = rows.shape[0]
        if m >= self.cap:
            self.buf[: self.cap] = rows[-self.cap :]
            self.n = self.cap
            return
        if self.n + m > self.buf.shape[0]:
            keep = self.cap - m
            self.buf[:keep] = self.buf[self.n - keep : self.n]
            self.n = keep
        self.buf[self.n : self.n + m] = rows
        self.n += m

    def last(self, m: int | None = None) -> np.ndarray:
        m = min(self.n, self.cap) if m is None else min(int(m), self.n, self.cap)
        return self.buf[self.n - m : self.n]

    def __len__(self):
        return min(self.n, self.cap)


class TwinLogger:
    """Turn twin sample blocks into rerun entities.

    Parameters
    ----------
    rec : rerun.RecordingStream
    cfg : VizConfig
        Geometry (stator, bearing fault orders) and display settings.

    ``counts`` (a Counter) tracks what was logged: ``samples/<sensor>``,
    ``blocks/<sensor>``, ``poincare/<sensor>``, ``orbit/<sensor>``, ``spectrum/<sensor>``,
    ``envelope/<sensor>``, ``alarms``, ``joint_states``; ``t_first`` / ``t_last`` the
    simulation time span seen.
    """

    def __init__(self, rec: rr.RecordingStream, cfg: VizConfig | None = None):
        self.rec = rec
        self.cfg = cfg or VizConfig()
        self.fs = self.cfg.fs_hz
        self.counts: Counter = Counter()
        self.t_first = None
        self.t_last = None
        self._hist: dict[str, _Ring] = {}
        self._angle: _Ring | None = None
        self._speed_js = None
        self._next_orbit: dict[str, float] = {}
        self._next_spec: dict[str, float] = {}
        self._next_env: dict[str, float] = {}
        self._env_topic: set[str] = set()
        self._pc_pending: dict[str, deque] = {s: deque() for s in P_SENSORS_ALL}
        self._pc_last: dict[str, tuple] = {}
        self._alarms = AlarmLog()
        self._marks = Marks()
        self._pc_out: dict[str, list] = {}  # sensor -> [(times, points)] not yet sent
        self._speed_out: list = []  # [(t, speed_hz)] not yet sent
        self._next_batch = -math.inf
        self._band: dict[str, tuple] = {}
        self._static_done = False
        self._envelope_mode = self.cfg.envelope_source
        # twin resets restart t at 0: each restart opens an "epoch" whose display time is
        # t + offset, so the timeline stays monotonic (a live viewer keeps following)
        self._offsets = [0.0]
        self._sensor_epoch: dict[str, int] = {}
        self._raw_last: dict[str, float] = {}

    # ------------------------------------------------------------------ static
    def log_static(self) -> None:
        """Series names/colours, point styles, the y-up frames, the stator circle: once,
        before the data."""
        log_static(self.rec, self.cfg)
        self._static_done = True

    def update_config(self, cfg: VizConfig) -> None:
        """New geometry (e.g. the twin's parameters arrived or changed): re-log the static
        entities; the data history is kept."""
        if cfg.has_stator != self.cfg.has_stator and not cfg.has_stator:
            self.rec.log(P.stator("disk"), rr.Clear(recursive=True), static=True)
        self.cfg = cfg
        if cfg.fs_hz and self.fs is None:
            self.fs = cfg.fs_hz
        self._envelope_mode = cfg.envelope_source
        self.log_static()

    # ------------------------------------------------------------------ time
    @property
    def offset(self) -> float:
        """Display-time offset of the current epoch (0 until the twin is reset)."""
        return self._offsets[-1]

    def t_last_raw(self) -> float | None:
        """Latest simulation time seen (without the epoch offset)."""
        return None if self.t_last is None else self.t_last - self.offset

    def _epoch_offset(self, sensor: str, t0: float) -> float:
        last = self._raw_last.get(sensor)
        e = self._sensor_epoch.get(sensor, 0)
        if last is not None and t0 < last - 0.5 / self.fs:  # time went back: the twin was reset
            e += 1
            if e >= len(self._offsets):
                base = self.t_last if self.t_last is not None else 0.0
                self._offsets.append(base + 1.0 / self.fs - t0)
                self.rec.set_time(P.TIMELINE, duration=base + 1.0 / self.fs)
                self.rec.log(
                    P.alarms("twin"),
                    rr.TextLog(
                        f"twin reset: simulation time restarted at {t0:.3f} s; sim_time continues "
                        f"from {base:.3f} s "
                        f"(offset {self._offsets[-1]:.3f} s)",
                        level="INFO",
                    ),
                )
            self._sensor_epoch[sensor] = e
            self._hist.pop(sensor, None)
            self._pc_pending[sensor].clear()
            self._pc_last.pop(sensor, None)
            for d in (self._next_orbit, self._next_spec, self._next_env, self._band):
                d.pop(sensor, None)
            if sensor == "disk":
                self._angle = None
            self.counts["resets_seen"] += 1
        return self._offsets[e]

    # ------------------------------------------------------------------ waveforms
    def _ring(self, sensor: str) -> _Ring:
        r = self._hist.get(sensor)
        if r is None:
            r = self._hist[sensor] = _Ring(int(HISTORY_S * self.fs) + 1, 5)
        return r

    def _fs_from(self, t: np.ndarray) -> None:
        if self.fs is None and t.size >= 2:
            dt = float(np.median(np.diff(t)))
            if dt > 0:
                self.fs = 1.0 / dt

    def speed_hz(self) -> float | None:
        """Current shaft-speed estimate: shaft angle slope, else joint states, else nominal."""
        if self._angle is not None and len(self._angle) >= 2:
            a = self._angle.last(min(len(self._angle), 1280))
            dt = a[-1, 0] - a[0, 0]
            if dt > 0:
                return float((a[-1, 1] - a[0, 1]) / dt / (2 * math.pi))
        if self._speed_js is not None:
            return self._speed_js
        return self.cfg.speed_hz

    def waveform(self, sensor: str, t, x, y, ax, ay, shaft_angle=None) -> None:
        """One block of one sensor: times (s, simulation), displacements (m), accelerations
        (m/s^2), and the unwrapped shaft angle (rad) if the block carries it."""
        if not self._static_done:
            self.log_static()
        t = np.asarray(t, dtype=np.float64)
        n = t.size
        if n == 0:
            return
        self._fs_from(t)
        if self.fs is None:  # a single-sample block before fs is known
            self.fs = 25600.0
        off = self._epoch_offset(sensor, float(t[0]))
        self._raw_last[sensor] = float(t[-1])
        if off:
            t = t + off
        cols = np.column_stack(
            [
                t,
                np.asarray(x, float),
                np.asarray(y, float),
                np.asarray(ax, float),
                np.asarray(ay, float),
            ]
        )
        self.counts[f"samples/{sensor}"] += n
        self.counts[f"blocks/{sensor}"] += 1
        self.t_first = t[0] if self.t_first is None else min(self.t_first, t[0])
        self.t_last = t[-1] if self.t_last is None else max(self.t_last, t[-1])
        # accelerations: every sample (or every stride-th), columnar
        k = self.cfg.waveform_stride
        sl = slice(None, None, k) if k > 1 else slice(None)
        self.rec.send_columns(
            P.accel(sensor),
            indexes=[rr.TimeColumn(P.TIMELINE, duration=t[sl])],
            columns=rr.Scalars.columns(scalars=cols[sl, 3:5]),
        )
        self.counts[f"accel_rows/{sensor}"] += cols[sl].shape[0]
        ring = self._ring(sensor)
        ring.append(cols)
        if shaft_angle is not None:
            phi = np.asarray(shaft_angle, dtype=np.float64)
            if self._angle is None:
                self._angle = _Ring(int(HISTORY_S * self.fs) + 1, 2)
            self._angle.append(np.column_stack([t, phi]))
        self._pc_pending[sensor].append(cols[:, :3].copy())
        t_end = float(t[-1])
        if t_end >= self._next_batch:
            self._drain_poincare()
            self._send_batches()
            self._next_batch = t_end + BATCH_S - 0.5 / self.fs
        if t_end >= self._next_orbit.get(sensor, -math.inf):
            self._log_orbit(sensor, t_end)
            self._next_orbit[sensor] = t_end + ORBIT_PERIOD_S - 0.5 / self.fs
        if t_end >= self._next_spec.get(sensor, -math.inf) and len(ring) >= int(
            self.cfg.spectrum_window_s * self.fs
        ):
            self._log_spectrum(sensor, t_end)
            self._next_spec[sensor] = t_end + self.cfg.spectrum_period_s - 0.5 / self.fs
        if (
            self._compute_envelope(sensor)
            and t_end >= self._next_env.get(sensor, -math.inf)
            and len(ring) >= int(self.cfg.envelope_window_s * self.fs)
        ):
            self._log_local_envelope(sensor, t_end)
            self._next_env[sensor] = t_end + self.cfg.envelope_period_s - 0.5 / self.fs

    # -- orbit
    def _log_orbit(self, sensor: str, t_end: float) -> None:
        ring = self._hist[sensor]
        f_r = self.speed_hz()
        n = int(self.cfg.orbit_revs * self.fs / f_r) if f_r and f_r > 0.1 else int(0.1 * self.fs)
        w = ring.last(max(n, 2))
        stride = max(1, int(math.ceil(w.shape[0] / self.cfg.orbit_max_points)))
        xy = w[::stride, 1:3] * P.UM_PER_M
        if stride > 1:  # keep the newest sample as the strip's end
            xy = np.vstack([xy, w[-1, 1:3] * P.UM_PER_M])
        rec = self.rec
        rec.set_time(P.TIMELINE, duration=t_end)
        rec.log(P.orbit_path(sensor), rr.LineStrips2D.from_fields(strips=[xy.astype(np.float32)]))
        rec.log(
            P.orbit_now(sensor),
            rr.Points2D.from_fields(positions=(w[-1:, 1:3] * P.UM_PER_M).astype(np.float32)),
        )
        if sensor == "disk" and self.cfg.has_stator:
            c = np.asarray(self.cfg.stator_center_m)
            r = np.hypot(w[:, 1] - c[0], w[:, 2] - c[1])
            hit = w[r >= self.cfg.clearance_m, 1:3]
            if hit.shape[0] > self.cfg.orbit_max_points:
                hit = hit[:: int(math.ceil(hit.shape[0] / self.cfg.orbit_max_points))]
            rec.log(
                P.contact(sensor),
                rr.Points2D.from_fields(positions=(hit * P.UM_PER_M).astype(np.float32)),
            )
            self.counts[f"contact_samples/{sensor}"] += int(
                np.count_nonzero(r[-int(ORBIT_PERIOD_S * self.fs) :] >= self.cfg.clearance_m)
            )
        self.counts[f"orbit/{sensor}"] += 1

    # -- Poincaré
    def _drain_poincare(self) -> None:
        """Poincaré points of every pending block whose shaft angle is known (the disk's
        blocks carry it; the bearings' wait for the disk block of the same time)."""
        a = self._angle
        for sensor, q in self._pc_pending.items():
            ready = []
            while q:
                blk = q[0]
                if a is None or len(a) < 2:
                    # no angle yet: keep at most HISTORY_S of blocks waiting
                    if q[-1][-1, 0] - blk[-1, 0] > HISTORY_S or len(q) > 200:
                        q.popleft()
                        continue
                    break
                track = a.last()
                if blk[-1, 0] > track[-1, 0] + 0.25 / self.fs:
                    break  # the angle for this block has not arrived yet
                q.popleft()
                if blk[0, 0] < track[0, 0] - 0.25 / self.fs:
                    self._pc_last.pop(sensor, None)
                    continue  # older than the angle history: skip
                ready.append(blk)
            if ready:
                blk = np.concatenate(ready) if len(ready) > 1 else ready[0]
                track = a.last()
                self._poincare(sensor, blk, np.interp(blk[:, 0], track[:, 0], track[:, 1]))

    def _poincare(self, sensor: str, blk: np.ndarray, phi: np.ndarray) -> None:
        from rotor_twin.analysis import poincare_section

        rows = np.column_stack([blk, phi])  # t, x, y, phi
        last = self._pc_last.get(sensor)
        if last is not None and 0 < rows[0, 0] - last[0] <= 1.5 / self.fs:
            rows = np.vstack([last, rows])
        self._pc_last[sensor] = rows[-1].copy()
        if rows.shape[0] < 2:
            return
        if np.any(np.diff(rows[:, 0]) <= 0) or np.any(np.diff(rows[:, 3]) < 0):
            # a gap or overlap in the blocks: section each contiguous, monotonic piece
            cut = np.flatnonzero((np.diff(rows[:, 0]) <= 0) | (np.diff(rows[:, 3]) < 0)) + 1
            pieces = np.split(rows, cut)
        else:
            pieces = [rows]
        for r in pieces:
            if r.shape[0] < 2:
                continue
            ps = poincare_section(r[:, 3], r[:, 1], r[:, 2], t=r[:, 0])
            if len(ps):
                self._pc_out.setdefault(sensor, []).append((ps.t, ps.points))
                self.counts[f"poincare/{sensor}"] += len(ps)

    def _send_batches(self) -> None:
        """Send the buffered Poincaré points and shaft speeds (one send_columns each)."""
        for sensor, parts in self._pc_out.items():
            if not parts:
                continue
            t = np.concatenate([p[0] for p in parts])
            pts = np.concatenate([p[1] for p in parts]) * P.UM_PER_M
            self.rec.send_columns(
                P.poincare_points(sensor),
                indexes=[rr.TimeColumn(P.TIMELINE, duration=t)],
                columns=rr.Points2D.columns(positions=pts.astype(np.float32)),
            )
            parts.clear()
        if self._speed_out:
            arr = np.asarray(self._speed_out)
            self._speed_out.clear()
            self.rec.send_columns(
                P.SHAFT_SPEED,
                indexes=[rr.TimeColumn(P.TIMELINE, duration=arr[:, 0])],
                columns=rr.Scalars.columns(scalars=arr[:, 1]),
            )

    # -- spectra
    def _log_spectrum(self, sensor: str, t_end: float) -> None:
        from rotor_twin.analysis import amplitude_spectrum

        ring = self._hist[sensor]
        col = 3 if self.cfg.spectrum_channel == "ax" else 4
        x = ring.last(int(self.cfg.spectrum_window_s * self.fs))[:, col]
        f, amp = amplitude_spectrum(x - x.mean(), self.fs)
        f_r = self.speed_hz()
        fmax = spectrum_fmax(self.cfg, self.fs, f_r, self.cfg.spectrum_max_orders, spectrum=True)
        self._chart(P.spectrum(sensor), t_end, f, amp, fmax, f_r, max_orders=10)
        self.counts[f"spectrum/{sensor}"] += 1

    def _compute_envelope(self, sensor: str) -> bool:
        if self._envelope_mode == "compute":
            return True
        if self._envelope_mode == "topic":
            return False
        return sensor not in self._env_topic

    def _log_local_envelope(self, sensor: str, t_end: float) -> None:
        from rotor_twin.analysis import envelope_spectrum, select_band

        ring = self._hist[sensor]
        col = 3 if self.cfg.spectrum_channel == "ax" else 4
        x = ring.last(int(self.cfg.envelope_window_s * self.fs))[:, col]
        f_r = self.speed_hz()
        fo = self.cfg.fault_orders
        min_bw = 4 * fo["bpfi"] * f_r if (fo and f_r) else None
        try:
            band = self._band.get(sensor)
            if band is None or t_end - band[1] >= BAND_RESELECT_S:
                # the kurtogram is the expensive part: choose the band every BAND_RESELECT_S only
                band = (select_band(x, self.fs, min_bandwidth_hz=min_bw, method="kurtogram"), t_end)
                self._band[sensor] = band
            b = band[0]
            if b[0] <= 0 and b[1] >= self.fs / 2:
                b = None
            f, S = envelope_spectrum(x, self.fs, band=b)
        except Exception as err:  # noqa: BLE001 - an unusable window (e.g. constant signal)
            _log.debug("envelope of %s at t = %.3f s skipped: %s", sensor, t_end, err)
            return
        self._envelope(sensor, t_end, f, S)

    def envelope_spectrum(self, sensor: str, t: float, freqs, amplitude) -> None:
        """An envelope spectrum published by the monitor (frequency Hz, amplitude)."""
        self._env_topic.add(sensor)
        self._envelope(
            sensor, float(t) + self.offset, np.asarray(freqs, float), np.asarray(amplitude, float)
        )

    def _envelope(self, sensor, t, f, S):
        f_r = self.speed_hz()
        fmax = spectrum_fmax(self.cfg, self.fs, f_r, self.cfg.envelope_max_orders, spectrum=False)
        if self._chart(P.envelope(sensor), t, f, S, fmax, f_r, max_orders=3):
            self.counts[f"envelope/{sensor}"] += 1

    def _chart(
        self,
        root: str,
        t: float,
        f: np.ndarray,
        amp: np.ndarray,
        fmax: float,
        f_r: float | None,
        max_orders: int,
    ) -> bool:
        """The bars up to ``fmax`` (at most MAX_BARS) and their marks at time ``t``; False if
        no frequency is left to show."""
        keep = f <= fmax
        f, amp = maxpool(f[keep], amp[keep], MAX_BARS)
        if f.size == 0:
            return False
        self.rec.set_time(P.TIMELINE, duration=t)
        df = log_bars(self.rec, root, f, amp)
        ymax = float(amp[1:].max()) if amp.size > 1 else 0.0
        self._marks.log(self.rec, self.cfg, root, fmax, ymax, df, f_r, max_orders=max_orders)
        return True

    # ------------------------------------------------------------------ shaft
    def joint_state(self, t: float, position=None, velocity=None) -> None:  # noqa: ARG002
        """Shaft joint state: angle (rad) and angular velocity (rad/s)."""
        if velocity is None:
            return
        self._speed_js = float(velocity) / (2 * math.pi)
        self._speed_out.append((float(t) + self.offset, self._speed_js))
        self.counts["joint_states"] += 1
        if len(self._speed_out) >= 200:
            self._send_batches()

    def shaft_speed_columns(self, t, speed_hz) -> None:
        """Many shaft-speed samples at once (offline)."""
        t = np.asarray(t, float)
        if t.size == 0:
            return
        self._speed_js = float(np.asarray(speed_hz)[-1])
        self.rec.send_columns(
            P.SHAFT_SPEED,
            indexes=[rr.TimeColumn(P.TIMELINE, duration=t + self.offset)],
            columns=rr.Scalars.columns(scalars=np.asarray(speed_hz, float)),
        )
        self.counts["joint_states"] += t.size

    # ------------------------------------------------------------------ alarms
    def diagnostics(self, t: float | None, statuses, namespace: str | None = None) -> int:
        """Statuses ``(name, level, message, values)`` of /diagnostics (``values`` a dict, may
        be empty). Logs level changes, and the first status of each, to ``/alarms/<sensor>``
        (monitor ``<ns>/monitor: <sensor>/<fault>``) or ``/alarms/<node>`` (twin, monitor
        stream). The time is the status's ``t_s`` (stream time) when it has one, else ``t``
        (simulation time of the message stamp). Returns the number of lines logged."""
        logged = self._alarms.log(self.rec, t, statuses, namespace, self.offset)
        self.counts["alarms"] += logged
        return logged

    def alarm_levels(self) -> dict:
        """Current level per (sensor, fault) as logged."""
        return self._alarms.levels()

    def flush(self) -> None:
        """Send what is buffered (Poincaré points of every block whose angle is known, shaft
        speeds) and flush the recording."""
        self._drain_poincare()
        self._send_batches()
        self.rec.flush()


P_SENSORS_ALL = ("disk", "bearing_left", "bearing_right")
