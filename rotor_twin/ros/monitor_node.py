"""The monitor node: feeds the twin's waveforms to :class:`rotor_twin.monitor.Monitor`.

Subscribes to ``<ns>/<sensor>/waveform`` (all three sensors; the shaft speed comes from the
disk's ``shaft_angle``, so no joint-state subscription keeps the twin pacing them); publishes
``<ns>/<bearing>/envelope_spectrum`` at each monitor update and ``/diagnostics`` (one status
per (sensor, fault), plus ``<ns>/monitor: stream``) about once a second and at once when an
alarm changes.

The node translates: messages in (taken serialized and read with numpy,
:mod:`rotor_twin.ros.monitor_wire`), parameters, the twin's bearing geometry (its parameter
service), spectra and diagnostics out. Matching the three sensors' blocks, gaps, restarts and
joining a running stream are :class:`rotor_twin.monitor.stream.BlockStream`'s (see there);
the diagnostics' content is :mod:`rotor_twin.monitor.status`'s.
"""

from __future__ import annotations

import time
from typing import Any

from rotor_twin import contract as C
from rotor_twin.contract.pointcloud import pack, pointfields, to_pointcloud
from rotor_twin.errors import ParameterError
from rotor_twin.ros.monitor_wire import WaveformReader
from rotor_twin.ros.runtime import clock_ns

# rotor_twin.monitor (numba, scipy.signal: ~2 s to import) is imported once the node's
# endpoints exist, so that discovery matches them meanwhile (see MonitorNode.__init__)

__all__ = ["MonitorNode", "MONITOR_PARAM"]

#: the monitor's own waveform reader keeps this many blocks per sensor (10 s at 50 ms; the
#: contract's depth is 100): blocks that arrive while it imports and warms up its kernels wait
READER_DEPTH = 200

MONITOR_PARAM = {p.key: p for p in C.MONITOR_PARAMS}
_GEOMETRY_KEYS = ("bearing.n_balls", "bearing.ball_diameter_m", "bearing.pitch_diameter_m")


def _unknown(key: str, value: Any) -> ParameterError:
    return ParameterError(
        key, value, "unknown monitor node parameter; allowed: " + ", ".join(MONITOR_PARAM)
    )


def node_values(ns: str, node_params: dict | None) -> dict:
    """The monitor's parameter values: the defaults, ``node_params`` validated over them."""
    vals = {p.key: p.default for p in C.MONITOR_PARAMS}
    for k, v in (node_params or {}).items():
        if k not in MONITOR_PARAM:
            raise _unknown(k, v)
        vals[k] = MONITOR_PARAM[k].coerce(v)
    vals["namespace"] = ns
    ratio = vals["window_s"] / vals["update_s"]
    if abs(ratio - round(ratio)) > 1e-6:
        raise ParameterError(
            "update_s", vals["update_s"], f"allowed: a divisor of window_s = {vals['window_s']:g} s"
        )
    return vals


