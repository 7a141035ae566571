#!/usr/bin/env python3
"""Reproduce the parameter studies of Liu et al. (2026) and write recordings/paper/REPORT.md.

    python scripts/reproduce_paper.py            # full: 20 s records + the regime study
    python scripts/reproduce_paper.py --quick    # CI smoke run: 1 s records, well under 2 minutes

The report has one row per quantitative claim of the paper (paper value, ours, reproduced or
not, why not, where in the explored parameter space it holds, what the paper's printed
equations give), the details behind each (Table 3 at our resolution, 1x amplitude versus k_c
and e, BPFI transmission bearing -> disk in the raw and the envelope spectrum, a chaos check),
the section "Where the paper's claims hold" (regime maps over speed, k_c, e and the clearance,
and the printed nondimensional equations integrated with scipy), and per study the figures of
the disk and the left bearing side by side. See docs/studies.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _positive(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name} = {text!r}: allowed: a finite number > 0"
            ) from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: allowed: a finite number > 0")
        return v

    return conv


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--quick", action="store_true", help="short records (CI smoke run, < 2 minutes)"
    )
    ap.add_argument(
        "--out",
        default=str(ROOT / "recordings" / "paper"),
        metavar="DIR",
        help="output directory (default recordings/paper)",
    )
    ap.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="N",
        help="worker processes (default: one per core)",
    )
    ap.add_argument(
        "--duration",
        type=_positive("--duration"),
        default=None,
        metavar="S",
        help="recorded seconds per run (default 20, quick 1)",
    )
    ap.add_argument(
        "--settle",
        type=_positive("--settle"),
        default=None,
        metavar="S",
        help="settling seconds per run (default 1, quick 0.3)",
    )
    ap.add_argument(
        "--dpi",
        type=int,
        default=None,
        metavar="N",
        help="figure resolution (default 80, quick 50)",
    )
    ap.add_argument(
        "--no-figures", action="store_true", help="skip the figures (report tables only)"
    )
    ap.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the regime study on a Dask cluster (tcp://HOST:PORT) instead of local processes",
    )
    ap.add_argument(
        "--no-regime",
        action="store_true",
        help="skip the regime study and the printed-equations reference",
    )
    args = ap.parse_args(argv)
    if args.jobs is not None and args.jobs < 1:
        ap.error(f"--jobs = {args.jobs}: allowed: an integer >= 1")

    from rotor_twin.errors import RotorTwinError
    from rotor_twin.sweep.paper import FULL, QUICK
    from rotor_twin.sweep.paper_report import reproduce

    st = dataclasses.replace(QUICK if args.quick else FULL)
    if args.duration:
        st.duration_s = args.duration
    if args.settle:
        st.settle_s = args.settle
    if args.no_regime:
        st.regime = False
    dpi = args.dpi or (50 if args.quick else 80)
    t0 = time.perf_counter()
    try:
        path = reproduce(
            args.out,
            st,
            jobs=args.jobs,
            figures=not args.no_figures,
            dpi=dpi,
            repo_root=ROOT,
            scheduler=args.scheduler,
        )
    except RotorTwinError as err:
        print(f"reproduce_paper: error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {path} in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
