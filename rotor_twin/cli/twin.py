"""rotor-twin twin: run the twin node (real-time simulator publishing the ROS topics)."""

from __future__ import annotations

HELP = (
    "run the twin node: the simulator in real time, publishing waveforms, IMU, joint states, "
    "diagnostics"
)
#: accepts ``--ros-args ...`` (remapping, -p, --params-file, --log-level, use_sim_time)
ROS_ARGS = True
EPILOG = (
    "ROS arguments: append `--ros-args ...` as for any ROS 2 node, e.g. "
    "`--ros-args -r __ns:=/rig2 -p speed_hz:=40.0 --params-file rig.yaml --log-level debug`; "
    "-p and params-file values (model keys such as rub.enabled, node parameters such as "
    "block_s) are validated like --set."
)


def add_arguments(p):
    from rotor_twin.cli._common import add_node_arguments, add_param_arguments

    add_param_arguments(p)
    add_node_arguments(p, TWIN_DURATION_HELP)
    p.add_argument("--block-s", metavar="S", help="waveform block length (default 0.05 s)")
    p.add_argument("--imu-rate-hz", metavar="HZ", help="IMU rate (default 250 Hz)")
    p.add_argument("--joint-rate-hz", metavar="HZ", help="joint-state rate (default 100 Hz)")
    p.add_argument(
        "--start-subscribers",
        metavar="N",
        help="before the first block, wait (at most 30 s) until N subscriptions are matched on "
        "every waveform topic (default 0: only those discovery already knows of)",
    )
    p.add_argument(
        "--exact-substeps",
        action="store_true",
        help="auto time step for the starting configuration only (cheaper; enabling rub live "
        "is then less accurate)",
    )


TWIN_DURATION_HELP = (
    "stop after S seconds of stream: the twin publishes S s of simulated time (at real time: "
    "S * fs samples per sensor, contiguous), then stops with its final status; a stream stopped "
    "by a runaway ends after S s of wall time (default: run until Ctrl-C / SIGTERM)"
)


def duration_from_args(args):
    from rotor_twin.cli._common import positive_seconds

    return None if args.duration is None else positive_seconds("--duration", args.duration)


def node_params_from_args(args) -> dict:
    from rotor_twin.twin.params import TWIN_PARAM

    out = {}
    for key, opt in (
        ("block_s", "block_s"),
        ("imu_rate_hz", "imu_rate_hz"),
        ("joint_rate_hz", "joint_rate_hz"),
        ("start_subscribers", "start_subscribers"),
    ):
        v = getattr(args, opt, None)
        if v is not None:
            out[key] = TWIN_PARAM[key].coerce(v)
    if getattr(args, "exact_substeps", False):
        out["rub_ready_substeps"] = False
    return out


def apply_overrides(params, node_params: dict, overrides: dict):
    """``(params, node_params)`` with the ``--ros-args`` parameter values applied, validated
    as a live change would be (ParameterError naming the parameter, the value and what is
    allowed)."""
    from rotor_twin.contract import TWIN_PARAMS
    from rotor_twin.twin.params import validate_changes

    if not overrides:
        return params, node_params
    node = {p.key: p.default for p in TWIN_PARAMS}
    node.update(node_params)
    new, _model_changes, node_changes = validate_changes(params, node, overrides, at_start=True)
    return new, {**node_params, **node_changes}


def run(args) -> int:
    import sys
    import time

    from rotor_twin.cli._common import params_from_args
    from rotor_twin.contract import TWIN_NODE, TWIN_READY_LOG, normalize_namespace
    from rotor_twin.errors import InputError

    params = params_from_args(args)
    ns = normalize_namespace(args.namespace)
    duration = duration_from_args(args)
    node_params = node_params_from_args(args)

    from rotor_twin.ros.runtime import parameter_overrides, run_node

    box: list = []

    def warmup() -> None:  # every kernel variant, before the first block (no stall at a fault)
        from rotor_twin.physics import warmup as physics_warmup

        physics_warmup(lambda line: print(line, file=sys.stderr, flush=True))

    def make(ctx):
        nonlocal params, node_params
        ov = parameter_overrides(ctx, TWIN_NODE, ns)  # (run_node holds the participant)
        params, node_params = apply_overrides(params, node_params, ov.node_values())
        from rotor_twin.ros.twin_node import TwinNode  # (numba: while discovery runs)

        box.append(
            TwinNode(params, ns, node_params, context=ctx, duration_s=duration, warmup=warmup)
        )
        return box[0]

    t_start: list[float] = []

    def started(twin) -> None:
        t_start.append(time.monotonic())
        twin.get_logger().info(
            f"{TWIN_READY_LOG}{twin.ns}: fs {params['sim.fs_hz']:g} Hz, "
            f"block {twin.block_s:g} s, {twin.engine.substeps} RK4 steps per sample"
            + ("" if duration is None else f", stopping after {duration:g} s of stream")
        )

    def done() -> bool:
        if not box:
            return False
        twin = box[0]
        if twin.finished or twin.conflict is not None:
            return True
        # a stream stopped by a runaway (waiting for a reset) ends after S s of wall time
        return (
            duration is not None
            and twin.state == "runaway"
            and time.monotonic() - t_start[0] >= duration
        )

    run_node(make, ros_args=args.ros_args, stop=done, on_start=started)
    if box and box[0].conflict is not None:
        raise InputError(box[0].conflict)
    return 0
