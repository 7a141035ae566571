"""rotor-twin diagnose: offline diagnosis of a recording with the streaming monitor.

The whole recording is streamed through :class:`rotor_twin.monitor.Monitor` in blocks of one
update period, exactly as the live monitor sees it; the final alarm state is reported (and,
without ``--json``, the alarm timeline).
"""

from __future__ import annotations

HELP = "diagnose bearing faults, rub and severity in a recording (.mat CWRU, .csv, .wav, .npz, bag)"

_FAULT_ORDER = ("outer_race", "inner_race", "ball", "cage", "rub")


def add_arguments(p):
    p.add_argument(
        "path",
        metavar="PATH",
        help="recording: .mat (CWRU layout), .csv, .wav, a run file .npz or a bag (rotor-twin record)",
    )
    p.add_argument(
        "--channel",
        action="append",
        metavar="NAME",
        help="channel to analyse (repeatable; default: DE for CWRU files, every channel otherwise)",
    )
    p.add_argument("--fs", metavar="HZ", help="sample rate in Hz (default: from the file)")
    p.add_argument("--rpm", metavar="RPM", help="shaft speed in rev/min (default: from the file)")
    p.add_argument(
        "--bearing",
        metavar="NAME",
        help="catalog bearing: paper, skf6205 (CWRU drive end), skf6203 (CWRU fan end)",
    )
    p.add_argument("--balls", metavar="N", help="custom bearing: number of balls")
    p.add_argument("--ball-diameter", metavar="MM", help="custom bearing: ball diameter in mm")
    p.add_argument("--pitch-diameter", metavar="MM", help="custom bearing: pitch diameter in mm")
    p.add_argument(
        "--contact-angle",
        metavar="DEG",
        help="custom bearing: contact angle in degrees (default 0)",
    )
    p.add_argument(
        "--unit",
        metavar="UNIT",
        help="unit of the channels: g or m/s^2 (default: from the file; CWRU = g, run files = m/s^2)",
    )
    p.add_argument("--window", metavar="S", help="analysis window in s (default 4)")
    p.add_argument("--update", metavar="S", help="update period in s (default 0.5)")
    p.add_argument("--cage", action="store_true", help="also detect cage (FTF) faults")
    p.add_argument(
        "--json", action="store_true", help="print one JSON object instead of the summary"
    )
    p.add_argument(
        "--plot", metavar="OUT.png", help="write a figure: envelope spectrum + score timeline"
    )


# ------------------------------------------------------------------ argument parsing
def _number(key, value, lo=None, lo_open=False, integer=False):
    import math

    from rotor_twin.errors import ParameterError

    what = "an integer" if integer else "a number"
    bound = "" if lo is None else f" {'>' if lo_open else '>='} {lo:g}"
    try:
        v = int(value) if integer else float(value)
    except (TypeError, ValueError):
        raise ParameterError(key, value, f"{what}{bound}") from None
    if not math.isfinite(v) or (lo is not None and (v <= lo if lo_open else v < lo)):
        raise ParameterError(key, value, f"{what}{bound}")
    return v


def _bearing(args, rec):
    """The bearing geometry from --bearing / --balls ... or the file."""
    import math

    from rotor_twin.analysis.bearing_frequencies import CATALOG, BearingGeometry, get_bearing
    from rotor_twin.errors import ParameterError

    custom = {
        "--balls": args.balls,
        "--ball-diameter": args.ball_diameter,
        "--pitch-diameter": args.pitch_diameter,
    }
    given = {k: v for k, v in custom.items() if v is not None}
    if args.bearing is not None and (given or args.contact_angle is not None):
        k = next(iter(given)) if given else "--contact-angle"
        raise ParameterError(
            k,
            given.get(k, args.contact_angle),
            "not together with --bearing (a catalog bearing or a custom geometry)",
        )
    if args.bearing is not None:
        try:
            return get_bearing(args.bearing)
        except ParameterError:
            raise ParameterError(
                "--bearing",
                args.bearing,
                f"one of {sorted(CATALOG)} (or --balls/--ball-diameter/--pitch-diameter)",
            ) from None
    if given:
        missing = [k for k, v in custom.items() if v is None]
        if missing:
            raise ParameterError(
                missing[0], None, "required with " + ", ".join(given) + " (custom bearing)"
            )
        n = _number("--balls", args.balls, 3, integer=True)
        d = _number("--ball-diameter", args.ball_diameter, 0.0, lo_open=True)
        D = _number("--pitch-diameter", args.pitch_diameter, 0.0, lo_open=True)
        if not d < D:
            raise ParameterError(
                "--ball-diameter", args.ball_diameter, f"smaller than --pitch-diameter = {D:g} mm"
            )
        a = (
            0.0
            if args.contact_angle is None
            else _number("--contact-angle", args.contact_angle, 0.0)
        )
        if a >= 90:
            raise ParameterError("--contact-angle", args.contact_angle, "0 <= angle < 90 degrees")
        return BearingGeometry(
            n, d * 1e-3, D * 1e-3, math.radians(a), name=f"custom {n}x{d:g}/{D:g} mm"
        )
    if args.contact_angle is not None:
        raise ParameterError(
            "--contact-angle",
            args.contact_angle,
            "only with --balls/--ball-diameter/--pitch-diameter",
        )
    if rec.bearing is not None:
        b = rec.bearing
        if isinstance(b, dict):
            return BearingGeometry(
                b["n_balls"],
                b["ball_diameter_m"],
                b["pitch_diameter_m"],
                b.get("contact_angle_rad", 0.0),
                name="from the run file",
            )
        return get_bearing(b)
    raise ParameterError(
        "--bearing",
        None,
        f"a catalog bearing {sorted(CATALOG)} or --balls N --ball-diameter MM "
        "--pitch-diameter MM (the file names no bearing)",
    )


