"""rotor-twin view: the rerun viewer -- live from the topics, or offline from a bag / run file."""

from __future__ import annotations

import sys

HELP = (
    "rerun viewer: bridge the live topics (or convert a bag / run file) to rerun: --spawn, "
    "--serve, --save FILE.rrd"
)
#: live: accepts ``--ros-args ...`` (remapping, --log-level, -p use_sim_time:=true)
ROS_ARGS = True
EPILOG = (
    "ROS arguments (live): append `--ros-args ...` as for any ROS 2 node, e.g. "
    "`--ros-args -r __ns:=/rig2` (the twin's namespace) or `-p use_sim_time:=true` (follow "
    "/clock of `rotor-twin replay --clock`)."
)


def add_arguments(p):
    from rotor_twin.cli._common import add_param_arguments

    p.add_argument(
        "source",
        nargs="?",
        metavar="BAG",
        help="offline: a recorded bag (directory or .mcap) or a `rotor-twin simulate` .npz run "
        "file; "
        "without it: live, from the topics of --namespace",
    )
    p.add_argument(
        "--namespace",
        default=None,
        metavar="NS",
        help="namespace of the twin (default /rotor_twin; offline: found from the bag's topics)",
    )
    out = p.add_argument_group("outputs (at least one; --save combines with either viewer)")
    out.add_argument(
        "--spawn", action="store_true", help="open a local rerun viewer (needs a display)"
    )
    out.add_argument(
        "--serve",
        action="store_true",
        help="serve the web viewer and its gRPC proxy on 127.0.0.1 and print the URL",
    )
    out.add_argument("--save", metavar="FILE.rrd", help="write the recording to FILE.rrd")
    out.add_argument(
        "--grpc-port",
        type=int,
        default=None,
        metavar="PORT",
        help="port of the viewer's gRPC proxy (default 9876; 0 = a free port)",
    )
    out.add_argument(
        "--web-port",
        type=int,
        default=None,
        metavar="PORT",
        help="--serve: port of the web viewer (default 9090; 0 = a free port)",
    )
    out.add_argument(
        "--memory-limit",
        default="25%",
        metavar="LIMIT",
        help="memory cap of the spawned viewer / the web server's buffer, e.g. 2GB or 25%% "
        "(default "
        "25%%); rerun drops the oldest data beyond it",
    )
    geo = p.add_argument_group(
        "geometry (stator circle, fault-frequency marks)",
        "default: the twin's ROS parameters (live), the parameters stored in the bag or run "
        "file (offline); --preset/--config replace them, --set changes them",
    )
    add_param_arguments(geo, default_preset=None)
    disp = p.add_argument_group("display")
    disp.add_argument(
        "--orbit-revs",
        type=float,
        default=5.0,
        metavar="N",
        help="revolutions shown in the orbit (default 5)",
    )
    disp.add_argument(
        "--axis",
        choices=("x", "y"),
        default="y",
        help="acceleration axis of the spectra (default y, like the monitor)",
    )
    disp.add_argument(
        "--envelope",
        choices=("auto", "topic", "compute"),
        default="auto",
        help="envelope spectra: the monitor's topic where it publishes one, else computed here "
        "(auto), "
        "only the topic, or always computed here",
    )
    disp.add_argument(
        "--waveform-stride",
        type=int,
        default=1,
        metavar="K",
        help="log every K-th acceleration sample (default 1: all)",
    )
    run = p.add_argument_group("run")
    run.add_argument(
        "--duration", default=None, metavar="S", help="live: stop after S seconds (default: Ctrl-C)"
    )
    run.add_argument(
        "--params-wait",
        type=float,
        default=5.0,
        metavar="S",
        help="live: hold the data back up to S s at start until the twin's parameters arrive "
        "(default 5)",
    )
    run.add_argument(
        "--stats-json",
        metavar="FILE",
        help="write what was received / logged (and the CPU used) as JSON",
    )
    run.add_argument("--quiet", action="store_true", help="print only errors")


def _settings(args) -> dict:
    from rotor_twin.errors import InputError

    if not (args.orbit_revs > 0):
        raise InputError(f"--orbit-revs = {args.orbit_revs!r}: allowed: a number > 0")
    if args.waveform_stride < 1:
        raise InputError(f"--waveform-stride = {args.waveform_stride!r}: allowed: an integer >= 1")
    return {
        "orbit_revs": float(args.orbit_revs),
        "spectrum_channel": "a" + args.axis,
        "envelope_source": args.envelope,
        "waveform_stride": int(args.waveform_stride),
    }


