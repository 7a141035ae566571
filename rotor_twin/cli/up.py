"""rotor-twin up: the twin, the monitor (and optionally the recorder and the viewer bridge)
as separate processes, started at once by a small launcher (rotor_twin.ros.launcher)."""

from __future__ import annotations

import argparse

HELP = (
    "start the twin and the monitor (separate processes), forward their logs, stop them on Ctrl-C"
)
#: ``--ros-args ...`` are passed on to the children (see :func:`route_ros_args`)
ROS_ARGS = True
EPILOG = (
    "ROS arguments: `--ros-args ...` go to the children: -r __ns:=NS sets the namespace of all "
    "(like --namespace); other remappings, --params-file (each node takes its section: twin:, "
    "monitor:, /**:), --log-level go to every node child; -p NAME:=VALUE goes to the node that "
    "has the parameter (speed_hz, block_s, model keys: the twin; window_s, ...: the monitor; "
    "use_sim_time: all). Bad values stop `up` with the child's one-line reason (exit 2)."
)

#: ROS flags that take a value (the others, e.g. --enable-rosout-logs, stand alone)
_ROS_VALUE_FLAGS = {
    "-r": "-r",
    "--remap": "-r",
    "-p": "-p",
    "--param": "-p",
    "--params-file": "--params-file",
    "--log-level": "--log-level",
    "-e": "-e",
    "--enclave": "-e",
    "--log-config-file": "--log-config-file",
    "--log-file-name": "--log-file-name",
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    from rotor_twin.cli._common import add_param_arguments

    add_param_arguments(p)
    p.add_argument(
        "--namespace",
        default=None,
        metavar="NS",
        help="namespace of the topics (default /rotor_twin; with --fleet: the prefix of the "
        "rigs' namespaces, default /fleet)",
    )
    p.add_argument(
        "--duration",
        default=None,
        metavar="S",
        help="stop after S seconds of stream: the twin publishes S s of simulated time (at "
        "real time) and exits, then the others are stopped (the recorder last, so that it holds "
        "all of it); default: run until Ctrl-C / SIGTERM",
    )
    p.add_argument(
        "--block-s", metavar="S", help="waveform block length of the twin (default 0.05 s)"
    )
    p.add_argument(
        "--exact-substeps",
        action="store_true",
        help="twin: time step for the starting configuration only (cheaper; "
        "see `rotor-twin twin --help`)",
    )
    p.add_argument("--no-monitor", action="store_true", help="start the twin only")
    p.add_argument(
        "--restart",
        action="store_true",
        help="restart a child that dies (default: stop all, exit 1)",
    )
    p.add_argument("--log-dir", metavar="DIR", help="also write each child's log to DIR/<name>.log")
    p.add_argument(
        "--fleet",
        type=int,
        default=None,
        metavar="N",
        help="N rigs: N twins and N monitors (and recorders with --record: one bag per rig in "
        "DIR/<rig>) in the namespaces /fleet1 .. /fleetN (or <NS>1 .. <NS>N with --namespace NS); "
        "the rigs start one after another, each once the one before streams (~4 s a rig)",
    )
    rec = p.add_argument_group("recorder (rotor-twin record)")
    rec.add_argument(
        "--record",
        nargs="?",
        const="",
        default=None,
        metavar="DIR",
        help="also record the topics (rotor-twin record) into DIR "
        "(default recordings/rotor_twin_YYYY_MM_DD-HH_MM_SS)",
    )
    rec.add_argument(
        "--record-compression",
        choices=("zstd", "lz4", "none"),
        default="zstd",
        help="chunk compression of --record (default zstd)",
    )
    view = p.add_argument_group("viewer bridge (rotor-twin view)")
    view.add_argument(
        "--view",
        nargs="?",
        const="auto",
        choices=("auto", "spawn", "serve", "save"),
        default=None,
        metavar="MODE",
        help="also start the rerun viewer bridge (`rotor-twin view`); MODE: spawn (a local "
        "viewer), serve (the web viewer on 127.0.0.1, prints the URL), save (only --view-save, "
        "default recordings/viewer.rrd), auto (default: spawn if there is a display, else serve)",
    )
    view.add_argument(
        "--view-save",
        metavar="FILE.rrd",
        default=None,
        help="with --view: also write the rerun recording to FILE.rrd",
    )


def prepare(args: argparse.Namespace) -> None:
    """Validate the arguments in this process (fail fast, exit 2) and fill defaults."""
    from rotor_twin.cli._common import params_from_args, positive_seconds
    from rotor_twin.contract import normalize_namespace
    from rotor_twin.errors import InputError

    params_from_args(args)  # a bad --preset / --set fails here, not in a child
    fleet = getattr(args, "fleet", None)
    if fleet is not None:
        if not 1 <= fleet <= 64:
            raise InputError(f"--fleet = {fleet}: allowed: an integer 1..64 (rigs)")
        if getattr(args, "view", None) is not None or getattr(args, "view_save", None):
            raise InputError("--view with --fleet: start `rotor-twin view --namespace /fleetK`")
        args.fleet_prefix = None if args.namespace is None else normalize_namespace(args.namespace)
    args.namespace = normalize_namespace(args.namespace)
    if getattr(args, "block_s", None) is not None:
        from rotor_twin.contract import TWIN_PARAMS

        next(p for p in TWIN_PARAMS if p.key == "block_s").coerce(args.block_s)
    if args.duration is not None:
        positive_seconds("--duration", args.duration)


def _ros_tokens(ros_args: list[str]) -> list[tuple[str, str | None]]:
    """``[(flag, value)]`` of a ROS argument list (rclpy parses the values in the children)."""
    from rotor_twin.errors import InputError

    out: list[tuple[str, str | None]] = []
    it = iter(ros_args)
    for a in it:
        flag = _ROS_VALUE_FLAGS.get(a)
        if flag is None:
            out.append((a, None))
            continue
        v = next(it, None)
        if v is None:
            raise InputError(f"--ros-args {' '.join(ros_args)}: {a} needs a value")
        out.append((flag, v))
    return out


def route_ros_args(ros_args: list[str]) -> tuple[str | None, dict[str, list[str]]]:
    """``(namespace or None, {child ros_node: [ROS arguments]})`` for ``up``'s children.

    ``-r __ns:=NS`` is taken out and returned (``up`` gives every child ``--namespace NS``, the
    recorder included); a bare ``-r __node:=`` is refused (it would give every child one name;
    ``-r twin:__node:=twin_b`` is fine); ``-p NAME:=VALUE`` goes to the node(s) that have
    ``NAME`` (rclpy's own parameters, use_sim_time, to all); everything else to all."""
    from rotor_twin.contract import MONITOR_PARAMS, TWIN_PARAMS
    from rotor_twin.errors import InputError
    from rotor_twin.physics.params import SPECS
    from rotor_twin.ros.runtime import ROS_OWN_PARAMETERS

    twin_keys = set(SPECS) | {p.key for p in TWIN_PARAMS}
    monitor_keys = {p.key for p in MONITOR_PARAMS}
    nodes = ("twin", "monitor", "viewer", "recorder")
    out: dict[str, list[str]] = {n: [] for n in nodes}
    ns = None
    for flag, v in _ros_tokens(list(ros_args)):
        to = nodes
        if flag == "-r" and v is not None and v.startswith("__ns:="):
            ns = v.split(":=", 1)[1]
            continue
        if flag == "-r" and v is not None and v.startswith("__node:="):
            raise InputError(
                f"--ros-args -r {v}: would give every child of `up` the same name; "
                "prefix it with the node, e.g. -r twin:__node:=twin_b"
            )
        if flag == "-p" and v is not None:
            name = v.split(":=", 1)[0]
            if name in ROS_OWN_PARAMETERS:
                to = nodes
            else:
                to = tuple(
                    n
                    for n, keys in (("twin", twin_keys), ("monitor", monitor_keys))
                    if name in keys
                )
                if not to:
                    raise InputError(
                        f"--ros-args -p {v}: {name!r} is a parameter of neither the twin nor "
                        "the monitor (`rotor-twin params` lists the twin's; msgs_docs/"
                        "parameters.md both)"
                    )
        for n in to:
            out[n] += [flag] if v is None else [flag, v]
    return ns, out


def _ros_capable() -> dict[str, bool]:
    """Which children's commands take ``--ros-args`` (their ``ROS_ARGS`` flag)."""
    import importlib

    mods = {"twin": "twin", "monitor": "monitor", "viewer": "view", "recorder": "record"}
    return {
        n: bool(getattr(importlib.import_module(f"rotor_twin.cli.{m}"), "ROS_ARGS", False))
        for n, m in mods.items()
    }


def child_ros_args(args: argparse.Namespace):  # noqa: ANN201 (a callable for launch_entries)
    """Route ``args.ros_args`` (sets ``args.namespace`` from ``-r __ns:=``); returns the
    ``extra`` callable of :func:`rotor_twin.ros.launcher.launch_entries`, or None."""
    from rotor_twin.contract import normalize_namespace
    from rotor_twin.errors import InputError

    ros_args = list(getattr(args, "ros_args", None) or [])
    if not ros_args:
        return None
    ns, routed = route_ros_args(ros_args)
    if ns is not None:
        if getattr(args, "fleet", None):
            raise InputError(
                f"--ros-args -r __ns:={ns} with --fleet: give the prefix with --namespace"
            )
        args.namespace = normalize_namespace(ns)
    capable = _ros_capable()
    for n, extra in routed.items():
        if extra and not capable[n]:
            routed[n] = []  # e.g. a recorder without --ros-args: it gets --namespace only

    def extra(spec, _a: argparse.Namespace) -> list[str]:  # noqa: ANN001
        got = routed.get(spec.ros_node) or []
        return ["--ros-args", *got] if got else []

    return extra


def warm_simulator_if_cold() -> None:
    """On a first run (numba's cache empty or stale) compile the simulator here, once, with
    the line that says so, before the children start (they then load the cache instead of
    compiling at the same time); on a warm cache do nothing, so the children start at once."""
    import sys

    from rotor_twin.physics import warmup
    from rotor_twin.physics._warmup import expected_compile_s

    if expected_compile_s() is not None:
        warmup(lambda line: print(line, file=sys.stderr, flush=True))


def run(args: argparse.Namespace) -> int:
    import signal
    import sys

    from rotor_twin.ros.launcher import Launcher, launch_entries

    extra = child_ros_args(args)
    prepare(args)
    warm_simulator_if_cold()
    la = Launcher(launch_entries(args, extra), restart=args.restart, log_dir=args.log_dir)
    old = {s: signal.signal(s, la.request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        la.start()
        rc = la.watch()
    finally:
        la.stop()
        for s, h in old.items():
            signal.signal(s, h)
    if la.failed:
        name, code = la.failed
        reason = la.error_of(name)
        if code == 2 and reason:  # a bad value or argument the child refused: say it, exit 2
            print(f"rotor-twin: error: {name}: {reason}", file=sys.stderr)
            return 2
        print(f"rotor-twin up: child {name!r} died (exit code {code})", file=sys.stderr)
        return 1
    return rc
