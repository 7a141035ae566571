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

ROS arguments: :func:`main` takes everything after ``--ros-args`` (up to an optional ``--``;
several blocks allowed, as rclpy reads them) out of argv before argparse sees it and puts it
in ``args.ros_args`` (a list, empty when there is none).  A command that creates ROS nodes
sets ``ROS_ARGS = True`` in its module and passes ``args.ros_args`` on, e.g. to
:func:`rotor_twin.ros.runtime.run_node`; any other command refuses them.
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
    def error(self, message: str):  # type: ignore[override]  # one line, exit 2
        message = _REFUSED.sub(lambda m: f"{m[1]} = {m[2]}", message)
        self.exit(2, f"rotor-twin: error: {message}\n")


ROS_ARGS_FLAG = "--ros-args"


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """``(other_args, ros_args)``: ``argv`` split as rclpy splits a command line.

    Everything after ``--ros-args`` up to ``--`` (or the end) is a ROS argument; there may be
    several such blocks, and ``--ros-args`` inside a block is allowed (it is dropped).  The
    ROS arguments are returned without the flags, in order; rclpy parses them
    (:func:`rotor_twin.ros.runtime.init_context`), this only keeps them from argparse.
    """
    other: list[str] = []
    ros: list[str] = []
    in_ros = False
    for a in argv:
        if a == ROS_ARGS_FLAG:
            in_ros = True
        elif in_ros and a == "--":
            in_ros = False
        elif in_ros:
            ros.append(a)
        else:
            other.append(a)
    return other, ros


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
            name,
            help=getattr(mod, "HELP", ""),
            description=getattr(mod, "HELP", None),
            epilog=getattr(mod, "EPILOG", None),
        )
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run, _ros_args_ok=bool(getattr(mod, "ROS_ARGS", False)))
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    other, ros_args = split_ros_args(list(sys.argv[1:] if argv is None else argv))
    args = parser.parse_args(other)
    args.ros_args = ros_args
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    if ros_args and not args._ros_args_ok:
        print(
            f"rotor-twin: error: {ROS_ARGS_FLAG} {' '.join(ros_args)}: `rotor-twin {args.command}` "
            "creates no ROS node; ROS arguments are accepted by the node commands only",
            file=sys.stderr,
        )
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
