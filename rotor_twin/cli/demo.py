"""rotor-twin demo: the twin and the monitor with a fault scenario, printing the alarm timeline."""

from __future__ import annotations

HELP = (
    "30 s scenario: healthy, inner-race defect injected at 10 s, rub at 20 s; prints the alarm "
    "timeline"
)
#: ``--ros-args ...`` are passed on to the twin and the monitor as by ``up``
ROS_ARGS = True

#: a wall-clock gap between consecutive waveform blocks above this is a real-time miss (s)
GAP_MISS_S = 0.25


def add_arguments(p):  # noqa: ANN001, ANN201
    p.add_argument(
        "--duration",
        default="30",
        metavar="S",
        help="scenario length in stream seconds (default 30)",
    )
    p.add_argument(
        "--inner-at",
        default="10",
        metavar="S",
        help="inject the inner-race defect at this stream time (default 10)",
    )
    p.add_argument(
        "--rub-at", default="20", metavar="S", help="switch rub on at this stream time (default 20)"
    )
    p.add_argument(
        "--namespace", default=None, metavar="NS", help="namespace (default /rotor_twin)"
    )
    p.add_argument(
        "--out",
        default="recordings/demo",
        metavar="DIR",
        help="output directory (default recordings/demo)",
    )
    p.add_argument(
        "--logs", action="store_true", help="also forward the nodes' logs to the console"
    )
    p.add_argument(
        "--no-record",
        action="store_true",
        help="do not record the scenario (default: a bag in OUT/bag, "
        "and a rerun recording OUT/bag.rrd beside it)",
    )


_SCENARIO = (
    (
        "inner",
        "inner race defect on the left bearing",
        {"inner_defect.enabled": True, "inner_defect.bearing": "left"},
    ),
    ("rub", "rotor-stator rub at the disk", {"rub.enabled": True}),
)


def _print(*a):
    """print that survives a closed stdout (``rotor-twin demo | head``): the outputs are
    still written."""
    try:
        print(*a, flush=True)
    except (BrokenPipeError, OSError):
        pass


