"""rotor-twin up: the twin, the monitor (and optionally the recorder and the viewer bridge)
as separate processes, started at once by a small launcher (rotor_twin.ros.launcher)."""

from __future__ import annotations

import argparse

HELP = (
    "start the twin and the monitor (separate processes), forward their logs, stop them on Ctrl-C"
)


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
        "DIR/<rig>) in the namespaces /fleet1 .. /fleetN (or <NS>1 .. <NS>N with --namespace NS)",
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


def run(args: argparse.Namespace) -> int:
    import signal
    import sys

    from rotor_twin.ros.launcher import Launcher, launch_entries

    prepare(args)
    la = Launcher(launch_entries(args), restart=args.restart, log_dir=args.log_dir)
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
        print(f"rotor-twin up: child {name!r} died (exit code {code})", file=sys.stderr)
        return 1
    return rc
