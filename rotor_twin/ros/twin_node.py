"""The twin node: the real-time engine (:mod:`rotor_twin.twin.engine`) wired to ROS.

The node declares every model parameter and the contract's node parameters, serves the
reset service and the periodic diagnostics (in the caller's executor), and runs two threads:
the **stepper** (:meth:`TwinEngine.run`: one block at each deadline, changes applied between
blocks) and the **publisher** (:class:`twin_messages.TwinOutput`: a block's waveforms at
once, then its IMU and JointState instants one at a time at their rate).

Start-up publishes at once: :meth:`TwinNode.start` waits only for the subscriptions that
discovery already knows of on the waveform topics to be matched (at most ``START_MATCH_S``;
the node is created before the model, so discovery runs during the set-up), and a
:class:`runtime.PublisherWatch` looks for a second twin in the namespace for as long as the
node lives.  :meth:`TwinNode.stop` waits (at most ``FINAL_ACK_S`` in all) until the reliable
subscribers acknowledged the last waveforms, then publishes one final status (state
``stopped``) with the final counters (``blocks``, ``samples_<sensor>``, ``overruns``).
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
from rotor_twin.twin.engine import Block, TwinEngine, build_rotor
from rotor_twin.twin.params import TWIN_PARAM, is_live, validate_changes

__all__ = ["TwinNode", "build_rotor", "validate_changes", "TWIN_PARAM", "is_live"]

#: at start: longest wait for the subscriptions discovery knows of to be matched (s)
START_MATCH_S = 3.0
#: ... and for the ``start_subscribers`` it was told to expect (s)
START_EXPECTED_S = 30.0
#: at stop: longest wait for the acknowledgement of the last waveforms and final status (s)
FINAL_ACK_S = 1.0
#: ... of which the final status gets at least this much
FINAL_STATUS_ACK_S = 0.3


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
        try:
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

        from diagnostic_msgs.msg import DiagnosticArray
        from std_srvs.srv import Trigger

        nv = engine.node_values
        frames = {s: C.frame_id(self.ns, s) for s in C.SENSORS}
        self.output = TwinOutput(
            self, frames, nv["imu_rate_hz"], nv["joint_rate_hz"], engine.published
        )
        self._diag_pub = self.create_publisher(
            DiagnosticArray, C.DIAGNOSTICS_TOPIC, C.DIAGNOSTICS_QOS.profile()
        )
        self._diag_cls = DiagnosticArray
        self._diag_lock = threading.Lock()
        self._reset_srv = self.create_service(Trigger, "~/reset", self._on_reset)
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
        matched, and at least ``start_subscribers`` on each, at most ``timeout_s`` (default
        START_MATCH_S, or START_EXPECTED_S when subscribers are expected); returns
        ``{topic: matched}``.  Samples published before a reader is matched never reach it
        (volatile): a launcher that starts a recorder first says how many to expect, since
        discovery on a busy machine can take seconds to find them."""
        expected = int(self.get_parameter("start_subscribers").value or 0)
        if timeout_s is None:
            timeout_s = START_EXPECTED_S if expected else START_MATCH_S
        pubs = list(self.output.wave_pub.values())
        end = time.monotonic() + timeout_s
        while True:
            matched = [p.get_subscription_count() for p in pubs]
            known = [max(expected, self.count_subscribers(p.topic_name)) for p in pubs]
            if all(m >= k for m, k in zip(matched, known, strict=True)):
                return {p.topic_name: m for p, m in zip(pubs, matched, strict=True)}
            if time.monotonic() >= end:
                if expected:
                    self.get_logger().warning(
                        f"start: {min(matched)} of the {expected} expected subscriptions "
                        f"matched after {timeout_s:g} s; publishing anyway"
                    )
                return {p.topic_name: m for p, m in zip(pubs, matched, strict=True)}
            time.sleep(0.02)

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

    def _warm_up(self) -> None:
        """Load everything the first real block needs (numba, scipy, message types)."""
        st = self.engine.rotor.stepper()
        fs = float(st.params["sim.fs_hz"])
        data = st.advance(max(1, round(self.engine.block_s * fs)))
        self.output.warm_up(Block(0, data, 0, fs, True, 0.0, float(st.params["gravity_m_per_s2"])))

    # ------------------------------------------------------------------ diagnostics
    def diagnostics_values(self) -> dict:
        vals = self.engine.diagnostics_values()
        out = {}
        for k, v in vals.items():
            out[k] = v
            if k == "faults":
                out["publish_queue"] = str(self.output.queued)
        out.update({f"samples_{s}": str(n) for s, n in self.output.samples.items()})
        return out

    def publish_diagnostics(self) -> None:
        st = diagnostic_status(
            C.twin_status_name(self.ns), self.get_fully_qualified_name(), self.diagnostics_values()
        )
        arr = self._diag_cls()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        with self._diag_lock:
            self._diag_pub.publish(arr)
