"""One ``rotor-twin up`` (twin + monitor, healthy preset) for the whole session.

Starting ``up`` costs 10-30 s on a loaded 2-core machine; the ROS tests that only *read* from
a running twin and monitor (rates, fields, diagnostics, ``status``) share this one instead of
starting their own::

    def test_something(shared_up):
        st = shared_up.streams
        assert st.wait_count("disk", st.count("disk") + 20, timeout=10.0)

A test that changes the twin (parameters, injections, reset, kill) must start its own, so
that the others see the process as it started. ``shared_up`` runs in its own namespace
(:data:`NS`) on its own ROS domain; it is stopped right after the last test of the session
that uses it (tests/conftest.py calls :func:`stop_shared_up`), so that it does not take CPU
from the tests after it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

from tests.helpers.procs import Background

__all__ = ["NS", "FS", "Streams", "SharedUp", "shared_up", "stop_shared_up"]

NS = "/shared_up"
FS = 25600.0
#: ``up --duration``: bounds the process if the session dies without stopping it.
DURATION_S = 1800


class Streams:
    """Waveform blocks, IMU and joint-state messages of one namespace, received by ``probe``.

    Per sensor, :meth:`blocks` lists ``(monotonic receive time, first sample index, width)``;
    :attr:`last` holds the latest message per sensor and :attr:`imu` / :attr:`joint_states`
    ``(receive time, message)`` pairs (IMU of ``bearing_left``).
    """

    def __init__(self, node: Any, ns: str, fs: float = FS) -> None:
        from sensor_msgs.msg import Imu, JointState, PointCloud2

        from rotor_twin import contract as C
        from rotor_twin.contract.pointcloud import decode

        self.fs = fs
        self._decode = decode
        self._lock = threading.Lock()
        self._blocks: dict[str, list[tuple[float, int, int]]] = {s: [] for s in C.SENSORS}
        self.last: dict[str, Any] = {}
        self.imu: list[tuple[float, Any]] = []
        self.joint_states: list[tuple[float, Any]] = []
        self._subs = [
            node.create_subscription(
                PointCloud2,
                C.waveform_topic(ns, s),
                lambda m, s=s: self._on_block(s, m),
                C.WAVEFORM_QOS.profile(),
            )
            for s in C.SENSORS
        ]
        self._subs.append(
            node.create_subscription(
                Imu,
                C.imu_topic(ns, "bearing_left"),
                lambda m: self.imu.append((time.monotonic(), m)),
                C.IMU_QOS.profile("best_effort"),
            )
        )
        self._subs.append(
            node.create_subscription(
                JointState,
                C.joint_states_topic(ns),
                lambda m: self.joint_states.append((time.monotonic(), m)),
                C.JOINT_STATES_QOS.profile(),
            )
        )

    def _on_block(self, sensor: str, msg: Any) -> None:
        now = time.monotonic()
        t0 = float(self._decode(msg)["t"][0])
        with self._lock:
            self._blocks[sensor].append((now, round(t0 * self.fs), int(msg.width)))
            self.last[sensor] = msg

    def count(self, sensor: str = "disk") -> int:
        with self._lock:
            return len(self._blocks[sensor])

    def blocks(self, sensor: str, since: int = 0) -> list[tuple[float, int, int]]:
        with self._lock:
            return list(self._blocks[sensor][since:])

    def wait_count(self, sensor: str, n: int, timeout: float) -> bool:
        """Wait until ``sensor`` has at least ``n`` blocks; True if it has."""
        end = time.monotonic() + timeout
        while self.count(sensor) < n and time.monotonic() < end:
            time.sleep(0.05)
        return self.count(sensor) >= n


@dataclass
class SharedUp:
    """What :func:`shared_up` yields. Read from it; do not change the twin."""

    ns: str
    domain_id: int
    env: dict[str, str]
    process: Background
    streams: Streams
    diag: Any  # rotor_twin.ros.client.DiagnosticsWatcher
    probe: Any = field(repr=False)  # rotor_twin.ros.testing.Probe

    def wait_for(self, cond: Callable[[], Any], timeout: float) -> bool:
        from rotor_twin.ros.testing import wait_for

        return wait_for(cond, timeout)

    def wait_monitoring(self, timeout: float = 60.0) -> bool:
        """Wait until the monitor's stream status says ``monitoring``."""
        from rotor_twin import contract as C

        name = C.stream_status_name(self.ns)
        return self.wait_for(
            lambda: (
                (self.diag.latest.get(name) or {}).get("values", {}).get("state") == "monitoring"
            ),
            timeout,
        )


#: how to stop the running shared ``up`` (set while it runs)
_STOP: list[Callable[[], None]] = []


def stop_shared_up() -> None:
    """Stop the shared ``up`` now, if it runs (the fixture's teardown then has nothing left)."""
    while _STOP:
        _STOP.pop()()


@pytest.fixture(scope="session")
def shared_up() -> Iterator[SharedUp]:
    """One ``rotor-twin up --namespace /shared_up`` for the session (see the module doc)."""
    from rotor_twin.ros.client import DiagnosticsWatcher
    from rotor_twin.ros.testing import Probe, domain_id_for, ros_env, wait_for

    from rotor_twin import contract as C

    dom = domain_id_for("shared_up")
    env = ros_env(dom)
    up = Background("up", "--namespace", NS, "--duration", DURATION_S, env=env)
    probe: Any = None

    def stop() -> None:
        if probe is not None:
            probe.close()
        up.stop()

    _STOP.append(stop)
    try:
        probe = Probe(dom, "shared_up_probe")
        streams = Streams(probe.node, NS)
        diag = DiagnosticsWatcher(probe.node, NS)
        ok = wait_for(lambda: all(streams.count(s) >= 2 for s in C.SENSORS), 90.0)
        assert ok, "no waveforms from `rotor-twin up`:\n" + up.tail()
        yield SharedUp(NS, dom, env, up, streams, diag, probe)
    finally:
        stop_shared_up()
