"""The viewer bridge node: the twin's topics -> rerun (``rotor-twin view``).

Threads
-------
* the executor (the caller's ``spin``): raw subscriptions whose callbacks only append the
  serialized bytes to a queue (bounded by bytes; the oldest are dropped and counted if the
  worker ever falls that far behind) -- a callback never waits for rerun or numpy;
* **worker** (``_work``): deserializes, decodes the PointCloud2 blocks and feeds
  :class:`rotor_twin.viz.TwinLogger` (rerun's own batcher thread does the encoding and the
  sending).

Geometry: the stator clearance circle and centre and the bearing geometry are not on the
topics. They come from ``cfg`` if given (the ``--preset/--config/--set`` of ``rotor-twin
view``), else from the twin node's ROS parameters (``<ns>/twin/get_parameters``, all model
keys; the stator centre is computed from them by the physics model exactly as the twin
does), fetched at start and again when ``/parameter_events`` reports a change of the twin's
model parameters.

Importing this module does not import rclpy.
"""

from __future__ import annotations

import collections
import threading
import time

from rotor_twin import contract as C

__all__ = ["ViewerBridge", "cpu_seconds"]

_SPEED_KEYS = {"speed_hz", "speed.ramp_to_hz", "speed.ramp_start_s", "speed.ramp_duration_s"}


class _ByteQueue:
    """FIFO of (topic, bytes, t_recv) bounded by total bytes; put never blocks."""

    def __init__(self, max_bytes: int):
        self.max_bytes = int(max_bytes)
        self._q = collections.deque()
        self._bytes = 0
        self._cv = threading.Condition()
        self.dropped = 0
        self.high_water = 0

    def put(self, item) -> None:
        n = len(item[1])
        with self._cv:
            self._q.append(item)
            self._bytes += n
            while self._bytes > self.max_bytes and len(self._q) > 1:
                old = self._q.popleft()
                self._bytes -= len(old[1])
                self.dropped += 1
            self.high_water = max(self.high_water, self._bytes)
            self._cv.notify()

    def get(self, timeout: float):
        with self._cv:
            if not self._q:
                self._cv.wait(timeout)
            if not self._q:
                return None
            item = self._q.popleft()
            self._bytes -= len(item[1])
            return item

    def __len__(self):
        return len(self._q)