def _speed(args, rec, n):
    """(shaft_angle or None, speed_hz or None, source text)."""
    import numpy as np

    from rotor_twin.errors import ParameterError

    if args.rpm is not None:
        rpm = _number("--rpm", args.rpm, 0.0, lo_open=True)
        return None, rpm / 60.0, f"{rpm:g} rpm (--rpm)"
    if rec.shaft_angle is not None and len(rec.shaft_angle) == n:
        return np.asarray(rec.shaft_angle, dtype=float), None, "shaft angle in the file"
    if rec.speed_hz is not None and len(rec.speed_hz) == n:
        return None, np.asarray(rec.speed_hz, dtype=float), "speed in the file"
    if rec.rpm is not None and rec.rpm > 0:
        return None, rec.rpm / 60.0, f"{rec.rpm:g} rpm (from the file)"
    raise ParameterError("--rpm", None, "the shaft speed in rev/min, > 0 (the file stores none)")


def _configure(args):
    from rotor_twin.errors import InputError, ParameterError
    from rotor_twin.io import read_recording
    from rotor_twin.monitor import ChannelConfig, MonitorConfig
    from rotor_twin.monitor.config import unit_scale

    fs_arg = None if args.fs is None else _number("--fs", args.fs, 0.0, lo_open=True)
    rec = read_recording(args.path, fs=fs_arg)
    if rec.fs is None:
        raise ParameterError(
            "--fs",
            None,
            f"the sample rate in Hz, > 0 (not stored in this {rec.format} file"
            + (
                "; the CWRU data set uses 12000 or 48000"
                if rec.meta.get("layout") == "cwru"
                else ""
            )
            + ")",
        )
    names = args.channel or rec.default_channels
    for nm in names:
        if nm not in rec.channels:
            raise ParameterError("--channel", nm, f"one of {list(rec.channels)}")
    if len(set(names)) != len(names):
        raise ParameterError("--channel", names, "each channel once")
    unit = None
    if args.unit is not None:
        try:
            unit_scale(args.unit)
        except ParameterError:
            raise ParameterError("--unit", args.unit, "g, m/s^2 or mm/s^2") from None
        unit = args.unit
    geometry = _bearing(args, rec)
    n = rec.n_samples
    angle, speed, speed_src = _speed(args, rec, n)
    window = 4.0 if args.window is None else _number("--window", args.window, 0.0, lo_open=True)
    update = 0.5 if args.update is None else _number("--update", args.update, 0.0, lo_open=True)
    if n / rec.fs < window:
        raise InputError(
            f"{args.path}: {n / rec.fs:.3g} s of signal is shorter than the analysis window "
            f"({window:g} s); use --window (e.g. {max(update, n / rec.fs / 2):.2g})"
        )
    chans, extra = [], {}
    for nm in names:
        role = rec.roles.get(nm, "bearing")
        disp = rec.displacement.get(nm) if role == "disk" else None
        chans.append(
            ChannelConfig(nm, role=role, unit=unit or rec.units.get(nm), displacement=disp)
        )
        if disp:
            for d in disp:
                extra[d] = rec.extra[d]
    try:
        cfg = MonitorConfig(
            fs=rec.fs,
            channels=chans,
            bearing=geometry,
            window_s=window,
            update_s=update,
            detect_cage=bool(args.cage),
            clearance_m=rec.meta.get("clearance_m"),
            stator_center_m=rec.meta.get("stator_center_m", (0.0, 0.0)),
        )
    except ParameterError as err:
        key = {"monitor.window_s": "--window", "monitor.update_s": "--update"}.get(err.key)
        if key:
            raise ParameterError(key, err.value, err.allowed) from None
        raise
    return rec, cfg, names, extra, angle, speed, speed_src


