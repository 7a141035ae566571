"""rotor-twin inject: change parameters of a running twin (live fault injection)."""

from __future__ import annotations

HELP = (
    "set parameters on a running twin, e.g. `rotor-twin inject "
    "inner_defect.enabled=true`; exit 2 if refused"
)


def add_arguments(p):
    p.add_argument(
        "assignments",
        nargs="*",
        metavar="KEY=VALUE",
        help="parameters to set (model keys as in `rotor-twin params`, or block_s); "
        "applied together at the "
        "next block boundary",
    )
    p.add_argument(
        "--namespace",
        default=None,
        metavar="NS",
        help="namespace of the twin (default /rotor_twin)",
    )
    p.add_argument(
        "--reset",
        action="store_true",
        help="reset the twin to the static equilibrium (after the assignments)",
    )
    p.add_argument(
        "--each",
        action="store_true",
        help="set each parameter separately (default: all or nothing)",
    )
    p.add_argument(
        "--timeout", default="10", metavar="S", help="how long to wait for the twin (default 10 s)"
    )


def run(args) -> int:
    from rotor_twin.cli._common import positive_seconds
    from rotor_twin.errors import InputError
    from rotor_twin.ros.client import TwinClient, parse_assignments, ros_session
    from rotor_twin.contract import normalize_namespace

    ns = normalize_namespace(args.namespace)
    timeout = positive_seconds("--timeout", args.timeout)
    changes = parse_assignments(args.assignments)
    if not changes and not args.reset:
        raise InputError("nothing to do: give KEY=VALUE assignments and/or --reset")
    refused = False
    with ros_session("rotor_twin_inject") as (node, ex):
        tc = TwinClient(node, ex, ns)
        if changes:
            for key, value, ok, reason in tc.set(changes, atomic=not args.each, timeout=timeout):
                if ok:
                    print(f"accepted: {key} = {value!r} (applies at the next block boundary)")
                else:
                    refused = True
                    print(
                        f"refused: {key} = {value!r}: {reason}"
                        if not reason.startswith(f"{key} = ")
                        else f"refused: {reason}"
                    )
        if args.reset and not refused:
            ok, msg = tc.reset(timeout)
            print(("reset: " if ok else "reset failed: ") + msg)
            refused = refused or not ok
    return 2 if refused else 0
