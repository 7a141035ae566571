"""rotor-twin monitor: run the monitor node (fault detection on the twin's waveforms)."""

from __future__ import annotations

import argparse

HELP = "run the monitor node: bearing-fault, rub and severity alarms from the waveform topics"


def add_arguments(p: argparse.ArgumentParser) -> None:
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
        help="stop after analysing S seconds of stream (stream time, not wall time; "
        "default: run until Ctrl-C / SIGTERM)",
    )
    p.add_argument(
        "--bearing",
        metavar="NAME",
        help="bearing for the fault frequencies: 'twin' (ask the twin, default) or a catalog name",
    )
    p.add_argument("--axis", choices=("x", "y"), help="acceleration axis analysed (default y)")
    p.add_argument("--window-s", metavar="S", help="analysis window (default 4 s)")
    p.add_argument("--update-s", metavar="S", help="evaluation period (default 0.5 s)")
    p.add_argument("--persistence", metavar="N", help="windows to raise an alarm (default 3)")


def node_params_from_args(args: argparse.Namespace) -> dict:
    from rotor_twin.ros.monitor_node import MONITOR_PARAM

    out = {}
    for key in ("bearing", "axis", "window_s", "update_s", "persistence"):
        v = getattr(args, key, None)
        if v is not None:
            out[key] = MONITOR_PARAM[key].coerce(v)
    return out


def run(args: argparse.Namespace) -> int:
    from rotor_twin.cli._common import positive_seconds
    from rotor_twin.contract import normalize_namespace
    from rotor_twin.errors import InputError

    ns = normalize_namespace(args.namespace)
    duration = None if args.duration is None else positive_seconds("--duration", args.duration)
    node_params = node_params_from_args(args)

    from rotor_twin.ros.monitor_node import MonitorNode
    from rotor_twin.ros.runtime import init_context, make_executor, shutdown, spin_until

    ctx = init_context(node_process=True)
    mon = None
    try:
        mon = MonitorNode(ns, node_params, context=ctx)
        ex = make_executor(ctx)
        ex.add_node(mon.node)
        mon.node.get_logger().info(f"monitor listening on {mon.ns}/<sensor>/waveform")

        def done() -> bool:
            return mon.conflict is not None or (
                duration is not None and mon.stream_seconds() >= duration
            )

        spin_until(ex, ctx, None, stop=done)
        if mon.conflict is not None:
            raise InputError(mon.conflict)
    finally:
        if mon is not None:
            mon.destroy()
        shutdown(ctx)
    return 0
