"""rotor-twin twin: run the twin node (real-time simulator publishing the ROS topics)."""

from __future__ import annotations

HELP = "run the twin node: the simulator in real time, publishing waveforms, IMU, joint states, diagnostics"


def add_arguments(p):
    from rotor_twin.cli._common import add_param_arguments

    add_param_arguments(p)
    add_ros_arguments(p)
    p.add_argument("--block-s", metavar="S", help="waveform block length (default 0.05 s)")
    p.add_argument("--imu-rate-hz", metavar="HZ", help="IMU rate (default 250 Hz)")
    p.add_argument("--joint-rate-hz", metavar="HZ", help="joint-state rate (default 100 Hz)")
    p.add_argument(
        "--exact-substeps",
        action="store_true",
        help="auto time step for the starting configuration only (cheaper; enabling rub live is then less accurate)",
    )


def add_ros_arguments(p):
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
        help="stop after S seconds (default: run until Ctrl-C / SIGTERM)",
    )


def duration_from_args(args):
    from rotor_twin.cli._common import positive_seconds

    return None if args.duration is None else positive_seconds("--duration", args.duration)


def node_params_from_args(args) -> dict:
    from rotor_twin.ros.twin_node import TWIN_PARAM

    out = {}
    for key, opt in (
        ("block_s", "block_s"),
        ("imu_rate_hz", "imu_rate_hz"),
        ("joint_rate_hz", "joint_rate_hz"),
    ):
        v = getattr(args, opt, None)
        if v is not None:
            out[key] = TWIN_PARAM[key].coerce(v)
    if getattr(args, "exact_substeps", False):
        out["rub_ready_substeps"] = False
    return out


def run(args) -> int:
    from rotor_twin.cli._common import params_from_args
    from rotor_twin.contract import normalize_namespace

    params = params_from_args(args)
    ns = normalize_namespace(args.namespace)
    duration = duration_from_args(args)
    node_params = node_params_from_args(args)

    from rotor_twin.ros.runtime import init_context, make_executor, shutdown, spin_until
    from rotor_twin.ros.twin_node import TwinNode

    ctx = init_context(node_process=True)
    twin = None
    try:
        twin = TwinNode(params, ns, node_params, context=ctx)
        ex = make_executor(ctx)
        ex.add_node(twin.node)
        twin.start()
        twin.node.get_logger().info(
            f"twin running in {ns}: fs {params['sim.fs_hz']:g} Hz, block {twin._node_vals['block_s']:g} s, "
            f"{twin._rotor.substeps} RK4 steps per sample"
        )
        spin_until(ex, ctx, duration)
    finally:
        if twin is not None:
            twin.stop()
            try:
                twin.node.destroy_node()
            except Exception:
                pass
        shutdown(ctx)
    return 0
