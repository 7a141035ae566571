"""Blocks of several sensors, as a publisher sends them, turned into one gapless stream for
:class:`~rotor_twin.monitor.Monitor` (no ROS: the monitor node hands it decoded columns).

Each sensor delivers blocks ``{"t": ..., <axis>: ..., ["shaft_angle": ...]}``; the blocks of
all sensors are matched by their first sample index ``round(t[0] * fs)`` and fed together.
Every block's ``t`` is checked: a discontinuity inside a block or between consecutive blocks of
a sensor is a *gap* (counted; the monitor library assumes a gapless stream, so its analysis
restarts from the next block). ``t`` going back to near 0 is a *restart* (the source was
reset): the analysis restarts too, without a gap, once the new stream has gone on for
``CONFIRM_BLOCKS`` blocks with the old one silent (its blocks are held meanwhile, none lost);
a stream from near 0 *interleaved* with the running one is another publisher on the topic (a
second twin started in the namespace, refused a moment later): its blocks are counted as
``foreign`` and ignored, and the running analysis goes on undisturbed. Joining a running
stream, the sensors' subscriptions may match one by one, so the first blocks may reach only
some of them: a block some sensor missed is skipped (logged), not counted as a gap, until
``join_blocks`` blocks have arrived complete; after that every missing sample is a gap.

The bearing geometry may be unknown at first (the node asks the twin for it): blocks are then
kept (at most ``backlog_s`` of stream) and fed once :attr:`BlockStream.geometry` is set.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from rotor_twin.monitor._kernels import sample_indices
from rotor_twin.monitor.config import ChannelConfig, MonitorConfig
from rotor_twin.monitor.monitor import Monitor, Verdict

__all__ = ["BlockStream", "CONFIRM_BLOCKS", "JOIN_BLOCKS", "warm_up"]

#: complete blocks (every sensor) after which the stream counts as joined: before, blocks that
#: some sensor missed are skipped as part of joining, not reported as gaps
JOIN_BLOCKS = 10
#: incomplete blocks kept waiting for their other sensors at most
_MAX_PENDING = 40
#: blocks a stream restarted near t = 0 must deliver in a row, the old stream silent, to be
#: taken as a restart (twin reset) rather than another publisher's (200 ms of stream)
CONFIRM_BLOCKS = 4


class _Candidate:
    """A sensor's stream that started again near t = 0, not yet confirmed (see the module
    docstring): its next sample index, the blocks held, how many came in a row."""

    __slots__ = ("next_k", "held", "run")

    def __init__(self) -> None:
        self.next_k = 0
        self.held: list[tuple[Mapping[str, np.ndarray], int, int, int]] = []
        self.run = 0


Log = Callable[[str, str], None]  # (level "info" / "warning", message)


def _no_log(_level: str, _msg: str) -> None:
    return None


class BlockStream:
    """Match, check and feed the sensors' blocks to a :class:`Monitor`.

    Parameters
    ----------
    sensors : sequence of str
        The sensors whose blocks make one stream (every block of the stream has all of them).
    disk : str
        The sensor whose block also carries ``shaft_angle``.
    axis : str
        The column analysed of every sensor (e.g. ``"ay"``).
    make_config : callable ``(fs, geometry) -> MonitorConfig``
        The monitor's configuration once the sample rate and the bearing are known (the
        channels named after ``sensors``).
    now_ns : callable
        The clock of the stream's bookkeeping (ns, the clock of the stamps): last
        reception, gap time, lag.
    log : callable ``(level, message)``, optional
    backlog_s : float
        Stream kept while the geometry is unknown (older blocks are dropped).
    join_blocks : int
        See the module docstring.
    """

    def __init__(
        self,
        sensors: Sequence[str],
        disk: str,
        axis: str,
        make_config: Callable[[float, Any], MonitorConfig],
        now_ns: Callable[[], int],
        log: Log = _no_log,
        backlog_s: float = 12.0,
        join_blocks: int = JOIN_BLOCKS,
    ) -> None:
        self.sensors = tuple(sensors)
        self.disk = disk
        self.axis = axis
        self._make_config = make_config
        self._now_ns = now_ns
        self._log = log
        self.backlog_s = float(backlog_s)
        self.join_blocks = int(join_blocks)
        self.geometry: Any = None  # the bearing (None: not known yet, blocks are kept)
        #: ``hook(verdicts)`` after every block fed that completed evaluations
        self.on_verdicts: Callable[[list[Verdict]], None] | None = None
        self.monitor: Monitor | None = None
        self.fs: float | None = None
        self._next_k: dict[str, int | None] = dict.fromkeys(self.sensors)
        self._epoch = dict.fromkeys(self.sensors, 0)
        self._analysis_epoch = 0
        self._pending: dict[int, dict[str, tuple[Mapping[str, np.ndarray], int, int]]] = {}
        self._complete_blocks = 0  # blocks every sensor delivered (join_blocks: joined)
        self._feed_next: int | None = None
        self.block_stamp: tuple[float, int] | None = None  # (t0, stamp_ns) of the last block fed
        self.stats = {
            "gaps": 0,
            "missing_samples": 0,
            "restarts": 0,
            "samples": 0,
            "dropped": 0,
            "foreign": 0,
        }
        self._cand: dict[str, _Candidate] = {}
        self.last_foreign_s: float | None = None  # clock time of the last foreign block (s)
        self.last_gap = ""
        self.last_gap_s: float | None = None  # clock time of the last gap (s)
        self._gap_keys: deque[tuple[int, int]] = deque(maxlen=64)
        self._backlog: deque[tuple[int, dict]] = deque()  # blocks before the geometry was known
        self.last_rx_s: float | None = None  # clock time of the last block received (s)
        self.stream_t: float | None = None  # t of the last sample fed
        self.lag_s: float | None = None  # reception of the last block fed - its last sample
        #: shaft speed over the last block fed (Hz), from the disk's shaft angle
        self.speed_hz: float | None = None
        self._notes_seen = 0
        self._need = {s: self._needed(s) for s in self.sensors}

    def _needed(self, sensor: str) -> frozenset[str]:
        return frozenset({"t", self.axis} | ({"shaft_angle"} if sensor == self.disk else set()))

    # ------------------------------------------------------------------ state
    @property
    def evaluations(self) -> int:
        return self.monitor.n_evaluations if self.monitor is not None else 0

    def stream_seconds(self) -> float:
        """Seconds of stream analysed so far (samples per sensor / fs)."""
        return self.stats["samples"] / self.fs if self.fs else 0.0

    # ------------------------------------------------------------------ input
    def add(self, sensor: str, cols: Mapping[str, np.ndarray], stamp_ns: int) -> None:
        """One block of ``sensor``: its columns (``t`` and the analysed axis; the disk's
        ``shaft_angle`` too) and the time stamp of its first sample (ns, for the lag and the
        published spectra). Raises ValueError if a needed column is missing."""
        self.last_rx_s = self._now_ns() * 1e-9
        missing = self._need[sensor].difference(cols)
        if missing:
            raise ValueError(f"fields {sorted(missing)} missing")
        t = cols["t"]
        n = t.shape[0]
        if n == 0:
            return
        fs = self.fs
        if n >= 2:
            fs_blk = round((n - 1) / (float(t[-1]) - float(t[0])), 3)
            if fs is None or abs(fs_blk - fs) > 1e-6 * fs:
                if fs is not None:
                    self._log(
                        "info", f"sample rate changed {fs:g} -> {fs_blk:g} Hz: analysis restarts"
                    )
                self.fs = fs = fs_blk
                self.monitor = None
                self._restart_analysis()
                self._next_k = dict.fromkeys(self.sensors)
                self._cand.clear()
        if fs is None:
            return
        k0, bad, k_a, k_b = sample_indices(t, fs)
        if bad >= 0:
            self._gap(
                sensor,
                k_a + 1,
                k_b,
                f"t jumps by {k_b - k_a} samples inside a block (block not analysed)",
            )
            self._next_k[sensor] = int(np.rint(t[-1] * fs)) + 1
            return
        k_end = k_b
        exp = self._next_k[sensor]
        cand = self._cand.get(sensor)
        if cand is not None and k0 == cand.next_k:  # the stream restarted near 0 goes on
            cand.next_k = k_end
            cand.held.append((cols, stamp_ns, n, k0))
            cand.run += 1
            if cand.run >= CONFIRM_BLOCKS:
                self._restart(sensor, cand)
            return
        if exp is not None and k0 < exp and float(t[0]) < 1.0:  # restarted near 0 (reset?)
            cand = self._cand[sensor] = _Candidate()
            cand.next_k = k_end
            cand.held.append((cols, stamp_ns, n, k0))
            cand.run = 1
            if cand.run >= CONFIRM_BLOCKS:
                self._restart(sensor, cand)
            return
        if cand is not None and exp is not None and k0 == exp:
            # the running stream goes on: the held blocks were another publisher's
            self._foreign(sensor, cand)
        self._accept(sensor, cols, stamp_ns, n, k0, k_end)

    def _foreign(self, sensor: str, cand: _Candidate) -> None:
        if cand.held:
            self.stats["foreign"] += len(cand.held)
            self.last_foreign_s = self._now_ns() * 1e-9
            t0 = float(cand.held[0][0]["t"][0])
            self._log(
                "warning",
                f"{sensor}: {len(cand.held)} blocks from t = {t0:.3f} s interleaved with the "
                "running stream (another publisher on the topic?): ignored",
            )
        cand.held.clear()
        cand.run = 0

    def _restart(self, sensor: str, cand: _Candidate) -> None:
        """The candidate stream of ``sensor`` confirmed: this sensor's stream restarted."""
        del self._cand[sensor]
        self._epoch[sensor] += 1  # this sensor's stream restarted (twin reset)
        if self._epoch[sensor] > self._analysis_epoch:
            self._analysis_epoch = self._epoch[sensor]
            self.stats["restarts"] += 1
            t0 = float(cand.held[0][0]["t"][0])
            self._log("info", f"t restarted at {t0:.3f} s (twin reset): analysis restarts")
            self._restart_analysis()
        self._next_k[sensor] = None
        for cols, stamp_ns, n, k0 in cand.held:
            self._accept(sensor, cols, stamp_ns, n, k0, k0 + n)

    def _accept(
        self,
        sensor: str,
        cols: Mapping[str, np.ndarray],
        stamp_ns: int,
        n: int,
        k0: int,
        k_end: int,
    ) -> None:
        """A block of the sensor's current stream: checked against the previous one (gap,
        joining, duplicate), then matched with the other sensors' and fed."""
        fs = self.fs
        assert fs is not None
        exp = self._next_k[sensor]
        self._next_k[sensor] = k_end
        if exp is not None and k0 != exp:
            if k0 > exp and self._complete_blocks < self.join_blocks:
                self._log(
                    "info",
                    f"joining the stream: {sensor} skipped {k0 - exp} samples at "
                    f"t = {exp / fs:.3f} s (not analysed)",
                )
            elif k0 > exp:
                self._gap(sensor, exp, k0, f"{k0 - exp} samples missing")
            else:
                self.stats["dropped"] += 1
                return  # duplicate / out of order
        if self._epoch[sensor] < self._analysis_epoch:
            return  # a straggler of the stream before the restart
        self._pending.setdefault(k0, {})[sensor] = (cols, stamp_ns, n)
        self._feed_complete()

    def _gap(self, sensor: str, k_from: int, k_to: int, what: str) -> None:
        """Report samples ``k_from .. k_to - 1`` missing (or unusable) on ``sensor``; a gap
        seen on several sensors (the usual case: a lost block of each) counts once."""
        key = (int(k_from), int(k_to))
        if key in self._gap_keys:
            return
        self._gap_keys.append(key)
        self.stats["gaps"] += 1
        self.stats["missing_samples"] += max(0, key[1] - key[0])
        t = key[0] / self.fs if self.fs else math.nan
        self.last_gap = f"{sensor}: {what} (t = {t:.6f} s)"
        self.last_gap_s = self._now_ns() * 1e-9
        self._log("warning", f"gap in the {sensor} waveform: {what} at t = {t:.6f} s")

    def _restart_analysis(self) -> None:
        self._pending.clear()
        self._backlog.clear()
        self._feed_next = None
        if self.monitor is not None:
            self.monitor.reset()

    def _feed_complete(self) -> None:
        full = len(self.sensors)
        pending = self._pending
        while pending:
            k0 = min(pending)
            entry = pending[k0]
            if len(entry) < full:
                # an incomplete older block while newer ones are complete: a sensor missed it
                newer_complete = any(len(e) == full for kk, e in pending.items() if kk > k0)
                if newer_complete or len(pending) > _MAX_PENDING:
                    del pending[k0]
                    missing = [s for s in self.sensors if s not in entry]
                    n = next(iter(entry.values()))[2]
                    if self._complete_blocks < self.join_blocks:
                        # joining a running stream: the subscriptions match one by one, so the
                        # first blocks may reach only some of them; not a loss of the stream
                        assert self.fs is not None
                        self._log(
                            "info",
                            f"joining the stream: block at t = {k0 / self.fs:.3f} s "
                            f"arrived without {', '.join(missing)} (not analysed)",
                        )
                        continue
                    self._gap(",".join(missing), k0, k0 + n, f"{n} samples missing")
                    continue
                return
            del pending[k0]
            self._complete_blocks += 1
            lengths = {v[2] for v in entry.values()}
            if len(lengths) != 1:
                self._gap(
                    "all",
                    k0,
                    k0 + min(lengths),
                    "the sensors' blocks differ in length (not analysed)",
                )
                continue
            self._feed(k0, entry)

    def _feed(self, k0: int, entry: dict) -> None:
        if self.geometry is None:  # keep the blocks until the bearing is known
            self._backlog.append((k0, entry))
            assert self.fs is not None
            while (self._backlog[-1][0] - self._backlog[0][0]) / self.fs > self.backlog_s:
                self._backlog.popleft()
                self.stats["dropped"] += 1
            return
        while self._backlog:
            self._feed_one(*self._backlog.popleft())
        self._feed_one(k0, entry)

    def _feed_one(self, k0: int, entry: dict) -> None:
        fs = self.fs
        assert fs is not None
        if self.monitor is None:
            self.monitor = Monitor(self._make_config(fs, self.geometry))
            self._notes_seen = 0
            self._feed_next = None
        mon = self.monitor
        if self._feed_next is not None and k0 != self._feed_next:
            # the library assumes a gapless stream: start its analysis again after a gap
            self._log("info", f"analysis restarts at t = {k0 / fs:.6f} s after a gap")
            self._pending = {kk: e for kk, e in self._pending.items() if kk > k0}
            mon.reset()
            self._notes_seen = 0
        disk, stamp0, n = entry[self.disk]
        axis = self.axis
        blocks = {
            s: np.ascontiguousarray(entry[s][0][axis], dtype=np.float64) for s in self.sensors
        }
        t = disk["t"]
        t0 = float(t[0])
        phi = np.ascontiguousarray(disk["shaft_angle"])
        verdicts = mon.feed(blocks, shaft_angle=phi, t0=t0)
        if n > 1:
            self.speed_hz = float(phi[-1] - phi[0]) * fs / ((n - 1) * 2 * math.pi)
        self._feed_next = k0 + n
        self.stats["samples"] += n
        self.block_stamp = (t0, stamp0)
        self.stream_t = float(t[-1])
        self.lag_s = (self._now_ns() - stamp0) * 1e-9 - (n - 1) / fs
        if verdicts and self.on_verdicts is not None:
            self.on_verdicts(verdicts)
        notes = mon.notes
        seen = self._notes_seen
        if len(notes) != seen:
            for note in notes[seen:] if len(notes) > seen else notes[-1:]:
                self._log("info", f"monitor: {note}")
            self._notes_seen = len(notes)

    def stamp_of(self, t: float) -> int:
        """Time stamp (ns) of stream time ``t``, from the last block fed."""
        assert self.block_stamp is not None
        t0, s0 = self.block_stamp
        return s0 + round((t - t0) * 1e9)


def warm_up() -> None:
    """Load the monitor's compiled kernels (numba cache) and its first-evaluation code paths on
    a short synthetic stream, so that the first real block does not stall a caller (the ROS
    node's executor) for a second."""
    fs = 2560.0
    mon = Monitor(
        MonitorConfig(
            fs=fs,
            channels=[ChannelConfig("b"), ChannelConfig("d", role="disk")],
            window_s=1.0,
            update_s=0.5,
            segment_s=0.5,
        )
    )
    n = int(1.6 * fs)
    rng = np.random.default_rng(0)
    phi = 2 * math.pi * 30.0 * np.arange(n) / fs
    mon.feed({"b": rng.standard_normal(n), "d": rng.standard_normal(n)}, shaft_angle=phi)
