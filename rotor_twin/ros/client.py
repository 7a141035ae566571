"""Client side helpers: set parameters on a running twin, reset it, read /diagnostics.

Used by ``rotor-twin inject`` / ``status`` / ``demo``, the tests and the benchmark.

>>> (typed_value("inner_defect.width_m", "1e-3"), typed_value("rub.enabled", "on"),
...  typed_value("slip.seed", "7"))
(0.001, True, 7)
>>> typed_value("no.such_key", "12")
12
"""

from __future__ import annotations

import contextlib
import math
import time

from rotor_twin.errors import InputError
from rotor_twin import contract as C

__all__ = [
    "typed_value",
    "parse_assignments",
    "ros_session",
    "TwinClient",
    "DiagnosticsWatcher",
    "status_to_dict",
    "LEVEL_NAMES",
]

LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
_BOOL = {"true": True, "false": False, "on": True, "off": False, "yes": True, "no": False}


def _guess(text: str):
    s = text.strip()
    if s.lower() in _BOOL:
        return _BOOL[s.lower()]
    try:
        return int(s, 0)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        return text


def typed_value(key: str, text: str):
    """The ROS-typed value of ``key=text``: by the parameter's declared type when the key is
    known (a model or node parameter), else guessed (bool, int, float, string). Text that
    does not parse as the declared type is sent as a string (the twin refuses it, saying why)."""
    from rotor_twin.physics.params import SPECS

    spec = SPECS.get(key)
    kind = spec.kind if spec is not None else None
    if kind is None:
        for p in C.TWIN_PARAMS:
            if p.key == key:
                kind = p.kind
    s = text.strip()
    if kind is float:
        try:
            return float(s)
        except ValueError:
            return text
    if kind is int:
        try:
            return int(s, 0)
        except ValueError:
            try:
                f = float(s)
                return int(f) if math.isfinite(f) and f == int(f) else f
            except ValueError:
                return text
    if kind is bool:  # as --set / TOML accept them (Spec.coerce): also 1 / 0
        return _BOOL.get(s.lower(), {"1": True, "0": False}.get(s, text))
    if kind is str:
        return text
    return _guess(text)


def parse_assignments(items) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise InputError(f"{item!r}: expected KEY=VALUE, e.g. inner_defect.enabled=true")
        out[key] = typed_value(key, value)
    return out


@contextlib.contextmanager
def ros_session(name: str = "rotor_twin_cli", domain_id: int | None = None):
    """``(node, executor)`` in a private, initialised context; everything is torn down after."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from rotor_twin.ros.runtime import init_context, shutdown

    ctx = init_context(domain_id)
    node = ex = None
    try:
        node = Node(name, context=ctx, start_parameter_services=False)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        yield node, ex
    finally:
        if ex is not None:
            ex.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        shutdown(ctx)


def _spin_until(ex, cond, timeout):
    """Spin ``ex`` (or, if None, just wait: another thread spins) until ``cond()``."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        if ex is None:
            time.sleep(0.02)
        else:
            ex.spin_once(timeout_sec=0.05)
    return cond()


