"""Helpers shared by subcommands: building a parameter set from --preset/--config/--set, and
validated number options (``type=arg(rule)``, rules from :mod:`rotor_twin.validate`)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from rotor_twin.errors import InputError, ParameterError
from rotor_twin.validate import Rule, positive
from rotor_twin.validate import number as number_rule

if TYPE_CHECKING:
    from rotor_twin.physics.params import Params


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


def params_from_args(args: argparse.Namespace) -> Params:
    from rotor_twin.physics.params import Params, load_preset, parse_set

    if getattr(args, "config", None):
        base = Params.from_toml(args.config)
    else:
        base = load_preset(args.preset or args._default_preset)
    return base.with_updates(parse_set(args.overrides))


def arg(rule: Rule) -> Callable[[str], Any]:
    """An argparse ``type=`` callable that validates with ``rule`` (rotor_twin.validate).

    A bad value makes argparse print one line, exit 2:
    ``rotor-twin: error: --duration = '-1': allowed: a finite number > 0 s``.
    ``p.add_argument("--rate", type=arg(positive()), default="1")``
    """

    def parse(text: str) -> Any:
        try:
            return rule.check("value", text)
        except ParameterError as err:
            raise argparse.ArgumentTypeError(f"{text!r}: {err.allowed}") from None

    parse.__name__ = f"{rule.kind.__name__} argument"
    return parse


#: ``type=`` of an option taking seconds > 0
SECONDS = arg(positive(unit="s"))
#: ``type=`` of an option taking seconds >= 0
SECONDS_OR_ZERO = arg(number_rule(0.0, unit="s"))


def number(name: str, value: Any, lo: float = 0.0, lo_open: bool = True, unit: str = "") -> float:
    """A command-line number already parsed as text: finite and above ``lo`` (``>`` if
    ``lo_open`` else ``>=``), or an InputError naming the option, the text and what is allowed.
    (New options: ``type=arg(...)`` instead.)"""
    try:
        return Rule(float, lo, None, lo_open, unit=unit.strip()).check(name, value)
    except ParameterError as err:
        raise InputError(f"{name} = {value!r}: {err.allowed}") from None


def positive_seconds(name: str, value: Any) -> float:
    """``number(name, value)`` in seconds, > 0."""
    return number(name, value, 0.0, True, "s")


def warmup_simulator() -> float:
    """Compile or load the simulator's kernels before the first block (rotor_twin.physics.
    warmup): on a first run (empty or stale numba cache) one line on stderr says so and how
    long it usually takes. Returns the seconds it took."""
    import sys

    from rotor_twin.physics import warmup

    return warmup(lambda line: print(line, file=sys.stderr, flush=True))


def add_node_arguments(p: argparse.ArgumentParser, duration_help: str | None = None) -> None:
    """``--namespace`` and ``--duration`` of the node commands (twin, monitor)."""
    p.add_argument(
        "--namespace",
        default=None,
        metavar="NS",
        help="namespace of the topics (default /rotor_twin)",
    )
    p.add_argument(
        "--duration",
        default=None,
        metavar="S",
        help=duration_help or "stop after S seconds (default: run until Ctrl-C / SIGTERM)",
    )
