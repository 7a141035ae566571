"""`rotor-twin up` as a launcher: clean stop on SIGTERM, failure or restart when a child dies."""

from __future__ import annotations

import pytest

import signal
import subprocess
import sys
import threading
import time

import psutil

from rotor_twin.ros.testing import domain_id_for, ros_env, up_children, wait_for

#: start DDS nodes / processes; each run takes more than 10 s
pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _start_up(request, *extra):
    env = ros_env(domain_id_for(request.node.name))
    proc = subprocess.Popen(
        [sys.executable, "-m", "rotor_twin", "up", "--namespace", "/launch_test", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=env,
        text=True,
    )
    lines = []
    threading.Thread(target=lambda: [lines.append(x) for x in proc.stdout], daemon=True).start()
    request.addfinalizer(lambda: proc.poll() is None and (proc.kill(), proc.wait(5)))
    return proc, lines


def _children(proc):
    return {k: v for k, v in up_children(proc.pid).items() if k in ("twin", "monitor")}


def _wait_running(proc, lines, timeout=60.0):
    ok = wait_for(
        lambda: (
            any("[twin]" in x and "twin running" in x for x in lines)
            and any("[monitor]" in x and "listening" in x for x in lines)
        ),
        timeout,
    )
    assert ok, "".join(lines[-20:])
    kids = _children(proc)
    assert set(kids) == {"twin", "monitor"}, kids
    return kids


def test_sigterm_stops_all_within_5_s_and_restart_revives_a_dead_child(request):
    proc, lines = _start_up(request, "--restart")
    kids = _wait_running(proc, lines)
    old_pid = kids["monitor"].pid
    kids["monitor"].kill()
    assert wait_for(lambda: any("restarted monitor" in x for x in lines), 15.0), "".join(
        lines[-20:]
    )
    assert wait_for(lambda: sum("[monitor]" in x and "listening" in x for x in lines) >= 2, 60.0), (
        "".join(lines[-20:])
    )
    new = _children(proc)
    assert (
        "monitor" in new and new["monitor"].pid != old_pid and new["twin"].pid == kids["twin"].pid
    )
    all_kids = list(new.values())
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(10)
    dt = time.monotonic() - t0
    assert dt < 5.0, f"stopping took {dt:.1f} s"
    assert rc == 0
    gone, alive = psutil.wait_procs(all_kids, timeout=1.0)
    assert not alive, alive
    stops = [x for x in lines if "exited with code" in x and "[up]" in x and "restarting" not in x]
    assert len(stops) == 2 and all("code 0" in x and "after" not in x for x in stops), (
        stops
    )  # SIGINT sufficed


def test_a_dying_child_makes_up_fail_and_name_it(request):
    proc, lines = _start_up(request)
    kids = _wait_running(proc, lines)
    kids["twin"].kill()
    rc = proc.wait(15)
    assert rc != 0
    out = "".join(lines)
    assert "child 'twin'" in out and "exited with code -9" in out
    gone, alive = psutil.wait_procs([kids["monitor"]], timeout=3.0)
    assert not alive, "the other child must be stopped"


def test_node_processes_exit_cleanly_on_sigterm_and_sigint(request):
    env = ros_env(domain_id_for(request.node.name))
    procs, lines = {}, {}
    for name, sig in (("twin", signal.SIGTERM), ("monitor", signal.SIGINT)):
        p = subprocess.Popen(
            [sys.executable, "-m", "rotor_twin", name, "--namespace", "/sig_test"],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=env,
            text=True,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        request.addfinalizer(lambda p=p: p.poll() is None and (p.kill(), p.wait(5)))
        procs[name], lines[name] = (p, sig), []
        threading.Thread(
            target=lambda p=p, out=lines[name]: [out.append(x) for x in p.stdout], daemon=True
        ).start()
    assert wait_for(
        lambda: (
            any("twin running" in x for x in lines["twin"])
            and any("listening" in x for x in lines["monitor"])
        ),
        60.0,
    ), lines
    for name, (p, sig) in procs.items():
        t0 = time.monotonic()
        p.send_signal(sig)
        assert p.wait(10) == 0, (name, "".join(lines[name][-5:]))
        assert time.monotonic() - t0 < 5.0, name


def test_demo_smoke(request, tmp_path):
    env = ros_env(domain_id_for(request.node.name))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "rotor_twin",
            "demo",
            "--duration",
            "3",
            "--inner-at",
            "1",
            "--rub-at",
            "2",
            "--namespace",
            "/demo_test",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "inject inner race defect on the left bearing" in r.stdout and "accepted" in r.stdout
    assert "inject rotor-stator rub at the disk" in r.stdout
    assert f"outputs in {tmp_path}/" in r.stdout
    import json

    tl = json.loads((tmp_path / "timeline.json").read_text())
    assert set(tl["injected_at_s"]) == {"inner", "rub"} and tl["events"]
    assert (tmp_path / "twin.log").read_text() and (tmp_path / "monitor.log").exists()
