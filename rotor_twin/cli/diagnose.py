"""rotor-twin diagnose: offline diagnosis of a recording with the streaming monitor.

A thin front end: parses the options, reads the file with :mod:`rotor_twin.io`, calls
:func:`rotor_twin.monitor.offline.diagnose` and prints the summary (or ``--json``).
"""

from __future__ import annotations

import argparse
from typing import Any

from rotor_twin.cli._common import arg
from rotor_twin.validate import integer, number, positive

HELP = "diagnose bearing faults, rub and severity in a recording (.mat CWRU, .csv, .wav, .npz, bag)"

#: library option names -> the flags a user typed (error messages name the flag)
_FLAGS = {
    "rpm": "--rpm",
    "rpm_nominal": "--rpm-nominal",
    "window_s": "--window",
    "update_s": "--update",
    "fs": "--fs",
    "bearing": "--bearing",
    "channels": "--channel",
    "unit": "--unit",
    "variable": "--variable",
}


def _positive(p: argparse.ArgumentParser, flag: str, unit: str, metavar: str, text: str) -> None:
    """An option taking one positive number in ``unit``."""
    p.add_argument(flag, type=arg(positive(unit=unit)), metavar=metavar, help=text)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "path",
        metavar="PATH",
        help="recording: .mat (CWRU layout or a struct), .csv, .wav, a run file .npz or a bag",
    )
    p.add_argument(
        "--channel",
        action="append",
        metavar="NAME",
        help="channel to analyse (repeatable; default: DE for CWRU files, every channel otherwise)",
    )
    p.add_argument(
        "--variable",
        metavar="PATH",
        help=".mat files: the signal variable or struct field, e.g. bearing.gs (default: a "
        "CWRU X<nnn>_DE_time, a struct with gs/sr/rate, or the numeric vectors)",
    )
    _positive(p, "--fs", "Hz", "HZ", "sample rate in Hz (default: from the file)")
    _positive(p, "--rpm", "rpm", "RPM", "shaft speed in rev/min (default: from the file)")
    _positive(
        p,
        "--rpm-nominal",
        "rpm",
        "RPM",
        "nominal speed in rev/min: when the file stores no speed, the shaft speed is "
        "estimated from the signal within +-10 %% of it (reported as estimated)",
    )
    p.add_argument(
        "--bearing",
        metavar="NAME",
        help="catalog bearing: paper, skf6205 (CWRU drive end), skf6203 (CWRU fan end)",
    )
    p.add_argument(
        "--balls", type=arg(integer(3)), metavar="N", help="custom bearing: number of balls"
    )
    _positive(p, "--ball-diameter", "mm", "MM", "custom bearing: ball diameter in mm")
    _positive(p, "--pitch-diameter", "mm", "MM", "custom bearing: pitch diameter in mm")
    p.add_argument(
        "--contact-angle",
        type=arg(number(0.0, 90.0, hi_open=True, unit="deg")),
        metavar="DEG",
        help="custom bearing: contact angle in degrees (default 0)",
    )
    p.add_argument(
        "--unit",
        metavar="UNIT",
        help="unit of the channels: g or m/s^2 (default: from the file; CWRU = g, run files "
        "= m/s^2)",
    )
    _positive(
        p,
        "--window",
        "s",
        "S",
        "analysis window in s (default 4; shorter records get the longest window that "
        "allows 3 evaluations, down to 3 Hz resolution)",
    )
    _positive(p, "--update", "s", "S", "update period in s (default 0.5)")
    p.add_argument("--cage", action="store_true", help="also detect cage (FTF) faults")
    p.add_argument(
        "--json", action="store_true", help="print one JSON object instead of the summary"
    )
    p.add_argument(
        "--plot", metavar="OUT.png", help="write a figure: envelope spectrum + score timeline"
    )


# ------------------------------------------------------------------ argument parsing
def _bearing(args: argparse.Namespace) -> object:
    """The bearing from --bearing / --balls ... (None: the file's)."""
    import math

    from rotor_twin.analysis.bearing_frequencies import BearingGeometry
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
        return args.bearing
    if given:
        missing = [k for k, v in custom.items() if v is None]
        if missing:
            raise ParameterError(
                missing[0], None, "required with " + ", ".join(given) + " (custom bearing)"
            )
        n, d, D = args.balls, args.ball_diameter, args.pitch_diameter  # checked by argparse
        if not d < D:
            raise ParameterError(
                "--ball-diameter",
                args.ball_diameter,
                f"allowed: smaller than --pitch-diameter = {D:g} mm",
            )
        a = 0.0 if args.contact_angle is None else args.contact_angle
        return BearingGeometry(
            n, d * 1e-3, D * 1e-3, math.radians(a), name=f"custom {n}x{d:g}/{D:g} mm"
        )
    if args.contact_angle is not None:
        raise ParameterError(
            "--contact-angle",
            args.contact_angle,
            "only with --balls/--ball-diameter/--pitch-diameter",
        )
    return None


def _diagnose(args: argparse.Namespace):  # -> rotor_twin.monitor.offline.Diagnosis
    from rotor_twin.errors import ParameterError
    from rotor_twin.io import read_recording
    from rotor_twin.monitor.offline import DiagnoseConfig, diagnose

    fs = args.fs  # numbers: checked by argparse (type=arg(rule))
    cfg = DiagnoseConfig(
        channels=args.channel,
        bearing=_bearing(args),
        rpm=args.rpm,
        rpm_nominal=args.rpm_nominal,
        unit=args.unit,
        window_s=args.window,
        update_s=args.update,
        detect_cage=bool(args.cage),
    )
    try:
        rec = read_recording(args.path, fs=fs, variable=args.variable)
        return diagnose(rec, cfg)
    except ParameterError as err:
        if err.key in _FLAGS:
            raise ParameterError(_FLAGS[err.key], err.value, err.allowed) from None
        raise


def _plot(path: str, mon: Any, history: list) -> None:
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
        t, y = zip(*pts, strict=True)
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


def run(args: argparse.Namespace) -> int:
    import json

    from rotor_twin.monitor.offline import format_summary

    d = _diagnose(args)
    if args.plot:
        _plot(args.plot, d.monitor, d.history)
    if args.json:
        print(json.dumps(d.report, default=float))
    else:
        print(format_summary(d))
    return 0
