"""Helpers shared by subcommands: building a parameter set from --preset/--config/--set."""

from __future__ import annotations

import argparse
import math

from rotor_twin.errors import InputError


def add_param_arguments(p: argparse.ArgumentParser, default_preset: str | None = "healthy") -> None:
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--preset",
        metavar="NAME",
        help=f"start from a preset (default: {default_preset}); `rotor-twin presets` lists them",
    )
    src.add_argument(
        "--config",
        metavar="FILE.toml",
        help="start from a TOML file (may name a `preset = ...` to build on)",
    )
    p.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        dest="overrides",
        help="override one parameter (repeatable), e.g. --set rub.friction=0.2",
    )
    p.set_defaults(_default_preset=default_preset)


def params_from_args(args: argparse.Namespace):
    from rotor_twin.physics.params import Params, load_preset, parse_set

    if getattr(args, "config", None):
        base = Params.from_toml(args.config)
    else:
        base = load_preset(args.preset or args._default_preset)
    return base.with_updates(parse_set(args.overrides))


def number(name: str, value, lo: float = 0.0, lo_open: bool = True, unit: str = "") -> float:
    """A command-line number: finite and above ``lo`` (``>`` if ``lo_open`` else ``>=``), or an
    InputError naming the option, the value and what is allowed."""
    what = f"a finite number {'>' if lo_open else '>='} {lo:g}{unit}"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {value!r}: allowed: {what}") from None
    if not math.isfinite(v) or v < lo or (lo_open and v == lo):
        raise InputError(f"{name} = {value!r}: allowed: {what}")
    return v


def positive_seconds(name: str, value: str) -> float:
    return number(name, value, 0.0, True, " (seconds)")