def run(args) -> int:  # noqa: ANN001
    import json
    import math
    import sys
    import time
    from pathlib import Path

    import numpy as np

    from rotor_twin.cli._common import positive_seconds
    from rotor_twin.errors import InputError
    from rotor_twin import contract as C
    from rotor_twin.ros.launcher import Launcher

    from rotor_twin.cli.up import route_ros_args

    ns_remap, routed = route_ros_args(list(getattr(args, "ros_args", None) or []))
    ns = C.normalize_namespace(ns_remap if ns_remap is not None else args.namespace)
    duration = positive_seconds("--duration", args.duration)
    at = {"inner": float(args.inner_at), "rub": float(args.rub_at)}
    for k, v in at.items():
        if not (math.isfinite(v) and v >= 0):
            raise InputError(f"--{k}-at = {v!r}: allowed: a finite number >= 0 (seconds)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for f in ("twin.log", "monitor.log", "recorder.log"):
        (out / f).unlink(missing_ok=True)
    bag = out / "bag"
    if not args.no_record:
        import shutil

        if bag.exists():  # the demo's own previous bag: replaced, as the rest of OUT is
            shutil.rmtree(bag)
        (out / "bag.rrd").unlink(missing_ok=True)

    timeline = []
    t_stream = [None]  # latest stream time (s)
    t_wall0 = time.monotonic()

    def stamp():
        return (
            f"[{t_stream[0]:6.2f} s]"
            if t_stream[0] is not None
            else f"[wall {time.monotonic() - t_wall0:5.1f} s]"
        )

    def say(msg, **rec):
        _print(f"{stamp()} {msg}")
        timeline.append(
            {
                "t_s": None if t_stream[0] is None else round(t_stream[0], 3),
                "wall_s": round(time.monotonic() - t_wall0, 3),
                "event": msg,
                **rec,
            }
        )

    _print(
        f"rotor-twin demo: {duration:g} s in {ns}: healthy, inner race defect at "
        f"{at['inner']:g} s, "
        f"rub at {at['rub']:g} s (outputs in {out}/)"
    )

    def ros(node: str) -> list[str]:
        return ["--ros-args", *routed[node]] if routed.get(node) else []

    kids = [
        ("twin", ["twin", "--namespace", ns, "--preset", "healthy", *ros("twin")]),
        ("monitor", ["monitor", "--namespace", ns, *ros("monitor")]),
    ]
    if (
        not args.no_record
    ):  # the recorder first, so that it is subscribed before the twin's first block
        kids.insert(
            0, ("recorder", ["record", "--namespace", ns, "--out", str(bag)], None, True)
        )  # stopped last
    from rotor_twin.cli.up import warm_simulator_if_cold

    warm_simulator_if_cold()  # the "compiling the simulator" line on a first run
    la = Launcher(kids, out=sys.stdout if args.logs else None, log_dir=out)
    import signal

    old = {s: signal.signal(s, la.request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    injected, first_alarm, spectra = {}, {}, {}
    injected_wall, alarm_wall = {}, {}  # monotonic times: injection accepted, alarm received
    arrivals = []  # (monotonic arrival, stream t) of the disk waveform blocks
    misses = []  # (stream t, gap s) of the real-time misses
    diag_last = {}
    rc = 0
    try:
        la.start()
        from sensor_msgs.msg import PointCloud2

        from rotor_twin.ros.client import DiagnosticsWatcher, TwinClient, ros_session
        from rotor_twin.contract.pointcloud import decode

        with ros_session("rotor_twin_demo") as (node, ex):
            tc = TwinClient(node, ex, ns)

            def on_wave(msg):
                d = decode(msg)
                now = time.monotonic()
                if arrivals:
                    gap = now - arrivals[-1][0]
                    if gap > GAP_MISS_S:
                        misses.append((float(d["t"][0]), gap))
                        say(
                            f"real-time miss: no waveform block for {gap:.2f} s (> "
                            f"{GAP_MISS_S:g} s) before t = {float(d['t'][0]):.2f} s",
                            gap_s=round(gap, 3),
                        )
                arrivals.append((now, float(d["t"][0])))
                if t_stream[0] is None:
                    t_stream[0] = float(d["t"][-1])
                    say(
                        f"twin streaming: {msg.width} samples per block on "
                        f"{C.waveform_topic(ns, 'disk')}"
                    )
                t_stream[0] = float(d["t"][-1])

            def on_spec(sensor, msg):
                spectra[sensor] = {k: np.array(v) for k, v in decode(msg).items()}

            def on_status(d, prev):
                diag_last[d["name"]] = d
                parsed = C.parse_monitor_status_name(d["name"])
                old_level = prev["level"] if prev else "OK"
                if d["name"] == C.twin_status_name(ns):
                    if prev is None or prev["values"].get("state") != d["values"].get("state"):
                        say(f"twin: {d['values'].get('state')} ({d['message']})")
                    return
                if d["name"] == C.stream_status_name(ns):
                    if prev is None or prev["values"].get("state") != d["values"].get("state"):
                        say(f"monitor: {d['values'].get('state', '').replace('_', ' ')}")
                    return
                if parsed is None or d["level"] == old_level:
                    return
                _, sensor, fault = parsed
                v = d["values"]
                key = f"{sensor}/{fault}"
                since = None
                try:
                    since = float(v.get("since_t_s") or v.get("t_s"))
                except (TypeError, ValueError):
                    pass
                if d["level"] in ("WARN", "ERROR") and (key, d["level"]) not in first_alarm:
                    first_alarm[(key, d["level"])] = since
                    alarm_wall[(key, d["level"])] = time.monotonic()
                say(
                    f"ALARM {key}: {old_level} -> {d['level']}: {d['message']}",
                    sensor=sensor,
                    fault=fault,
                    level=d["level"],
                    previous=old_level,
                    stream_t_s=since,
                    score=v.get("score"),
                )

            node.create_subscription(
                PointCloud2,
                C.waveform_topic(ns, "disk"),
                on_wave,
                C.WAVEFORM_QOS.profile("best_effort"),
            )
            for s in C.BEARING_SENSORS:
                node.create_subscription(
                    PointCloud2,
                    C.spectrum_topic(ns, s),
                    lambda m, s=s: on_spec(s, m),
                    C.SPECTRUM_QOS.profile(),
                )
            DiagnosticsWatcher(node, ns, callback=on_status)
            deadline_start = time.monotonic() + 90.0
            while not la.stop_requested:
                ex.spin_once(timeout_sec=0.05)
                if not la.check():
                    rc = 1
                    break
                t = t_stream[0]
                if t is None:
                    if time.monotonic() > deadline_start:
                        say("error: the twin did not start streaming within 90 s")
                        rc = 1
                        break
                    continue
                for key, what, changes in _SCENARIO:
                    if key not in injected and t >= at[key]:
                        res = tc.set(changes)
                        ok = all(r[2] for r in res)
                        injected[key] = t if ok else None
                        injected_wall[key] = time.monotonic() if ok else None
                        desc = " ".join(f"{k}={str(v).lower()}" for k, v in changes.items())
                        say(
                            f"inject {what} ({desc}): "
                            f"{'accepted' if ok else 'refused: ' + res[0][3]}",
                            inject=key,
                            changes=changes,
                        )
                if t >= duration:
                    break
    finally:
        la.stop()
        for s, h in old.items():
            signal.signal(s, h)

    # ---------------------------------------------------------------- summary + outputs
    _print("\nalarm timeline (stream time):")
    for e in timeline:
        _print(f"  {'' if e['t_s'] is None else format(e['t_s'], '7.2f')} s  {e['event']}")
    checks = []
    for key, alarm in (("inner", "bearing_left/inner_race"), ("rub", "disk/rub")):
        t_inj = injected.get(key)
        t_err = first_alarm.get((alarm, "ERROR"))
        if t_inj is None:
            checks.append(f"{alarm}: not injected")
        elif t_err is None:
            checks.append(f"{alarm}: no ERROR within the run")
        else:
            w_inj, w_err = injected_wall.get(key), alarm_wall.get((alarm, "ERROR"))
            wall = "" if w_inj is None or w_err is None else f", {w_err - w_inj:.2f} s wall time"
            checks.append(
                f"{alarm}: ERROR {t_err - t_inj:.2f} s after the injection (stream time{wall})"
            )
    gaps = [b[0] - a[0] for a, b in zip(arrivals, arrivals[1:], strict=False)]
    worst = max(gaps, default=0.0)
    checks.append(
        f"waveform blocks: largest wall-clock gap {worst:.3f} s; "
        + (
            f"{len(misses)} real-time miss(es) (gap > {GAP_MISS_S:g} s)"
            if misses
            else f"no real-time miss (every gap <= {GAP_MISS_S:g} s)"
        )
    )
    _print("\n" + "\n".join("  " + c for c in checks))
    (out / "timeline.json").write_text(
        json.dumps(
            {
                "namespace": ns,
                "scenario": {k: at[k] for k in at},
                "injected_at_s": injected,
                "checks": checks,
                "largest_block_gap_s": round(worst, 4),
                "real_time_misses": [{"t_s": t, "gap_s": round(g, 4)} for t, g in misses],
                "events": timeline,
            },
            indent=1,
            default=str,
        )
    )
    (out / "timeline.txt").write_text(
        "\n".join(
            f"{'' if e['t_s'] is None else format(e['t_s'], '7.2f')} s  {e['event']}"
            for e in timeline
        )
        + "\n"
    )
    (out / "diagnostics.json").write_text(
        json.dumps(list(diag_last.values()), indent=1, default=str)
    )
    if spectra:
        np.savez(
            out / "envelope_spectra.npz",
            **{f"{s}_{k}": v for s, d in spectra.items() for k, v in d.items()},
        )
    if not args.no_record and (bag / "metadata.yaml").exists():
        try:
            from rotor_twin.viz.convert import rrd_beside_bag

            rrd_beside_bag(bag, log=_print)
        except Exception as err:  # noqa: BLE001 (the bag is the output; say why no .rrd)
            _print(f"(no rerun recording: {err.__class__.__name__}: {err})")
        _print(
            f"bag: {bag}/  (rotor-twin inspect {bag}; rotor-twin replay {bag}; "
            f"rotor-twin diagnose {bag})"
        )
    files = sorted(p.name for p in out.iterdir())
    _print(f"\noutputs in {out}/: " + ", ".join(files))
    if la.failed:
        print(
            f"rotor-twin demo: child {la.failed[0]!r} died (exit code {la.failed[1]})",
            file=sys.stderr,
        )
        return 1
    return rc
