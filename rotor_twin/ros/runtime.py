"""Process plumbing shared by the node entry points: safe environment, rclpy context with
the command's ROS arguments, the parameter overrides they give a node, and :func:`run_node`
(start, spin until Ctrl-C / SIGTERM / a duration / a stop condition, clean stop, shutdown).

ROS arguments (``rotor-twin CMD ... --ros-args -r __ns:=/rig2 -p speed_hz:=40.0``) are parsed
by rclpy (:func:`init_context` passes them to ``rclpy.init``), so remapping (``-r __ns:=``,
``-r __node:=``, ``-r FROM:=TO``), ``-p name:=value``, ``--params-file FILE.yaml``,
``--log-level`` and ``-p use_sim_time:=true`` apply to every node created in the context.
Before a node uses the parameter values, the command reads them with
:func:`parameter_overrides` and validates them with the project's validators (one-line
error, exit 2).
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from rotor_twin.errors import InputError
from rotor_twin.ros import safe_environment

__all__ = [
    "init_context",
    "make_executor",
    "spin_until",
    "shutdown",
    "run_node",
    "participant_anchor",
    "parameter_overrides",
    "NodeOverrides",
    "ROS_OWN_PARAMETERS",
    "TERMINATE",
    "check_no_other_publisher",
    "PublisherWatch",
    "clock_ns",
]

#: set by SIGTERM (and SIGINT) in the node processes (see :func:`init_context`):
#: :func:`spin_until` returns
TERMINATE = threading.Event()


def _on_sigterm(_signum: int, _frame: object) -> None:
    TERMINATE.set()


@contextlib.contextmanager
def _stderr_captured() -> Iterator[list[str]]:
    """Capture what C code writes to file descriptor 2 (rcl logs "Failed to parse global
    arguments" before rclpy raises); the caller decides whether to show it."""
    out: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable fd 2 (e.g. under some test runners)
        yield out
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read().decode(errors="replace"))


def _ros_args_reason(err: BaseException) -> str:
    """rcl's reason without the C source locations (``, at /path/file.c:123``)."""
    msg = str(err).strip()
    if type(err).__name__ == "UnknownROSArgsError":
        return "unknown ROS arguments " + msg
    msg = re.sub(r"^failed to initialize rcl: ", "", msg)
    msg = re.sub(r",? at [^,]*\.c:\d+", "", msg)
    return " ".join(msg.split()) or type(err).__name__


def init_context(
    domain_id: int | None = None,
    node_process: bool = False,
    ros_args: Sequence[str] = (),
) -> Any:
    """A fresh, initialised rclpy Context (after :func:`safe_environment`).

    ``node_process`` (the twin and monitor processes): SIGINT and SIGTERM set
    :data:`TERMINATE` instead of raising inside a callback, so :func:`spin_until` returns
    between callbacks and the caller cleans up. Otherwise rclpy's default SIGINT handling
    applies (KeyboardInterrupt).

    ``ros_args``: the command's ROS arguments (what followed ``--ros-args``), given to
    ``rclpy.init``; they apply to every node created in the context.  Arguments rclpy cannot
    parse raise InputError (one line: the arguments and rcl's reason).
    """
    safe_environment()
    import rclpy
    from rclpy.context import Context

    kw: dict[str, Any] = {} if domain_id is None else {"domain_id": int(domain_id)}
    if node_process and threading.current_thread() is threading.main_thread():
        from rclpy.signals import SignalHandlerOptions

        kw["signal_handler_options"] = SignalHandlerOptions.NO
        signal.signal(signal.SIGTERM, _on_sigterm)
        if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
            signal.signal(signal.SIGINT, _on_sigterm)
    ctx = Context()
    ros_args = list(ros_args)
    if not ros_args:
        rclpy.init(args=[], context=ctx, **kw)
        return ctx
    from rclpy.exceptions import InvalidNamespaceException, InvalidNodeNameException

    try:
        with _stderr_captured() as logged:
            rclpy.init(args=["rotor-twin", "--ros-args", *ros_args], context=ctx, **kw)
    except (RuntimeError, InvalidNamespaceException, InvalidNodeNameException) as err:
        # RCLError, UnknownROSArgsError (both RuntimeError)
        raise InputError(
            f"--ros-args {' '.join(ros_args)}: {_ros_args_reason(err)} "
            "(see the ROS 2 documentation on node arguments)"
        ) from None
    if logged and logged[0]:
        sys.stderr.write(logged[0])  # e.g. --log-level debug output of rcl's init
    return ctx


#: parameters that rclpy itself declares or reads on every node (accepted from ``-p`` /
#: params files without the node's validators)
ROS_OWN_PARAMETERS = ("use_sim_time", "start_type_description_service")


