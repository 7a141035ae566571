"""kill -9 of the monitor, the recorder and the twin in turn under `rotor-twin up --record`.

With ``--restart`` the others keep running (same pids, the twin's stream stays contiguous in
the bag across the monitor's and the recorder's deaths), the dead child is restarted (the
recorder into ``<DIR>.restart-1``, because a bag directory is never reopened) and every bag
written so far stays readable, by rosbags as well as by our reader.  Without ``--restart``
``up`` names the dead child, stops the others cleanly and exits non-zero; the bag stays
readable.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading

import numpy as np
import psutil

from rotor_twin.bag import BagReader
from rotor_twin import contract as C
from rotor_twin.ros.testing import domain_id_for, ros_env, up_children, wait_for

NS = "/kill_test"
DISK = C.waveform_topic(NS, "disk")


def _start_up(request, bag, *extra):
    env = ros_env(domain_id_for(request.node.name))
    proc = subprocess.Popen(
        [sys.executable, "-m", "rotor_twin", "up", "--namespace", NS, "--record", str(bag), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=env,
        text=True,
    )
    lines: list[str] = []
    threading.Thread(target=lambda: [lines.append(x) for x in proc.stdout], daemon=True).start()
    request.addfinalizer(lambda: proc.poll() is None and (proc.kill(), proc.wait(5)))
    return proc, lines


def _children(proc) -> dict:
    return up_children(proc.pid)


def _count(lines, *words) -> int:
    return sum(all(w in x for w in words) for x in list(lines))


def _tail(lines, n=30) -> str:
    return "".join(list(lines)[-n:])


def _wait_all(proc, lines, twins=1, monitors=1, recorders=1, timeout=90.0) -> dict:
    ok = wait_for(
        lambda: (
            _count(lines, "[twin]", "twin running") >= twins
            and _count(lines, "[monitor]", "listening") >= monitors
            and _count(lines, "[recorder]", "recording to") >= recorders
        ),
        timeout,
    )
    assert ok, _tail(lines)
    kids = _children(proc)
    assert set(kids) == {"twin", "monitor", "recorder"}, (kids, _tail(lines))
    return kids


def _disk_t(bag) -> list[np.ndarray]:
    """The disk waveform's sample times, one array per block, in log-time order."""
    from rotor_twin.io.bag import _columns

    out = []
    with BagReader(bag) as b:
        for m in b.messages(topics=[DISK]):
            out.append(_columns(b.decode(m))["t"])
    return out


def _recorded(bag) -> int:
    """Disk waveform blocks committed so far to a bag being written (0 if not readable yet)."""
    try:
        return len(_disk_t(bag))
    except Exception:  # noqa: BLE001 - not created / first chunk not committed yet
        return 0


def _after_restart(bag) -> int:
    """Disk blocks committed to ``bag`` after the (first) restart of ``t``, 0 if none yet."""
    try:
        t0 = [b[0] for b in _disk_t(bag)]
    except Exception:  # noqa: BLE001 - not created / first chunk not committed yet
        return 0
    starts = [i for i in range(1, len(t0)) if t0[i] < t0[i - 1]]
    return len(t0) - starts[0] if starts else 0


def _contiguous(blocks, fs=25600.0) -> bool:
    t = np.concatenate(blocks)
    k = np.rint(t * fs).astype(np.int64)
    return bool(np.all(np.diff(k) == 1))


def _rosbags_count(bag, topic) -> int:
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as r:
        cons = [c for c in r.connections if c.topic == topic]
        return sum(1 for _ in r.messages(connections=cons))


