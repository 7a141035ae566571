"""rotor-twin status: the latest /diagnostics of the twin and the monitor."""

from __future__ import annotations

HELP = "print the latest /diagnostics of the twin and the monitor of a namespace"


def add_arguments(p):
    p.add_argument(
        "--namespace", default=None, metavar="NS", help="namespace (default /rotor_twin)"
    )
    p.add_argument(
        "--timeout", default="5", metavar="S", help="how long to listen at most (default 5 s)"
    )
    p.add_argument("--json", action="store_true", help="print the statuses as JSON")
    p.add_argument("-v", "--verbose", action="store_true", help="print every value of every status")


def _wanted(ns):
    from rotor_twin import contract as C

    names = [C.twin_status_name(ns), C.stream_status_name(ns)]
    for s in C.SENSORS:
        names += [C.monitor_status_name(ns, s, f) for f in C.FAULTS_OF[s] if f != "ball"]
    return names


def format_status(d, verbose=False) -> str:
    line = f"{d['level']:5s}  {d['name']}: {d['message']}"
    if verbose:
        line += "".join(f"\n         {k} = {v}" for k, v in d["values"].items())
    return line


def run(args) -> int:
    import json

    from rotor_twin.cli._common import positive_seconds
    from rotor_twin.errors import InputError
    from rotor_twin import contract as C
    from rotor_twin.ros.client import DiagnosticsWatcher, ros_session

    ns = C.normalize_namespace(args.namespace)
    timeout = positive_seconds("--timeout", args.timeout)
    import time

    with ros_session("rotor_twin_status") as (node, ex):
        w = DiagnosticsWatcher(node, ns)
        want = _wanted(ns)
        end = time.monotonic() + timeout
        while time.monotonic() < end and not all(n in w.latest for n in want):
            ex.spin_once(timeout_sec=0.05)
        got = dict(w.latest)
    if not got:
        raise InputError(
            f"no /diagnostics from {ns}/twin or {ns}/monitor within {timeout:g} s (is "
            f"`rotor-twin up` "
            "running with this --namespace, the same ROS_DOMAIN_ID and discovery range?)"
        )
    order = {n: i for i, n in enumerate(want)}
    rows = sorted(got.values(), key=lambda d: (order.get(d["name"], len(order)), d["name"]))
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    twin = [d for d in rows if d["name"] == C.twin_status_name(ns)]
    mon = [d for d in rows if d["name"] != C.twin_status_name(ns)]
    print(f"twin ({C.twin_node_name(ns)}):")
    for d in twin:
        print("  " + format_status(d, args.verbose))
        if not args.verbose:
            v = d["values"]
            print(
                f"         real-time factor {v.get('real_time_factor')}, overruns "
                f"{v.get('overruns')}, "
                f"sim time {v.get('sim_time_s')} s, speed {v.get('speed_hz')} Hz, faults: "
                f"{v.get('faults')}"
            )
    if not twin:
        print("  (no status received)")
    print(f"monitor ({C.monitor_node_name(ns)}):")
    for d in mon:
        print("  " + format_status(d, args.verbose))
    if not mon:
        print("  (no status received)")
    return 0