@dataclass(frozen=True)
class NodeOverrides:
    """What the context's ROS arguments give a node: its final name and namespace (after
    ``-r __node:=`` / ``-r __ns:=``) and its parameter overrides (``-p`` and params files,
    nested YAML maps flattened to dotted names), as ``{name: python value}``."""

    name: str
    namespace: str
    values: dict[str, Any] = field(default_factory=dict)

    def node_values(self) -> dict[str, Any]:
        """``values`` without rclpy's own parameters (use_sim_time, qos_overrides.*)."""
        return {
            k: v
            for k, v in self.values.items()
            if k not in ROS_OWN_PARAMETERS and not k.startswith("qos_overrides.")
        }


def parameter_overrides(context: Any, name: str, namespace: str) -> NodeOverrides:
    """The parameter overrides that the context's ROS arguments give a node called ``name``
    in ``namespace``, read as ``rclpy.node.Node.__init__`` reads them (rcl matches the
    ``/**``, ``<node>`` and ``/<ns>/<node>`` sections of params files and the ``-p`` rules
    against the node's name after remapping), without creating a full Node: an rcl node
    handle is created and destroyed at once (no publisher, no service)."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.parameter import Parameter

    with context.handle:
        handle = _rclpy.Node(name, namespace, context.handle, None, True, False)
    try:
        with handle:
            params = handle.get_parameters(Parameter)
            out = NodeOverrides(
                handle.get_node_name(),
                handle.get_namespace(),
                {k: p.value for k, p in params.items()},
            )
    finally:
        handle.destroy_when_not_in_use()
    return out


#: name of the hidden node that holds a process's DDS participant during start-up
ANCHOR_NODE = "_rotor_twin_start"


@contextlib.contextmanager
def participant_anchor(context: Any) -> Iterator[None]:
    """Hold the context's DDS participant for the duration: a hidden rcl node handle (no
    endpoints, no rosout), created first, destroyed at the end.

    rmw_fastrtps creates the participant with a context's first node and destroys it with
    its last one, so without an anchor :func:`parameter_overrides` (a node handle created and
    destroyed at once) discarded the participant that had started discovery, and the real
    node began it again: other processes' subscriptions were then matched 0.6-2.9 s later
    (a lost first exchange waits for the next announcement) instead of during the set-up."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    with context.handle:
        handle = _rclpy.Node(ANCHOR_NODE, "/", context.handle, None, False, False)
    try:
        yield
    finally:
        handle.destroy_when_not_in_use()


def spin_until(executor, context, duration_s: float | None = None, stop=None) -> None:
    """Spin ``executor`` until the context shuts down (signal), ``duration_s`` passed, or
    ``stop()`` returns True."""
    from rclpy.executors import ExternalShutdownException

    end = None if duration_s is None else time.monotonic() + duration_s
    try:
        while context.ok() and not TERMINATE.is_set():
            if end is not None and time.monotonic() >= end:
                break
            if stop is not None and stop():
                break
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def shutdown(context: Any) -> None:
    import rclpy
    from rclpy.exceptions import NotInitializedException

    try:
        if context.ok():
            rclpy.shutdown(context=context)
    except (NotInitializedException, RuntimeError):  # already shut down by a signal
        pass


def run_node(
    factory: Callable[[Any], Any],
    *,
    ros_args: Sequence[str] = (),
    duration_s: float | None = None,
    stop: Callable[[], bool] | None = None,
    domain_id: int | None = None,
    on_start: Callable[[Any], None] | None = None,
) -> None:
    """Run one node process: a context with ``ros_args`` (signals handled, see
    :func:`init_context`), ``factory(context)`` -> the node (an ``rclpy.node.Node``, or an
    object whose ``.node`` is one), an executor, ``node.start()`` if it has one, then
    ``on_start(node)``, spin until a signal, ``duration_s`` of wall time or ``stop()``, then
    ``node.stop()`` if it has one, destroy the node, shut the executor and context down.
    Exceptions from ``factory`` (e.g. a ParameterError) propagate after the clean-up."""
    ctx = init_context(domain_id, node_process=True, ros_args=ros_args)
    obj = ex = None
    try:
        with participant_anchor(ctx):
            obj = factory(ctx)
        node = getattr(obj, "node", obj)
        ex = make_executor(ctx)
        ex.add_node(node)
        if callable(getattr(obj, "start", None)):
            obj.start()
        if on_start is not None:
            on_start(obj)
        spin_until(ex, ctx, duration_s, stop)
    finally:
        try:
            if obj is not None:
                if callable(getattr(obj, "stop", None)):
                    obj.stop()
                getattr(obj, "node", obj).destroy_node()
            if ex is not None:
                ex.shutdown(timeout_sec=1.0)
        finally:
            shutdown(ctx)