class MonitorNode:
    """The monitor as an rclpy node (``self.node``)."""

    def __init__(
        self,
        namespace: str = C.DEFAULT_NAMESPACE,
        node_params: dict | None = None,
        context: Any = None,
        bearing_timeout_s: float = 10.0,
        check_conflict_s: float | None = None,
    ) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rcl_interfaces.msg import ParameterDescriptor
        from rclpy.node import Node
        from sensor_msgs.msg import PointCloud2

        vals = node_values(C.normalize_namespace(namespace), node_params)
        self.node = node = Node(C.MONITOR_NODE, namespace=vals["namespace"], context=context)
        # the namespace after remapping (``--ros-args -r __ns:=/rig2``): names, frames, ids
        self.ns = ns = C.normalize_namespace(node.get_namespace())
        vals["namespace"] = ns
        self.params = vals
        if check_conflict_s is None:
            from rotor_twin.ros.runtime import CONFLICT_CHECK_S as check_conflict_s
        for p in C.MONITOR_PARAMS:
            node.declare_parameter(
                p.key,
                vals[p.key],
                ParameterDescriptor(
                    description=f"{p.doc}; {p.allowed()}; fixed while running", dynamic_typing=True
                ),
            )
        node.add_on_set_parameters_callback(self._on_set)
        self._clock = node.get_clock()
        axis = "a" + vals["axis"]
        self.stream: Any = None  # the BlockStream, made once rotor_twin.monitor is imported
        self.events: list = []  # (wall time, Verdict) of every alarm change
        self.on_verdicts = None  # optional hook(list of Verdict)

        self._pc_cls = PointCloud2
        need = ("t", axis, "shaft_angle")
        # serialized (raw): read with numpy, no message objects per block (issue 18)
        wave_qos = C.WAVEFORM_QOS.profile()
        wave_qos.depth = max(wave_qos.depth, READER_DEPTH)
        self._subs = [
            node.create_subscription(
                PointCloud2,
                f"{s}/waveform",
                self._waveform_callback(s, WaveformReader(s, need)),
                wave_qos,
                raw=True,
            )
            for s in C.SENSORS
        ]
        self._spec_pub = {
            s: node.create_publisher(
                PointCloud2, f"{s}/envelope_spectrum", C.SPECTRUM_QOS.profile()
            )
            for s in C.BEARING_SENSORS
        }
        self._diag_pub = node.create_publisher(
            DiagnosticArray, C.DIAGNOSTICS_TOPIC, C.DIAGNOSTICS_QOS.profile()
        )
        self._spec_fields = C.spectrum_fields()
        self._spec_pfields = pointfields(self._spec_fields)
        self._frames = {s: C.frame_id(ns, s) for s in C.SENSORS}

        from rotor_twin.monitor.stream import BlockStream, warm_up  # the ~2 s import

        self.stream = BlockStream(
            C.SENSORS,
            "disk",
            axis,
            self._monitor_config,
            now_ns=clock_ns(self._clock),
            log=self._log,
            backlog_s=bearing_timeout_s + 2.0,
        )
        self.stream.on_verdicts = self._on_verdicts

        # bearing geometry
        self._geometry_note = ""
        self._bearing_deadline: float | None = None
        self._bearing_timeout = bearing_timeout_s
        self._param_client = None
        self._param_future = None
        if vals["bearing"] != "twin":
            from rotor_twin.analysis.bearing_frequencies import get_bearing

            self.stream.geometry = get_bearing(vals["bearing"])
            self._geometry_note = vals["bearing"]
        else:
            from rcl_interfaces.srv import GetParameters

            self._param_client = node.create_client(GetParameters, f"{C.TWIN_NODE}/get_parameters")
        self._timer = node.create_timer(vals["diagnostics_period_s"], self.publish_diagnostics)
        # the compiled kernels loaded after the endpoints exist: discovery (its own threads)
        # matches the subscriptions meanwhile, and up's twin, waiting for them, starts sooner;
        # blocks arriving now wait in the reader's history (READER_DEPTH)
        try:
            warm_up()
        except BaseException:
            node.destroy_node()
            raise
        # another monitor in this namespace? Watched all the time (runtime.PublisherWatch);
        # the newcomer window counts from here: subscribed and publishing (after the warm-up)
        from rotor_twin.ros.runtime import PublisherWatch

        self._watch = (
            PublisherWatch(
                node,
                C.spectrum_topic(ns, "bearing_left"),
                "another monitor",
                on_conflict=lambda: None,  # the command reads .conflict and stops
                since=time.monotonic(),
                own=1,
                newcomer_s=float(check_conflict_s),
            )
            if check_conflict_s > 0
            else None
        )
        self._geo_timer = (
            node.create_timer(0.5, self._resolve_bearing) if self._param_client else None
        )

    # ------------------------------------------------------------------ state for the command
    @property
    def conflict(self) -> str | None:
        """Why this monitor must stop: another monitor already publishes in its namespace and
        this one is the newcomer (see :class:`rotor_twin.ros.runtime.PublisherWatch`)."""
        return None if self._watch is None else self._watch.conflict

    def stream_seconds(self) -> float:
        """Seconds of stream analysed so far (samples per sensor / fs)."""
        return self.stream.stream_seconds()

    @property
    def monitor(self) -> Any:
        """The :class:`rotor_twin.monitor.Monitor` (None until the sample rate is known)."""
        return self.stream.monitor

    @property
    def fs(self) -> float | None:
        return self.stream.fs

    @property
    def stats(self) -> dict:
        """Counters: gaps, missing_samples, restarts, samples, dropped."""
        return self.stream.stats

    # ------------------------------------------------------------------ parameters
    def _on_set(self, params: list) -> Any:
        from rcl_interfaces.msg import SetParametersResult

        for p in params:
            if p.name not in MONITOR_PARAM:
                err = ParameterError(
                    p.name,
                    p.value,
                    "unknown monitor parameter; allowed: " + ", ".join(MONITOR_PARAM),
                )
            elif p.value != self.params.get(p.name):
                err = ParameterError(
                    p.name,
                    p.value,
                    "cannot change while running (restart the monitor with the new value)",
                )
            else:
                continue
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ bearing geometry (twin)
    def _resolve_bearing(self) -> None:
        if self.stream.geometry is not None:
            if self._geo_timer is not None:
                self._geo_timer.cancel()
            return
        now = time.monotonic()
        if self._bearing_deadline is None and self.stream.last_rx_s is not None:
            self._bearing_deadline = now + self._bearing_timeout
        assert self._param_client is not None
        if self._param_future is None and self._param_client.service_is_ready():
            from rcl_interfaces.srv import GetParameters

            self._param_future = self._param_client.call_async(
                GetParameters.Request(names=list(_GEOMETRY_KEYS))
            )
            self._param_future.add_done_callback(self._on_geometry)
        if (
            self._bearing_deadline is not None
            and now > self._bearing_deadline
            and self.stream.geometry is None
        ):
            from rotor_twin.analysis.bearing_frequencies import get_bearing

            self.stream.geometry = get_bearing("paper")
            self._geometry_note = "paper (the twin's parameters did not answer)"
            self.node.get_logger().warning(
                "bearing geometry: no answer from the twin; using the 'paper' bearing"
            )

    def _on_geometry(self, fut: Any) -> None:
        try:
            vals = list(fut.result().values)
            n, d, D = (
                int(vals[0].integer_value),
                float(vals[1].double_value),
                float(vals[2].double_value),
            )
            from rotor_twin.analysis.bearing_frequencies import BearingGeometry

            self.stream.geometry = BearingGeometry(n, d, D, 0.0, "twin")
            self._geometry_note = f"twin: {n} balls, d {d * 1e3:g} mm, D {D * 1e3:g} mm"
            self.node.get_logger().info(f"bearing geometry from the twin: {self._geometry_note}")
        except Exception as err:  # noqa: BLE001 (no or malformed answer: logged, retried)
            self.node.get_logger().warning(
                f"bearing geometry from the twin failed: {err!r}; retrying"
            )
            self._param_future = None

    def _monitor_config(self, fs: float, geometry: Any) -> Any:
        from rotor_twin.monitor import ChannelConfig, MonitorConfig

        p = self.params
        return MonitorConfig(
            fs=fs,
            bearing=geometry,
            channels=[
                ChannelConfig("bearing_left"),
                ChannelConfig("bearing_right"),
                ChannelConfig("disk", role="disk"),
            ],
            window_s=p["window_s"],
            update_s=p["update_s"],
            persistence=p["persistence"],
            clear_persistence=p["clear_persistence"],
            detect_ball=p["detect_ball"],
        )

    # ------------------------------------------------------------------ input
    def _waveform_callback(self, sensor: str, reader: WaveformReader) -> Any:
        def on_waveform(raw: bytes) -> None:
            stream = self.stream  # made after the subscriptions (see __init__)
            try:
                stamp_ns, cols = reader.read(raw)
                stream.add(sensor, cols, stamp_ns)
            except Exception as err:  # noqa: BLE001 (a bad message must not stop the monitor)
                stream.stats["dropped"] += 1
                self.node.get_logger().error(
                    f"{sensor} waveform not usable: {err}", throttle_duration_sec=5.0
                )

        return on_waveform

    def _log(self, level: str, msg: str) -> None:
        # one call site per severity: rclpy's logger refuses a site whose severity changes
        if level == "warning":
            self.node.get_logger().warning(msg)
        else:
            self.node.get_logger().info(msg)

    def _on_verdicts(self, verdicts: list) -> None:
        from rotor_twin.monitor.status import fmt

        self._publish_spectra()
        changed = [v for v in verdicts if v.changed]
        for v in changed:
            self.events.append((time.time(), v))
            self.node.get_logger().info(
                f"alarm {v.sensor}/{v.fault}: {v.previous} -> {v.level} at t = {v.t:.2f} s "
                f"(score {fmt(v.score)})"
            )
        if self.on_verdicts is not None:
            self.on_verdicts(verdicts)
        if changed:
            self.publish_diagnostics()

    # ------------------------------------------------------------------ output
    def _publish_spectra(self) -> None:
        assert self.monitor is not None
        for s, sp in self.monitor.latest_spectra().items():
            if s not in self._spec_pub:
                continue
            rec = pack(
                self._spec_fields,
                {"frequency": sp.freqs_hz, "amplitude": sp.amplitude, "floor": sp.floor},
            )
            msg = self._pc_cls()
            ns_ = self.stream.stamp_of(sp.t)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns_), 1_000_000_000)
            msg.header.frame_id = self._frames[s]
            to_pointcloud(msg, self._spec_fields, rec, self._spec_pfields)
            self._spec_pub[s].publish(msg)

    def _statuses(self) -> list:
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        lv = {
            "ok": DiagnosticStatus.OK,
            "warn": DiagnosticStatus.WARN,
            "error": DiagnosticStatus.ERROR,
            "stale": DiagnosticStatus.STALE,
        }

        def status(name: str, hardware_id: str, st: tuple[str, str, dict]) -> Any:
            level, message, vals = st
            return DiagnosticStatus(
                level=lv[level],
                name=name,
                message=message,
                hardware_id=hardware_id,
                values=[KeyValue(key=k, value=v) for k, v in vals.items()],
            )

        from rotor_twin.monitor.status import fault_status, stream_status

        mon = self.monitor
        states = mon.state() if mon is not None else {}
        out = []
        for sensor in C.SENSORS:
            for fault in C.FAULTS_OF[sensor]:
                if fault == "ball" and not self.params["detect_ball"]:
                    continue
                out.append(
                    status(
                        C.monitor_status_name(self.ns, sensor, fault),
                        C.monitor_hardware_id(self.ns, sensor),
                        fault_status(sensor, fault, states.get((sensor, fault)), mon),
                    )
                )
        stream = stream_status(
            self.stream,
            self._clock.now().nanoseconds * 1e-9,
            speed_hz=self.stream.speed_hz,
            bearing=self._geometry_note or "waiting for the twin",
            waiting_for=C.waveform_topic(self.ns, "disk"),
        )
        out.append(status(C.stream_status_name(self.ns), self.ns, stream))
        return out

    def publish_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        arr = DiagnosticArray()
        arr.header.stamp = self._clock.now().to_msg()
        arr.status = self._statuses()
        self._diag_pub.publish(arr)

    def destroy(self) -> None:
        self.node.destroy_node()
