"""Helpers for tests and benchmarks of the ROS side (isolated domains, waiting, probes)."""

from __future__ import annotations

import os
import threading
import time
import zlib

__all__ = [
    "domain_id_for",
    "ros_env",
    "wait_for",
    "up_children",
    "Probe",
    "Spinner",
    "first_waveform_s",
    "up_startup_figures",
]

_USED: set[int] = set()
_LOCK = threading.Lock()


def _worker_slice() -> tuple[int, int]:
    """``(k, n)``: this process may use the domain ids ``d`` with ``(d - 1) % n == k``.

    Under pytest-xdist (``PYTEST_XDIST_WORKER=gwK``, ``PYTEST_XDIST_WORKER_COUNT=N``, also
    inherited by the processes a test starts) each worker has its own slice, so that two
    tests running at the same time in two workers never share a domain; otherwise ``(0, 1)``."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    try:
        n = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
        k = int(worker[2:]) if worker.startswith("gw") else 0
    except ValueError:
        return 0, 1
    return (k % n, n) if n > 1 else (0, 1)


def domain_id_for(name: str) -> int:
    """A ROS domain id in 1..230 derived from ``name`` and the process id, distinct from the
    ones already handed out in this process (so tests and parallel test runs do not meet),
    and in this pytest-xdist worker's own slice of them (:func:`_worker_slice`)."""
    k, n = _worker_slice()
    ids = [d for d in range(1, 231) if (d - 1) % n == k]
    h = zlib.crc32(f"{name}:{os.getpid()}".encode())
    with _LOCK:
        for i in range(len(ids)):
            d = ids[(h + i) % len(ids)]
            if d not in _USED:
                _USED.add(d)
                return d
    raise RuntimeError("no free ROS domain id")


def ros_env(domain_id: int, base: dict | None = None) -> dict:
    """Environment for a child process on ``domain_id``, discovery limited to this host."""
    from pathlib import Path

    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def wait_for(cond, timeout: float, spin=None, step: float = 0.05) -> bool:
    """Spin (``spin(step)``) or sleep until ``cond()``; returns its last value."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        if spin is not None:
            spin(step)
        else:
            time.sleep(step)
    return bool(cond())


#: ``rotor-twin`` subcommand of a child of ``up`` -> the name ``up`` gives it
UP_CHILD_NAMES = {"twin": "twin", "monitor": "monitor", "record": "recorder", "view": "viewer"}


def up_children(pid: int) -> dict:
    """``{name: psutil.Process}`` of the running children of the ``rotor-twin up`` process
    ``pid`` (twin, monitor, recorder, viewer), recognised by their ``python -m rotor_twin
    SUBCOMMAND`` command line."""
    import psutil

    kids = {}
    for c in psutil.Process(pid).children():
        try:
            cmd = c.cmdline()
        except psutil.Error:
            continue
        name = (
            UP_CHILD_NAMES.get(cmd[3])
            if len(cmd) > 3 and cmd[1:3] == ["-m", "rotor_twin"]
            else None
        )
        if name is not None and c.is_running():
            kids[name] = c
    return kids


class Probe:
    """An rclpy node in its own context on ``domain_id``, spun by a background thread.

    ``probe.node`` is the node; create subscriptions/clients on it (their callbacks run in
    the background thread); ``probe.close()`` tears everything down. ``executor``: "single"
    (rclpy's SingleThreadedExecutor, what ``rclpy.spin`` uses) or "events" (the EventsExecutor
    of the node processes, :func:`rotor_twin.ros.runtime.make_executor`).
    """

    def __init__(self, domain_id: int, name: str = "probe", executor: str = "single"):
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        from rotor_twin.ros.runtime import init_context

        self.context = init_context(domain_id)
        self.node = Node(name, context=self.context, start_parameter_services=False)
        if executor == "events":
            from rclpy.experimental import EventsExecutor

            self.executor = EventsExecutor(context=self.context)
        elif executor == "single":
            self.executor = SingleThreadedExecutor(context=self.context)
        else:
            raise ValueError(f"executor = {executor!r}: allowed: 'single', 'events'")
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 (raised again unless the probe is closing)
                if self._stop.is_set():
                    break
                raise

    def close(self):
        from rotor_twin.ros.runtime import shutdown

        self._stop.set()
        self._thread.join(2.0)
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            shutdown(self.context)


class Spinner:
    """Run ``factory(context)`` (an object with ``.node``, e.g. a TwinNode) in its own context
    on ``domain_id``, spun by a background thread. ``close()`` stops and destroys it."""

    def __init__(self, domain_id: int, factory):
        from rclpy.executors import SingleThreadedExecutor

        from rotor_twin.ros.runtime import init_context

        self.context = init_context(domain_id)
        self.obj = factory(self.context)
        self.errors: list[BaseException] = []
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.obj.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception as err:  # noqa: BLE001 (a callback failed: reported at close())
                if self._stop.is_set():
                    break
                self.errors.append(err)

    def close(self):
        """Stop and destroy; raises the first exception a callback raised, if any."""
        from rotor_twin.ros.runtime import shutdown

        self._stop.set()
        self._thread.join(2.0)
        if hasattr(self.obj, "stop"):
            self.obj.stop()
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.obj.node.destroy_node()
        finally:
            shutdown(self.context)
        if self.errors:
            raise self.errors[0]


def first_waveform_s(
    argv: list[str],
    ns: str = "/startup",
    timeout: float = 180.0,
    name: str = "startup",
    env_extra: dict | None = None,
) -> float:
    """Seconds from launching ``python -m rotor_twin ARGV`` (e.g. ``["up", "--namespace",
    ns]``, its environment updated with ``env_extra``) to the first ``<ns>/disk/waveform``
    block received by a subscriber that was already running (so its discovery is not
    counted); the process is stopped afterwards. Raises RuntimeError if nothing arrives
    within ``timeout``."""
    import signal
    import subprocess
    import sys

    from sensor_msgs.msg import PointCloud2

    from rotor_twin import contract as C

    dom = domain_id_for(f"{name}:{time.monotonic_ns()}")
    probe = Probe(dom, "startup_probe")
    first: list[float] = []
    probe.node.create_subscription(
        PointCloud2,
        C.waveform_topic(ns, "disk"),
        lambda _m: first.append(time.monotonic()) if not first else None,
        C.WAVEFORM_QOS.profile(),
    )
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "rotor_twin", *argv],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**ros_env(dom), **(env_extra or {})},
    )
    try:
        if not wait_for(lambda: bool(first), timeout):
            raise RuntimeError(f"no waveform on {ns} within {timeout:g} s: rotor-twin {argv}")
        return first[0] - t0
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        probe.close()


def up_startup_figures(
    runs: int = 3, preset: str = "healthy", env_extra: dict | None = None
) -> dict:
    """First waveform after ``rotor-twin up --preset PRESET`` (warm cache; ``env_extra``:
    see :func:`first_waveform_s`), ``runs`` times: ``{"runs_s": [...], "median_s": ...}``
    (for scripts/bench_startup.py; issue 13's target is a median <= 3.0 s on a quiet 2-core
    machine)."""
    import statistics

    ns = "/startup_up"
    got = [
        first_waveform_s(
            ["up", "--preset", preset, "--namespace", ns], ns, name="up", env_extra=env_extra
        )
        for _ in range(runs)
    ]
    return {
        "command": f"rotor-twin up --preset {preset}",
        "runs_s": got,
        "median_s": statistics.median(got),
    }