#: How long a starting twin or monitor looks for a running one in its namespace (s, from the
#: node's creation). Endpoint discovery on localhost usually takes well under a second, but on
#: a busy machine a lost initial exchange is repeated only at the next heartbeat of the
#: built-in discovery writers (3 s): a second `up` started beside a running one found it after
#: 2.6-2.9 s in a fresh-clone test run, past the 2.5 s this was before.
CONFLICT_CHECK_S = 4.0


def check_no_other_publisher(
    node, topic: str, since: float, wait_s: float, what: str, own: int = 0
) -> None:
    """Raise InputError if something already publishes ``topic`` (e.g. a second twin in the
    same namespace), looking until ``since + wait_s`` (monotonic): discovery takes a moment,
    so call this after the slow part of a node's start-up, before publishing anything.
    ``own``: publishers of ``topic`` the node itself has created (they are counted too)."""
    from rotor_twin.errors import InputError

    end = since + wait_s
    while True:
        if node.count_publishers(topic) > own:
            raise InputError(
                f"--namespace {node.get_namespace()}: {what} is already publishing {topic} on "
                "this ROS domain; stop it, or use another --namespace or ROS_DOMAIN_ID"
            )
        if time.monotonic() >= end:
            return
        time.sleep(0.05)


def _conflict_message(node: Any, topic: str, what: str) -> str:
    return (
        f"--namespace {node.get_namespace()}: {what} is already publishing {topic} on "
        "this ROS domain; stop it, or use another --namespace or ROS_DOMAIN_ID"
    )


class PublisherWatch:
    """Watch the ROS graph, for as long as the node lives, for another publisher of
    ``topic`` (e.g. a second twin started in the same namespace), without delaying the
    node's start.

    :meth:`check` (call it just before publishing the first message) raises InputError if
    one is known already, after letting discovery look until ``since + look_s`` (usually
    past by then: the node's set-up takes longer).  Then a timer looks every ``period_s``:
    a publisher that appears within ``newcomer_s`` of ``since`` means this node is the
    newcomer: :attr:`conflict` is set to the reason and ``on_conflict()`` is called (stop
    the stream; the command exits 2 with the reason).  One that appears later is the
    newcomer's, which stops itself: this node logs a warning and goes on.
    ``own``: publishers of ``topic`` the node itself has created.
    """

    def __init__(
        self,
        node: Any,
        topic: str,
        what: str,
        on_conflict: Callable[[], None],
        since: float,
        own: int = 1,
        look_s: float = 1.0,
        newcomer_s: float = CONFLICT_CHECK_S,
        period_s: float = 0.25,
    ):
        self.node, self.topic, self.what, self.own = node, topic, what, own
        self.since, self.look_s, self.newcomer_s = since, look_s, newcomer_s
        self._on_conflict = on_conflict
        self.conflict: str | None = None
        self._warned = False
        self._timer = node.create_timer(period_s, self._tick)

    def _others(self) -> bool:
        return self.node.count_publishers(self.topic) > self.own

    def check(self) -> None:
        """Raise InputError if another publisher is known (see the class docstring)."""
        while not self._others() and time.monotonic() < self.since + self.look_s:
            time.sleep(0.02)
        if self._others():
            self.conflict = _conflict_message(self.node, self.topic, self.what)
            raise InputError(self.conflict)

    def _tick(self) -> None:
        if self.conflict is not None or self._warned or not self._others():
            return
        if time.monotonic() - self.since < self.newcomer_s:
            self.conflict = _conflict_message(self.node, self.topic, self.what)
            self.node.get_logger().error(self.conflict)
            self._on_conflict()
        else:
            self._warned = True
            self.node.get_logger().warning(
                f"another publisher of {self.topic} appeared (a second {self.what.split()[-1]} "
                "started in this namespace?); it stops itself, this one goes on"
            )


def make_executor(context):
    """The executor of a node process: rclpy's EventsExecutor (about half the CPU per callback
    of the SingleThreadedExecutor: the monitor's 60 waveform + 100 joint-state callbacks a
    second cost 5-6 % of a core instead of 10-12 %), or the SingleThreadedExecutor with
    ``ROTOR_TWIN_EXECUTOR=single`` (or when the EventsExecutor is not available)."""
    import os

    if os.environ.get("ROTOR_TWIN_EXECUTOR", "events").strip().lower() != "single":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor(context=context)
        except ImportError:
            pass
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor(context=context)


def clock_ns(clock: Any) -> Callable[[], int]:
    """``clock.now().nanoseconds`` of an rclpy Clock (its ROS time: the simulated time with
    ``use_sim_time``) without the ``Time`` object and the handle's context manager of each
    ``now()`` call: read from the clock's handle (``Clock.handle``) when this rclpy has it.
    The monitor reads its clock for every block (issue 18: ``now()`` was 7 % of its CPU)."""
    get = getattr(getattr(clock, "handle", None), "get_now", None)
    if get is None:
        return lambda: int(clock.now().nanoseconds)
    return lambda: int(get().nanoseconds)
