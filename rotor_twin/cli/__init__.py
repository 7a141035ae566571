"""The ``rotor-twin`` command line.

Each subcommand lives in its own module of this package and defines::

    HELP = "one line shown in `rotor-twin --help`"
    def add_arguments(parser: argparse.ArgumentParser) -> None: ...
    def run(args: argparse.Namespace) -> int: ...

Modules are discovered automatically (a module whose name starts with ``_`` is not a
command; the command name is the module name with ``_`` replaced by ``-``).  Heavy
imports belong inside ``run`` so that ``rotor-twin --help`` stays fast.

Errors: a :class:`rotor_twin.errors.RotorTwinError` (or argparse usage error) prints one
line ``rotor-twin: error: ...`` to stderr and exits with code 2, without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import re
import sys

from rotor_twin import __version__
from rotor_twin.errors import RotorTwinError


# "argument --rate: '-1': allowed: ..." (a type=_common.arg(...) refusal) -> "--rate = '-1': ..."
_REFUSED = re.compile(r"^argument (\S+): ('.*': allowed: .*)$")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse default prints usage too)
        message = _REFUSED.sub(lambda m: f"{m[1]} = {m[2]}", message)
        self.exit(2, f"rotor-twin: error: {message}\n")


def _commands():
    pkg = sys.modules[__name__]
    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        yield info.name.replace("_", "-"), importlib.import_module(f"{__name__}.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="rotor-twin",
        description="Digital twin of a rotor with bearing defects and rub-impact.",
    )
    parser.add_argument("--version", action="version", version=f"rotor-twin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, mod in _commands():
        p = sub.add_parser(
            name, help=getattr(mod, "HELP", ""), description=getattr(mod, "HELP", None)
        )
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except RotorTwinError as err:
        print(f"rotor-twin: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rotor-twin: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
