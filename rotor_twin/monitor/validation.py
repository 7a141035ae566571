"""The streaming monitor on a simulated machine: the building blocks of
scripts/validate_monitor.py (and of tests/test_monitor_sim.py, its short version).

``monitor/`` does not import the simulator (docs/architecture.md): the caller passes
``rotor_for(preset, updates)``, which returns a simulator rotor (``rotor_twin.physics.rotor.Rotor``
of the named preset with the parameter updates), e.g.::

    def rotor_for(preset, updates):
        return Rotor(load_preset(preset).with_updates(updates))
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from rotor_twin.analysis.bearing_frequencies import BearingGeometry
from rotor_twin.monitor import ChannelConfig, Monitor, MonitorConfig
from rotor_twin.monitor.monitor import Verdict

__all__ = [
    "BEARING_CH",
    "BEARING_FAULTS",
    "DISK_CH",
    "RotorFactory",
    "healthy_rms",
    "monitor_for",
    "noise_only",
    "onset",
    "steady",
    "stream",
]

RotorFactory = Callable[[str, Mapping[str, Any]], Any]
"""``rotor_for(preset, updates) -> Rotor``: a simulator rotor of the preset with the updates."""

BEARING_CH = ("bearing_left_ax", "bearing_left_ay", "bearing_right_ax", "bearing_right_ay")
DISK_CH = ("disk_ax", "disk_ay")
BEARING_FAULTS = ("outer_race", "inner_race", "ball", "cage")
BLOCK_S = 0.1


def monitor_for(rotor: Any) -> Monitor:
    """A monitor for the simulated machine: the four bearing channels and the two disk ones
    (with the disk displacement for the rub indicators when rub is enabled)."""
    p = rotor.params
    rub = bool(p["rub.enabled"])
    chans = [ChannelConfig(c) for c in BEARING_CH]
    chans += [
        ChannelConfig(c, role="disk", displacement=("disk_x", "disk_y") if rub else None)
        for c in DISK_CH
    ]
    info = rotor.info()
    g = rotor.geometry
    bearing = BearingGeometry(g.n_balls, g.ball_diameter_m, g.pitch_diameter_m, 0.0, name="paper")
    cfg = MonitorConfig(
        fs=p["sim.fs_hz"],
        channels=chans,
        bearing=bearing,
        clearance_m=p["rub.clearance_m"] if rub else None,
        stator_center_m=tuple(info["stator_center_m"]),
    )
    return Monitor(cfg)


def _keys(mon: Monitor) -> list[str]:
    keys = [c.name for c in mon.config.channels]
    for c in mon.config.channels:
        if c.displacement:
            keys += [d for d in c.displacement if d not in keys]
    return keys


def stream(
    rotor: Any,
    mon: Monitor,
    seconds: float,
    stepper: Any = None,
    on_block: Callable[[dict[str, np.ndarray]], None] | None = None,
) -> tuple[Any, list[Verdict]]:
    """Advance the simulation ``seconds`` in 0.1 s blocks feeding the monitor; returns the
    stepper and every verdict."""
    p = rotor.params
    fs = p["sim.fs_hz"]
    if stepper is None:
        stepper = rotor.stepper()
        settle = int(round(p["sim.settle_s"] * fs))
        stepper.advance(settle, raw=True)
    keys = _keys(mon)
    n_blk = int(round(BLOCK_S * fs))
    verdicts: list[Verdict] = []
    for _ in range(int(round(seconds / BLOCK_S))):
        d = stepper.advance(n_blk)
        verdicts.extend(
            mon.feed({k: d[k] for k in keys}, shaft_angle=d["shaft_angle"], t0=float(d["t"][0]))
        )
        if on_block:
            on_block(d)
    return stepper, verdicts


def healthy_rms(rotor_for: RotorFactory, seconds: float = 2.0) -> float:
    """RMS of ``bearing_left_ay`` of the healthy preset (the sensor noise of the noisy cases)."""
    r = rotor_for("healthy", {})
    d = r.simulate(seconds).data
    return float(np.std(d["bearing_left_ay"]))


def onset(
    rotor_for: RotorFactory,
    fault: str,
    width_m: float,
    noisy: bool,
    lead_s: float = 5.0,
    after_s: float = 7.0,
    noise_rms: float | None = None,
) -> dict[str, Any]:
    """Healthy for ``lead_s``, then a ``fault`` ('inner'/'outer') defect on the left bearing."""
    upd: dict[str, Any] = {}
    if noisy:
        upd = {
            "noise.accel_rms_m_per_s2": noise_rms or healthy_rms(rotor_for),
            "slip.fraction": 0.01,
        }
    rotor = rotor_for("healthy", upd)
    mon = monitor_for(rotor)
    st, v0 = stream(rotor, mon, lead_s)
    t_on = st.t
    key = f"{fault}_defect"
    changes = {
        f"{key}.enabled": True,
        f"{key}.width_m": width_m,
        f"{key}.depth_m": 1e-3,
        f"{key}.bearing": "left",
    }
    if fault == "outer":
        changes[f"{key}.angle_rad"] = -np.pi / 2
    st.update(changes)
    st, v1 = stream(rotor, mon, after_s, stepper=st)
    want = "inner_race" if fault == "inner" else "outer_race"
    first_full = t_on + mon.config.window_s
    t_err: dict[str, float | None] = {c: None for c in BEARING_CH}
    wrong = []
    before = []
    for v in v0 + v1:
        if v.fault in BEARING_FAULTS and v.level != "ok":
            if v.t < t_on:
                before.append((round(v.t, 2), v.sensor, v.fault, v.level))
            elif v.fault != want:
                wrong.append((round(v.t, 2), v.sensor, v.fault, v.level))
        if v.fault == want and v.level == "error" and t_err[v.sensor] is None and v.t >= t_on:
            t_err[v.sensor] = v.t
    left = [t for c in BEARING_CH if c.startswith("bearing_left") and (t := t_err[c]) is not None]
    delay = (min(left) - first_full) if left else None
    ok = delay is not None and delay <= 2.0 and not wrong and not before
    final = {
        f"{s}/{f}": st_.level
        for (s, f), st_ in mon.state().items()
        if f in BEARING_FAULTS and st_.level != "ok"
    }
    return {
        "fault": fault,
        "width_mm": width_m * 1e3,
        "noisy": noisy,
        "t_on": round(t_on, 3),
        "first_full_window_t": round(first_full, 3),
        "t_error": {k: None if v is None else round(v, 3) for k, v in t_err.items()},
        "delay_after_first_full_window_s": None if delay is None else round(delay, 3),
        "wrong_alarms": wrong[:10],
        "alarms_before_onset": before[:10],
        "final_alarms": final,
        "pass": ok,
    }


def steady(
    rotor_for: RotorFactory,
    preset: str,
    seconds: float,
    noisy: bool = False,
    noise_rms: float | None = None,
) -> dict[str, Any]:
    """Run a preset for ``seconds``; collect every non-ok bearing verdict and the rub levels."""
    upd: dict[str, Any] = {}
    if noisy:
        upd = {
            "noise.accel_rms_m_per_s2": noise_rms or healthy_rms(rotor_for),
            "slip.fraction": 0.01,
        }
    rotor = rotor_for(preset, upd)
    mon = monitor_for(rotor)
    bearing_alarms = []
    rub_levels: dict[str, set[str]] = {c: set() for c in DISK_CH}
    max_score: dict[str, float] = {}
    n = 0
    stepper = None
    remaining = seconds
    while remaining > 1e-9:
        chunk = min(30.0, remaining)
        stepper, vs = stream(rotor, mon, chunk, stepper=stepper)
        remaining -= chunk
        for v in vs:
            n += 1
            if v.fault in BEARING_FAULTS:
                if v.level != "ok" or v.raw_level != "ok":
                    bearing_alarms.append((round(v.t, 2), v.sensor, v.fault, v.raw_level, v.level))
                if v.score is not None:
                    max_score[v.fault] = max(max_score.get(v.fault, -99.0), v.score)
            elif v.fault == "rub":
                rub_levels[v.sensor].add(v.level)
    rub_final = {c: mon.state()[(c, "rub")].level for c in DISK_CH}
    has_rub = bool(rotor.params["rub.enabled"])
    if has_rub:
        rub_ok = all(lv in ("warn", "error") for lv in rub_final.values())
    else:
        rub_ok = all(lvs <= {"ok"} for lvs in rub_levels.values())
    # the only bearing alarms allowed: the preset's own defect, on the bearing that has it
    p = rotor.params
    allowed = set()
    for part, fault in (("inner_defect", "inner_race"), ("outer_defect", "outer_race")):
        if p[f"{part}.enabled"]:
            allowed |= {(f"bearing_{p[f'{part}.bearing']}_{ax}", fault) for ax in ("ax", "ay")}
    wrong = [a for a in bearing_alarms if a[4] != "ok" and (a[1], a[2]) not in allowed]
    found = {(a[1], a[2]) for a in bearing_alarms if a[4] == "error"}
    expected_found = not allowed or any(k in found for k in allowed)
    return {
        "preset": preset,
        "seconds": seconds,
        "noisy": noisy,
        "verdicts": n,
        "bearing_alarm_windows": len(bearing_alarms),
        "bearing_alarm_examples": bearing_alarms[:8],
        "wrong_bearing_alarms": wrong[:8],
        "expected_defect_flagged": expected_found,
        "max_bearing_score_db": {k: round(v, 2) for k, v in max_score.items()},
        "rub_final": rub_final,
        "rub_levels_seen": {k: sorted(v) for k, v in rub_levels.items()},
        "pass": rub_ok and not wrong and expected_found,
    }


def noise_only(seconds: float = 600.0, fs: float = 12000.0, seed: int = 1) -> dict[str, Any]:
    """False alarms on synthetic noise: white, and red noise + 11 shaft harmonics + random impacts
    (SKF 6205, 29.95 Hz); returns the worst window."""
    out = {}
    for kind in ("white", "tones+red+impacts"):
        rng = np.random.default_rng(seed)
        mon = Monitor(MonitorConfig(fs=fs, bearing="skf6205", channels=[ChannelConfig("x")]))
        worst_s, worst_m, raw_bad = -99.0, 0.0, 0
        blk = int(fs // 2)
        for i in range(0, int(fs * seconds), blk):
            x = rng.standard_normal(blk)
            if kind != "white":
                t = (i + np.arange(blk)) / fs
                x = np.cumsum(x) * 0.05
                x -= x.mean()
                x += sum(
                    np.sin(2 * np.pi * k * 29.95 * t + k) for k in range(1, 12)
                ) * 0.3 + rng.standard_normal(blk)
                idx = rng.integers(0, blk, 3)
                x[idx] += rng.normal(0, 8, 3)
            for v in mon.feed({"x": x}, speed_hz=29.95):
                if v.fault in BEARING_FAULTS:
                    raw_bad += v.raw_level != "ok"
                    worst_s = max(worst_s, -99.0 if v.score is None else v.score)
                    worst_m = max(worst_m, v.evidence.get("modulation", 0.0))
        out[kind] = {
            "seconds": seconds,
            "windows": mon.n_evaluations,
            "windows_not_ok": raw_bad,
            "max_score_db": round(worst_s, 2),
            "max_modulation": round(worst_m, 3),
            "pass": raw_bad == 0,
        }
    return out
