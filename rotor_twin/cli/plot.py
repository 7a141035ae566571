"""rotor-twin plot: figures of a run file (time history, phase portrait, Poincaré, orbit,
spectra)."""

from __future__ import annotations

HELP = "draw the figures of a run file (.npz) into a directory of PNGs"

_BODIES = ("disk", "bearing_left", "bearing_right")


def add_arguments(p):
    p.add_argument("run", metavar="RUN.npz", help="run file written by `rotor-twin simulate`")
    p.add_argument(
        "--out", required=True, metavar="DIR", help="output directory (created if missing)"
    )
    p.add_argument(
        "--bodies",
        default=",".join(_BODIES),
        metavar="LIST",
        help=f"comma-separated bodies (default: {','.join(_BODIES)})",
    )
    p.add_argument(
        "--separate",
        action="store_true",
        help="also write every panel as its own PNG (<body>_<panel>.png)",
    )
    p.add_argument(
        "--zoom-revs",
        default="5",
        metavar="N",
        help="revolutions in the zoomed time history (default 5, the last ones)",
    )
    p.add_argument(
        "--orbit-revs",
        default="30",
        metavar="N",
        help="revolutions in the phase portrait and the orbit (default 30)",
    )
    p.add_argument(
        "--spectrum",
        default="displacement",
        choices=("displacement", "acceleration"),
        help="signal of the direct spectrum (default displacement)",
    )
    p.add_argument(
        "--fmax",
        default=None,
        metavar="HZ",
        help="upper frequency of the direct spectrum (default 10.5 x shaft speed; 4.5 "
        "x BPFI for acceleration)",
    )
    p.add_argument(
        "--skip",
        default="0",
        metavar="S",
        help="seconds dropped from the start of the record (default 0)",
    )
    p.add_argument("--dpi", default="110", metavar="N", help="resolution (default 110)")
    p.add_argument("--prefix", default="", metavar="STR", help="prefix of the file names")


def _int(name, value, lo):
    from rotor_twin.errors import InputError

    try:
        v = int(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {value!r}: allowed: an integer >= {lo}") from None
    if v < lo:
        raise InputError(f"{name} = {value!r}: allowed: an integer >= {lo}")
    return v


def _float(name, value, lo, open_lo=False):
    from rotor_twin.cli._common import number

    return number(name, value, lo, open_lo)


def run(args) -> int:
    from rotor_twin.errors import InputError

    bodies = [b.strip() for b in args.bodies.split(",") if b.strip()]
    bad = [b for b in bodies if b not in _BODIES]
    if bad or not bodies:
        raise InputError(
            f"--bodies = {args.bodies!r}: allowed: a comma-separated subset of {', '.join(_BODIES)}"
        )
    kw = dict(
        zoom_revs=_int("--zoom-revs", args.zoom_revs, 1),
        orbit_revs=_int("--orbit-revs", args.orbit_revs, 1),
        spectrum=args.spectrum,
        skip_s=_float("--skip", args.skip, 0.0),
    )
    if args.fmax is not None:
        kw["fmax"] = _float("--fmax", args.fmax, 0.0, open_lo=True)
    dpi = _int("--dpi", args.dpi, 20)

    from rotor_twin.plotting import load_run, plot_run

    run_ = load_run(args.run)
    for path in plot_run(
        run_, args.out, bodies=bodies, separate=args.separate, dpi=dpi, prefix=args.prefix, **kw
    ):
        print(path)
    return 0
