"""rotor-twin monitor: run the monitor node (fault detection on the twin's waveforms)."""

from __future__ import annotations

import argparse

HELP = "run the monitor node: bearing-fault, rub and severity alarms from the waveform topics"
#: accepts ``--ros-args ...`` (remapping, -p, --params-file, --log-level, use_sim_time)
ROS_ARGS = True
EPILOG = (
    "ROS arguments: append `--ros-args ...` as for any ROS 2 node, e.g. "
    "`--ros-args -r __ns:=/rig2 -p window_s:=2.0 --params-file rig.yaml`; -p and params-file "
    "values of the monitor's parameters are validated like the options; with "
    "`-p use_sim_time:=true` the node follows /clock (e.g. `rotor-twin replay --clock`)."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from rotor_twin.cli._common import add_node_arguments

    add_node_arguments(
        p,
        "stop after analysing S seconds of stream (stream time, not wall time; "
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


def apply_overrides(node_params: dict, overrides: dict) -> dict:
    """``node_params`` with the ``--ros-args`` values (``-p``, params files) of the monitor's
    parameters, each validated (ParameterError naming it, the value and what is allowed)."""
    from rotor_twin.errors import ParameterError
    from rotor_twin.ros.monitor_node import MONITOR_PARAM

    out = dict(node_params)
    for key, value in overrides.items():
        spec = MONITOR_PARAM.get(key)
        if spec is None:
            raise ParameterError(
                key, value, "unknown monitor parameter; allowed: " + ", ".join(MONITOR_PARAM)
            )
        if key == "namespace":
            raise ParameterError(
                key, value, "read-only: set the namespace with --namespace or -r __ns:=NS"
            )
        if isinstance(value, bool) and spec.kind is not bool:
            raise ParameterError(key, value, f"{spec.allowed()} (a ROS bool was given)")
        out[key] = spec.coerce(value)
    return out


def run(args: argparse.Namespace) -> int:
    from rotor_twin.cli._common import positive_seconds
    from rotor_twin.contract import MONITOR_NODE, normalize_namespace
    from rotor_twin.errors import InputError

    ns = normalize_namespace(args.namespace)
    duration = None if args.duration is None else positive_seconds("--duration", args.duration)
    node_params = node_params_from_args(args)

    from rotor_twin.ros.monitor_node import MonitorNode
    from rotor_twin.ros.runtime import parameter_overrides, run_node

    mon: MonitorNode | None = None

    def make(ctx: object) -> MonitorNode:
        nonlocal mon
        ov = parameter_overrides(ctx, MONITOR_NODE, ns)
        mon = MonitorNode(ns, apply_overrides(node_params, ov.node_values()), context=ctx)
        return mon

    def started(m: MonitorNode) -> None:
        m.node.get_logger().info(f"monitor listening on {m.ns}/<sensor>/waveform")

    def done() -> bool:
        return mon is not None and (
            mon.conflict is not None or (duration is not None and mon.stream_seconds() >= duration)
        )

    run_node(make, ros_args=getattr(args, "ros_args", []), stop=done, on_start=started)
    if mon is not None and mon.conflict is not None:
        raise InputError(mon.conflict)
    return 0
