#!/usr/bin/env python3
"""N CPU-bound busy processes until stopped: load to check that the tests pass on a busy machine.

    python scripts/stress.py 2 &              # two busy processes in the background
    scripts/test.sh                           # the suite, with two cores' worth of competition
    kill -INT %1                              # (or Ctrl-C in its terminal, or SIGTERM)

    python scripts/stress.py 2 --seconds 60   # stops by itself after 60 s

It prints the children's pids on start and their CPU time on stop.  SIGINT or SIGTERM to this
process stops every child and waits for it; a child whose parent disappears (SIGKILL) stops
within about a second by itself, so no busy process is left behind.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import resource
import signal
import sys
import threading
import time
from types import FrameType


def _busy(parent_pid: int) -> None:
    """Spin on one core until SIGTERM / SIGINT or until the parent is gone."""

    def _stop(_signum: int, _frame: FrameType | None) -> None:
        raise SystemExit(0)

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    x = 0
    next_check = time.monotonic() + 0.5
    while True:
        for _ in range(200_000):
            x = (x * 1103515245 + 12345) & 0x7FFFFFFF
        now = time.monotonic()
        if now >= next_check:
            if os.getppid() != parent_pid:
                raise SystemExit(0)
            next_check = now + 0.5


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"N={text!r}: allowed: an integer >= 1") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"N={n}: allowed: an integer >= 1")
    return n


def _positive_float(text: str) -> float:
    try:
        s = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seconds={text!r}: allowed: a number > 0") from None
    if not s > 0 or s == float("inf"):
        raise argparse.ArgumentTypeError(f"--seconds={s}: allowed: a finite number > 0")
    return s


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="stress.py",
        description="Run N CPU-bound busy processes until SIGINT / SIGTERM (or --seconds).",
    )
    ap.add_argument("n", metavar="N", type=_positive_int, help="number of busy processes")
    ap.add_argument(
        "--seconds", type=_positive_float, default=None, help="stop by itself after S seconds"
    )
    args = ap.parse_args(argv)

    stop = threading.Event()

    def _on_signal(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    # Handlers first, so that a signal while the children start still stops them all.
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)

    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    me = os.getpid()
    t0 = time.monotonic()
    procs = []
    try:
        for i in range(args.n):
            p = ctx.Process(target=_busy, args=(me,), name=f"stress-{i}", daemon=True)
            p.start()
            procs.append(p)
            if stop.is_set():
                break
        pids = " ".join(str(p.pid) for p in procs)
        bound = f", for {args.seconds:g} s" if args.seconds else ""
        what = f"{len(procs)} busy process" + ("es" if len(procs) != 1 else "")
        print(
            f"stress: {what}{bound}: pids {pids} (stop: kill -INT {me}, or Ctrl-C)",
            flush=True,
        )
        stop.wait(args.seconds)
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()  # SIGTERM: the child exits 0
        for p in procs:
            p.join(5.0)
            if p.is_alive():  # did not stop within 5 s: should not happen
                p.kill()
                p.join(1.0)
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall = time.monotonic() - t0
    left = [p.pid for p in procs if p.is_alive()]
    print(
        f"stress: stopped {len(procs)} after {wall:.1f} s "
        f"(their CPU time {ru.ru_utime + ru.ru_stime:.1f} s)"
        + (f"; still alive: {left}" if left else ""),
        flush=True,
    )
    return 1 if left else 0


if __name__ == "__main__":
    sys.exit(main())
