"""rotor-twin up: the twin and the monitor as separate processes (a small launcher)."""

from __future__ import annotations

HELP = (
    "start the twin and the monitor (separate processes), forward their logs, stop them on Ctrl-C"
)


def add_arguments(p):
    from rotor_twin.cli._common import add_param_arguments
    from rotor_twin.cli.twin import add_ros_arguments
    from rotor_twin.ros.launcher import children

    add_param_arguments(p)
    add_ros_arguments(p)
    p.add_argument(
        "--block-s", metavar="S", help="waveform block length of the twin (default 0.05 s)"
    )
    p.add_argument(
        "--exact-substeps",
        action="store_true",
        help="twin: time step for the starting configuration only (cheaper; see `rotor-twin twin --help`)",
    )
    p.add_argument(
        "--restart",
        action="store_true",
        help="restart a child that dies (default: stop all, exit 1)",
    )
    p.add_argument("--log-dir", metavar="DIR", help="also write each child's log to DIR/<name>.log")
    for c in children():
        if c.add_arguments is not None:
            c.add_arguments(p)


def prepare(args):
    """Validate the arguments in this process (fail fast, exit 2) and fill defaults."""
    from rotor_twin.cli._common import params_from_args, positive_seconds
    from rotor_twin.contract import normalize_namespace

    params_from_args(args)  # a bad --preset / --set fails here, not in a child
    args.namespace = normalize_namespace(args.namespace)
    if getattr(args, "block_s", None) is not None:
        from rotor_twin.ros.twin_node import TWIN_PARAM

        TWIN_PARAM["block_s"].coerce(args.block_s)
    return None if args.duration is None else positive_seconds("--duration", args.duration)


def run(args) -> int:
    import signal

    from rotor_twin.ros.launcher import Launcher, children

    duration = prepare(args)
    kids = [c.launch_entry(args) for c in children() if c.enabled(args)]
    la = Launcher(kids, restart=args.restart, log_dir=args.log_dir)
    old = {s: signal.signal(s, la.request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        la.start()
        rc = la.watch(duration)
    finally:
        la.stop()
        for s, h in old.items():
            signal.signal(s, h)
    if la.failed:
        name, code = la.failed
        import sys

        print(f"rotor-twin up: child {name!r} died (exit code {code})", file=sys.stderr)
        return 1
    return rc
