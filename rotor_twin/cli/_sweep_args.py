"""Command-line arguments shared by ``rotor-twin sweep`` and ``rotor-twin bifurcation``.

The argparse side of :mod:`rotor_twin.sweep` (which itself imports neither argparse nor cli).
"""

from __future__ import annotations

import argparse
from typing import Any


def add_common(
    p: argparse.ArgumentParser,
    vary_help: str,
    default_preset: str = "healthy",
    default_duration: str = "1.0",
) -> None:
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--preset",
        metavar="NAME",
        help=f"start from a preset (default {default_preset}); `rotor-twin presets` lists them",
    )
    src.add_argument("--config", metavar="FILE.toml", help="start from a TOML parameter file")
    p.add_argument(
        "--vary", action="append", default=[], metavar="KEY=START:STOP:COUNT", help=vary_help
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        dest="sets",
        metavar="KEY=VALUE",
        help="fix a parameter for every run (repeatable), e.g. --set rub.friction=0.2",
    )
    dur = p.add_mutually_exclusive_group()
    dur.add_argument(
        "--duration",
        default=None,
        metavar="S",
        help=f"recorded seconds per run, after settling (default {default_duration})",
    )
    dur.add_argument(
        "--revs",
        default=None,
        metavar="N",
        help="recorded revolutions per run instead (duration = N / speed_hz of the run)",
    )
    p.add_argument(
        "--settle",
        default=None,
        metavar="S",
        help="settling seconds dropped before recording (default sim.settle_s)",
    )
    p.add_argument(
        "--jobs", default=None, metavar="N", help="local worker processes (default: one per core)"
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on a Dask distributed cluster instead (e.g. tcp://10.0.0.5:8786); "
        "--jobs is then ignored",
    )
    p.add_argument(
        "--connect-timeout",
        default="20",
        metavar="S",
        help="seconds to wait for the Dask scheduler (default 20)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(_default_preset=default_preset, _default_duration=default_duration)


def number(name: str, value: Any, lo: float = 0.0, lo_open: bool = True) -> float | None:
    """``None`` passes through (an option not given); otherwise cli._common.number."""
    from rotor_twin.cli._common import number as _number

    return None if value is None else _number(name, value, lo, lo_open)


def jobs(value: Any) -> int | None:
    from rotor_twin.errors import InputError

    if value is None:
        return None
    try:
        v = int(value)
    except (TypeError, ValueError):
        raise InputError(f"--jobs = {value!r}: allowed: an integer >= 1") from None
    if v < 1:
        raise InputError(f"--jobs = {value!r}: allowed: an integer >= 1")
    return v


def resolve(args: argparse.Namespace) -> tuple:
    """-> (base Params, varies, duration_s, revs, settle_s, jobs).

    Also sets ``args.connect_timeout_s``.
    """
    from rotor_twin.physics.params import parse_set
    from rotor_twin.sweep.grid import parse_varies
    from rotor_twin.sweep.sweep import base_params

    fixed = parse_set(args.sets)
    varies = parse_varies(args.vary, fixed)
    base = base_params(
        args.preset or (None if args.config else args._default_preset), args.config, args.sets
    )
    revs = number("--revs", args.revs)
    duration = number("--duration", args.duration)
    if duration is None and revs is None:
        duration = float(args._default_duration)
    settle = number("--settle", args.settle, lo=0.0, lo_open=False)
    args.connect_timeout_s = number("--connect-timeout", args.connect_timeout)
    return base, varies, duration, revs, settle, jobs(args.jobs)
