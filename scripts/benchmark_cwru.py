#!/usr/bin/env python3
"""CWRU bearing benchmark: ``rotor-twin diagnose`` on every CWRU-named ``.mat`` of a directory.

    python scripts/benchmark_cwru.py DIR [--json] [--out recordings/benchmark_cwru.json]

For each file ``<rate>_<end>_<fault><size>[@<clock>]_<load>_<record>.mat`` (``normal_*`` =
healthy) the fault class, size, load, end and clock position are read from the name; the
channel of the faulty end (``DE`` / ``FE``) is analysed with that end's bearing given as
``--balls/--ball-diameter/--pitch-diameter`` (SKF 6205 at the drive end, SKF 6203 at the fan
end, as in the data set's README), and ``--rpm-nominal`` = the nominal speed of the load (1797 /
1772 / 1750 / 1730 rpm at 0-3 hp), exactly as a user runs ``rotor-twin diagnose``; the speed is the
file's, or estimated from the signal near the nominal when the file stores none.

Beside it, a **plain reference** method (the baseline of issue 17): 2-5.5 kHz Butterworth band
(order 4, zero phase), Hilbert envelope, squared-envelope spectrum (amplitude of one FFT of the
whole record, no window), the largest line within +-2 % of BPFO / BPFI over the median of
5-500 Hz; the reference "sees" a race when that ratio is >= 10. It is given the stored RPM (or the
nominal speed of the load when none is stored).

Table per class and end: records, flagged right (the faulty race at warn or error; for ball
faults: ``ball``), wrong-type (an alarm on another bearing family), missed although the reference
sees the line, no verdict (error exit), reference sees, and the time per record (wall, one
process, after a first untimed record that loads the imports and compiled kernels). Writes the
per-record results and the table as JSON (``--out``); ``--json`` prints the JSON instead.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import re
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rotor_twin.io.cwru import BEARINGS, NOMINAL_RPM, parse_name  # noqa: E402

#: the monitor's bearing fault families, as in ``diagnose --json``
FAMILIES = ("outer_race", "inner_race", "ball", "cage")


def fault_orders(end: str) -> dict:
    from rotor_twin.analysis import fault_orders as orders
    from rotor_twin.analysis.bearing_frequencies import BearingGeometry

    _, n, d, D = BEARINGS[end]
    return orders(BearingGeometry(n, d * 0.0254, D * 0.0254))


def reference(x: np.ndarray, fs: float, shaft_hz: float, end: str) -> dict:
    """The plain envelope reference: ``{race: ratio of the largest line to the median}``."""
    import scipy.signal as sig

    sos = sig.butter(4, (2000.0, 5500.0), "bandpass", fs=fs, output="sos")
    y = sig.sosfiltfilt(sos, x - x.mean())
    e2 = np.abs(sig.hilbert(y)) ** 2
    P = np.abs(np.fft.rfft(e2 - e2.mean()))
    f = np.fft.rfftfreq(e2.shape[0], 1.0 / fs)
    med = float(np.median(P[(f >= 5.0) & (f <= 500.0)]))
    o = fault_orders(end)
    out = {}
    for race, key in (("outer_race", "bpfo"), ("inner_race", "bpfi")):
        F = o[key] * shaft_hz
        k = (f >= 0.98 * F) & (f <= 1.02 * F)
        out[race] = float(P[k].max() / med) if np.any(k) and med > 0 else 0.0
    return out


def diagnose(path: Path, meta: dict, rpm_stored: bool = True) -> tuple[dict | None, str, float]:
    """``rotor-twin diagnose PATH --channel END --balls ... --json`` in this process:
    (report or None, error text, wall seconds)."""
    from rotor_twin.cli import main

    _, n, d, D = BEARINGS[meta["end"]]
    args = ["diagnose", str(path), "--channel", meta["end"], "--json"]
    args += ["--balls", str(n), "--ball-diameter", f"{d * 25.4:.4f}"]
    args += ["--pitch-diameter", f"{D * 25.4:.4f}"]
    if not rpm_stored:  # the nominal speed of the load (README): the speed is estimated near it
        args += ["--rpm-nominal", f"{NOMINAL_RPM[meta['load_hp']]:g}"]
    if not re.search(r"(12|48)k", path.name):
        args += ["--fs", str(1000 * meta["rate_khz"])]  # normal_*.mat: 12 kHz (README)
    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(args)
        except SystemExit as ex:  # a usage error (e.g. an option this version lacks)
            rc = ex.code if isinstance(ex.code, int) else 2
    dt = time.perf_counter() - t0
    if rc != 0:
        return None, err.getvalue().strip().splitlines()[-1:][0] if err.getvalue() else "", dt
    return json.loads(out.getvalue()), "", dt


def evaluate(path: Path, meta: dict, threshold: float = 10.0) -> dict:
    import scipy.io

    d = scipy.io.loadmat(str(path))
    rpm_keys = [k for k in d if re.match(r"^X\d+RPM$", k)]
    rep, err, dt = diagnose(path, meta, rpm_stored=bool(rpm_keys))
    rpm = float(np.ravel(d[rpm_keys[0]])[0]) if rpm_keys else NOMINAL_RPM[meta["load_hp"]]
    chans = sorted(k for k in d if k.endswith(f"_{meta['end']}_time"))
    x = np.asarray(d[chans[0]], dtype=float).ravel()
    fs = 1000.0 * meta["rate_khz"]
    ref = reference(x, fs, rpm / 60.0, meta["end"])
    row = {
        "file": path.name,
        **meta,
        "rpm_stored": bool(rpm_keys),
        "rpm": rpm,
        "seconds": round(dt, 3),
        "duration_s": round(len(x) / fs, 3),
        "reference": {k: round(v, 2) for k, v in ref.items()},
        "reference_sees": meta["fault"] in ref and ref[meta["fault"]] >= threshold,
        "error": err or None,
    }
    if rep is None:
        row.update({"levels": None, "verdict": "no verdict"})
        return row
    levels = {f: rep["faults"][f]["level"] for f in FAMILIES if f in rep["faults"]}
    alarms = [f for f, lv in levels.items() if lv != "ok"]
    row["levels"] = levels
    row["shaft_hz"] = rep.get("shaft_hz")
    row["speed_source"] = rep.get("speed_source")
    row["resolution_hz"] = rep.get("resolution_hz")
    row["window_s"] = rep.get("window_s")
    row["right"] = meta["fault"] in alarms
    row["wrong_type"] = [f for f in alarms if f != meta["fault"]]
    row["missed_seen"] = bool(row["reference_sees"] and not row["right"])
    return row


def group_key(row: dict) -> str:
    if row["fault"] == "healthy":
        return "healthy"
    end = "drive end" if row["end"] == "DE" else "fan end"
    return f"{row['rate_khz']} kHz {end}, {row['fault'].replace('_', ' ')}"


def table(rows: list) -> list:
    groups: dict[str, list] = {}
    for r in rows:
        groups.setdefault(group_key(r), []).append(r)
    out = []
    for k in sorted(groups):
        g = groups[k]
        out.append(
            {
                "records": k,
                "n": len(g),
                "flagged_right": sum(bool(r.get("right")) for r in g),
                "reference_sees": sum(bool(r["reference_sees"]) for r in g),
                "missed_though_reference_sees": sum(bool(r.get("missed_seen")) for r in g),
                "wrong_type": sum(bool(r.get("wrong_type")) for r in g),
                "no_verdict": sum(r["levels"] is None for r in g),
                "s_per_record": round(float(np.mean([r["seconds"] for r in g])), 2),
            }
        )
    return out


def print_table(tab: list, rows: list) -> None:
    hdr = (
        "| records | n | flagged right | reference sees (>= 10x median) | missed though the "
        "reference sees it | wrong-type alarm | no verdict | s / record |"
    )
    print(hdr)
    print("|---|---|---|---|---|---|---|---|")
    for t in tab:
        healthy = t["records"] == "healthy"
        right = ("no alarm" if t["wrong_type"] == 0 else "ALARM") if healthy else t["flagged_right"]
        print(
            f"| {t['records']} | {t['n']} | {right} | "
            f"{'-' if healthy else t['reference_sees']} | "
            f"{'-' if healthy else t['missed_though_reference_sees']} | {t['wrong_type']} | "
            f"{t['no_verdict']} | {t['s_per_record']:.2f} |"
        )
    print()
    for r in rows:
        lv = r["levels"]
        lv_s = (
            "no verdict: " + (r["error"] or "")
            if lv is None
            else " ".join(f"{k}={v}" for k, v in lv.items() if v != "ok") or "all ok"
        )
        ref = " ".join(f"{k.split('_')[0]} {v:g}x" for k, v in r["reference"].items())
        sp = "" if lv is None else f"shaft {r['shaft_hz']} Hz ({r['speed_source']}), "
        print(f"  {r['file']:36s} {r['seconds']:5.2f} s  {sp}{lv_s}; reference {ref}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("dir", type=Path, help="directory of CWRU .mat files")
    p.add_argument("--json", action="store_true", help="print the JSON instead of the table")
    p.add_argument("--out", type=Path, default=ROOT / "recordings" / "benchmark_cwru.json")
    a = p.parse_args()
    files = sorted(f for f in a.dir.glob("*.mat") if parse_name(f.name) is not None)
    if not files:
        print(f"benchmark_cwru: no CWRU-named .mat files in {a.dir}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    diagnose(files[0], parse_name(files[0].name))  # imports + compiled kernels: not per record
    startup = time.perf_counter() - t0
    rows = [evaluate(f, parse_name(f.name)) for f in files]
    tab = table(rows)
    res = {
        "startup_s": round(startup, 2),
        "dir": str(a.dir),
        "n_files": len(rows),
        "table": tab,
        "records": rows,
        "loadavg": list(os.getloadavg()),
        "total_s": round(sum(r["seconds"] for r in rows), 2),
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(res, indent=1))
    if a.json:
        print(json.dumps(res))
    else:
        print_table(tab, rows)
        la = ", ".join(f"{v:.2f}" for v in res["loadavg"])
        print(
            f"\n{len(rows)} records, {res['total_s']:.1f} s in all (+ {startup:.1f} s start-up: "
            f"imports and compiled kernels, first record); load average {la}"
        )
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