def _explicit_params(args):
    """Params from --preset/--config (+ --set), or None; --set alone is returned separately."""
    from rotor_twin.cli._common import params_from_args
    from rotor_twin.physics.params import parse_set

    sets = parse_set(args.overrides)
    if args.preset or args.config:
        return params_from_args(args), {}
    return None, sets


def _ports(args):
    from rotor_twin.errors import InputError

    for opt, v in (("--grpc-port", args.grpc_port), ("--web-port", args.web_port)):
        if v is not None and not (0 <= v <= 65535):
            raise InputError(f"{opt} = {v}: allowed: 0 (a free port) or 1..65535")


def _say(args, *lines):
    if not args.quiet:
        for ln in lines:
            print(f"rotor-twin view: {ln}", flush=True)


def _write_stats(path, stats):
    import json

    from rotor_twin.errors import InputError

    try:
        with open(path, "w") as fh:
            json.dump(stats, fh, indent=1, default=float)
    except OSError as err:
        raise InputError(f"--stats-json {path!r}: cannot write ({err.strerror})") from None


def run(args) -> int:
    from rotor_twin.errors import InputError
    from rotor_twin.contract import normalize_namespace

    settings = _settings(args)
    _ports(args)
    params, sets = _explicit_params(args)
    if not (args.save or args.spawn or args.serve):
        raise InputError(
            "choose an output: --save FILE.rrd, --spawn (local viewer) and/or --serve (web viewer)"
        )
    if args.spawn and args.serve:
        raise InputError("--spawn and --serve: choose one viewer (both combine with --save)")
    ns = None if args.namespace is None else normalize_namespace(args.namespace)
    if args.source is not None:
        if getattr(args, "ros_args", None):
            raise InputError(
                f"--ros-args {' '.join(args.ros_args)}: only for the live viewer (no BAG); "
                "offline, use --namespace"
            )
        return _offline(args, ns, params, sets, settings)
    return _live(args, ns or normalize_namespace(None), params, sets, settings)


def _open_sinks(args):
    from rotor_twin.viz.sinks import Sinks

    return Sinks.open(
        save=args.save,
        spawn=args.spawn,
        serve=args.serve,
        grpc_port=args.grpc_port,
        web_port=args.web_port,
        memory_limit=args.memory_limit,
    )


def _with_sets(params, sets):
    return params.with_updates(sets) if (params is not None and sets) else params


def _offline(args, ns, params, sets, settings) -> int:
    from pathlib import Path

    from rotor_twin.errors import InputError

    src = Path(args.source)
    if not src.exists():
        raise InputError(f"{args.source!r}: no such file or directory")
    is_run = src.is_file() and src.suffix.lower() == ".npz"
    if not is_run and not (src.is_dir() or src.suffix.lower() == ".mcap"):
        raise InputError(f"{args.source!r}: not a bag directory, .mcap file or .npz run file")
    if params is None and sets:
        params = _stored_params(src, is_run)
        if params is None:
            from rotor_twin.physics.params import Params

            params = Params()
        params = params.with_updates(sets)
    sinks = _open_sinks(args)
    try:
        _say(args, *sinks.describe())
        if is_run:
            from rotor_twin.viz.convert import run_to_rrd

            summary = run_to_rrd(src, args.save, params=params, sinks=sinks, settings=settings)
        else:
            from rotor_twin.viz.convert import bag_to_rrd

            summary = bag_to_rrd(
                src,
                args.save,
                params=params,
                namespace=ns,
                sinks=sinks,
                settings=settings,
                progress=None if args.quiet else (lambda m: _say(args, m)),
            )
        c = summary["counts"]
        n = sum(c.get(f"samples/{s}", 0) for s in ("disk", "bearing_left", "bearing_right"))
        _say(
            args,
            f"converted {summary['sim_s']:.2f} s of simulation ({n} samples, "
            f"{c.get('alarms', 0)} alarm lines) in {summary['wall_s']:.2f} s "
            f"({summary['speedup']:.1f}x real time); geometry: {summary['geometry']}",
        )
        if args.save:
            _say(args, f"open it with: rerun {args.save}")
        if args.stats_json:
            _write_stats(args.stats_json, summary)
        if sinks.url is not None:
            _say(args, f"serving {sinks.url} until Ctrl-C")
            try:
                import time

                while True:
                    time.sleep(1.0)
            except KeyboardInterrupt:
                pass
    finally:
        sinks.close()
    return 0


