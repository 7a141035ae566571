"""`up --fleet`: the launcher starts the rigs one by one, each once the previous rig's twin
says it streams (contract.TWIN_READY_LOG), at most RIG_START_S after it; a stop request or a
failed rig ends the start. Children here are small Python scripts (launcher.CHILD_PREFIX),
not nodes: no DDS."""

from __future__ import annotations

import sys
import threading
import time

import pytest

from rotor_twin import contract as C
from rotor_twin.ros import launcher as L

pytestmark = pytest.mark.ros  # (starts processes)

#: a child: ``<role> <rig> <ready after s> [exit code]``; a twin prints the ready line then
#: lives 30 s (with an exit code: exits with it instead of printing the line)
_CHILD = (
    f"READY = {C.TWIN_READY_LOG!r}\n"
    + """
import sys, time
role, rig, after = sys.argv[1], sys.argv[2], float(sys.argv[3])
time.sleep(after)
if role == "twin":
    if len(sys.argv) > 4:  # refused at start (e.g. a bad value): exits before streaming
        sys.exit(int(sys.argv[4]))
    print(READY + "/fleet" + rig + ": fs 25600 Hz", flush=True)
time.sleep(30)
"""
)


def _fleet(n: int, after: float, twin_exit: dict[int, int] | None = None) -> list[tuple]:
    out = []
    for k in range(1, n + 1):
        code = [] if not twin_exit or k not in twin_exit else [str(twin_exit[k])]
        twin = ["twin", str(k), str(after), *code]
        out.append((f"twin{k}", twin, None, False, False, str(k), C.TWIN_READY_LOG))
        out.append((f"monitor{k}", ["monitor", str(k), "0"], None, False, False, str(k), ""))
    return out


@pytest.fixture(autouse=True)
def scripts(monkeypatch):
    monkeypatch.setattr(L, "CHILD_PREFIX", (sys.executable, "-c", _CHILD))


def _by_name(la: L.Launcher) -> dict[str, L.Child]:
    return {c.name: c for c in la.children}


def test_each_rig_starts_after_the_previous_twin_streams():
    la = L.Launcher(_fleet(3, 0.4), out=None)
    try:
        la.start(rig_start_s=20.0)
        kids = _by_name(la)
        for k in (1, 2):
            twin, nxt = kids[f"twin{k}"], kids[f"twin{k + 1}"]
            assert twin.ready_at is not None
            assert nxt.t_start is not None and nxt.t_start >= twin.ready_at
            # the rig's own monitor started with its twin, not after it
            assert kids[f"monitor{k}"].t_start <= twin.ready_at
    finally:
        la.stop(timeout=3.0)


def test_a_silent_twin_delays_the_next_rig_at_most_rig_start_s():
    la = L.Launcher(_fleet(2, 60.0), out=None)  # never says it streams
    try:
        t0 = time.monotonic()
        la.start(rig_start_s=0.5)
        took = time.monotonic() - t0
        assert 0.5 <= took < 5.0, took
        assert all(c.proc is not None for c in la.children)  # every rig started
    finally:
        la.stop(timeout=3.0)


def test_a_failed_rig_or_a_stop_request_starts_no_more_rigs():
    la = L.Launcher(_fleet(3, 0.2, twin_exit={1: 2}), out=None)
    try:
        la.start(rig_start_s=10.0)
        started = [c.name for c in la.children if c.proc is not None]
        assert started == ["twin1", "monitor1"], started
        assert not la.check() and la.failed == ("twin1", 2)
    finally:
        la.stop(timeout=3.0)

    la = L.Launcher(_fleet(3, 60.0), out=None)
    try:
        threading.Timer(0.3, la.request_stop).start()  # Ctrl-C while the first rig starts
        t0 = time.monotonic()
        la.start(rig_start_s=10.0)
        assert time.monotonic() - t0 < 5.0
        assert [c.name for c in la.children if c.proc is not None] == ["twin1", "monitor1"]
    finally:
        t0 = time.monotonic()
        la.stop(timeout=3.0)
        assert time.monotonic() - t0 < 5.0  # the rigs never started are not waited for


@pytest.mark.slow
def test_up_fleet_starts_rig_2_after_rig_1_streams(request):
    """The real thing: ``up --fleet 2 --duration 2`` starts twin2 only after twin1 logged
    its ready line, and both rigs complete their run (exit 0)."""
    import subprocess

    from rotor_twin.ros.testing import domain_id_for, ros_env

    env = ros_env(domain_id_for(request.node.name))
    cmd = [sys.executable, "-m", "rotor_twin", "up", "--fleet", "2", "--namespace", "/lf"]
    r = subprocess.run(
        [*cmd, "--preset", "healthy", "--duration", "2"],
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    lines = r.stdout.splitlines()

    def first(pred) -> int:
        return next(i for i, x in enumerate(lines) if pred(x))

    ready1 = first(lambda x: x.startswith("[twin1]") and C.TWIN_READY_LOG + "/lf1" in x)
    start2 = first(lambda x: x.startswith("[up] started twin2"))
    assert ready1 < start2, "\n".join(lines[:40])
    assert any(x.startswith("[twin2]") and C.TWIN_READY_LOG + "/lf2" in x for x in lines)
