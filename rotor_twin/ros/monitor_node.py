"""The monitor node: feeds the twin's waveforms to :class:`rotor_twin.monitor.Monitor`.

Subscribes to ``<ns>/<sensor>/waveform`` (all three sensors) and ``<ns>/shaft/joint_states``;
publishes ``<ns>/<bearing>/envelope_spectrum`` at each monitor update and ``/diagnostics``
(one status per (sensor, fault), plus ``<ns>/monitor: stream``) about once a second and at
once when an alarm changes.

The three sensors' blocks are matched by their first sample index ``round(t[0] * fs)`` and
fed together. Every block's ``t`` is checked: a discontinuity inside a block or between
consecutive blocks of a sensor is a *gap* (counted, reported, WARN on the stream status
for 10 s); since the monitor library assumes a gapless stream, its analysis then restarts
from the next block. ``t`` going back to near 0 is a *restart* (the twin was reset): the
analysis restarts too, without a gap.  Joining a running stream, the three subscriptions
match one by one, so the first blocks may reach only some of them: a block some sensor
missed is skipped (logged), not counted as a gap, until ``JOIN_BLOCKS`` blocks have arrived
complete (discovery of a DDS reader by a writer and of the writer by the
reader are separate events, so the first blocks of one topic can be irregular); after that
every missing sample is a gap.
"""

from __future__ import annotations

import json
import math
import time
from collections import deque

import numpy as np

from rotor_twin.errors import ParameterError
from rotor_twin import contract as C
from rotor_twin.contract.pointcloud import decode, pack, pointfields, to_pointcloud

__all__ = ["MonitorNode", "MONITOR_PARAM", "JOIN_BLOCKS"]

#: complete blocks (every sensor) after which the stream counts as joined: before, blocks that
#: some sensor missed are skipped as part of joining, not reported as gaps
JOIN_BLOCKS = 10

MONITOR_PARAM = {p.key: p for p in C.MONITOR_PARAMS}
_SCORE_UNIT = {
    "inner_race": "dB",
    "outer_race": "dB",
    "ball": "dB",
    "cage": "dB",
    "rub": "points",
    "severity": "mm/s",
}
_FREQ_KEY = {
    "inner_race": ("bpfi", 1.0),
    "outer_race": ("bpfo", 1.0),
    "ball": ("bsf", 2.0),
    "cage": ("ftf", 1.0),
}
_GEOMETRY_KEYS = ("bearing.n_balls", "bearing.ball_diameter_m", "bearing.pitch_diameter_m")
GAP_WARN_S = 10.0
STALE_S = 2.0


def _steady_clock():  # noqa: ANN202 (rclpy is imported lazily)
    """A steady clock for the graph watch (it must run with use_sim_time before /clock)."""
    from rclpy.clock import Clock, ClockType

    return Clock(clock_type=ClockType.STEADY_TIME)


def _fmt(v, nd=4):
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.{nd}g}" if math.isfinite(v) else ""
    return str(v)


def _warm_up():
    """Load the monitor's compiled kernels (numba cache) before subscribing, so that the
    first real block does not stall the executor for a second."""
    from rotor_twin.monitor import ChannelConfig, Monitor, MonitorConfig

    fs = 2560.0
    mon = Monitor(
        MonitorConfig(
            fs=fs,
            channels=[ChannelConfig("b"), ChannelConfig("d", role="disk")],
            window_s=1.0,
            update_s=0.5,
            segment_s=0.5,
        )
    )
    n = int(1.6 * fs)
    rng = np.random.default_rng(0)
    phi = 2 * math.pi * 30.0 * np.arange(n) / fs
    mon.feed({"b": rng.standard_normal(n), "d": rng.standard_normal(n)}, shaft_angle=phi)