# ------------------------------------------------------------------ run
def diagnose(args):
    """Stream the recording through the monitor; returns (report dict, monitor, history)."""
    import numpy as np

    from rotor_twin.monitor import Monitor

    rec, cfg, names, extra, angle, speed, speed_src = _configure(args)
    mon = Monitor(cfg)
    n = rec.n_samples
    step = cfg.n_update
    history = []
    for i in range(0, n, step):
        sl = slice(i, min(n, i + step))
        blocks = {nm: rec.channels[nm][sl] for nm in names}
        blocks.update({k: v[sl] for k, v in extra.items()})
        sp = speed[sl] if isinstance(speed, np.ndarray) else speed
        history.extend(
            mon.feed(
                blocks,
                shaft_angle=None if angle is None else angle[sl],
                speed_hz=sp,
                t0=rec.meta.get("t0_s"),
            )
        )
    return _report(rec, cfg, mon, names, speed_src), mon, history


def _fault_entry(st):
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
    out = {
        "level": st.level,
        "frequency_hz": _r(v.frequency_hz, 3),
        "score": _r(v.score, 2),
        "sensor": st.sensor,
        "threshold_warn": v.threshold_warn,
        "threshold_error": v.threshold_error,
        "since_s": _r(st.since_t, 3),
    }
    if st.fault == "rub":
        out["points"] = e.get("points")
        out["indicators"] = {
            k: {
                kk: vv
                for kk, vv in d.items()
                if kk
                in (
                    "kurtosis",
                    "crest",
                    "sync",
                    "fraction",
                    "re_1x_db",
                    "db",
                    "points",
                    "evaluated",
                )
            }
            for k, d in e.get("indicators", {}).items()
        }
    else:
        out.update(
            {
                "modulation": e.get("modulation"),
                "confirmed": e.get("confirmed"),
                "nominal_hz": e.get("nominal_hz"),
                "band_hz": e.get("band_hz"),
                "sideband_db": e.get("sideband_db"),
                "harmonics": e.get("harmonics"),
            }
        )
    return out


def _r(v, nd):
    import math

    if v is None:
        return None
    v = float(v)
    return round(v, nd) if math.isfinite(v) else None


def _report(rec, cfg, mon, names, speed_src):
    import math

    summ = mon.summary()
    faults = {}
    for f in _FAULT_ORDER:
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
    g = cfg.bearing
    geo = {c.name: (c.bearing or g) for c in cfg.channels}
    first = geo[names[0]]
    ff = {}
    if shaft:
        ff = {k: round(v, 3) for k, v in mon.fault_frequencies(names[0], shaft).items()}
    sensors = {}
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
    return {
        "path": rec.path,
        "format": rec.format,
        "fs": rec.fs,
        "duration_s": round(rec.n_samples / rec.fs, 4),
        "channels": {c.name: {"role": c.role, "unit": c.unit} for c in cfg.channels},
        "shaft_hz": shaft,
        "speed_source": speed_src,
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
        "notes": mon.notes,
        **(
            {"live_alarms": rec.meta["live_alarms"]}
            if rec.meta.get("live_alarms") is not None
            else {}
        ),
    }


