"""rotor-twin replay: republish a bag with its recorded timing."""

from __future__ import annotations

HELP = (
    "replay a bag: republish the recorded messages (raw bytes) with the recorded timing "
    "scaled by --rate"
)
#: accepts ``--ros-args ...`` (topic remaps -r FROM:=TO, -r __node:=, --log-level)
ROS_ARGS = True
EPILOG = (
    "ROS arguments: append `--ros-args ...` as for any ROS 2 node, e.g. "
    "`--ros-args -r /rotor_twin/disk/waveform:=/replayed/disk/waveform` (the same as --remap); "
    "recorded names are absolute, so -r __ns:= does not move them (use --remap or topic remaps)."
)


def add_arguments(p):
    p.add_argument("bag", metavar="BAG", help="bag directory or .mcap file")
    p.add_argument(
        "--rate",
        default="1",
        metavar="R",
        help="playback speed factor (default 1; 4 = four times faster)",
    )
    p.add_argument("--loop", action="store_true", help="start over at the end (until Ctrl-C)")
    p.add_argument(
        "--topics",
        nargs="+",
        metavar="TOPIC",
        help="replay only these recorded topics (default: all but /rosout and /parameter_events)",
    )
    p.add_argument("--start", default="0", metavar="S", help="skip the first S seconds of the bag")
    p.add_argument(
        "--remap",
        action="append",
        default=[],
        metavar="OLD:=NEW",
        help="publish recorded topic OLD as NEW (repeatable)",
    )
    p.add_argument(
        "--wait",
        default="5",
        metavar="S",
        help="wait up to S s for subscribers before starting (default 5; 0: start at once)",
    )
    p.add_argument(
        "--delay",
        default="0.5",
        metavar="S",
        help="after the subscribers matched, wait S s more before the first message (discovery "
        "completes on the subscribers' side too; default 0.5)",
    )
    p.add_argument(
        "--wait-for",
        nargs="+",
        metavar="TOPIC",
        help="topics (recorded names) that must have a subscriber before starting "
        "(default: all replayed)",
    )
    p.add_argument(
        "--depth",
        default="1000",
        metavar="N",
        help="publisher keep-last depth: how many messages per topic a slow reliable subscriber "
        "may lag "
        "before losing the oldest (default 1000)",
    )
    p.add_argument(
        "--no-realtime",
        action="store_true",
        help="do not publish from a real-time priority thread (SCHED_RR 1, used where permitted)",
    )
    p.add_argument(
        "--clock",
        nargs="?",
        const="100",
        default=None,
        metavar="HZ",
        help="also publish rosgraph_msgs/Clock on /clock at HZ (default 100 Hz): the bag's time, "
        "scaled by --rate, for nodes run with --ros-args -p use_sim_time:=true",
    )
    p.add_argument(
        "--json", action="store_true", help="print the report as one JSON object on stdout"
    )


def _number(name, value, lo=0.0, lo_open=False):
    from rotor_twin.cli._common import number

    return number(name, value, lo, lo_open)


def run(args) -> int:
    import json
    import sys
    import time

    from rotor_twin.bag.reader import BagReader
    from rotor_twin.errors import InputError
    from rotor_twin.ros.replay import parse_remap

    rate = _number("--rate", args.rate, 0.0, lo_open=True)
    start = _number("--start", args.start)
    wait = _number("--wait", args.wait)
    delay = _number("--delay", args.delay)
    depth = int(_number("--depth", args.depth, 1.0))
    clock_hz = None if args.clock is None else _number("--clock", args.clock, 0.0, lo_open=True)
    remap = parse_remap(args.remap)
    reader = BagReader(args.bag)  # InputError before any ROS set-up
    wait_for = None
    if args.wait_for:
        wait_for = ["/" + t.strip().strip("/") for t in args.wait_for]
        bad = [t for t in wait_for if t not in reader.topics]
        if bad:
            raise InputError(f"--wait-for {bad[0]!r}: not a topic of the bag")

    from rotor_twin.ros.replay import Replayer
    from rotor_twin.ros.runtime import init_context, shutdown

    ctx = init_context(ros_args=getattr(args, "ros_args", None) or [])
    from rclpy.node import Node

    node = None
    rep = None
    try:
        node = Node("rotor_twin_replay", context=ctx, start_parameter_services=False)
        player = Replayer(
            node,
            reader,
            topics=args.topics,
            remap=remap,
            rate=rate,
            start_s=start,
            loop=args.loop,
            depth=depth,
            realtime=not args.no_realtime,
            clock_hz=clock_hz,
        )
        from rotor_twin.cli.record import _on_sigterm

        _on_sigterm(player.stop)
        for n, why in player.skipped.items():
            print(f"rotor-twin replay: skipping {n}: {why}", file=sys.stderr)
        left = player.wait_for_subscribers(wait, wait_for, ok=ctx.ok)
        if left and wait > 0:
            print(
                f"rotor-twin replay: no subscriber after {wait:g} s on: {', '.join(left)}",
                file=sys.stderr,
            )
        end = time.monotonic() + delay
        while delay > 0 and time.monotonic() < end and ctx.ok() and not player.stopped:
            time.sleep(0.02)
        print(
            f"rotor-twin replay: {reader.path} at rate {rate:g}" + (" (loop)" if args.loop else ""),
            file=sys.stderr,
            flush=True,
        )
        try:
            rep = player.play(ok=ctx.ok)
        except KeyboardInterrupt:
            player.stop()
            rep = player.report()
        if ctx.ok():
            player.wait_acked(2.0)
    finally:
        if node is not None:
            from rclpy.exceptions import InvalidHandle

            try:
                node.destroy_node()
            except (InvalidHandle, RuntimeError) as err:  # already gone with the context
                print(f"rotor-twin replay: node not destroyed: {err!r}", file=sys.stderr)
        reader.close()
        shutdown(ctx)
    if args.json:
        print(json.dumps(rep))
    lt = rep["lateness"]
    print(
        f"rotor-twin replay: published {rep['messages']} messages on {len(rep['published'])} "
        "topics in "
        f"{rep['elapsed_s']:.2f} s"
        + (
            f"; lateness p50 {lt['p50_ms']:.2f} ms, p99 {lt['p99_ms']:.2f} ms, "
            f"max {lt['max_ms']:.2f} ms"
            if lt
            else ""
        ),
        file=sys.stderr,
    )
    return 0