class ViewerBridge:
    """Subscribe to one twin's topics and log them to rerun.

    Parameters
    ----------
    context : rclpy Context (initialised)
    namespace : the twin's namespace
    rec : rerun.RecordingStream (sinks attached)
    cfg : VizConfig or None
        Fixed geometry/settings; None: geometry from the twin's parameters, display settings
        from ``settings``.
    settings : dict of VizConfig display settings (orbit_revs, spectrum_channel, ...)
    params_wait_s : how long to hold the data back at start while waiting for the twin's
        parameters (they are applied whenever they arrive; the data are queued meanwhile)
    queue_mb : bound of the receive queue
    """

    def __init__(
        self,
        context,
        namespace,
        rec,
        cfg=None,
        settings=None,
        params_wait_s: float = 3.0,
        queue_mb: float = 128.0,
        blueprint_sender=None,
        log=None,
        overrides=None,
    ):
        self.context = context
        self.ns = C.normalize_namespace(namespace)
        self.rec = rec
        self.settings = dict(settings or {})
        self.fixed_cfg = cfg
        self.overrides = dict(overrides or {})
        self.params_wait_s = float(params_wait_s)
        self.queue = _ByteQueue(int(queue_mb * 1e6))
        self.blueprint_sender = blueprint_sender
        self.log = log or (lambda _msg: None)
        self.node = None
        self.logger = None
        self.feeder = None
        self._stop = threading.Event()
        self._worker = None
        self._params_event = threading.Event()
        self._params_values = None
        self._params_pending = False
        self._params_again = False
        self._params_lock = threading.Lock()
        self._param_client = None
        self._retry_timer = None
        self.received = collections.Counter()
        self.processed = collections.Counter()
        self.errors = collections.Counter()
        self.max_lag_s = 0.0
        self._lag_sum = 0.0
        self._lag_n = 0
        self.geometry_source = "none"
        self.t_start = None
        self._steady0 = None  # (cpu s, wall s) when the start-up backlog was logged
        self._steady1 = None

    # ------------------------------------------------------------------ setup
    def start(self) -> ViewerBridge:
        from diagnostic_msgs.msg import DiagnosticArray
        from rcl_interfaces.msg import ParameterEvent
        from rcl_interfaces.srv import GetParameters
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState, PointCloud2

        from rotor_twin.viz.config import VizConfig
        from rotor_twin.viz.feed import Feeder
        from rotor_twin.viz.logger import TwinLogger

        self.t_start = time.monotonic()
        self.node = Node(
            "viewer", namespace=self.ns, context=self.context, start_parameter_services=False
        )
        # the namespace after remapping (``--ros-args -r __ns:=/rig2``): the topics below are
        # absolute names built from it
        self.ns = C.normalize_namespace(self.node.get_namespace())
        cfg = self.fixed_cfg or VizConfig(**self.settings)
        if self.fixed_cfg is not None:
            self.geometry_source = cfg.geometry_source
        self.logger = TwinLogger(self.rec, cfg)
        self.feeder = Feeder(self.logger, self.ns)
        self._types = {}
        subs = []
        for s in C.SENSORS:
            subs.append((C.waveform_topic(self.ns, s), PointCloud2, C.WAVEFORM_QOS.profile()))
        for s in C.BEARING_SENSORS:
            subs.append((C.spectrum_topic(self.ns, s), PointCloud2, C.SPECTRUM_QOS.profile()))
        subs.append((C.joint_states_topic(self.ns), JointState, C.JOINT_STATES_QOS.profile()))
        diag_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=10,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        subs.append((C.DIAGNOSTICS_TOPIC, DiagnosticArray, diag_qos))
        self._subs = []
        for topic, cls, qos in subs:
            self._types[topic] = cls
            self._subs.append(
                self.node.create_subscription(cls, topic, self._make_cb(topic), qos, raw=True)
            )
        if self.fixed_cfg is None:
            self._param_client = self.node.create_client(
                GetParameters, f"{C.twin_node_name(self.ns)}/get_parameters"
            )
            self._subs.append(
                self.node.create_subscription(
                    ParameterEvent, "/parameter_events", self._on_param_event, QoSProfile(depth=100)
                )
            )
            self._retry_timer = self.node.create_timer(1.0, self._request_params)
            self._request_params()
        else:
            self._params_event.set()
        self._worker = threading.Thread(target=self._work, name="viewer-worker", daemon=True)
        self._worker.start()
        return self

    def _make_cb(self, topic):
        q = self.queue
        rc = self.received

        def cb(raw):
            rc[topic] += 1
            q.put((topic, raw, time.monotonic()))

        return cb

    # ------------------------------------------------------------------ twin parameters
    def _request_params(self):
        """(executor thread) ask the twin for its model parameters, if not already asking."""
        from rcl_interfaces.srv import GetParameters

        from rotor_twin.physics.params import SPECS

        with self._params_lock:
            if self._params_pending or self._stop.is_set():
                return
            if self._params_values is not None and not self._params_again:
                if self._retry_timer is not None:
                    self._retry_timer.cancel()
                return
            if not self._param_client.service_is_ready():
                return  # the timer retries
            self._params_pending = True
            self._params_again = False
        fut = self._param_client.call_async(GetParameters.Request(names=list(SPECS)))
        fut.add_done_callback(self._on_params)

    def _on_params(self, fut):
        from rclpy.parameter import parameter_value_to_python

        from rotor_twin.physics.params import SPECS

        with self._params_lock:
            self._params_pending = False
        try:
            res = fut.result()
        except Exception as err:  # noqa: BLE001 (the twin went away or refused: the timer retries; logged)
            self.errors["params"] += 1
            self.log(f"twin parameters: request failed ({err.__class__.__name__})")
            return
        names = list(SPECS)
        values = {n: parameter_value_to_python(v) for n, v in zip(names, res.values, strict=False)}
        with self._params_lock:
            self._params_values = {k: v for k, v in values.items() if v is not None}
        self._params_event.set()

    def _on_param_event(self, ev):
        if ev.node != C.twin_node_name(self.ns):
            return
        keys = {p.name for p in list(ev.changed_parameters) + list(ev.new_parameters)}
        from rotor_twin.physics.params import SPECS

        if any(k in SPECS and k not in _SPEED_KEYS for k in keys):
            with self._params_lock:
                self._params_again = True
            if self._retry_timer is not None and self._retry_timer.is_canceled():
                self._retry_timer.reset()
            self._request_params()

    def _apply_params(self, first: bool):
        """(worker) turn the fetched parameter values into a VizConfig."""
        from rotor_twin.viz.config import VizConfig
        from rotor_twin.viz.convert import params_from_twin_values

        with self._params_lock:
            values = self._params_values
        self._params_event.clear()
        if values is None:
            return
        from rotor_twin.errors import RotorTwinError

        params = params_from_twin_values(values)
        if params is None:
            self.log(
                "twin parameters: not a valid parameter set; drawing without the stator geometry"
            )
            return
        src = f"the twin's ROS parameters ({C.twin_node_name(self.ns)})"
        if self.overrides:
            try:
                params = params.with_updates(self.overrides)
                src += " with --set"
            except RotorTwinError as err:
                self.log(
                    f"--set does not apply to the twin's parameters ({err}); using them unchanged"
                )
        cfg = VizConfig.from_params(params, source=src, **self.settings)
        if cfg == self.logger.cfg:
            return
        self.logger.update_config(cfg)
        self.geometry_source = src
        if self.blueprint_sender is not None:
            self.blueprint_sender(cfg, first)
        what = (
            f"stator clearance {cfg.clearance_m * 1e6:.3g} um at "
            f"({cfg.stator_center_m[0] * 1e6:.3g}, {cfg.stator_center_m[1] * 1e6:.3g}) um"
            if cfg.has_stator
            else "no rub (no stator circle)"
        )
        self.log(
            f"geometry from {src}: {what}; bearing BPFO {cfg.fault_orders['bpfo']:.3f}x, BPFI "
            f"{cfg.fault_orders['bpfi']:.3f}x"
        )

    # ------------------------------------------------------------------ worker
    def _work(self):
        from rclpy.serialization import deserialize_message

        if self.fixed_cfg is None:
            self._params_event.wait(self.params_wait_s)
            if self._params_event.is_set():
                self._apply_params(first=True)
            else:
                self.log(
                    f"no answer from {C.twin_node_name(self.ns)} within {self.params_wait_s:g} s: "
                    "drawing without the stator geometry until its parameters arrive"
                )
        if self.blueprint_sender is not None and self.geometry_source == "none":
            self.blueprint_sender(self.logger.cfg, True)
        self.logger.log_static()
        while True:
            if self._params_event.is_set() and self.fixed_cfg is None:
                self._apply_params(first=False)
            item = self.queue.get(0.2)
            if item is None:
                if self._stop.is_set():
                    break
                continue
            topic, raw, t_recv = item
            try:
                msg = deserialize_message(raw, self._types[topic])
                self.feeder.feed(topic, msg)
                self.processed[topic] += 1
                if self._steady0 is None and topic.endswith("/waveform") and len(self.queue) == 0:
                    self._steady0 = (cpu_seconds(), time.monotonic())  # start-up backlog done
            except Exception as err:  # noqa: BLE001 (one bad message must not stop the viewer; logged)
                self.errors[topic] += 1
                if self.errors[topic] == 1:
                    self.log(f"{topic}: cannot use a message ({err.__class__.__name__}: {err})")
            lag = time.monotonic() - t_recv
            self._lag_sum += lag
            self._lag_n += 1
            if lag > self.max_lag_s:
                self.max_lag_s = lag

    # ------------------------------------------------------------------ teardown
    def stop(self, drain_timeout: float = 10.0) -> None:
        """Stop receiving, log what is queued (up to ``drain_timeout``), flush."""
        if self._steady1 is None:
            self._steady1 = (cpu_seconds(), time.monotonic())
        for s in getattr(self, "_subs", []):
            self.node.destroy_subscription(s)
        self._subs = []
        if self._retry_timer is not None:
            self._retry_timer.cancel()
        end = time.monotonic() + drain_timeout
        while (
            len(self.queue)
            and time.monotonic() < end
            and self._worker is not None
            and self._worker.is_alive()
        ):
            time.sleep(0.02)
        self._stop.set()
        if self._worker is not None:
            self._worker.join(max(0.5, end - time.monotonic()))
            if not self._worker.is_alive() and self.logger is not None:
                self.logger.flush()  # the buffered Poincaré points and shaft speeds
            self._worker = None
        if self.node is not None:
            self.node.destroy_node()
            self.node = None

    def steady_cpu_fraction(self):
        """CPU of this process (all threads, rerun's included) per wall second, from the moment
        the start-up backlog was logged (the queue ran empty after the first waveform block)
        to the stop: the cost of keeping up with the stream."""
        if self._steady0 is None:
            return None
        c1, w1 = self._steady1 or (cpu_seconds(), time.monotonic())
        dw = w1 - self._steady0[1]
        return (c1 - self._steady0[0]) / dw if dw > 0 else None

    def stats(self) -> dict:
        lg = self.logger
        c = dict(lg.counts) if lg is not None else {}
        return {
            "namespace": self.ns,
            "geometry": self.geometry_source,
            "received": dict(self.received),
            "processed": dict(self.processed),
            "dropped": self.queue.dropped,
            "queue_high_water_mb": self.queue.high_water / 1e6,
            "errors": dict(self.errors),
            "samples": {s: c.get(f"samples/{s}", 0) for s in C.SENSORS},
            "accel_rows": {s: c.get(f"accel_rows/{s}", 0) for s in C.SENSORS},
            "poincare": {s: c.get(f"poincare/{s}", 0) for s in C.SENSORS},
            "alarms": c.get("alarms", 0),
            "mean_lag_s": (self._lag_sum / self._lag_n) if self._lag_n else 0.0,
            "max_lag_s": self.max_lag_s,
            "steady_cpu_fraction": self.steady_cpu_fraction(),
            "sim_t_first": None if lg is None or lg.t_first is None else float(lg.t_first),
            "sim_t_last": None if lg is None or lg.t_last is None else float(lg.t_last),
            "counts": c,
        }


def cpu_seconds() -> float:
    """User + system CPU time of this process so far (s)."""
    import os

    t = os.times()
    return t.user + t.system