def _print_summary(rep):
    def fmt(v, f="{:.1f}"):
        return "-" if v is None else f.format(v)

    chans = ", ".join(f"{k} [{v['unit'] or 'unit?'}]" for k, v in rep["channels"].items())
    print(f"rotor-twin diagnose: {rep['path']}")
    print(f"  {rep['format']}, {rep['fs']:g} Hz, {rep['duration_s']:.2f} s; channels {chans}")
    b = rep["bearing"]
    ff = b["fault_frequencies_hz"]
    fr = rep["shaft_hz"]
    print(
        f"  shaft {fmt(fr, '{:.3f}')} Hz ({rep['speed_source']}); bearing {b['name']} "
        f"({b['n_balls']} balls, {b['ball_diameter_mm']:g}/{b['pitch_diameter_mm']:g} mm)"
    )
    if ff:
        print(
            f"  BPFO {ff['bpfo']:.2f} Hz, BPFI {ff['bpfi']:.2f} Hz, 2xBSF {2 * ff['bsf']:.2f} Hz, "
            f"FTF {ff['ftf']:.2f} Hz"
        )
    print(
        f"  {rep['n_windows']} windows of {rep['window_s']:g} s every {rep['update_s']:g} s; final state:"
    )
    for f, e in rep["faults"].items():
        lv = e["level"].upper() if e["level"] != "ok" else "ok"
        if not e.get("evaluated", True) and e.get("score") is None:
            print(
                f"    {f:11s} {lv:5s}  not evaluated" + (f" ({e['note']})" if e.get("note") else "")
            )
            continue
        if f == "rub":
            ind = e.get("indicators", {})
            imp, orb = ind.get("impacts", {}), ind.get("orbit", {})
            print(
                f"    {f:11s} {lv:5s}  {fmt(e['score'], '{:.0f}')} point(s) [{e['sensor']}]: kurtosis "
                f"{fmt(imp.get('kurtosis'))}, impact sync {fmt(imp.get('sync'), '{:.2f}')}, orbit at clearance "
                f"{fmt(None if orb.get('fraction') is None else 100 * orb['fraction'])} %"
            )
            continue
        print(
            f"    {f:11s} {lv:5s}  score {fmt(e['score']):>5s} dB at {fmt(e['frequency_hz'], '{:.2f}')} Hz "
            f"(nominal {fmt(e.get('nominal_hz'), '{:.2f}')}), modulation {fmt(e.get('modulation'), '{:.2f}')}, "
            f"sidebands {fmt(e.get('sideband_db'))} dB [{e['sensor']}, band {e.get('band_hz')} Hz]"
        )
    s = rep["severity"]
    if s.get("zone"):
        print(
            f"    {'severity':11s} {s['level'].upper() if s['level'] != 'ok' else 'ok':5s}  "
            f"{s['v_rms_mm_s']:.3f} mm/s RMS {s['band_hz'][0]:g}-{s['band_hz'][1]:g} Hz, zone {s['zone']} "
            f"(A/B/C/D at {'/'.join(f'{z:g}' for z in s['zones_mm_s'])} mm/s) [{s['sensor']}]"
        )
    else:
        print(f"    {'severity':11s} -      {s.get('note', '')}")
    print("  alarm timeline:" + ("" if rep["timeline"] else " no change (all ok)"))
    for ev in rep["timeline"]:
        print(
            f"    t = {ev['t']:8.2f} s  {ev['sensor']:16s} {ev['fault']:11s} {ev['from']:>5s} -> {ev['to']:5s}"
            f"  score {fmt(ev['score'])} at {fmt(ev['frequency_hz'], '{:.2f}')} Hz"
        )


def _plot(path, rep, mon, history):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from rotor_twin.errors import InputError

    specs = mon.latest_spectra()
    fig, axes = plt.subplots(2, 1, figsize=(10, 7.5))
    ax = axes[0]
    if specs:
        name, sp = next(iter(specs.items()))
        ff = sp.fault_frequencies_hz
        top = 3.5 * max(ff["bpfi"], ff["bpfo"])
        k = sp.freqs_hz <= top
        ax.semilogy(
            sp.freqs_hz[k],
            sp.amplitude[k] ** 2,
            lw=0.7,
            color="k",
            label=f"{name}, band {sp.band_hz[0]:.0f}-{sp.band_hz[1]:.0f} Hz",
        )
        ax.semilogy(
            sp.freqs_hz[k], sp.floor[k] ** 2, lw=0.8, color="0.6", label="noise floor (median)"
        )
        for key, lab, col in (
            ("bpfo", "BPFO", "tab:blue"),
            ("bpfi", "BPFI", "tab:red"),
            ("bsf", "2xBSF", "tab:green"),
        ):
            f0 = ff[key] * (2 if key == "bsf" else 1)
            for h in (1, 2, 3):
                ax.axvline(
                    h * f0, color=col, ls="--", lw=0.8, alpha=0.7, label=lab if h == 1 else None
                )
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("squared-envelope power")
        ax.set_title(f"envelope spectrum at t = {sp.t:.2f} s (shaft {sp.shaft_hz:.2f} Hz)")
        ax.legend(fontsize=8, loc="upper right")
    else:
        ax.text(0.5, 0.5, "no bearing channel", ha="center", transform=ax.transAxes)
    ax = axes[1]
    series = {}
    for v in history:
        if v.fault in ("outer_race", "inner_race", "ball", "cage"):
            series.setdefault((v.sensor, v.fault), []).append(
                (v.t, np.nan if v.score is None else v.score)
            )
    for (s, f), pts in series.items():
        t, y = zip(*pts)
        ax.plot(t, y, marker=".", ms=3, lw=0.8, label=f"{s} {f}")
    th = mon.config.bearing_thresholds
    ax.axhline(th.line_warn_db, color="orange", ls=":", lw=1, label="warn")
    ax.axhline(th.line_error_db, color="red", ls=":", lw=1, label="error")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("series score (dB over floor)")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=110)
    except (OSError, ValueError) as err:
        raise InputError(f"--plot {path!r}: cannot write ({err})") from None
    finally:
        plt.close(fig)


def run(args) -> int:
    import json

    rep, mon, history = diagnose(args)
    if args.plot:
        _plot(args.plot, rep, mon, history)
    if args.json:
        print(json.dumps(rep, default=float))
    else:
        _print_summary(rep)
    return 0
