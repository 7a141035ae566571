"""The report of an offline diagnosis: the JSON-ready dict (``rotor-twin diagnose --json``)
built from the monitor's final state, and the text summary printed by ``rotor-twin diagnose``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from rotor_twin.monitor.config import MonitorConfig
from rotor_twin.monitor.monitor import Monitor
from rotor_twin.monitor.verdict import AlarmState

if TYPE_CHECKING:
    from rotor_twin.monitor.offline import Diagnosis, RecordingLike, SpeedInfo, WindowPlan

__all__ = ["FAULT_ORDER", "build_report", "format_summary"]

FAULT_ORDER = ("outer_race", "inner_race", "ball", "cage", "rub")


def _r(v: Any, nd: int) -> float | None:
    if v is None:
        return None
    v = float(v)
    return round(v, nd) if math.isfinite(v) else None


def _fault_entry(st: AlarmState) -> dict:
    """The report entry of one (sensor, fault) state."""
    v = st.verdict
    if v is None:
        return {
            "level": st.level,
            "frequency_hz": None,
            "score": None,
            "sensor": st.sensor,
            "evaluated": False,
        }
    e = v.evidence
    out: dict[str, Any] = {
        "level": st.level,
        "frequency_hz": _r(v.frequency_hz, 3),
        "score": _r(v.score, 2),
        "sensor": st.sensor,
        "threshold_warn": v.threshold_warn,
        "threshold_error": v.threshold_error,
        "since_s": _r(st.since_t, 3),
    }
    if st.fault == "rub":
        keep = ("kurtosis", "crest", "sync", "fraction", "re_1x_db", "db", "points", "evaluated")
        out["points"] = e.get("points")
        out["indicators"] = {
            k: {kk: vv for kk, vv in d.items() if kk in keep}
            for k, d in e.get("indicators", {}).items()
        }
    else:
        out.update(
            {
                k: e.get(k)
                for k in (
                    "modulation",
                    "confirmed",
                    "nominal_hz",
                    "band_hz",
                    "sideband_db",
                    "harmonics",
                    "note",
                )
            }
        )
    return out


def build_report(
    rec: RecordingLike,
    cfg: MonitorConfig,
    mon: Monitor,
    names: list[str],
    speed: SpeedInfo,
    plan: WindowPlan,
) -> dict:
    """The JSON-ready report of a finished run (``rotor-twin diagnose --json``)."""
    summ = mon.summary()
    faults: dict[str, dict] = {}
    for f in FAULT_ORDER:
        if f in summ:
            faults[f] = _fault_entry(summ[f])
        elif f == "rub":
            faults[f] = {
                "level": "ok",
                "frequency_hz": None,
                "score": None,
                "evaluated": False,
                "note": "no disk channel: rub is detected on the rotor (disk) sensor",
            }
        elif f == "ball":
            faults[f] = {"level": "ok", "frequency_hz": None, "score": None, "evaluated": False}
    sev = summ.get("severity")
    if sev is not None and sev.verdict is not None:
        e = sev.verdict.evidence
        severity = {
            "level": sev.level,
            "v_rms_mm_s": e.get("v_rms_mm_s"),
            "zone": e.get("zone"),
            "sensor": sev.sensor,
            "band_hz": e.get("band_hz"),
            "zones_mm_s": e.get("zones_mm_s"),
            "unit": e.get("unit"),
        }
        if e.get("zone") is None:
            severity["note"] = e.get("note")
            severity["v_rms_channel_unit_s"] = e.get("v_rms_channel_unit_s")
    else:
        severity = {"level": "ok", "v_rms_mm_s": None, "zone": None, "note": "no bearing channel"}
    shaft = None
    for st in mon.state().values():
        if st.verdict is not None and st.verdict.evidence.get("shaft_hz") is not None:
            shaft = st.verdict.evidence["shaft_hz"]
            break
    geo = {c.name: (c.bearing or cfg.bearing) for c in cfg.channels}
    first: Any = geo[names[0]]
    ff = {}
    if shaft:
        ff = {k: round(v, 3) for k, v in mon.fault_frequencies(names[0], shaft).items()}
    sensors: dict[str, dict] = {}
    for (s, f), st in mon.state().items():
        sensors.setdefault(s, {})[f] = (
            _fault_entry(st)
            if f != "severity"
            else {
                "level": st.level,
                "v_rms_mm_s": None if st.verdict is None else st.verdict.evidence.get("v_rms_mm_s"),
                "zone": None if st.verdict is None else st.verdict.evidence.get("zone"),
            }
        )
    res = next(
        (r for r in (mon.resolution_hz(c.name) for c in cfg.channels if c.role == "bearing") if r),
        1.0 / cfg.segment_s,
    )
    timeline = [
        {
            "t": round(v.t, 3),
            "sensor": v.sensor,
            "fault": v.fault,
            "from": v.previous,
            "to": v.level,
            "score": _r(v.score, 2),
            "frequency_hz": _r(v.frequency_hz, 3),
        }
        for v in mon.events
    ]
    out = {
        "path": rec.path,
        "format": rec.format,
        "fs": rec.fs,
        "duration_s": round(rec.n_samples / float(rec.fs or 1.0), 4),
        "channels": {c.name: {"role": c.role, "unit": c.unit} for c in cfg.channels},
        "shaft_hz": shaft,
        "speed_source": speed.source,
        "speed_estimated": speed.estimated,
        "speed": speed.as_dict(),
        "bearing": {
            "name": getattr(first, "name", "") or "custom",
            "n_balls": first.n_balls,
            "ball_diameter_mm": round(first.ball_diameter_m * 1e3, 4),
            "pitch_diameter_mm": round(first.pitch_diameter_m * 1e3, 4),
            "contact_angle_deg": round(math.degrees(first.contact_angle_rad), 4),
            "fault_frequencies_hz": ff,
        },
        "faults": faults,
        "severity": severity,
        "sensors": sensors,
        "timeline": timeline,
        "n_windows": mon.n_evaluations,
        "window_s": cfg.window_s,
        "update_s": cfg.update_s,
        "segment_s": cfg.segment_s,
        "resolution_hz": round(res, 4),
        "window_adapted": plan.adapted,
        "notes": mon.notes,
    }
    if rec.meta.get("variable") is not None:
        out["variable"] = rec.meta["variable"]
    if rec.meta.get("live_alarms") is not None:
        out["live_alarms"] = rec.meta["live_alarms"]
    return out


# ------------------------------------------------------------------ text summary
def _fmt(v: Any, f: str = "{:.1f}") -> str:
    return "-" if v is None else f.format(v)


def format_summary(d: Diagnosis | dict) -> str:
    """The human-readable summary printed by ``rotor-twin diagnose``."""
    rep = d if isinstance(d, dict) else d.report
    lines = []
    chans = ", ".join(f"{k} [{v['unit'] or 'unit?'}]" for k, v in rep["channels"].items())
    lines.append(f"rotor-twin diagnose: {rep['path']}")
    src = f", {rep['variable']}" if rep.get("variable") else ""
    lines.append(
        f"  {rep['format']}{src}, {rep['fs']:g} Hz, {rep['duration_s']:.2f} s; channels {chans}"
    )
    b = rep["bearing"]
    ff = b["fault_frequencies_hz"]
    lines.append(
        f"  shaft {_fmt(rep['shaft_hz'], '{:.3f}')} Hz ({rep['speed_source']}); bearing "
        f"{b['name']} ({b['n_balls']} balls, {b['ball_diameter_mm']:g}/"
        f"{b['pitch_diameter_mm']:g} mm)"
    )
    if ff:
        lines.append(
            f"  BPFO {ff['bpfo']:.2f} Hz, BPFI {ff['bpfi']:.2f} Hz, 2xBSF {2 * ff['bsf']:.2f} Hz, "
            f"FTF {ff['ftf']:.2f} Hz"
        )
    adapted = " (adapted to the short record)" if rep.get("window_adapted") else ""
    lines.append(
        f"  {rep['n_windows']} windows of {rep['window_s']:g} s every {rep['update_s']:g} s, "
        f"resolution {rep['resolution_hz']:.3g} Hz{adapted}; final state:"
    )
    for f, e in rep["faults"].items():
        lv = e["level"].upper() if e["level"] != "ok" else "ok"
        if not e.get("evaluated", True) and e.get("score") is None:
            note = f" ({e['note']})" if e.get("note") else ""
            lines.append(f"    {f:11s} {lv:5s}  not evaluated{note}")
            continue
        if f == "rub":
            ind = e.get("indicators", {})
            imp, orb = ind.get("impacts", {}), ind.get("orbit", {})
            frac = None if orb.get("fraction") is None else 100 * orb["fraction"]
            lines.append(
                f"    {f:11s} {lv:5s}  {_fmt(e['score'], '{:.0f}')} point(s) [{e['sensor']}]: "
                f"kurtosis {_fmt(imp.get('kurtosis'))}, impact sync "
                f"{_fmt(imp.get('sync'), '{:.2f}')}, orbit at clearance {_fmt(frac)} %"
            )
            continue
        lines.append(
            f"    {f:11s} {lv:5s}  score {_fmt(e['score']):>5s} dB at "
            f"{_fmt(e['frequency_hz'], '{:.2f}')} Hz "
            f"(nominal {_fmt(e.get('nominal_hz'), '{:.2f}')}), "
            f"modulation {_fmt(e.get('modulation'), '{:.2f}')}, sidebands "
            f"{_fmt(e.get('sideband_db'))} dB [{e['sensor']}, band {e.get('band_hz')} Hz]"
        )
    s = rep["severity"]
    if s.get("zone"):
        lv = s["level"].upper() if s["level"] != "ok" else "ok"
        zones = "/".join(f"{z:g}" for z in s["zones_mm_s"])
        lines.append(
            f"    {'severity':11s} {lv:5s}  {s['v_rms_mm_s']:.3f} mm/s RMS "
            f"{s['band_hz'][0]:g}-{s['band_hz'][1]:g} Hz, zone {s['zone']} "
            f"(A/B/C/D at {zones} mm/s) [{s['sensor']}]"
        )
    else:
        lines.append(f"    {'severity':11s} -      {s.get('note', '')}")
    lines.append("  alarm timeline:" + ("" if rep["timeline"] else " no change (all ok)"))
    for ev in rep["timeline"]:
        lines.append(
            f"    t = {ev['t']:8.2f} s  {ev['sensor']:16s} {ev['fault']:11s} {ev['from']:>5s} -> "
            f"{ev['to']:5s}  score {_fmt(ev['score'])} at {_fmt(ev['frequency_hz'], '{:.2f}')} Hz"
        )
    return "\n".join(lines)
