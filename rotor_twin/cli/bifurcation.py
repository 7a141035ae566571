"""rotor-twin bifurcation: Poincaré points of the disk against one swept parameter."""

from __future__ import annotations

HELP = (
    "bifurcation diagram: disk Poincaré points (once per revolution) against one swept "
    "parameter (.png + .npz)"
)


def add_arguments(p):
    from rotor_twin.cli._sweep_args import add_common

    add_common(
        p,
        vary_help="the swept parameter, exactly one: KEY=START:STOP:COUNT "
        "(e.g. speed_hz=20:200:400)",
        default_preset="rub",
        default_duration="1.0",
    )
    p.add_argument(
        "--angle",
        default="0",
        metavar="RAD",
        help="section phase: sample at shaft angle RAD + 2 pi n (default 0)",
    )
    p.add_argument(
        "--coordinate", default="x", choices=("x", "y"), help="disk coordinate plotted (default x)"
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="FILE.png",
        help="diagram; the data are written beside it as FILE.npz",
    )


def run(args) -> int:
    import math
    import time
    from pathlib import Path

    from rotor_twin.errors import InputError
    from rotor_twin.cli._sweep_args import resolve
    from rotor_twin.sweep.sweep import run_bifurcation, save_bifurcation

    if Path(args.out).suffix.lower() != ".png":
        raise InputError(
            f"--out {args.out!r}: the diagram must end in .png (the data go beside it as .npz)"
        )
    base, varies, duration, revs, settle, jobs = resolve(args)
    if len(varies) != 1:
        raise InputError(
            f"--vary: a bifurcation diagram sweeps exactly one parameter (got {len(varies)}), "
            "e.g. --vary speed_hz=20:200:400"
        )
    try:
        angle = float(args.angle)
    except ValueError:
        angle = math.nan
    if not math.isfinite(angle):
        raise InputError(f"--angle = {args.angle!r}: allowed: a finite number (rad)")
    t0 = time.perf_counter()
    res = run_bifurcation(
        base,
        varies[0],
        duration_s=duration,
        revs=revs,
        settle_s=settle,
        angle0=angle,
        jobs=jobs,
        scheduler=args.scheduler,
        progress=False if args.quiet else None,
        connect_timeout_s=args.connect_timeout_s,
    )
    png, npz = save_bifurcation(res, args.out, coordinate=args.coordinate)
    if not args.quiet:
        bad = int((res["status"] != "ok").sum())
        print(
            f"wrote {png} and {npz}: {len(res['values'])} values, {res['x_m'].size} points "
            f"in {time.perf_counter() - t0:.1f} s"
            + (f"; {bad} runs failed (see 'status'/'error' in the .npz)" if bad else "")
        )
    return 0
