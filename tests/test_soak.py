"""The soak (scripts/soak.py): its bag checker (rotor_twin.ros.soak) on a bag with a missing
and a duplicated block, and :func:`run_soak`, the soak in short (twin + monitor + recorder for
30 s with every check of the 10-minute run), which tests/test_stalled_subscriber.py runs with
stalled subscribers beside it (one soak for both: the same processes, the checks of both)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from rotor_twin import contract as C
from rotor_twin.ros import soak
from rotor_twin.ros.testing import domain_id_for, ros_env

REPO = Path(__file__).resolve().parents[1]
SOAK = REPO / "scripts" / "soak.py"


def run_soak(tmp_path, request, *extra, minutes=0.5, warmup=5.0, timeout=240, domain=None):
    """``scripts/soak.py`` in a subprocess on the test's own domain (or ``domain``); returns
    (rc, report, output)."""
    env = ros_env(domain_id_for(request.node.name) if domain is None else domain)
    out, js = tmp_path / "soak", tmp_path / "soak.json"
    r = subprocess.run(
        [
            sys.executable,
            str(SOAK),
            "--minutes",
            str(minutes),
            "--warmup",
            str(warmup),
            "--out",
            str(out),
            "--json-out",
            str(js),
            # generous: the bound a loaded CI machine meets (the target, 250 ms with two CPU
            # hogs, is measured by the soak and scripts/bench_record.py). With two hogs at load
            # 15 the transport's repairs of dropped samples (delivered in order) reached 2.7 s
            # p99 for joint states once, nothing lost; the recorder that fell behind reached
            # its 4 s queue depth and lost thousands
            "--max-log-delay-ms",
            "3000",
            # the received rate over the measured period within 5 % of fs (the soak's own
            # 0.1 % is the quiet-machine figure: at load 11 a twin that fell behind and caught
            # up was received at 25790 samples/s over 18 s, 0.74 % off, nothing lost)
            "--max-rate-error",
            "0.05",
            *extra,
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
    )
    rep = json.loads(js.read_text()) if js.exists() else None
    return r.returncode, rep, r.stdout + r.stderr


def _write_bag(path, blocks, fs=25600.0):
    """A bag with the disk waveform topic holding blocks ``[(k0, n)]`` (t = k / fs)."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import PointCloud2

    from rotor_twin.bag.writer import BagWriter
    from rotor_twin.contract.pointcloud import pack, to_pointcloud

    f = C.waveform_fields("disk")
    bag = BagWriter(path, compression="none")
    topic = bag.add_topic(C.waveform_topic("/rotor_twin", "disk"), "sensor_msgs/msg/PointCloud2")
    for i, (k0, n) in enumerate(blocks):
        t = np.arange(k0, k0 + n) / fs
        msg = to_pointcloud(PointCloud2(), f, pack(f, {x.name: t for x in f}))
        bag.write(
            topic,
            1_000_000_000 + i * 50_000_000,
            1_000_000_000 + i * 50_000_000,
            serialize_message(msg),
        )
    bag.close()


def test_bag_checker_finds_a_missing_and_a_duplicated_block(tmp_path):
    n = 1280
    blocks = [(0, n), (n, n), (3 * n, n), (3 * n, n), (4 * n, n)]  # block 2 missing, block 3 twice
    _write_bag(tmp_path / "bag", blocks)
    got, _ = soak.bag_waveforms(tmp_path / "bag", "/rotor_twin", 25600.0)
    d = got["disk"]
    assert (d["blocks"], d["samples"], d["gaps"], d["missing_samples"]) == (5, 5 * n, 1, n)
    assert (d["duplicate_blocks"], d["duplicated_samples"], d["first_k"], d["end_k"]) == (
        1,
        n,
        0,
        5 * n,
    )
    assert got["bearing_left"]["samples"] == 0
    # and the checks fail on it
    fig = {
        "died": None,
        "exit_codes": {p: 0 for p in soak.PROCS},
        "fs_hz": 25600.0,
        "minutes": 0.5,
        "twin_final": {
            "values": {f"samples_{s}": str(5 * n if s == "disk" else 0) for s in C.SENSORS}
        },
        "bag_waveforms": got,
        "stream_final": {
            "values": {"gaps": "0", "missing_samples": "0", "restarts": "0", "dropped": "0"}
        },
        "monitor_covers_last_block": True,
        "recorder_report": {
            "received": 5,
            "written": 5,
            "dropped": 0,
            "transport_gaps": 0,
            "failed": None,
        },
        "rss": {
            p: {
                "start_mb": 100.0,
                "end_mb": 100.0 + 30 * (p == "monitor"),
                "growth_mb": 30.0 * (p == "monitor"),
                "slope_mb_per_min": 0.0,
            }
            for p in soak.PROCS
        },
    }
    for w in got.values():
        w["receive_rate_hz"] = 25600.0
    res = {name: ok for name, ok, _ in soak.evaluate(fig, 20.0, 1.0, 1e-3)}
    assert res["disk: t contiguous"] is False
    assert res["disk: bag holds every published sample"] is True  # the count alone would not tell
    assert res["monitor: RSS flat"] is False and res["twin: RSS flat"] is True
    assert res["recorder: nothing dropped or lost"] is True