class MonitorNode:
    """The monitor as an rclpy node (``self.node``)."""

    def __init__(
        self,
        namespace: str = C.DEFAULT_NAMESPACE,
        node_params: dict | None = None,
        context=None,
        bearing_timeout_s: float = 10.0,
        check_conflict_s: float | None = None,
    ):
        from diagnostic_msgs.msg import DiagnosticArray
        from rcl_interfaces.msg import ParameterDescriptor
        from rclpy.node import Node
        from sensor_msgs.msg import JointState, PointCloud2

        ns = C.normalize_namespace(namespace)
        self.ns = ns
        vals = {p.key: p.default for p in C.MONITOR_PARAMS}
        for k, v in (node_params or {}).items():
            if k not in MONITOR_PARAM:
                raise ParameterError(
                    k, v, "unknown monitor node parameter; allowed: " + ", ".join(MONITOR_PARAM)
                )
            vals[k] = MONITOR_PARAM[k].coerce(v)
        vals["namespace"] = ns
        ratio = vals["window_s"] / vals["update_s"]
        if abs(ratio - round(ratio)) > 1e-6:
            raise ParameterError(
                "update_s",
                vals["update_s"],
                f"allowed: a divisor of window_s = {vals['window_s']:g} s",
            )
        self.node = node = Node(C.MONITOR_NODE, namespace=ns, context=context)
        # the namespace after remapping (``--ros-args -r __ns:=/rig2``): names, frames, ids
        self.ns = ns = C.normalize_namespace(node.get_namespace())
        vals["namespace"] = ns
        self.params = vals
        if check_conflict_s is None:
            from rotor_twin.ros.runtime import CONFLICT_CHECK_S as check_conflict_s
        self._conflict_window_s = float(check_conflict_s)
        #: set when another monitor publishes in this namespace and this one is the newcomer
        #: (found within ``check_conflict_s`` of its start): the process stops with this reason
        self.conflict: str | None = None
        self._conflict_warned = False
        try:
            _warm_up()
        except BaseException:
            node.destroy_node()
            raise
        for p in C.MONITOR_PARAMS:
            node.declare_parameter(
                p.key,
                vals[p.key],
                ParameterDescriptor(
                    description=f"{p.doc}; {p.allowed()}; fixed while running", dynamic_typing=True
                ),
            )
        node.add_on_set_parameters_callback(self._on_set)

        self._pc_cls = PointCloud2
        self._subs = [
            node.create_subscription(
                PointCloud2,
                f"{s}/waveform",
                lambda m, s=s: self._on_waveform(s, m),
                C.WAVEFORM_QOS.profile(),
            )
            for s in C.SENSORS
        ]
        self._js_sub = node.create_subscription(
            JointState, "shaft/joint_states", self._on_joint_state, C.JOINT_STATES_QOS.profile()
        )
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

        # bearing geometry
        self._geometry = None
        self._geometry_note = ""
        self._bearing_deadline = None
        self._bearing_timeout = bearing_timeout_s
        self._param_client = None
        self._param_future = None
        if vals["bearing"] != "twin":
            from rotor_twin.analysis.bearing_frequencies import get_bearing

            self._geometry = get_bearing(vals["bearing"])
            self._geometry_note = vals["bearing"]
        else:
            from rcl_interfaces.srv import GetParameters

            self._param_client = node.create_client(GetParameters, f"{C.TWIN_NODE}/get_parameters")
        # stream state
        self.monitor = None
        self.fs = None
        self._next_k = {s: None for s in C.SENSORS}
        self._epoch = {s: 0 for s in C.SENSORS}
        self._analysis_epoch = 0
        self._pending: dict[int, dict] = {}
        self._complete_blocks = (
            0  # blocks every sensor delivered (JOIN_BLOCKS: the stream is joined)
        )
        self._feed_next = None
        self._block_stamp = None  # (t0, stamp_ns) of the last block fed
        self.stats = {"gaps": 0, "missing_samples": 0, "restarts": 0, "samples": 0, "dropped": 0}
        self._last_gap = ""
        self._last_gap_wall = None
        self._gap_keys = deque(maxlen=64)
        self._backlog = deque()  # blocks that arrived before the bearing geometry was known
        self._last_rx_wall = None
        self._speed_hz = None
        self._stream_t = None
        self._lag = None
        self._notes_seen = 0
        self.events = []  # (wall time, Verdict) of every alarm change
        self.on_verdicts = None  # optional hook(list of Verdict)
        self._timer = node.create_timer(vals["diagnostics_period_s"], self.publish_diagnostics)
        self._graph_timer = (
            node.create_timer(0.25, self._watch_graph, clock=_steady_clock())
            if check_conflict_s > 0
            else None
        )
        # the newcomer window counts from here: subscribed and publishing (after the warm-up)
        self._t_start = time.monotonic()
        self._geo_timer = (
            node.create_timer(0.5, self._resolve_bearing) if self._param_client else None
        )

    # ------------------------------------------------------------------ another monitor?
    def _watch_graph(self) -> None:
        """Look for another monitor in this namespace (another publisher of an envelope
        spectrum topic), continuously: the monitor subscribes and publishes at once instead of
        looking for a while first. Found within ``check_conflict_s`` of the start (discovery on
        a busy machine takes up to ~3 s), this monitor is the newcomer: :attr:`conflict` says
        why and the process stops. Found later (both were alone when they started, e.g. two
        networks joined), it is logged once: the newcomer stops itself."""
        topic = C.spectrum_topic(self.ns, "bearing_left")
        if self.node.count_publishers(topic) <= 1:  # our own publisher
            return
        why = (
            f"--namespace {self.ns}: another monitor is already publishing {topic} on this ROS "
            "domain; stop it, or use another --namespace or ROS_DOMAIN_ID"
        )
        if time.monotonic() - self._t_start <= self._conflict_window_s:
            self.conflict = why
            if self._graph_timer is not None:
                self._graph_timer.cancel()
        elif not self._conflict_warned:
            self._conflict_warned = True
            self.node.get_logger().warning(
                f"a second monitor appeared in {self.ns} (publishing {topic}); this one keeps "
                "running, the newcomer stops"
            )

    def stream_seconds(self) -> float:
        """Seconds of stream analysed so far (samples per sensor / fs)."""
        return self.stats["samples"] / self.fs if self.fs else 0.0

    # ------------------------------------------------------------------ parameters
    def _on_set(self, params):
        from rcl_interfaces.msg import SetParametersResult

        for p in params:
            spec = MONITOR_PARAM.get(p.name)
            if spec is None:
                return SetParametersResult(
                    successful=False,
                    reason=str(
                        ParameterError(
                            p.name,
                            p.value,
                            "unknown monitor parameter; allowed: " + ", ".join(MONITOR_PARAM),
                        )
                    ),
                )
            if p.value != self.params.get(p.name):
                return SetParametersResult(
                    successful=False,
                    reason=str(
                        ParameterError(
                            p.name,
                            p.value,
                            "cannot change while running (restart the monitor with the new value)",
                        )
                    ),
                )
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ bearing geometry (twin)
    def _resolve_bearing(self):
        if self._geometry is not None:
            if self._geo_timer is not None:
                self._geo_timer.cancel()
            return
        now = time.monotonic()
        if self._bearing_deadline is None and self._last_rx_wall is not None:
            self._bearing_deadline = now + self._bearing_timeout
        if self._param_future is None and self._param_client.service_is_ready():
            from rcl_interfaces.srv import GetParameters

            self._param_future = self._param_client.call_async(
                GetParameters.Request(names=list(_GEOMETRY_KEYS))
            )
            self._param_future.add_done_callback(self._on_geometry)
        if (
            self._bearing_deadline is not None
            and now > self._bearing_deadline
            and self._geometry is None
        ):
            from rotor_twin.analysis.bearing_frequencies import get_bearing

            self._geometry = get_bearing("paper")
            self._geometry_note = "paper (the twin's parameters did not answer)"
            self.node.get_logger().warning(
                "bearing geometry: no answer from the twin; using the 'paper' bearing"
            )

    def _on_geometry(self, fut):
        try:
            vals = [p for p in fut.result().values]
            n, d, D = (
                int(vals[0].integer_value),
                float(vals[1].double_value),
                float(vals[2].double_value),
            )
            from rotor_twin.analysis.bearing_frequencies import BearingGeometry

            self._geometry = BearingGeometry(n, d, D, 0.0, "twin")
            self._geometry_note = f"twin: {n} balls, d {d * 1e3:g} mm, D {D * 1e3:g} mm"
            self.node.get_logger().info(f"bearing geometry from the twin: {self._geometry_note}")
        except Exception as err:  # noqa: BLE001 (no or malformed answer: logged, retried)
            self.node.get_logger().warning(
                f"bearing geometry from the twin failed: {err!r}; retrying"
            )
            self._param_future = None

    # ------------------------------------------------------------------ input
    def _on_joint_state(self, msg):
        if msg.velocity:
            self._speed_hz = float(msg.velocity[0]) / (2 * math.pi)

    def _gap(self, sensor, k_from, k_to, what):
        """Report samples ``k_from .. k_to - 1`` missing (or unusable) on ``sensor``; a gap
        seen on several sensors (the usual case: a lost block of each) counts once."""
        key = (int(k_from), int(k_to))
        if key in self._gap_keys:
            return
        self._gap_keys.append(key)
        self.stats["gaps"] += 1
        self.stats["missing_samples"] += max(0, key[1] - key[0])
        t = key[0] / self.fs if self.fs else float("nan")
        self._last_gap = f"{sensor}: {what} (t = {t:.6f} s)"
        self._last_gap_wall = self._now_s()
        self.node.get_logger().warning(f"gap in the {sensor} waveform: {what} at t = {t:.6f} s")

    def _restart_analysis(self):
        self._pending.clear()
        self._backlog.clear()
        self._feed_next = None
        if self.monitor is not None:
            self.monitor.reset()

    def _on_waveform(self, sensor, msg):
        try:
            self._on_waveform_unsafe(sensor, msg)
        except Exception as err:  # noqa: BLE001 (a bad message must not stop the monitor; logged)
            self.stats["dropped"] += 1
            self.node.get_logger().error(
                f"{sensor} waveform not usable: {err}", throttle_duration_sec=5.0
            )

    def _on_waveform_unsafe(self, sensor, msg):
        self._last_rx_wall = self._now_s()
        cols = decode(msg)
        missing = {"t", "a" + self.params["axis"]} - set(cols) | (
            {"shaft_angle"} - set(cols) if sensor == "disk" else set()
        )
        if missing:
            raise ValueError(f"fields {sorted(missing)} missing")
        if "t" not in cols or cols["t"].shape[0] == 0:
            return
        t = cols["t"]
        n = t.shape[0]
        fs = self.fs
        if n >= 2:
            fs_blk = (n - 1) / (float(t[-1]) - float(t[0]))
            fs_blk = round(fs_blk, 3)
            if fs is None or abs(fs_blk - fs) > 1e-6 * fs:
                if fs is not None:
                    self.node.get_logger().info(
                        f"sample rate changed {fs:g} -> {fs_blk:g} Hz: analysis restarts"
                    )
                self.fs = fs = fs_blk
                self.monitor = None
                self._restart_analysis()
                self._next_k = {s: None for s in C.SENSORS}
        if fs is None:
            return
        k = np.rint(t * fs).astype(np.int64)
        k0 = int(k[0])
        d = np.diff(k)
        if n > 1 and not np.all(d == 1):
            bad = int(np.argmax(d != 1))
            self._gap(
                sensor,
                int(k[bad]) + 1,
                int(k[bad + 1]),
                f"t jumps by {d[bad]} samples inside a block (block not analysed)",
            )
            self._next_k[sensor] = int(k[-1]) + 1
            return
        exp = self._next_k[sensor]
        self._next_k[sensor] = int(k[-1]) + 1
        if exp is not None and k0 != exp:
            if k0 < exp and float(t[0]) < 1.0:
                self._epoch[sensor] += 1  # this sensor's stream restarted (twin reset)
                if self._epoch[sensor] > self._analysis_epoch:
                    self._analysis_epoch = self._epoch[sensor]
                    self.stats["restarts"] += 1
                    self.node.get_logger().info(
                        f"t restarted at {t[0]:.3f} s (twin reset): analysis restarts"
                    )
                    self._restart_analysis()
            elif k0 > exp and self._complete_blocks < JOIN_BLOCKS:
                self.node.get_logger().info(
                    f"joining the stream: {sensor} skipped {k0 - exp} samples at "
                    f"t = {exp / fs:.3f} s (not analysed)"
                )
            elif k0 > exp:
                self._gap(sensor, exp, k0, f"{k0 - exp} samples missing")
            else:
                self.stats["dropped"] += 1
                return  # duplicate / out of order
        ep = self._epoch[sensor]
        if ep < self._analysis_epoch:
            return  # a straggler of the stream before the restart
        entry = self._pending.setdefault(k0, {})
        entry[sensor] = (cols, msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, n)
        self._feed_complete()

    def _feed_complete(self):
        full = len(C.SENSORS)
        while self._pending:
            k0 = min(self._pending)
            entry = self._pending[k0]
            if len(entry) < full:
                # an incomplete older block while newer ones are complete: a sensor missed it
                newer_complete = any(len(e) == full for kk, e in self._pending.items() if kk > k0)
                if newer_complete or len(self._pending) > 40:
                    del self._pending[k0]
                    missing = [s for s in C.SENSORS if s not in entry]
                    n = next(iter(entry.values()))[2]
                    if self._complete_blocks < JOIN_BLOCKS:
                        # joining a running stream: the subscriptions match one by one, so the
                        # first blocks may reach only some of them; not a loss of the stream
                        self.node.get_logger().info(
                            f"joining the stream: block at t = {k0 / self.fs:.3f} s "
                            f"arrived without {', '.join(missing)} (not analysed)"
                        )
                        continue
                    self._gap(",".join(missing), k0, k0 + n, f"{n} samples missing")
                    continue
                return
            del self._pending[k0]
            self._complete_blocks += 1
            ns_ = {len(v[0]["t"]) for v in entry.values()}
            if len(ns_) != 1:
                self._gap(
                    "all", k0, k0 + min(ns_), "the sensors' blocks differ in length (not analysed)"
                )
                continue
            self._feed(k0, entry)

    def _feed(self, k0, entry):
        if self._geometry is None:  # keep the blocks until the bearing is known
            self._backlog.append((k0, entry))
            while (
                self._backlog[-1][0] - self._backlog[0][0]
            ) / self.fs > self._bearing_timeout + 2.0:
                self._backlog.popleft()
                self.stats["dropped"] += 1
            return
        while self._backlog:
            self._feed_one(*self._backlog.popleft())
        self._feed_one(k0, entry)

    def _feed_one(self, k0, entry):
        if self.monitor is None:
            self._build_monitor()
        if self._feed_next is not None and k0 != self._feed_next:
            # the library assumes a gapless stream: start its analysis again after a gap
            self.node.get_logger().info(
                f"analysis restarts at t = {k0 / self.fs:.6f} s after a gap"
            )
            self._pending = {kk: e for kk, e in self._pending.items() if kk > k0}
            self.monitor.reset()
            self._notes_seen = 0
        disk = entry["disk"][0]
        axis = "a" + self.params["axis"]
        blocks = {s: np.ascontiguousarray(entry[s][0][axis], dtype=np.float64) for s in C.SENSORS}
        t0 = float(disk["t"][0])
        n = len(disk["t"])
        verdicts = self.monitor.feed(
            blocks, shaft_angle=np.ascontiguousarray(disk["shaft_angle"]), t0=t0
        )
        self._feed_next = k0 + n
        self.stats["samples"] += n
        stamp0 = entry["disk"][1]
        self._block_stamp = (t0, stamp0)
        self._stream_t = float(disk["t"][-1])
        self._lag = (self.node.get_clock().now().nanoseconds - stamp0) * 1e-9 - (n - 1) / self.fs
        if verdicts:
            self._publish_spectra()
            changed = [v for v in verdicts if v.changed]
            for v in changed:
                self.events.append((time.time(), v))
                self.node.get_logger().info(
                    f"alarm {v.sensor}/{v.fault}: {v.previous} -> {v.level} at t = {v.t:.2f} s "
                    f"(score {_fmt(v.score)})"
                )
            if self.on_verdicts is not None:
                self.on_verdicts(verdicts)
            if changed:
                self.publish_diagnostics()
        notes = self.monitor.notes
        if len(notes) != self._notes_seen:
            for note in notes[self._notes_seen :] if len(notes) > self._notes_seen else notes[-1:]:
                self.node.get_logger().info(f"monitor: {note}")
            self._notes_seen = len(notes)

    def _build_monitor(self):
        from rotor_twin.monitor import ChannelConfig, Monitor, MonitorConfig

        p = self.params
        cfg = MonitorConfig(
            fs=self.fs,
            bearing=self._geometry,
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
        self.monitor = Monitor(cfg)
        self._notes_seen = 0
        self._feed_next = None

    def _now_s(self) -> float:
        """Now on the node's clock (s): ROS time, or /clock with ``use_sim_time:=true``, so
        that staleness and the gap warning follow a replayed bag at any rate."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ output
    def _stamp_of(self, t):
        t0, s0 = self._block_stamp
        return s0 + round((t - t0) * 1e9)

    def _publish_spectra(self):
        for s, sp in self.monitor.latest_spectra().items():
            if s not in self._spec_pub:
                continue
            rec = pack(
                self._spec_fields,
                {"frequency": sp.freqs_hz, "amplitude": sp.amplitude, "floor": sp.floor},
            )
            msg = self._pc_cls()
            ns_ = self._stamp_of(sp.t)
            msg.header.stamp.sec, msg.header.stamp.nanosec = (
                int(ns_ // 1_000_000_000),
                int(ns_ % 1_000_000_000),
            )
            msg.header.frame_id = self._frames[s]
            to_pointcloud(msg, self._spec_fields, rec, self._spec_pfields)
            self._spec_pub[s].publish(msg)

    def _statuses(self):
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        lv = {
            "ok": DiagnosticStatus.OK,
            "warn": DiagnosticStatus.WARN,
            "error": DiagnosticStatus.ERROR,
        }
        out = []
        states = self.monitor.state() if self.monitor is not None else {}
        for sensor in C.SENSORS:
            for fault in C.FAULTS_OF[sensor]:
                if fault == "ball" and not self.params["detect_ball"]:
                    continue
                st = DiagnosticStatus(
                    name=C.monitor_status_name(self.ns, sensor, fault),
                    hardware_id=C.monitor_hardware_id(self.ns, sensor),
                )
                a = states.get((sensor, fault))
                vals = {"fault": fault, "sensor": sensor}
                if a is None or a.verdict is None:
                    st.level = DiagnosticStatus.OK
                    st.message = (
                        "no evaluation yet (warming up)"
                        if self.monitor is not None
                        else "waiting for data"
                    )
                    vals.update(
                        {
                            "level": "ok",
                            "raw_level": "",
                            "score": "",
                            "score_unit": _SCORE_UNIT[fault],
                        }
                    )
                else:
                    v = a.verdict
                    st.level = lv[a.level]
                    exp = ""
                    shaft = v.evidence.get("shaft_hz") if isinstance(v.evidence, dict) else None
                    if fault in _FREQ_KEY and shaft:
                        key, mult = _FREQ_KEY[fault]
                        exp = _fmt(mult * self.monitor.fault_frequencies(sensor, shaft)[key], 6)
                    if v.score is None:
                        why = v.evidence.get("skipped") or v.evidence.get("note") or "not evaluated"
                        st.message = f"{a.level}: {why}"
                    elif fault == "severity":
                        st.message = (
                            f"{a.level}: {v.score:.2f} mm/s RMS, zone {v.evidence.get('zone')} "
                            f"(warn >= {v.threshold_warn:g}, error >= {v.threshold_error:g})"
                        )
                    elif fault == "rub":
                        st.message = (
                            f"{a.level}: {v.score:g} indicator points "
                            f"(warn >= {v.threshold_warn:g}, error >= {v.threshold_error:g})"
                        )
                    else:
                        f = f" at {v.frequency_hz:.2f} Hz" if v.frequency_hz else ""
                        st.message = (
                            f"{a.level}: line{f} {v.score:.1f} dB over the floor "
                            f"(expected {exp} Hz; "
                            f"warn >= {v.threshold_warn:g}, error >= {v.threshold_error:g} dB)"
                        )
                    vals.update(
                        {
                            "level": a.level,
                            "raw_level": v.raw_level,
                            "score": _fmt(v.score, 5),
                            "score_unit": _SCORE_UNIT[fault],
                            "threshold_warn": _fmt(v.threshold_warn),
                            "threshold_error": _fmt(v.threshold_error),
                            "frequency_hz": _fmt(v.frequency_hz, 6),
                            "expected_frequency_hz": exp,
                            "t_s": f"{v.t:.3f}",
                            "since_t_s": "" if a.since_t is None else f"{a.since_t:.3f}",
                            "evidence": json.dumps(v.evidence, separators=(",", ":"), default=str),
                        }
                    )
                st.values = [KeyValue(key=k, value=str(x)) for k, x in vals.items()]
                out.append(st)
        out.append(self._stream_status())
        return out

    def _stream_status(self):
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        now = self._now_s()
        st = DiagnosticStatus(name=C.stream_status_name(self.ns), hardware_id=self.ns)
        if self._last_rx_wall is None or now - self._last_rx_wall > STALE_S:
            state = "stale" if self._last_rx_wall is not None else "waiting"
            st.level = DiagnosticStatus.STALE
            st.message = (
                ("no waveform for %.1f s" % (now - self._last_rx_wall))
                if self._last_rx_wall is not None
                else f"waiting for {C.waveform_topic(self.ns, 'disk')}"
            )
        else:
            warming = self.monitor is None or self.monitor.n_evaluations == 0
            state = "warming_up" if warming else "monitoring"
            recent_gap = self._last_gap_wall is not None and now - self._last_gap_wall < GAP_WARN_S
            if recent_gap:
                st.level = DiagnosticStatus.WARN
                st.message = f"gap in the stream ({self._last_gap}); analysis restarted"
            else:
                st.level = DiagnosticStatus.OK
                st.message = state.replace("_", " ")
        vals = {
            "state": state,
            "fs_hz": _fmt(self.fs, 8),
            "stream_time_s": _fmt(self._stream_t, 8),
            "samples": str(self.stats["samples"]),
            "gaps": str(self.stats["gaps"]),
            "missing_samples": str(self.stats["missing_samples"]),
            "last_gap": self._last_gap,
            "restarts": str(self.stats["restarts"]),
            "dropped": str(self.stats["dropped"]),
            "lag_s": _fmt(self._lag, 3),
            "speed_hz": _fmt(self._speed_hz, 6),
            "bearing": self._geometry_note or "waiting for the twin",
            "evaluations": str(self.monitor.n_evaluations if self.monitor is not None else 0),
        }
        st.values = [KeyValue(key=k, value=v) for k, v in vals.items()]
        return st

    def publish_diagnostics(self):
        from diagnostic_msgs.msg import DiagnosticArray

        arr = DiagnosticArray()
        arr.header.stamp = self.node.get_clock().now().to_msg()
        arr.status = self._statuses()
        self._diag_pub.publish(arr)

    def destroy(self) -> None:
        self.node.destroy_node()
