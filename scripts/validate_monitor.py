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
from collections.abc import Mapping
from pathlib import Path
from typing import Any


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rotor_twin.monitor.validation import (  # noqa: E402
    healthy_rms,
    noise_only,
    onset,
    steady,
)
from rotor_twin.physics.params import load_preset  # noqa: E402
from rotor_twin.physics.rotor import Rotor  # noqa: E402


def rotor_for(preset: str, updates: Mapping[str, Any]) -> Rotor:
    return Rotor(load_preset(preset).with_updates(dict(updates)))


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
    noise = healthy_rms(rotor_for)
    print(f"healthy RMS of bearing_left_ay: {noise:.3f} m/s^2 (sensor noise of the noisy cases)")
    results = {"noise_rms_m_per_s2": noise, "onset": [], "steady": []}
    print("onset (defect switched on live; delay = first error - (onset + window)):")
    for fault in ("inner", "outer"):
        for w in widths:
            for noisy in (False, True):
                r = onset(rotor_for, fault, w, noisy, noise_rms=noise)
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
        r = steady(rotor_for, preset, secs, noisy, noise_rms=noise)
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