def _stored_params(src, is_run):
    import json

    import numpy as np

    from rotor_twin.physics.params import Params
    from rotor_twin.viz.convert import params_from_twin_values

    try:
        if is_run:
            z = np.load(src)
            return Params.from_json(str(z["params_json"])) if "params_json" in z.files else None
        from rotor_twin.bag import BagReader

        with BagReader(src) as r:
            raw = (r.info().get("custom_data") or {}).get("rotor_twin.twin_params")
        return params_from_twin_values(json.loads(raw)) if raw else None
    except (OSError, ValueError, KeyError):
        return None


def _live(args, ns, params, sets, settings) -> int:
    import time

    from rotor_twin.cli.twin import duration_from_args
    from rotor_twin.ros.runtime import init_context, shutdown, spin_until
    from rotor_twin.ros.viewer import ViewerBridge, cpu_seconds
    from rotor_twin.viz.blueprint import default_blueprint
    from rotor_twin.viz.config import VizConfig
    from rotor_twin.viz.convert import open_recording

    duration = duration_from_args(args)
    fixed = (
        VizConfig.from_params(
            _with_sets(params, sets), source="--preset/--config/--set", **settings
        )
        if params is not None
        else None
    )
    sinks = _open_sinks(args)
    ctx = None
    bridge = None
    rec = None
    try:
        _say(args, *sinks.describe())
        ctx = init_context(ros_args=getattr(args, "ros_args", []))
        cfg0 = fixed or VizConfig(**settings)
        rec = open_recording(
            sinks,
            cfg0,
            recording_id=f"live:{ns}:{int(time.time())}",
            name=f"rotor_twin {ns} (live)",
        )

        def send_blueprint(cfg, first):
            rec.send_blueprint(default_blueprint(cfg), make_active=first, make_default=True)

        # --set alone is applied on top of the twin's parameters when they arrive
        bridge = ViewerBridge(
            ctx,
            ns,
            rec,
            cfg=fixed,
            settings=settings,
            params_wait_s=args.params_wait,
            blueprint_sender=send_blueprint,
            log=(lambda m: _say(args, m)),
            overrides=sets if fixed is None else None,
        )
        bridge.start()
        from rclpy.executors import SingleThreadedExecutor

        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(bridge.node)
        _say(args, f"bridging {ns} -> rerun; Ctrl-C to stop")
        cpu0, wall0 = cpu_seconds(), time.monotonic()
        spin_until(ex, ctx, duration)
        wall_spin = time.monotonic() - wall0
        ex.shutdown(timeout_sec=1.0)
        bridge.stop()
        wall = time.monotonic() - wall0
        cpu = cpu_seconds() - cpu0
        st = bridge.stats()
        st.update(
            {
                "wall_s": wall,
                "spin_wall_s": wall_spin,
                "cpu_s": cpu,
                "cpu_fraction": cpu / wall if wall > 0 else 0.0,
                "save": args.save,
                "url": sinks.url,
            }
        )
        n = sum(st["samples"].values())
        blocks = st["counts"].get("msgs/waveform", 0)
        _say(
            args,
            f"logged {blocks} waveform blocks ({n} samples), {st['alarms']} alarm lines in "
            f"{wall:.1f} s; "
            f"CPU {100 * (st['steady_cpu_fraction'] or 0):.1f} % of one core while streaming "
            f"({100 * st['cpu_fraction']:.1f} % with startup); lag mean "
            f"{st['mean_lag_s'] * 1e3:.1f} ms, max {st['max_lag_s'] * 1e3:.0f} ms; "
            f"dropped {st['dropped']}; geometry: {st['geometry']}",
        )
        if args.stats_json:
            _write_stats(args.stats_json, st)
    finally:
        if bridge is not None and bridge.node is not None:
            bridge.stop(drain_timeout=1.0)
        sinks.close(rec)
        if ctx is not None:
            shutdown(ctx)
    if args.save and not args.quiet:
        print(f"rotor-twin view: open it with: rerun {args.save}", file=sys.stdout, flush=True)
    return 0
