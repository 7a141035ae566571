"""rotor-twin monitor: run the monitor node (fault detection on the twin's waveforms)."""

from __future__ import annotations

HELP = "run the monitor node: bearing-fault, rub and severity alarms from the waveform topics"


def add_arguments(p):
    from rotor_twin.cli.twin import add_ros_arguments

    add_ros_arguments(p)
    p.add_argument(
        "--bearing",
        metavar="NAME",
        help="bearing for the fault frequencies: 'twin' (ask the twin, default) or a catalog name",
    )
    p.add_argument("--axis", choices=("x", "y"), help="acceleration axis analysed (default y)")
    p.add_argument("--window-s", metavar="S", help="analysis window (default 4 s)")
    p.add_argument("--update-s", metavar="S", help="evaluation period (default 0.5 s)")
    p.add_argument("--persistence", metavar="N", help="windows to raise an alarm (default 3)")


def node_params_from_args(args) -> dict:
    from rotor_twin.ros.monitor_node import MONITOR_PARAM

    out = {}
    for key in ("bearing", "axis", "window_s", "update_s", "persistence"):
        v = getattr(args, key, None)
        if v is not None:
            out[key] = MONITOR_PARAM[key].coerce(v)
    return out


def run(args) -> int:
    from rotor_twin.cli.twin import duration_from_args
    from rotor_twin.contract import normalize_namespace

    ns = normalize_namespace(args.namespace)
    duration = duration_from_args(args)
    node_params = node_params_from_args(args)

    from rotor_twin.ros.monitor_node import MonitorNode
    from rotor_twin.ros.runtime import init_context, make_executor, shutdown, spin_until

    ctx = init_context(node_process=True)
    mon = None
    try:
        mon = MonitorNode(ns, node_params, context=ctx)
        ex = make_executor(ctx)
        ex.add_node(mon.node)
        mon.node.get_logger().info(f"monitor listening on {ns}/<sensor>/waveform")
        spin_until(ex, ctx, duration)
    finally:
        if mon is not None:
            try:
                mon.destroy()
            except Exception:
                pass
        shutdown(ctx)
    return 0
