"""Process plumbing shared by the node entry points: safe environment, rclpy context,
spinning until Ctrl-C / SIGTERM / a duration."""

from __future__ import annotations

import signal
import threading
import time

from rotor_twin.ros import safe_environment

__all__ = [
    "init_context",
    "make_executor",
    "spin_until",
    "shutdown",
    "TERMINATE",
    "check_no_other_publisher",
]

#: set by SIGTERM (and SIGINT) in the node processes (see :func:`init_context`): :func:`spin_until` returns
TERMINATE = threading.Event()


def _on_sigterm(signum, frame):
    TERMINATE.set()


def init_context(domain_id: int | None = None, node_process: bool = False):
    """A fresh, initialised rclpy Context (after :func:`safe_environment`).

    ``node_process`` (the twin and monitor processes): SIGINT and SIGTERM set
    :data:`TERMINATE` instead of raising inside a callback, so :func:`spin_until` returns
    between callbacks and the caller cleans up. Otherwise rclpy's default SIGINT handling
    applies (KeyboardInterrupt).
    """
    safe_environment()
    import rclpy
    from rclpy.context import Context

    kw = {} if domain_id is None else {"domain_id": int(domain_id)}
    if node_process and threading.current_thread() is threading.main_thread():
        from rclpy.signals import SignalHandlerOptions

        kw["signal_handler_options"] = SignalHandlerOptions.NO
        signal.signal(signal.SIGTERM, _on_sigterm)
        if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
            signal.signal(signal.SIGINT, _on_sigterm)
    ctx = Context()
    rclpy.init(args=[], context=ctx, **kw)
    return ctx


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


def shutdown(context) -> None:
    import rclpy

    try:
        if context.ok():
            rclpy.shutdown(context=context)
    except Exception:  # already shut down by a signal
        pass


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
                f"--namespace {node.get_namespace()}: {what} is already publishing {topic} on this ROS "
                "domain; stop it, or use another --namespace or ROS_DOMAIN_ID"
            )
        if time.monotonic() >= end:
            return
        time.sleep(0.05)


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
