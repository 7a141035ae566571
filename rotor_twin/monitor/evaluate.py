"""The evaluation of one analysis window: bearing-fault lines, severity zones and rub
indicators turned into :class:`Verdict` s through each (sensor, fault)'s alarm tracker."""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from rotor_twin.monitor.alarm import OK, AlarmTracker, level_name
from rotor_twin.monitor.bearing import FamilyResult, analyze_spectrum, noise_floor
from rotor_twin.monitor.channel import ChannelState, faults_of
from rotor_twin.monitor.config import MonitorConfig
from rotor_twin.monitor.rub import OFF_ORDERS, ORDERS, order_key, phase_concentration, rub_evaluate
from rotor_twin.monitor.severity import severity_levels, zone
from rotor_twin.monitor.verdict import AlarmState, EnvelopeSpectrum, Verdict

__all__ = ["Evaluator"]


class Evaluator:
    """Alarm bookkeeping and window evaluation for the channels of one monitor.

    Holds one :class:`AlarmTracker` and one :class:`AlarmState` per (sensor, fault), the
    alarm timeline ``events`` (verdicts that changed a state) and appends operational notes
    to ``notes`` (shared with the monitor).
    """

    def __init__(
        self, config: MonitorConfig, channels: dict[str, ChannelState], notes: deque[str]
    ) -> None:
        self.config = config
        self.notes = notes
        self.trackers: dict[tuple[str, str], AlarmTracker] = {}
        self.states: dict[tuple[str, str], AlarmState] = {}
        for ch in channels.values():
            for f in faults_of(ch, config):
                self.trackers[(ch.name, f)] = AlarmTracker(
                    config.persistence, config.clear_persistence
                )
                self.states[(ch.name, f)] = AlarmState(ch.name, f, "ok", None, None)
        self.events: list[Verdict] = []

    def verdict(
        self,
        ch: ChannelState,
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
        """Update the tracker of (``ch``, ``fault``) with this window's raise / hold levels and
        return its verdict; a state change is recorded in ``states`` and ``events``."""
        tr = self.trackers[(ch.name, fault)]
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
        st = self.states[(ch.name, fault)]
        st.level = v.level
        if changed:
            st.since_t = t
            self.events.append(v)
        st.verdict = v
        return v

    def bearing(self, ch: ChannelState, fr: float, spread: float, t: float) -> list[Verdict]:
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
            self.notes.append(
                f"t={t:.2f} s: speed varied by {100 * spread:.1f} % in the window; bearing faults "
                "not evaluated"
            )
            out = []
            for f in fams:
                tr = self.trackers[(ch.name, f)]
                out.append(
                    self.verdict(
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
                self.verdict(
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

    def severity(self, ch: ChannelState, t: float) -> Verdict:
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
            return self.verdict(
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
        return self.verdict(
            ch, "severity", t, r, h, v_mm, th.zones_mm_s[1], th.zones_mm_s[2], None, ev
        )

    def rub(self, ch: ChannelState, fr: float, t: float) -> list[Verdict]:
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
                self.notes.append(f"t={t:.2f} s: rub baseline of {ch.name} learned at {f0:.3g} Hz")
        ev = {
            "shaft_hz": round(fr, 4),
            "orders": {k: float(f"{v:.6g}") for k, v in orders.items()},
            "baseline": None if base is None else {k: float(f"{v:.6g}") for k, v in base.items()},
            "indicators": _round_tree(res["indicators"]),
            "points": res["points"],
            "strong_points": res["strong_points"],
        }
        return [
            self.verdict(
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

    def _baseline_for(self, ch: ChannelState, fr: float) -> dict | None:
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


def _round_tree(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _round_tree(v) for k, v in d.items()}
    if isinstance(d, float):
        return float(f"{d:.5g}") if math.isfinite(d) else None
    return d
