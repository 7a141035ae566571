#!/usr/bin/env python3
"""Headless screenshot of the rerun viewer showing an .rrd (docs/images/viewer_rub.png).

    scripts/screenshot_viewer.py RECORDING.rrd [--out docs/images/viewer_rub.png] [--size 1920x1080]
    scripts/screenshot_viewer.py --bag recordings/run1 ...      # convert the bag first

How: the native viewer of rerun-sdk runs headless (``rerun --headless --bind 127.0.0.1``: no
window, rendered offscreen by its test harness on whatever Vulkan adapter there is -- on a
machine without a GPU, Mesa's lavapipe: ``apt-get install -y mesa-vulkan-drivers``); the
rerun SDK's ``ViewerClient`` opens the file, waits until it has loaded, puts the time cursor
at the end of the recording (``--at`` to choose another simulation time), waits for the
on-demand chunks and saves the PNG. The viewer is stopped (by pid) at the end.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _stop(proc, timeout=10):
    if proc is None or proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rrd", nargs="?", help="the .rrd to show")
    ap.add_argument("--bag", help="convert this bag first (rotor-twin view BAG --save)")
    ap.add_argument(
        "--rrd-out", default=None, help="where the bag conversion writes (default: a temp file)"
    )
    ap.add_argument("--out", default=str(ROOT / "docs" / "images" / "viewer_rub.png"))
    ap.add_argument("--size", default="1920x1080", help="viewer size in points (default 1920x1080)")
    ap.add_argument(
        "--at", type=float, default=None, help="simulation time of the cursor (default: the end)"
    )
    ap.add_argument(
        "--settle",
        type=float,
        default=20.0,
        help="seconds to let the views fetch and paint (default 20)",
    )
    a = ap.parse_args(argv)

    from rerun.experimental import ViewerClient

    from rotor_twin.viz import paths as P
    from rotor_twin.viz.rrd import rrd_summary
    from rotor_twin.viz.sinks import free_port, port_open, rerun_binary

    tmp = Path(tempfile.mkdtemp(prefix="rt_shot_"))
    if a.rrd:
        rrd = Path(a.rrd).resolve()
    elif a.bag:
        from rotor_twin.viz.convert import bag_to_rrd

        rrd = (Path(a.rrd_out) if a.rrd_out else tmp / "viewer.rrd").resolve()
        s = bag_to_rrd(a.bag, rrd)
        print(f"converted {a.bag} -> {rrd} ({s['sim_s']:.1f} s of simulation)")
    else:
        ap.error("give an .rrd or --bag DIR")
    t_at = a.at
    if t_at is None:
        ends = [e.times[-1] for e in rrd_summary(rrd).values() if e.rows and e.times.size]
        if not ends:
            sys.exit(f"screenshot_viewer: {rrd} has no data on the {P.TIMELINE} timeline")
        t_at = max(ends)
    out = Path(a.out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    port = free_port()
    viewer = subprocess.Popen(
        [
            rerun_binary(),
            "--headless",
            "--port",
            str(port),
            "--bind",
            "127.0.0.1",
            "--window-size",
            a.size,
            "--hide-welcome-screen",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        end = time.monotonic() + 30
        while not port_open(port):
            if viewer.poll() is not None or time.monotonic() > end:
                err = (
                    viewer.stderr.read().decode("utf-8", "replace").strip().splitlines()
                    if viewer.poll() is not None
                    else []
                )
                sys.exit(
                    "screenshot_viewer: the headless viewer did not start"
                    + (f": {err[-1]}" if err else "")
                    + " (no Vulkan adapter? apt-get install -y mesa-vulkan-drivers)"
                )
            time.sleep(0.1)
        client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
        client.open(str(rrd))
        end = time.monotonic() + 120
        while client.get_state().loading and time.monotonic() < end:
            time.sleep(1.0)
        client.set_time(P.TIMELINE, duration=float(t_at), play_state="paused")
        print(
            f"viewer loaded {rrd.name}; cursor at sim_time {t_at:.3f} s; letting it "
            f"paint for {a.settle:g} s"
        )
        time.sleep(a.settle)
        client.save_screenshot(str(out))
    finally:
        _stop(viewer)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