def test_kill_each_child_in_turn_with_restart(request, tmp_path):
    bag = tmp_path / "bag"
    proc, lines = _start_up(request, bag, "--restart")
    kids = _wait_all(proc, lines)
    assert wait_for(lambda: _recorded(bag) >= 20, 30.0), _tail(
        lines
    )  # 1 s of stream before the first kill

    # 1. the monitor: the twin and the recorder keep running (same processes)
    kids["monitor"].kill()
    assert wait_for(lambda: _count(lines, "[up]", "restarted monitor") == 1, 15.0), _tail(lines)
    kids2 = _wait_all(proc, lines, monitors=2)
    assert kids2["twin"].pid == kids["twin"].pid and kids2["recorder"].pid == kids["recorder"].pid
    # >= 2 s of stream in the first bag before its recorder dies (checked below)
    assert wait_for(lambda: _recorded(bag) >= 40, 30.0), _tail(lines)

    # 2. the recorder: restarted into <bag>.restart-1; the twin and the monitor keep running
    kids2["recorder"].kill()
    assert wait_for(lambda: _count(lines, "[up]", "restarted recorder", ".restart-1") == 1, 15.0), (
        _tail(lines)
    )
    kids3 = _wait_all(proc, lines, monitors=2, recorders=2)
    assert kids3["twin"].pid == kids["twin"].pid and kids3["monitor"].pid == kids2["monitor"].pid
    assert wait_for(lambda: _recorded(tmp_path / "bag.restart-1") >= 20, 30.0), _tail(lines)

    # 3. the twin: the monitor sees the stream restart at t = 0 and keeps running
    kids3["twin"].kill()
    assert wait_for(lambda: _count(lines, "[up]", "restarted twin") == 1, 15.0), _tail(lines)
    kids4 = _wait_all(proc, lines, twins=2, monitors=2, recorders=2)
    assert (
        kids4["monitor"].pid == kids3["monitor"].pid
        and kids4["recorder"].pid == kids3["recorder"].pid
    )
    assert wait_for(lambda: _count(lines, "[monitor]", "t restarted at") >= 1, 30.0), _tail(lines)
    # >= 10 blocks of the new twin in the second bag (checked below)
    assert wait_for(lambda: _after_restart(tmp_path / "bag.restart-1") >= 10, 30.0), _tail(lines)

    proc.send_signal(signal.SIGTERM)
    assert proc.wait(15) == 0, _tail(lines)

    # the first bag (its recorder was killed): readable, the twin's stream contiguous in it,
    # across the monitor's death
    first = _disk_t(bag)
    assert len(first) >= 40, len(first)  # >= 2 s of 50 ms blocks
    assert _contiguous(first)
    assert _rosbags_count(bag, DISK) == len(first)
    # the restarted recorder's bag: the first twin until its death, then the new twin from t = 0
    second = _disk_t(tmp_path / "bag.restart-1")
    assert _rosbags_count(tmp_path / "bag.restart-1", DISK) == len(second)
    starts = [i for i in range(1, len(second)) if second[i][0] < second[i - 1][0]]
    assert len(starts) == 1, [b[0] for b in second[:3]]
    old, new = second[: starts[0]], second[starts[0] :]
    assert len(old) >= 20 and len(new) >= 10, (len(old), len(new))
    assert _contiguous(old) and _contiguous(new) and new[0][0] < 1.0
    # what the killed recorder had not committed, plus the restart time, is missing between
    # the two bags (documented: at most ~1 s uncommitted, plus the recorder's start)
    lost_s = old[0][0] - first[-1][-1]
    print(f"between the bags: {lost_s:.2f} s of the twin's stream not recorded")
    assert 0 < lost_s < 10.0, lost_s


def test_kill_without_restart_names_the_child_stops_the_others_and_keeps_the_bag(request, tmp_path):
    bag = tmp_path / "bag"
    proc, lines = _start_up(request, bag)
    kids = _wait_all(proc, lines)
    assert wait_for(lambda: _recorded(bag) >= 30, 30.0), _tail(lines)
    kids["recorder"].kill()
    rc = proc.wait(20)
    out = "".join(lines)
    assert rc == 1, _tail(lines)
    assert "child 'recorder'" in out and "exited with code -9" in out
    gone, alive = psutil.wait_procs([kids["twin"], kids["monitor"]], timeout=5.0)
    assert not alive, "the others must be stopped"
    for name in ("twin", "monitor"):  # stopped cleanly, on SIGINT
        assert f"[up] {name} exited with code 0\n" in lines, _tail(lines)
    blocks = _disk_t(bag)
    assert len(blocks) >= 30 and _contiguous(blocks), len(blocks)
    assert _rosbags_count(bag, DISK) == len(blocks)


def _final_twin_status(bag) -> dict:
    """The twin's last status recorded in the bag (values as a dict)."""
    last = None
    with BagReader(bag) as b:
        for m in b.messages(topics=["/diagnostics"]):
            for st in b.decode(m)["status"]:
                if st["name"] == C.twin_status_name(NS):
                    last = {kv["key"]: kv["value"] for kv in st["values"]}
    return last or {}


def test_a_clean_stop_records_the_twins_last_block_and_final_status(request, tmp_path):
    """`up --record` stops the recorder after the twin: the bag holds every sample the twin
    says (in its final status, recorded too) it published."""
    bag = tmp_path / "bag"
    proc, lines = _start_up(request, bag)
    _wait_all(proc, lines)
    assert wait_for(lambda: _recorded(bag) >= 20, 30.0), _tail(lines)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(15) == 0, _tail(lines)
    final = _final_twin_status(bag)
    assert final.get("state") == "stopped", final
    blocks = _disk_t(bag)
    assert _contiguous(blocks)
    assert sum(len(b) for b in blocks) == int(final["samples_disk"]), (
        sum(len(b) for b in blocks),
        final,
    )
