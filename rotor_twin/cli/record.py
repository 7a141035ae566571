"""rotor-twin record: record the twin's and monitor's topics into a rosbag2 bag (MCAP)."""

from __future__ import annotations

HELP = (
    "record the twin's and monitor's topics (and /diagnostics) into a rosbag2 bag directory (MCAP)"
)
#: accepts ``--ros-args ...`` (remapping: -r __ns:=, -r __node:=, topic remaps)
ROS_ARGS = True
EPILOG = (
    "ROS arguments: append `--ros-args ...` as for any ROS 2 node: `-r __ns:=/rig2` records "
    "the /rig2 topics (it replaces --namespace), `-r __node:=NAME` renames the recorder node "
    "(and its status), `-r FROM:=TO` records topic TO under its own name."
)


def add_arguments(p):
    sel = p.add_mutually_exclusive_group()
    sel.add_argument(
        "--topics",
        nargs="+",
        metavar="TOPIC",
        help="record exactly these topics (relative names are in --namespace); default: the "
        "namespace's topics, /diagnostics and /parameter_events",
    )
    sel.add_argument(
        "--all", action="store_true", dest="all_topics", help="record every visible topic"
    )
    p.add_argument("--exclude", metavar="REGEX", help="do not record topics matching REGEX")
    p.add_argument(
        "--out",
        "-o",
        metavar="DIR",
        help="bag directory to create (default recordings/rotor_twin_YYYY_MM_DD-HH_MM_SS)",
    )
    p.add_argument(
        "--split-size", metavar="MB", help="start a new .mcap file every MB megabytes (10^6 bytes)"
    )
    p.add_argument(
        "--split-duration", metavar="S", help="start a new .mcap file every S seconds of data"
    )
    p.add_argument(
        "--compression",
        choices=("zstd", "lz4", "none"),
        default="zstd",
        help="MCAP chunk compression (default zstd)",
    )
    p.add_argument("--namespace", metavar="NS", help="namespace of the twin (default /rotor_twin)")
    p.add_argument(
        "--duration", metavar="S", help="stop after S seconds (default: until Ctrl-C / SIGTERM)"
    )
    p.add_argument(
        "--max-queue-mb",
        metavar="MB",
        default="512",
        help="messages waiting for the disk beyond this are dropped and counted (default 512)",
    )
    p.add_argument(
        "--no-status",
        action="store_true",
        help="do not publish the recorder status on /diagnostics",
    )
    p.add_argument(
        "--json", action="store_true", help="print the final report as one JSON object on stdout"
    )


def _positive(name: str, value: str) -> float:
    from rotor_twin.cli._common import number

    return number(name, value, 0.0, lo_open=True)


def default_out() -> str:
    import time

    return time.strftime("recordings/rotor_twin_%Y_%m_%d-%H_%M_%S")


def options(args) -> dict:
    """Validated options (InputError / ParameterError on bad values)."""
    from rotor_twin.contract import normalize_namespace
    from rotor_twin.ros.recorder import resolve_topic
    from rotor_twin.errors import InputError

    ns = normalize_namespace(args.namespace)
    topics = None
    if args.topics:
        try:
            for t in args.topics:
                resolve_topic(t, ns)
        except ValueError as err:
            raise InputError(str(err)) from None
        topics = list(args.topics)  # relative names: in the namespace after -r __ns:=
    if args.exclude:
        import re

        try:
            re.compile(args.exclude)
        except re.error as err:
            raise InputError(
                f"--exclude = {args.exclude!r}: not a regular expression ({err})"
            ) from None
    return {
        "namespace": ns,
        "topics": topics,
        "all_topics": bool(args.all_topics),
        "exclude": args.exclude,
        "out": args.out or default_out(),
        "split_size": None
        if args.split_size is None
        else int(_positive("--split-size", args.split_size) * 1e6),
        "split_duration_ns": None
        if args.split_duration is None
        else int(_positive("--split-duration", args.split_duration) * 1e9),
        "compression": args.compression,
        "duration": None if args.duration is None else _positive("--duration", args.duration),
        "max_queue_bytes": int(_positive("--max-queue-mb", args.max_queue_mb) * 2**20),
        "publish_status": not args.no_status,
    }


def summary_line(rep: dict) -> str:
    mb = rep["bytes"] / 1e6
    s = (
        f"rotor-twin record: {rep['bag']}: {rep['written']} messages on "
        f"{sum(1 for t in rep['topics'].values() if t['recorded'])} topics, {mb:.1f} MB in "
        f"{rep['duration_s']:.1f} s; "
        f"received {rep['received']}, written {rep['written']}, dropped {rep['dropped']}, "
        f"lost in transport {rep['transport_gaps']}"
    )
    if rep.get("failed"):
        s += f"; FAILED: {rep['failed']} ({rep['pending']} received messages not written)"
    return s


def _on_sigterm(callback):
    """SIGINT and SIGTERM -> ``callback()`` (a clean stop).

    Installed explicitly: rclpy handles only SIGINT, and a process started in the background
    by a non-interactive shell inherits SIGINT *ignored*.
    """
    import signal

    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda _signum, _frame: callback())
    except ValueError:  # not in the main thread
        pass
    try:  # `kill -USR1 PID` prints every thread's stack (a stuck process)
        import faulthandler

        faulthandler.register(signal.SIGUSR1, all_threads=True)
    except (AttributeError, ValueError, RuntimeError):
        pass


def run(args) -> int:
    import json
    import sys

    opts = options(args)

    from rclpy.executors import SingleThreadedExecutor

    from rotor_twin.bag.writer import BagWriter
    from rotor_twin.ros.recorder import Recorder
    from rotor_twin.ros.runtime import init_context, shutdown, spin_until

    # bad --ros-args are refused (exit 2) before the bag directory is created
    ctx = init_context(ros_args=getattr(args, "ros_args", None) or [])
    try:
        bag = BagWriter(
            opts["out"],
            compression=opts["compression"],
            split_size=opts["split_size"],
            split_duration_ns=opts["split_duration_ns"],
        )  # InputError: exit 2
    except BaseException:
        shutdown(ctx)
        raise
    rec = None
    try:
        rec = Recorder(
            bag,
            context=ctx,
            namespace=opts["namespace"],
            topics=opts["topics"],
            all_topics=opts["all_topics"],
            exclude=opts["exclude"],
            max_queue_bytes=opts["max_queue_bytes"],
            publish_status=opts["publish_status"],
        )
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(rec.node)
        rec.start()
        _on_sigterm(lambda: setattr(rec, "stop_requested", True))
        print(
            f"rotor-twin record: recording to {bag.path} (compression {opts['compression']}); "
            "Ctrl-C to stop",
            file=sys.stderr,
            flush=True,
        )
        spin_until(ex, ctx, opts["duration"], stop=lambda: rec.stop_requested)
    finally:
        rep = rec.stop() if rec is not None else None
        if rec is not None:
            rec.destroy()
        else:
            bag.close()
        shutdown(ctx)
    if args.json:
        print(json.dumps(rep))
    print(summary_line(rep), file=sys.stderr)
    for name, t in rep["topics"].items():
        if t["dropped"] or t["transport_gaps"]:
            print(
                f"rotor-twin record:   {name}: dropped {t['dropped']}, lost in transport "
                f"{t['transport_gaps']}",
                file=sys.stderr,
            )
    if rep.get("never_received"):
        print(
            f"rotor-twin record: no message on {', '.join(rep['never_received'])}", file=sys.stderr
        )
    if rep.get("failed"):
        print(f"rotor-twin: error: recording stopped: {rep['failed']}", file=sys.stderr)
        return 1
    return 0
