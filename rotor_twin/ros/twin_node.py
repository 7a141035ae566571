"""The twin node: steps the simulator in real time and publishes the contract's topics.

Threads
-------
* **stepper** (``_step_loop``): advances the :class:`~rotor_twin.physics.rotor.Stepper` one
  block at a time on an absolute schedule -- the block ending at sample ``k`` is due at
  ``anchor + (k - k_anchor) / fs`` (monotonic clock), so there is no drift; a block ready
  after its deadline is handed over at once and counted as an overrun (the schedule then
  catches up: nothing is dropped). Parameter changes accepted by the ROS callbacks are
  applied here, between two blocks.
* **publisher** (``_publish_loop``): turns blocks into PointCloud2 / Imu / JointState
  messages and publishes them, so a slow subscriber never delays stepping. The integrator
  (numba) holds the GIL for a whole block, so after handing a block over the stepper waits
  until its waveforms are sent, at most ``HANDOFF_S`` (5 ms): this keeps the
  publish-to-receive latency at a few ms instead of one block's computing time.
* the executor (the caller's ``spin``): parameter services, the reset service, diagnostics.

Before the first block :meth:`TwinNode.start` waits until the subscriptions that discovery
knows of on the waveform topics are matched (counts stable for ``START_SETTLE_S``, at most
``START_MATCH_S``), so a recorder or monitor started first gets the stream from t = 0.

A runaway publishes the valid part of the block, then stops the stream, reports ERROR on
/diagnostics with the cause and waits for ``<ns>/twin/reset``.

:meth:`TwinNode.stop` waits (at most ``FINAL_ACK_S`` in all: a reader that died without
leaving, e.g. a recorder killed with SIGKILL, never acknowledges) until the reliable
subscribers have acknowledged the last waveforms, then publishes one final status (state
``stopped``) with the final counters (``blocks``, ``samples_<sensor>``, ``overruns``), so a
recorder or a soak test can compare what the twin published with what it received.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np

from rotor_twin.errors import ParameterError, RunawayError
from rotor_twin.physics.params import SPECS, Params, coerce_one
from rotor_twin import contract as C
from rotor_twin.contract.pointcloud import pack, pointfields, record_dtype, to_pointcloud
from rotor_twin.ros.resample import Resampler

__all__ = [
    "TwinNode",
    "build_rotor",
    "validate_changes",
    "TWIN_PARAM",
    "NOT_APPLIED_LIVE",
    "is_live",
]

TWIN_PARAM = {p.key: p for p in C.TWIN_PARAMS}
#: Extra reasons given when a live change of these (non-live) model parameters is refused.
NOT_APPLIED_LIVE = {
    "rub.stator_offset_x_m": "the stator centre is fixed when the model is built",
    "rub.stator_offset_y_m": "the stator centre is fixed when the model is built",
}


def is_live(key: str) -> bool:
    """Whether the twin applies a change of model parameter ``key`` while running."""
    return SPECS[key].live and key not in NOT_APPLIED_LIVE


#: at start: the waveform subscriptions' match counts must stay unchanged this long (s) ...
START_SETTLE_S = 0.5
#: ... waiting at most this long for discovered subscriptions to be matched (s)
START_MATCH_S = 3.0
#: longest the stepper waits for the publisher to send a block's waveforms (s)
HANDOFF_S = 0.005
#: at stop: longest wait for the acknowledgement of the last waveforms and of the final status, in
#: all (s): well inside the launcher's SIGINT -> SIGTERM grace (60 % of STOP_TIMEOUT_S = 2.7 s)
FINAL_ACK_S = 1.0
#: ... of which the final status gets at least this much
FINAL_STATUS_ACK_S = 0.3
_RUB_KEYS = ("rub.enabled", "rub.stiffness_n_per_m")


def build_rotor(params: Params, rub_ready: bool = True):
    """A Rotor for ``params``; with ``rub_ready`` and automatic substeps, the time step is
    chosen as if rub were enabled (rub can be switched on live)."""
    from rotor_twin.physics.rotor import Rotor

    return Rotor(params, rub_ready=rub_ready)


def _ros_kind(value) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    return type(value).__name__


_KIND_NAME = {float: "double", int: "integer", bool: "bool", str: "string"}


def validate_changes(model: Params, node: dict, changes: dict, at_start: bool = False):
    """Validate ``{name: value}`` against the current model parameters and node parameters.

    Returns ``(new_model_params, model_changes, node_changes)`` where the changes contain only
    values that differ from the current ones. Raises ParameterError (nothing changed) on an
    unknown name, a wrong type, a bad value, or a change of a parameter that is not live.
    ``at_start``: the values of a starting twin (``-p`` / ``--params-file`` of
    ``--ros-args``): parameters that are not live are accepted too.
    """
    model_changes, node_changes = {}, {}
    for key, value in changes.items():
        np_ = TWIN_PARAM.get(key)
        spec = SPECS.get(key)
        kind = np_.kind if np_ is not None else (spec.kind if spec is not None else None)
        if (
            kind is not None
            and value is not None
            and _ros_kind(value) != _KIND_NAME[kind]
            and not (kind is float and _ros_kind(value) == "integer")
        ):
            allowed = np_.allowed() if np_ is not None else spec.allowed()
            if at_start:
                raise ParameterError(key, value, f"{allowed} (a ROS {_ros_kind(value)} was given)")
            raise ParameterError(
                key, value, f"wrong type {_ros_kind(value)}, expected {_KIND_NAME[kind]}; {allowed}"
            )
        if value is None:
            raise ParameterError(key, value, "cannot be unset")
        if at_start and key == "namespace":
            raise ParameterError(
                key, value, "read-only: set the namespace with --namespace or -r __ns:=NS"
            )
        if np_ is not None:
            v = np_.coerce(value)
            if v != node[key]:
                if not np_.live and not at_start:
                    raise ParameterError(
                        key,
                        value,
                        "cannot change while running (restart the twin with the new value)",
                    )
                node_changes[key] = v
            continue
        v = coerce_one(key, value)  # unknown name -> "did you mean ...?"
        if v != model[key]:
            if not is_live(key) and not at_start:
                why = f" ({NOT_APPLIED_LIVE[key]})" if key in NOT_APPLIED_LIVE else ""
                raise ParameterError(
                    key,
                    value,
                    f"cannot change while running{why} (restart the twin with the new value)",
                )
            model_changes[key] = v
    new = model.with_updates(model_changes) if model_changes else model
    if "block_s" in node_changes:
        n = round(node_changes["block_s"] * new["sim.fs_hz"])
        if n < 1:
            raise ParameterError("block_s", node_changes["block_s"], "allowed: at least one sample")
    return new, model_changes, node_changes


@dataclass
class _Block:
    k0: int
    data: dict
    stamp_ns: int
    fs: float
    reset: bool  # first block after a (re)start: resamplers restart


class TwinNode:
    """The twin as an rclpy node (composition: ``self.node`` is the rclpy Node).

    Parameters
    ----------
    params : Params
        Model parameters at start (from --preset / --config / --set).
    namespace : str
    node_params : dict, optional
        Values for the node parameters of :data:`contract.TWIN_PARAMS`.
    context : rclpy Context, optional
    check_conflict_s : float
        Refuse to start (InputError) if another twin already publishes in the namespace,
        looking for it this long after the node is created (0 = do not look; default
        runtime.CONFLICT_CHECK_S).
    """

    def __init__(
        self,
        params: Params,
        namespace: str = C.DEFAULT_NAMESPACE,
        node_params: dict | None = None,
        context=None,
        check_conflict_s: float | None = None,
    ):
        from rclpy.node import Node

        ns = C.normalize_namespace(namespace)
        self.ns = ns
        node_vals = {p.key: p.default for p in C.TWIN_PARAMS}
        for k, v in (node_params or {}).items():
            if k not in TWIN_PARAM:
                raise ParameterError(
                    k, v, "unknown twin node parameter; allowed: " + ", ".join(TWIN_PARAM)
                )
            node_vals[k] = TWIN_PARAM[k].coerce(v)
        node_vals["namespace"] = ns
        fs = params["sim.fs_hz"]
        if node_vals["imu_rate_hz"] > fs / 20:
            raise ParameterError(
                "imu_rate_hz",
                node_vals["imu_rate_hz"],
                f"allowed: at most sim.fs_hz / 20 = {fs / 20:g} Hz",
            )
        if node_vals["joint_rate_hz"] > fs / 2:
            raise ParameterError(
                "joint_rate_hz",
                node_vals["joint_rate_hz"],
                f"allowed: at most sim.fs_hz / 2 = {fs / 2:g} Hz",
            )
        if round(node_vals["block_s"] * fs) < 1:
            raise ParameterError("block_s", node_vals["block_s"], "allowed: at least one sample")
        self._model = params  # accepted (ROS-level) model parameters
        self._node_vals = node_vals
        self._lock = threading.Lock()
        self._pending_model: dict = {}
        self._pending_node: dict = {}
        self._model_next = params
        self._diag_lock = threading.Lock()
        self.node = node = Node(
            C.TWIN_NODE, namespace=ns, context=context, allow_undeclared_parameters=True
        )
        # the namespace after remapping (-r __ns:= of --ros-args)
        self.ns = ns = node_vals["namespace"] = node.get_namespace()
        self._t_node = time.monotonic()
        if check_conflict_s is None:
            from rotor_twin.ros.runtime import CONFLICT_CHECK_S as check_conflict_s
        self._check_conflict_s = check_conflict_s
        try:
            self._rotor = build_rotor(params, node_vals["rub_ready_substeps"])
            self._stepper = self._rotor.stepper()
        except Exception:
            node.destroy_node()
            raise
        self._declare_parameters()
        node.add_pre_set_parameters_callback(self._pre_set)
        node.add_on_set_parameters_callback(self._on_set)

        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import Imu, JointState, PointCloud2
        from std_srvs.srv import Trigger

        self._pc_cls, self._imu_cls, self._js_cls = PointCloud2, Imu, JointState
        self._wave_pub = {
            s: node.create_publisher(PointCloud2, f"{s}/waveform", C.WAVEFORM_QOS.profile())
            for s in C.SENSORS
        }
        self._imu_pub = {
            s: node.create_publisher(Imu, f"{s}/imu", C.IMU_QOS.profile()) for s in C.SENSORS
        }
        self._js_pub = node.create_publisher(
            JointState, "shaft/joint_states", C.JOINT_STATES_QOS.profile()
        )
        self._diag_pub = node.create_publisher(
            DiagnosticArray, C.DIAGNOSTICS_TOPIC, C.DIAGNOSTICS_QOS.profile()
        )
        self._reset_srv = node.create_service(Trigger, "~/reset", self._on_reset)
        self._fields = {s: C.waveform_fields(s) for s in C.SENSORS}
        self._pfields = {s: pointfields(self._fields[s]) for s in C.SENSORS}
        self._dtypes = {s: record_dtype(self._fields[s]) for s in C.SENSORS}
        self._frames = {s: C.frame_id(ns, s) for s in C.SENSORS}
        self._imu_msg = {s: self._new_imu(s) for s in C.SENSORS}
        self._js_msg = self._new_js()

        # state shared between threads (guarded by self._lock where it matters)
        self.state = "starting"
        self.runaway_cause = ""
        self.stats = {
            "blocks": 0,
            "overruns": 0,
            "max_lateness_s": 0.0,
            "resets": 0,
            **{f"samples_{s}": 0 for s in C.SENSORS},
        }
        self._final_sent = False
        self._period = {"sim_s": 0.0, "wall0": time.monotonic(), "compute_s": 0.0, "overruns": 0}
        self._last_change = ""
        self._last_refusal = ""
        self._speed_hz = params["speed_hz"]
        self._t_next = 0.0
        self._queue: queue.Queue = queue.Queue()
        self._handoff = threading.Event()
        self._stop = threading.Event()
        self._reset_req = threading.Event()
        self._reset_done = threading.Condition(self._lock)
        self._reset_count = 0
        self._reset_error = None
        self._diag_timer = node.create_timer(
            node_vals["diagnostics_period_s"], self.publish_diagnostics
        )
        self._threads = [
            threading.Thread(target=self._step_loop, name="twin-stepper", daemon=True),
            threading.Thread(target=self._publish_loop, name="twin-publisher", daemon=True),
        ]
        self.on_block = None  # optional hook(k0, n) for tests / benchmarks
        self._warm_up()  # before the schedule starts
        if check_conflict_s > 0:  # discovery had the warm-up's time; before publishing anything
            from rotor_twin.ros.runtime import check_no_other_publisher

            try:
                check_no_other_publisher(
                    node,
                    self._wave_pub["disk"].topic_name,
                    self._t_node,
                    check_conflict_s,
                    "another twin",
                    own=1,
                )
            except Exception:
                node.destroy_node()
                raise

    # ------------------------------------------------------------------ lifecycle
    def await_subscribers(
        self, settle_s: float = START_SETTLE_S, timeout_s: float = START_MATCH_S
    ) -> dict:
        """Before the first block: wait until every subscription discovery knows of on the
        waveform topics is matched, the counts unchanged for ``settle_s``, at most
        ``timeout_s``.  Samples published before a reader is matched never reach it
        (volatile): without this, a recorder or monitor started before the twin lost the
        twin's first blocks whenever discovery was slower than the twin's start.  Returns
        ``{topic: matched}``."""
        pubs = list(self._wave_pub.values())
        t0 = time.monotonic()
        last, since = None, t0
        while True:
            now = time.monotonic()
            matched = tuple(p.get_subscription_count() for p in pubs)
            known = tuple(self.node.count_subscribers(p.topic_name) for p in pubs)
            if matched != last:
                last, since = matched, now
            if (
                all(m >= k for m, k in zip(matched, known)) and now - since >= settle_s
            ) or now - t0 >= timeout_s:
                return {p.topic_name: m for p, m in zip(pubs, matched)}
            time.sleep(0.02)

    def start(self, await_subscribers: bool = True) -> TwinNode:
        """Start stepping and publishing (after :meth:`await_subscribers`, unless told not to)."""
        if await_subscribers:
            self.await_subscribers()
        for t in self._threads:
            t.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop stepping and publishing; the first call then flushes the last waveforms and
        publishes the final status (state ``stopped``, see the module docstring)."""
        self._stop.set()
        self._reset_req.set()
        for t in self._threads:
            if t.is_alive():
                t.join(timeout)
        if not self._final_sent:
            self._final_sent = True
            self._publish_final()

    def _publish_final(self):
        from rclpy.duration import Duration

        if not any(t.ident is not None for t in self._threads):
            return  # never started: nothing published, nothing to report
        end = time.monotonic() + FINAL_ACK_S
        try:
            for pub in self._wave_pub.values():
                left = end - FINAL_STATUS_ACK_S - time.monotonic()
                if left <= 0:
                    break
                pub.wait_for_all_acked(Duration(seconds=left))
            with self._lock:
                self.state = "stopped"
            self.publish_diagnostics()
            self._diag_pub.wait_for_all_acked(Duration(seconds=max(0.05, end - time.monotonic())))
        except Exception as err:  # noqa: BLE001 - e.g. the context is already shut down
            try:
                self.node.get_logger().debug(f"final status not published: {err!r}")
            except Exception:
                pass

    def destroy(self) -> None:
        self.stop()
        self.node.destroy_node()

    # ------------------------------------------------------------------ parameters
    def _declare_parameters(self):
        from rcl_interfaces.msg import ParameterDescriptor

        decl = []
        for spec in SPECS.values():
            live = (
                "live: changes apply at the next block boundary"
                if is_live(spec.key)
                else "not live: fixed while running"
            )
            unit = f" [{spec.unit}]" if spec.unit not in ("", "-") else ""
            d = ParameterDescriptor(
                description=f"{spec.doc}{unit}; {spec.allowed()}; {live}", dynamic_typing=True
            )
            decl.append((spec.key, self._model[spec.key], d))
        for p in C.TWIN_PARAMS:
            live = "live" if p.live else "not live: fixed while running"
            d = ParameterDescriptor(
                description=f"{p.doc}; {p.allowed()}; {live}", dynamic_typing=True, read_only=False
            )
            decl.append((p.key, self._node_vals[p.key], d))
        for key, value, d in decl:  # overrides (--ros-args) are in the values already
            self.node.declare_parameter(key, value, d, ignore_override=True)

    def _pre_set(self, params):
        """Canonical values before validation, so the node stores what the model uses: an
        integer for a double becomes a double (60 -> 60.0), a choice is stripped and
        lower-cased ('LEFT' -> 'left').  Nothing else is converted: 0 / 1 for a bool, 2.0
        for an integer or '60' for a double are refused as wrong types by :meth:`_on_set`."""
        from rclpy.parameter import Parameter

        out = []
        for p in params:
            spec = TWIN_PARAM.get(p.name) or SPECS.get(p.name)
            v = p.value
            if (
                spec is not None
                and spec.kind is float
                and isinstance(v, int)
                and not isinstance(v, bool)
            ):
                p = Parameter(p.name, value=float(v))
            elif (
                spec is not None
                and getattr(spec, "choices", None)
                and isinstance(v, str)
                and v.strip().lower() in spec.choices
                and v != v.strip().lower()
            ):
                p = Parameter(p.name, value=v.strip().lower())
            out.append(p)
        return out

    def _on_set(self, params):
        from rcl_interfaces.msg import SetParametersResult

        changes = {p.name: p.value for p in params}
        with self._lock:
            model = self._model_pending()
            node = {**self._node_vals, **self._pending_node}
            try:
                new, model_changes, node_changes = validate_changes(model, node, changes)
                if model_changes and self._rotor is not None:
                    self._rotor.substeps_for(new)  # a live change the time step cannot follow
            except ParameterError as err:
                self._last_refusal = str(err)
                self.node.get_logger().warning(f"refused: {err}")
                return SetParametersResult(successful=False, reason=str(err))
            self._pending_model.update(model_changes)
            self._pending_node.update(node_changes)
            self._model_next = new
        desc = (
            ", ".join(f"{k}={v}" for k, v in {**model_changes, **node_changes}.items())
            or "no change"
        )
        self._last_change = desc
        self.node.get_logger().info(f"accepted: {desc} (applies at the next block boundary)")
        return SetParametersResult(successful=True, reason="")

    def _model_pending(self) -> Params:
        if self._pending_model:
            return self._model_next
        return self._model

    # ------------------------------------------------------------------ reset service
    def _on_reset(self, request, response):
        with self._lock:
            before = self._reset_count
            t_before = self._t_next
            self._reset_req.set()
            ok = self._reset_done.wait_for(
                lambda: self._reset_count > before or self._stop.is_set(), timeout=5.0
            )
            failed = self._reset_error
        response.success = bool(ok and not self._stop.is_set() and not failed)
        if failed:
            response.message = f"reset failed: {failed}"
        else:
            response.message = (
                f"reset to the static equilibrium at t = 0 (was t = {t_before:.3f} s)"
                if response.success
                else "reset did not complete within 5 s"
            )
        return response

    # ------------------------------------------------------------------ stepping thread
    def _apply_pending(self):
        with self._lock:
            mc, nc = self._pending_model, self._pending_node
            self._pending_model, self._pending_node = {}, {}
            if mc:
                self._model = self._model_next
        if mc:
            live = dict(mc)  # (rub switched on live engages inside the clearance: Stepper.update)
            try:
                if live:
                    self._stepper.update(live)
            except ParameterError as err:  # should not happen: validated already
                self.node.get_logger().error(f"could not apply {live}: {err}")
        if nc:
            self._node_vals.update(nc)

    def _advance(self, st, n):
        """``st.advance(n)``, logging when a live rub request engages (see Stepper.update)."""
        before = st.rub_engaged_at
        data = st.advance(n)
        if st.rub_engaged_at is not None and st.rub_engaged_at != before:
            self.node.get_logger().info(
                f"rub engaged at t = {st.rub_engaged_at:.6f} s (disk inside the clearance)"
            )
        return data

    def _do_reset(self):
        try:
            rotor = build_rotor(self._model, self._node_vals["rub_ready_substeps"])
            err = None
        except Exception as e:  # e.g. the current parameters need too small a time step
            rotor, err = None, e
        with self._lock:
            if rotor is not None:
                self._rotor = rotor
                self._stepper = rotor.stepper()
                self.stats["resets"] += 1
                self.state = "running"
                self.runaway_cause = ""
                self._reset_error = None
            else:
                self._reset_error = str(err)
                self.state = "runaway"
                self.runaway_cause = f"reset failed: {err}"
            self._reset_count += 1
            self._reset_done.notify_all()
        return rotor is not None

    def _step_loop(self):
        while not self._stop.is_set():
            try:
                self._step_loop_unsafe()
                return
            except Exception as err:  # never die silently: report (ERROR) and wait for a reset
                self.node.get_logger().error(f"stepper failed: {err!r}")
                with self._lock:
                    self.state = "runaway"
                    self.runaway_cause = f"internal error: {err!r}"
                try:
                    self.publish_diagnostics()
                except Exception:
                    pass

    def _step_loop_unsafe(self):
        log = self.node.get_logger()
        clock = self.node.get_clock()
        first = True
        anchor_mono = anchor_ns = None
        k_anchor = 0
        while not self._stop.is_set():
            if self._reset_req.is_set():
                self._reset_req.clear()
                if self._stop.is_set():
                    break
                self._apply_pending()
                if not self._do_reset():
                    self.publish_diagnostics()
                    continue
                first = True
            if self.state == "runaway":
                self._reset_req.wait(0.5)
                continue
            self._apply_pending()
            st = self._stepper
            fs = st.params["sim.fs_hz"]
            if first:  # (re)anchor the schedule at the current wall time
                anchor_mono, anchor_ns, k_anchor = time.monotonic(), clock.now().nanoseconds, st.k
                with self._lock:
                    self.state = "running"
                    self._period = {
                        "sim_s": 0.0,
                        "wall0": anchor_mono,
                        "compute_s": 0.0,
                        "overruns": 0,
                    }
            n = max(1, round(self._node_vals["block_s"] * fs))
            k0 = st.k
            c0 = time.perf_counter()
            failed = None
            try:
                data = self._advance(st, n)
            except RunawayError as err:
                data, failed = err.block, err
            compute = time.perf_counter() - c0
            m = int(data["t"].shape[0])
            deadline = anchor_mono + (k0 + m - k_anchor) / fs
            late = time.monotonic() - deadline
            with self._lock:
                self._period["compute_s"] += compute
                self._period["sim_s"] += m / fs
                if late > 0:
                    self.stats["overruns"] += 1
                    self._period["overruns"] += 1
                    self.stats["max_lateness_s"] = max(self.stats["max_lateness_s"], late)
            if late < 0:
                self._stop.wait(-late)
                if self._stop.is_set():
                    break
            if m:
                stamp = anchor_ns + round((k0 - k_anchor) * 1e9 / fs)
                self._handoff.clear()
                self._queue.put(_Block(k0, data, stamp, fs, first))
                self._speed_hz = float(data["speed_hz"][-1])
                # The integrator holds the GIL for a whole block: let the publisher send the
                # waveforms first (bounded: a slow publisher costs at most HANDOFF_S per block).
                self._handoff.wait(HANDOFF_S)
            self._t_next = st.t
            first = False
            if failed is not None:
                with self._lock:
                    self.state = "runaway"
                    self.runaway_cause = str(failed)
                log.error(
                    f"{failed}; waveforms stopped, call {C.reset_service(self.ns)} to restart"
                )
                self.publish_diagnostics()

    # ------------------------------------------------------------------ publishing thread
    def _publish_loop(self):
        imu = jst = None
        while not self._stop.is_set():
            try:
                b = self._queue.get(timeout=0.2)
            except queue.Empty:
                continue
            if b.reset or imu is None or imu.fs != b.fs:
                imu = Resampler(
                    b.fs, self._node_vals["imu_rate_hz"], 2 * len(C.SENSORS), antialias=True
                )
                jst = Resampler(b.fs, self._node_vals["joint_rate_hz"], 2, antialias=False)
            try:
                self._publish_block(b, imu, jst)
            except Exception as err:  # never let the publisher die silently
                if self._stop.is_set():
                    break
                self.node.get_logger().error(f"publishing failed: {err!r}")
            with self._lock:
                self.stats["blocks"] += 1
            if self.on_block is not None:
                self.on_block(b.k0, b.data["t"].shape[0])

    def _stamp(self, msg_header, ns_total):
        msg_header.stamp.sec = int(ns_total // 1_000_000_000)
        msg_header.stamp.nanosec = int(ns_total % 1_000_000_000)

    def _publish_block(self, b: _Block, imu: Resampler, jst: Resampler, dry: bool = False):
        """Publish one block: the waveforms first (then release the stepper), then the IMU and
        joint-state messages (one preallocated message per publisher, refilled: ``publish``
        serializes it at once). ``dry``: build everything, publish nothing (warm-up)."""
        n = int(b.data["t"].shape[0])
        for s, (pub, msg) in zip(C.SENSORS, self._waveform_messages(b)):
            if not dry:
                pub.publish(msg)
                with self._lock:
                    self.stats[f"samples_{s}"] += n
        self._handoff.set()
        d = b.data
        t0 = b.k0 / b.fs
        x = np.stack([d[f"{s}_{a}"] for s in C.SENSORS for a in ("ax", "ay")])
        t_imu, v = imu.process(b.k0, x)
        vals = v.tolist()
        for j, tm in enumerate(t_imu.tolist()):
            ns_ = b.stamp_ns + round((tm - t0) * 1e9)
            for i, s in enumerate(C.SENSORS):
                m = self._imu_msg[s]
                self._stamp(m.header, ns_)
                m.linear_acceleration.x = vals[2 * i][j]
                m.linear_acceleration.y = vals[2 * i + 1][j]
                if not dry:
                    self._imu_pub[s].publish(m)
        t_js, v = jst.process(b.k0, np.stack([d["shaft_angle"], d["speed_hz"] * (2 * math.pi)]))
        vals = v.tolist()
        m = self._js_msg
        for j, tm in enumerate(t_js.tolist()):
            self._stamp(m.header, b.stamp_ns + round((tm - t0) * 1e9))
            m.position = [vals[0][j]]
            m.velocity = [vals[1][j]]
            if not dry:
                self._js_pub.publish(m)

    def _waveform_messages(self, b: _Block):
        d = b.data
        out = []
        for s in C.SENSORS:
            cols = {
                "t": d["t"],
                "x": d[f"{s}_x"],
                "y": d[f"{s}_y"],
                "ax": d[f"{s}_ax"],
                "ay": d[f"{s}_ay"],
            }
            if s == "disk":
                cols["shaft_angle"] = d["shaft_angle"]
            rec = pack(self._fields[s], cols)
            msg = self._pc_cls()
            self._stamp(msg.header, b.stamp_ns)
            msg.header.frame_id = self._frames[s]
            to_pointcloud(msg, self._fields[s], rec, self._pfields[s])
            out.append((self._wave_pub[s], msg))
        return out

    def _new_imu(self, sensor):
        m = self._imu_cls()
        m.header.frame_id = self._frames[sensor]
        m.orientation_covariance[0] = -1.0  # orientation not provided (REP 145)
        m.angular_velocity_covariance[0] = -1.0  # angular velocity not provided
        return m

    def _new_js(self):
        m = self._js_cls()
        m.name = [C.SHAFT_JOINT]
        return m

    def _warm_up(self):
        """Load everything the first real block would (numba, scipy, message types)."""
        st = self._rotor.stepper()
        data = st.advance(max(1, round(self._node_vals["block_s"] * st.params["sim.fs_hz"])))
        fs = st.params["sim.fs_hz"]
        imu = Resampler(fs, self._node_vals["imu_rate_hz"], 2 * len(C.SENSORS), antialias=True)
        jst = Resampler(fs, self._node_vals["joint_rate_hz"], 2, antialias=False)
        self._publish_block(_Block(0, data, 0, fs, True), imu, jst, dry=True)

    # ------------------------------------------------------------------ diagnostics
    def diagnostics_values(self) -> dict:
        now = time.monotonic()
        with self._lock:
            per = self._period
            wall = max(now - per["wall0"], 1e-9)
            rtf = per["sim_s"] / wall
            load = per["compute_s"] / wall
            ov_last = per["overruns"]
            self._period = {"sim_s": 0.0, "wall0": now, "compute_s": 0.0, "overruns": 0}
            st = dict(self.stats)
            state, cause = self.state, self.runaway_cause
        p = self._model
        ss = self._stepper.step_stats()
        faults = [
            k
            for k, on in (
                ("inner_defect", p["inner_defect.enabled"]),
                ("outer_defect", p["outer_defect.enabled"]),
                ("rub", p["rub.enabled"]),
            )
            if on
        ]
        vals = {
            "state": state,
            "real_time_factor": f"{rtf:.4f}",
            "overruns": str(st["overruns"]),
            "overruns_last_period": str(ov_last),
            "max_lateness_s": f"{st['max_lateness_s']:.4f}",
            "compute_load": f"{load:.4f}",
            "blocks": str(st["blocks"]),
            "sim_time_s": f"{self._t_next:.4f}",
            "speed_hz": f"{self._speed_hz:.4f}",
            "fs_hz": f"{p['sim.fs_hz']:g}",
            "block_s": f"{self._node_vals['block_s']:g}",
            "substeps": str(self._stepper.substeps),
            "substeps_free": str(self._stepper.substeps_free),
            "contact_step_fraction": f"{ss['contact_step_fraction']:.4f}",
            "faults": ", ".join(faults) or "none",
            "publish_queue": str(self._queue.qsize()),
            "resets": str(st["resets"]),
            "last_change": self._last_change,
            "last_refusal": self._last_refusal,
            "runaway_cause": cause,
            **{f"samples_{s}": str(st[f"samples_{s}"]) for s in C.SENSORS},
        }
        return vals

    def publish_diagnostics(self):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        vals = self.diagnostics_values()
        st = DiagnosticStatus()
        st.name = C.twin_status_name(self.ns)
        st.hardware_id = self.ns
        if vals["state"] == "runaway":
            st.level = DiagnosticStatus.ERROR
            st.message = "runaway: " + vals["runaway_cause"]
        elif vals["state"] == "stopped":
            st.level = DiagnosticStatus.OK
            st.message = f"stopped after {vals['blocks']} blocks ({vals['overruns']} overruns)"
        elif vals["overruns_last_period"] != "0":
            st.level = DiagnosticStatus.WARN
            st.message = f"running late: {vals['overruns_last_period']} overruns in the last period (caught up)"
        elif vals["state"] == "starting":
            st.level = DiagnosticStatus.OK
            st.message = "starting"
        else:
            st.level = DiagnosticStatus.OK
            st.message = f"running, real-time factor {float(vals['real_time_factor']):.3f}, faults: {vals['faults']}"
        st.values = [KeyValue(key=k, value=v) for k, v in vals.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.node.get_clock().now().to_msg()
        arr.status = [st]
        with self._diag_lock:
            self._diag_pub.publish(arr)
