"""The twin node: the real-time engine (:mod:`rotor_twin.twin.engine`) wired to ROS.

It declares the model and node parameters, serves the reset service and the periodic
diagnostics (in the caller's executor), and runs two threads: the **stepper**
(:meth:`TwinEngine.run`: one block per deadline, changes applied between blocks) and the
**publisher** (:class:`twin_messages.TwinOutput`: a block's waveforms at once, then its IMU
and JointState instants at their rate).  Its endpoints are created before the model, so
that discovery runs during the set-up; :meth:`TwinNode.start` then waits only for the
subscriptions discovery knows of (:func:`lifecycle.await_subscribers`), and a
:class:`runtime.PublisherWatch` looks for a second twin in the namespace while the node
lives.  :meth:`TwinNode.stop` waits (at most ``FINAL_ACK_S``) for the reliable subscribers'
acknowledgements, then publishes the final status (state ``stopped``, final counters).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node

from rotor_twin import contract as C
from rotor_twin.errors import ParameterError
from rotor_twin.physics.params import Params
from rotor_twin.ros.twin_messages import TwinOutput, diagnostic_status
from rotor_twin.ros.twin_parameters import canonical_values, declare_twin_parameters
from rotor_twin.twin import lifecycle
from rotor_twin.twin.engine import TwinEngine, build_rotor
from rotor_twin.twin.lifecycle import (
    FINAL_ACK_S,
    FINAL_STATUS_ACK_S,
    START_EXPECTED_S,
    START_MATCH_S,
)
from rotor_twin.twin.params import TWIN_PARAM, is_live, node_values, validate_changes

__all__ = ["TwinNode", "build_rotor", "validate_changes", "TWIN_PARAM", "is_live"]
__all__ += ["START_MATCH_S", "START_EXPECTED_S", "FINAL_ACK_S", "FINAL_STATUS_ACK_S"]


class TwinNode(Node):
    """The twin as an rclpy Node.

    Parameters
    ----------
    params : Params
        Model parameters at start (from --preset / --config / --set / --ros-args).
    namespace : str
        Namespace of the topics (``-r __ns:=`` of the context's ROS arguments wins).
    node_params : dict, optional
        Values for the node parameters of :data:`contract.TWIN_PARAMS`.
    context : rclpy Context, optional
    check_conflict_s : float, optional
        Refuse to start (InputError) if another twin already publishes in the namespace,
        looking this long after the node is created (0 = do not look; default
        runtime.CONFLICT_CHECK_S).
    """

    def __init__(
        self,
        params: Params,
        namespace: str = C.DEFAULT_NAMESPACE,
        node_params: dict | None = None,
        context: Any = None,
        check_conflict_s: float | None = None,
        duration_s: float | None = None,
        warmup: Callable[[], None] | None = None,
    ):  # warmup(): called after the node's creation, before the model (physics.warmup)
        super().__init__(
            C.TWIN_NODE,
            namespace=C.normalize_namespace(namespace),
            context=context,
            allow_undeclared_parameters=True,
        )  # first: discovery starts while the model is built
        t_node = time.monotonic()
        self.ns = self.get_namespace()  # after remapping (-r __ns:= of --ros-args)
        log = self.get_logger()
        log.debug("startup: node created")  # (scripts/bench_startup.py reads these phases)
        from diagnostic_msgs.msg import DiagnosticArray
        from std_srvs.srv import Trigger

        try:  # endpoints before the model: their discovery runs during its set-up
            nv = node_values(node_params, params["sim.fs_hz"], self.ns)
            frames = {s: C.frame_id(self.ns, s) for s in C.SENSORS}
            self.output = TwinOutput(
                self, frames, nv["imu_rate_hz"], nv["joint_rate_hz"], self._published
            )
            self._diag_pub = self.create_publisher(
                DiagnosticArray, C.DIAGNOSTICS_TOPIC, C.DIAGNOSTICS_QOS.profile()
            )
            self._reset_srv = self.create_service(Trigger, "~/reset", self._on_reset)
            if warmup is not None:
                warmup()
            self.engine = engine = TwinEngine(
                params,
                node_params,
                self.ns,
                stamp_ns=lambda: self.get_clock().now().nanoseconds,
                log=lambda level, msg: getattr(log, level)(msg),
                duration_s=duration_s,
            )
        except BaseException:
            self.destroy_node()
            raise
        log.debug("startup: model set up")
        declare_twin_parameters(self, engine.model, engine.node_values)
        self.add_pre_set_parameters_callback(canonical_values)
        self.add_on_set_parameters_callback(self._on_set)
        self._diag_cls = DiagnosticArray
        self._diag_lock = threading.Lock()
        self._final_sent = False
        self._diag_timer = self.create_timer(nv["diagnostics_period_s"], self.publish_diagnostics)
        self._stepper_thread = threading.Thread(
            target=lambda: engine.run(self.output.emit, self._on_runaway),
            name="twin-stepper",
            daemon=True,
        )
        self._watch = None
        if check_conflict_s is None:
            from rotor_twin.ros.runtime import CONFLICT_CHECK_S as check_conflict_s
        if check_conflict_s > 0:
            from rotor_twin.ros.runtime import PublisherWatch

            self._watch = PublisherWatch(
                self,
                self.output.wave_pub["disk"].topic_name,
                "another twin",
                self._on_conflict,
                since=t_node,
                newcomer_s=check_conflict_s,
            )
        self._warm_up()
        log.debug("startup: warmed up")

    # ------------------------------------------------------------------ state for callers
    @property
    def node(self) -> TwinNode:
        """The rclpy node (this object; kept for callers written for composition)."""
        return self

    @property
    def state(self) -> str:
        return self.engine.state

    @property
    def stepper(self) -> Any:
        return self.engine.stepper

    @property
    def rotor(self) -> Any:
        return self.engine.rotor

    @property
    def block_s(self) -> float:
        return self.engine.block_s

    @property
    def stats(self) -> dict:
        samples = {f"samples_{s}": n for s, n in self.output.samples.items()}
        return {**self.engine.stats, **samples}

    @property
    def on_block(self) -> Callable[[int, int], None] | None:
        """Optional hook ``(k0, n)`` called after each block's waveforms (tests, benchmarks)."""
        return self.output.on_block

    @on_block.setter
    def on_block(self, hook: Callable[[int, int], None] | None) -> None:
        self.output.on_block = hook

    @property
    def conflict(self) -> str | None:
        """Why the twin stopped itself (another twin in the namespace), else None."""
        return None if self._watch is None else self._watch.conflict

    @property
    def finished(self) -> bool:
        """``duration_s`` of stream published (the command then stops the node)."""
        return self.engine.finished and self.output.idle

    # ------------------------------------------------------------------ lifecycle
    def await_subscribers(self, timeout_s: float | None = None) -> dict:
        """Wait until every subscription discovery knows of on the waveform topics is
        matched, and at least ``start_subscribers`` on each (:func:`lifecycle.await_subscribers`:
        at most ``timeout_s``); returns ``{topic: matched}``."""
        pubs = list(self.output.wave_pub.values())
        got = lifecycle.await_subscribers(
            lambda: [p.get_subscription_count() for p in pubs],
            lambda: [self.count_subscribers(p.topic_name) for p in pubs],
            int(self.get_parameter("start_subscribers").value or 0),
            timeout_s,
            self.get_logger().warning,
        )
        return {p.topic_name: m for p, m in zip(pubs, got, strict=True)}

    def start(self, await_subscribers: bool = True) -> TwinNode:
        """Start stepping and publishing (after :meth:`await_subscribers`, unless told not
        to); InputError if another twin already publishes in the namespace."""
        if self._watch is not None:
            self._watch.check()
        if await_subscribers:
            self.await_subscribers()
        self.get_logger().debug("startup: publishing")
        self.output.thread.start()
        self._stepper_thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop stepping and publishing; the first call then flushes the last waveforms and
        publishes the final status (state ``stopped``)."""
        self.engine.stop()
        if self._stepper_thread.is_alive():
            self._stepper_thread.join(timeout)
        self.output.stop(timeout)
        if not self._final_sent:
            self._final_sent = True
            if self._stepper_thread.ident is not None:  # started: report
                self._publish_final()

    def _publish_final(self) -> None:
        from rclpy.duration import Duration

        end = time.monotonic() + FINAL_ACK_S
        try:
            self.output.wait_acked(end - FINAL_STATUS_ACK_S)
            self.engine.mark_stopped()
            self.publish_diagnostics()
            self._diag_pub.wait_for_all_acked(Duration(seconds=max(0.05, end - time.monotonic())))
        except (RuntimeError, ValueError) as err:  # e.g. the context is already shut down
            self.get_logger().debug(f"final status not published: {err!r}")

    def _on_conflict(self) -> None:
        self._final_sent = True  # the namespace's status is the other twin's
        self.engine.stop()

    def destroy(self) -> None:
        self.stop()
        self.destroy_node()

    # ------------------------------------------------------------------ parameters
    def _on_set(self, params: list) -> Any:
        from rcl_interfaces.msg import SetParametersResult

        try:
            mc, nc = self.engine.submit({p.name: p.value for p in params})
        except ParameterError as err:
            self.get_logger().warning(f"refused: {err}")
            return SetParametersResult(successful=False, reason=str(err))
        desc = ", ".join(f"{k}={v}" for k, v in {**mc, **nc}.items()) or "no change"
        self.get_logger().info(f"accepted: {desc} (applies at the next block boundary)")
        return SetParametersResult(successful=True, reason="")

    def _on_reset(self, _request: Any, response: Any) -> Any:
        response.success, response.message = self.engine.reset(5.0)
        return response

    # ------------------------------------------------------------------ threads
    def _on_runaway(self) -> None:
        cause = self.engine.runaway_cause
        self.get_logger().error(
            f"{cause}; waveforms stopped, call {C.reset_service(self.ns)} to restart"
        )
        self.publish_diagnostics()

    def _published(self) -> None:
        self.engine.published()

    def _warm_up(self) -> None:
        """Load everything the first real block needs (numba, scipy, message types)."""
        self.output.warm_up(lifecycle.warm_up_block(self.engine.rotor, self.engine.block_s))

    # ------------------------------------------------------------------ diagnostics
    def diagnostics_values(self) -> dict:
        out = self.output
        return lifecycle.with_output_counters(
            self.engine.diagnostics_values(), out.queued, out.samples, out.paced_published
        )

    def publish_diagnostics(self) -> None:
        st = diagnostic_status(
            C.twin_status_name(self.ns), self.get_fully_qualified_name(), self.diagnostics_values()
        )
        arr = self._diag_cls()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        with self._diag_lock:
            self._diag_pub.publish(arr)
