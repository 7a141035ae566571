#!/usr/bin/env python3
"""Validation of the streaming monitor on the simulator (issue 4).

1. Onset: a healthy rotor runs ``--lead`` s, then an inner- or outer-race defect of 1 mm and
   2 mm width (depth 1 mm) is switched on live (``Stepper.update``); clean, and with 1 % ball
   slip plus white sensor noise at the healthy RMS. Requirement: ``error`` on the defective
   bearing within 2 s of the first full window after the onset (``t_on + window_s``), for
   the right fault type, and no bearing alarm of another type.
2. Long runs: ``healthy`` and ``rub`` for ``--long`` s (default 600 s = 10 min): no bearing
   alarm (warn or error, any channel, any time); rub flagged on ``rub`` (and the compound
   presets, which must show their own defect and no other), never on ``healthy``.
3. Noise only: ``--long`` s of white noise and of red noise + shaft harmonics + random impacts
   at 12 kHz: no window above ``ok``.

Prints a table, writes recordings/validate_monitor.json, exits 1 if a requirement fails.
``--quick`` shortens everything (what tests/test_monitor_sim.py runs).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rotor_twin.monitor import ChannelConfig, Monitor, MonitorConfig  # noqa: E402
from rotor_twin.physics.params import load_preset  # noqa: E402
from rotor_twin.physics.rotor import Rotor  # noqa: E402

BEARING_CH = ("bearing_left_ax", "bearing_left_ay", "bearing_right_ax", "bearing_right_ay")
DISK_CH = ("disk_ax", "disk_ay")
BEARING_FAULTS = ("outer_race", "inner_race", "ball", "cage")
BLOCK_S = 0.1


def monitor_for(rotor) -> Monitor:
    p = rotor.params
    rub = bool(p["rub.enabled"])
    chans = [ChannelConfig(c) for c in BEARING_CH]
    chans += [
        ChannelConfig(c, role="disk", displacement=("disk_x", "disk_y") if rub else None)
        for c in DISK_CH
    ]
    info = rotor.info()
    g = rotor.geometry
    from rotor_twin.analysis.bearing_frequencies import BearingGeometry

    bearing = BearingGeometry(g.n_balls, g.ball_diameter_m, g.pitch_diameter_m, 0.0, name="paper")
    cfg = MonitorConfig(
        fs=p["sim.fs_hz"],
        channels=chans,
        bearing=bearing,
        clearance_m=p["rub.clearance_m"] if rub else None,
        stator_center_m=tuple(info["stator_center_m"]),
    )
    return Monitor(cfg)


def _keys(mon):
    keys = [c.name for c in mon.config.channels]
    for c in mon.config.channels:
        if c.displacement:
            keys += [d for d in c.displacement if d not in keys]
    return keys


def stream(rotor, mon, seconds, stepper=None, on_block=None):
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
    verdicts = []
    for _ in range(int(round(seconds / BLOCK_S))):
        d = stepper.advance(n_blk)
        verdicts.extend(
            mon.feed({k: d[k] for k in keys}, shaft_angle=d["shaft_angle"], t0=float(d["t"][0]))
        )
        if on_block:
            on_block(d)
    return stepper, verdicts


def healthy_rms(seconds=2.0) -> float:
    r = Rotor(load_preset("healthy"))
    d = r.simulate(seconds).data
    return float(np.std(d["bearing_left_ay"]))


def onset(fault: str, width_m: float, noisy: bool, lead_s=5.0, after_s=7.0, noise_rms=None):
    """Healthy for ``lead_s``, then a ``fault`` ('inner'/'outer') defect on the left bearing."""
    upd = {}
    if noisy:
        upd = {"noise.accel_rms_m_per_s2": noise_rms or healthy_rms(), "slip.fraction": 0.01}
    rotor = Rotor(load_preset("healthy").with_updates(upd))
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
    t_err = {c: None for c in BEARING_CH}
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
    left = [t_err[c] for c in BEARING_CH if c.startswith("bearing_left") and t_err[c] is not None]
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


def steady(preset: str, seconds: float, noisy=False, noise_rms=None):
    """Run a preset for ``seconds``; collect every non-ok bearing verdict and the rub levels."""
    upd = {}
    if noisy:
        upd = {"noise.accel_rms_m_per_s2": noise_rms or healthy_rms(), "slip.fraction": 0.01}
    rotor = Rotor(load_preset(preset).with_updates(upd))
    mon = monitor_for(rotor)
    bearing_alarms = []
    rub_levels = {c: set() for c in DISK_CH}
    max_score = {}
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


def noise_only(seconds=600.0, fs=12000.0, seed=1):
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--long",
        type=float,
        default=600.0,
        help="seconds of the healthy and rub runs (default 600)",
    )
    ap.add_argument(
        "--quick", action="store_true", help="short version (30 s long runs, 1 mm only)"
    )
    ap.add_argument("--out", default=str(ROOT / "recordings" / "validate_monitor.json"))
    args = ap.parse_args(argv)
    long_s = 30.0 if args.quick else args.long
    widths = (1e-3,) if args.quick else (1e-3, 2e-3)
    t0 = time.perf_counter()
    noise = healthy_rms()
    print(f"healthy RMS of bearing_left_ay: {noise:.3f} m/s^2 (sensor noise of the noisy cases)")
    results = {"noise_rms_m_per_s2": noise, "onset": [], "steady": []}
    print("onset (defect switched on live; delay = first error - (onset + window)):")
    for fault in ("inner", "outer"):
        for w in widths:
            for noisy in (False, True):
                r = onset(fault, w, noisy, noise_rms=noise)
                results["onset"].append(r)
                print(
                    f"  {fault:5s} {w * 1e3:.0f} mm {'noise+slip' if noisy else 'clean     '} "
                    f" delay "
                    f"{r['delay_after_first_full_window_s']} s  wrong {len(r['wrong_alarms'])}  "
                    f"{'PASS' if r['pass'] else 'FAIL'}"
                )
    print(f"steady runs ({long_s:g} s for healthy/rub, 20 s for the compound presets):")
    for preset, secs, noisy in (
        ("healthy", long_s, False),
        ("rub", long_s, False),
        ("healthy", min(long_s, 60), True),
        ("rub", min(long_s, 60), True),
        ("rub_inner", 20.0, False),
        ("rub_outer", 20.0, False),
    ):
        r = steady(preset, secs, noisy, noise_rms=noise)
        results["steady"].append(r)
        print(
            f"  {preset:9s} {secs:6.0f} s {'noise+slip' if noisy else 'clean     '} "
            f"bearing alarm windows "
            f"{r['bearing_alarm_windows']:4d} (wrong "
            f"{len(r['wrong_bearing_alarms'])})  rub {r['rub_final']}  "
            f"max scores {r['max_bearing_score_db']}  {'PASS' if r['pass'] else 'FAIL'}"
        )
    print(f"noise only ({long_s:g} s each, 12 kHz, SKF 6205):")
    results["noise"] = noise_only(long_s)
    for kind, r in results["noise"].items():
        print(
            f"  {kind:18s} {r['windows']} windows, not ok {r['windows_not_ok']}, max "
            f"score {r['max_score_db']} dB, "
            f"max modulation {r['max_modulation']}  {'PASS' if r['pass'] else 'FAIL'}"
        )
    ok = all(
        r["pass"] for r in results["onset"] + results["steady"] + list(results["noise"].values())
    )
    results["pass"] = ok
    results["wall_s"] = round(time.perf_counter() - t0, 1)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1, default=str))
    print(f"{'ALL PASS' if ok else 'FAILURES'} ({results['wall_s']} s); wrote {out}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
