"""Per-channel state of the streaming monitor, and the Welch segment each bearing channel
needs to resolve its fault lines from the shaft harmonics."""

from __future__ import annotations

from collections import deque

from rotor_twin.analysis.bearing_frequencies import BearingGeometry, fault_orders
from rotor_twin.monitor.config import ChannelConfig, MonitorConfig
from rotor_twin.monitor.frontend import DiskStats, EnvelopeBank, VelocityRMS
from rotor_twin.monitor.verdict import EnvelopeSpectrum

__all__ = ["ChannelState", "faults_of", "segment_for", "SEPARATION_BINS", "UNRESOLVABLE_REL"]


class ChannelState:
    """Per-channel state of the monitor: geometry, front ends, per-period accumulators,
    the latest spectrum and the learned rub baseline."""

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


def faults_of(ch: ChannelState, cfg: MonitorConfig) -> list[str]:
    """The faults evaluated on ``ch``: bearing faults + severity, or rub."""
    if ch.role == "bearing":
        f = ["outer_race", "inner_race"]
        if cfg.detect_ball:
            f.append("ball")
        if cfg.detect_cage:
            f.append("cage")
        return f + ["severity"]
    return ["rub"]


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