class TwinClient:
    """Parameter and reset calls to the twin of namespace ``ns``.

    ``ex``: the executor to spin while waiting, or None when another thread spins ``node``.
    """

    def __init__(self, node, ex, ns: str = C.DEFAULT_NAMESPACE):
        from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
        from std_srvs.srv import Trigger

        self.node, self.ex, self.ns = node, ex, C.normalize_namespace(ns)
        base = C.twin_node_name(self.ns)
        self._set = node.create_client(SetParameters, f"{base}/set_parameters")
        self._set_atomic = node.create_client(
            SetParametersAtomically, f"{base}/set_parameters_atomically"
        )
        self._get = node.create_client(GetParameters, f"{base}/get_parameters")
        self._reset = node.create_client(Trigger, C.reset_service(self.ns))

    def _wait(self, client, timeout):
        if not _spin_until(self.ex, client.service_is_ready, timeout):
            raise InputError(
                f"no twin answers at {C.twin_node_name(self.ns)} within {timeout:g} s (is "
                f"`rotor-twin up` "
                "running with this --namespace, the same ROS_DOMAIN_ID and discovery range?)"
            )

    def _call(self, client, request, timeout):
        self._wait(client, timeout)
        fut = client.call_async(request)
        if not _spin_until(self.ex, fut.done, timeout):
            raise InputError(f"{C.twin_node_name(self.ns)}: no answer within {timeout:g} s")
        return fut.result()

    def set(self, changes: dict, atomic: bool = True, timeout: float = 10.0):
        """Set parameters. Returns a list of ``(name, value, accepted, reason)``.

        ``atomic``: all or nothing at one block boundary (a refusal names the first bad value;
        the other names are reported as not applied)."""
        from rcl_interfaces.srv import SetParameters, SetParametersAtomically
        from rclpy.parameter import Parameter

        params = [Parameter(k, value=v).to_parameter_msg() for k, v in changes.items()]
        if atomic:
            res = self._call(
                self._set_atomic, SetParametersAtomically.Request(parameters=params), timeout
            ).result
            if res.successful:
                return [(k, v, True, "") for k, v in changes.items()]
            bad = res.reason.split(" = ", 1)[0] if " = " in res.reason else None
            out = []
            for k, v in changes.items():
                if k == bad or bad not in changes:
                    out.append((k, v, False, res.reason))
                    if bad not in changes:
                        bad = k  # report the reason once
                else:
                    out.append((k, v, False, "not applied (the change is atomic)"))
            return out
        res = self._call(self._set, SetParameters.Request(parameters=params), timeout).results
        return [
            (k, v, r.successful, r.reason) for (k, v), r in zip(changes.items(), res, strict=False)
        ]

    def get(self, names, timeout: float = 10.0) -> dict:
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        res = self._call(self._get, GetParameters.Request(names=list(names)), timeout)
        return {n: parameter_value_to_python(v) for n, v in zip(names, res.values, strict=False)}

    def reset(self, timeout: float = 10.0):
        from std_srvs.srv import Trigger

        r = self._call(self._reset, Trigger.Request(), timeout)
        return r.success, r.message


def status_to_dict(st) -> dict:
    lv = st.level if isinstance(st.level, int) else int.from_bytes(st.level, "little")
    return {
        "name": st.name,
        "level": LEVEL_NAMES.get(lv, str(lv)),
        "message": st.message,
        "hardware_id": st.hardware_id,
        "values": {kv.key: kv.value for kv in st.values},
    }


class DiagnosticsWatcher:
    """Keeps the latest status of every name on /diagnostics (optionally one namespace)."""

    def __init__(self, node, ns: str | None = None, callback=None):
        from diagnostic_msgs.msg import DiagnosticArray

        self.ns = None if ns is None else C.normalize_namespace(ns)
        self.latest: dict[str, dict] = {}
        self.callback = callback
        self._sub = node.create_subscription(
            DiagnosticArray, C.DIAGNOSTICS_TOPIC, self._on, _diag_sub_qos()
        )

    def _mine(self, name: str) -> bool:
        if self.ns is None:
            return True
        return name.startswith(f"{self.ns}/{C.TWIN_NODE}: ") or name.startswith(
            f"{self.ns}/{C.MONITOR_NODE}: "
        )

    def _on(self, msg):
        for st in msg.status:
            if not self._mine(st.name):
                continue
            d = status_to_dict(st)
            d["received"] = time.time()
            prev = self.latest.get(st.name)
            self.latest[st.name] = d
            if self.callback is not None:
                self.callback(d, prev)

    def twin(self):
        return self.latest.get(C.twin_status_name(self.ns or C.DEFAULT_NAMESPACE))

    def monitor(self, sensor, fault):
        return self.latest.get(C.monitor_status_name(self.ns or C.DEFAULT_NAMESPACE, sensor, fault))


def _diag_sub_qos():
    """Reliable, transient-local, depth 10: gets each publisher's latest array at once."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=10,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
