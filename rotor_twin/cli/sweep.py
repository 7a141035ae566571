"""rotor-twin sweep: run a parameter grid in parallel and write one feature row per run."""

from __future__ import annotations

HELP = (
    "run a parameter grid (cartesian product of --vary) in parallel; one feature row per run "
    "to .parquet/.npz"
)


def add_arguments(p):
    from rotor_twin.cli._sweep_args import add_common

    add_common(
        p,
        vary_help="swept parameter (repeatable; the grid is the cartesian product): "
        "KEY=START:STOP:COUNT (evenly spaced, ends included), KEY=START:STOP:COUNT:log or "
        "KEY=V1,V2,...; numeric keys only",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="FILE",
        help="feature table: .parquet (pyarrow) or .npz (column arrays)",
    )


def run(args) -> int:
    import sys
    import time

    from rotor_twin.errors import InputError
    from rotor_twin.cli._sweep_args import resolve
    from rotor_twin.sweep.sweep import run_sweep
    from rotor_twin.sweep.table import check_out_path, write_table

    base, varies, duration, revs, settle, jobs = resolve(args)
    if not varies:
        raise InputError(
            "--vary: give at least one swept parameter, "
            "e.g. --vary rub.stiffness_n_per_m=1e10:3e10:3"
        )
    out = check_out_path(args.out)
    from rotor_twin.cli._common import warmup_simulator

    warmup_simulator()  # once here, not in every worker: they load the cache
    t0 = time.perf_counter()
    rows, meta = run_sweep(
        base,
        varies,
        duration_s=duration,
        revs=revs,
        settle_s=settle,
        jobs=jobs,
        scheduler=args.scheduler,
        progress=False if args.quiet else None,
        connect_timeout_s=args.connect_timeout_s,
    )
    meta.update(
        preset=args.preset, config=args.config, sets=list(args.sets), command=" ".join(sys.argv)
    )
    write_table(rows, out, meta)
    if not args.quiet:
        bad = [r for r in rows if r["status"] != "ok"]
        print(
            f"wrote {len(rows)} rows to {out} in {time.perf_counter() - t0:.1f} s"
            + (f"; {len(bad)} runs failed (status column), first: {bad[0]['error']}" if bad else "")
        )
    return 0
