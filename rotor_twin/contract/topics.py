"""The ROS 2 topic contract of rotor_twin, defined once.

Everything a node, a recorder, a viewer or a test needs to agree on lives here: topic
names, message types, the fields of the PointCloud2 payloads (name, datatype, unit), QoS,
frames, services, diagnostic status names and the node parameters that are not model
parameters. ``msgs_docs/`` is generated from this module (``python -m rotor_twin.contract.docs``)
and a test checks that the committed docs equal the generated ones.

This module imports neither rclpy nor message packages at import time (it is used by the
docs generator and by tools that read bags offline); :meth:`Qos.profile` and
:meth:`Topic.msg_class` import them on demand.

>>> waveform_topic("/rotor_twin", "disk")
'/rotor_twin/disk/waveform'
>>> [f.name for f in waveform_fields("disk")]
['t', 'x', 'y', 'ax', 'ay', 'shaft_angle']
>>> monitor_status_name("/rotor_twin", "bearing_left", "inner_race")
'/rotor_twin/monitor: bearing_left/inner_race'
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from rotor_twin.validate import Rule

if TYPE_CHECKING:  # for annotations only: no rclpy at import time
    from rclpy.qos import QoSProfile


__all__ = [
    "CONTRACT_VERSION",
    "DEFAULT_NAMESPACE",
    "SENSORS",
    "BEARING_SENSORS",
    "FAULTS",
    "FAULTS_OF",
    "TWIN_NODE",
    "MONITOR_NODE",
    "SHAFT_JOINT",
    "Field",
    "Qos",
    "Topic",
    "Service",
    "NodeParam",
    "POINTFIELD_DATATYPES",
    "WAVEFORM_QOS",
    "IMU_QOS",
    "JOINT_STATES_QOS",
    "SPECTRUM_QOS",
    "DIAGNOSTICS_QOS",
    "DIAGNOSTICS_TOPIC",
    "TOPICS",
    "SERVICES",
    "normalize_namespace",
    "waveform_topic",
    "imu_topic",
    "joint_states_topic",
    "spectrum_topic",
    "frame_id",
    "twin_node_name",
    "monitor_node_name",
    "reset_service",
    "set_parameters_service",
    "twin_status_name",
    "monitor_status_name",
    "stream_status_name",
    "monitor_hardware_id",
    "waveform_fields",
    "spectrum_fields",
    "topic_names",
    "parse_monitor_status_name",
]

#: Bumped on any incompatible change (names, types, field layouts, QoS).
CONTRACT_VERSION = 1

DEFAULT_NAMESPACE = "/rotor_twin"
SENSORS = ("disk", "bearing_left", "bearing_right")
BEARING_SENSORS = ("bearing_left", "bearing_right")
#: Faults the monitor reports, per sensor (one diagnostic status each).
FAULTS = ("inner_race", "outer_race", "ball", "rub", "severity")
FAULTS_OF = {
    "bearing_left": ("inner_race", "outer_race", "ball", "severity"),
    "bearing_right": ("inner_race", "outer_race", "ball", "severity"),
    "disk": ("rub",),
}
TWIN_NODE = "twin"
MONITOR_NODE = "monitor"
SHAFT_JOINT = "shaft"
DIAGNOSTICS_TOPIC = "/diagnostics"

#: sensor_msgs/PointField datatype constants (the message defines the same numbers).
POINTFIELD_DATATYPES = {
    "int8": 1,
    "uint8": 2,
    "int16": 3,
    "uint16": 4,
    "int32": 5,
    "uint32": 6,
    "float32": 7,
    "float64": 8,
}


# ----------------------------------------------------------------------------- building blocks
@dataclass(frozen=True)
class Field:
    """One field of a PointCloud2 payload (count 1, packed in the order listed)."""

    name: str
    datatype: str  # a key of POINTFIELD_DATATYPES
    unit: str
    doc: str

    @property
    def size(self) -> int:
        return {
            "int8": 1,
            "uint8": 1,
            "int16": 2,
            "uint16": 2,
            "int32": 4,
            "uint32": 4,
            "float32": 4,
            "float64": 8,
        }[self.datatype]

    @property
    def pointfield_datatype(self) -> int:
        return POINTFIELD_DATATYPES[self.datatype]


@dataclass(frozen=True)
class Qos:
    """A QoS profile as plain data (``profile()`` builds the rclpy object)."""

    reliability: str  # "reliable" | "best_effort"
    durability: str  # "volatile" | "transient_local"
    depth: int  # history keep-last depth
    note: str = ""

    @property
    def history(self) -> str:
        return "keep_last"

    def profile(self, reliability: str | None = None) -> QoSProfile:
        """The rclpy ``QoSProfile``; ``reliability`` overrides (e.g. a best-effort viewer)."""
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        rel = reliability or self.reliability
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.depth,
            reliability=ReliabilityPolicy.RELIABLE
            if rel == "reliable"
            else ReliabilityPolicy.BEST_EFFORT,
            durability=(
                DurabilityPolicy.TRANSIENT_LOCAL
                if self.durability == "transient_local"
                else DurabilityPolicy.VOLATILE
            ),
        )

    def describe(self) -> str:
        return f"{self.reliability}, {self.durability}, keep-last {self.depth}"


@dataclass(frozen=True)
class Topic:
    """One topic (or one topic per sensor when ``sensors`` is set)."""

    key: str
    pattern: str  # with {ns} and, per sensor, {sensor}
    msg_type: str  # "pkg/msg/Name"
    publisher: str  # node that publishes it
    sensors: tuple[str, ...] = ()  # the {sensor} values; () = one topic
    rate: str = ""
    qos: Qos | None = None
    frame: str = ""
    doc: str = ""

    def name(self, ns: str = DEFAULT_NAMESPACE, sensor: str | None = None) -> str:
        ns = normalize_namespace(ns)
        if self.sensors:
            if sensor not in self.sensors:
                raise ValueError(
                    f"topic {self.key}: sensor must be one of {self.sensors}, got {sensor!r}"
                )
            return self.pattern.format(ns=ns, sensor=sensor)
        return self.pattern.format(ns=ns)

    def names(self, ns: str = DEFAULT_NAMESPACE) -> list[str]:
        return [self.name(ns, s) for s in self.sensors] if self.sensors else [self.name(ns)]

    def msg_class(self) -> Any:
        """The message class (imports the message package)."""
        pkg, _, name = self.msg_type.split("/")
        return getattr(importlib.import_module(f"{pkg}.msg"), name)


@dataclass(frozen=True)
class Service:
    key: str
    pattern: str
    srv_type: str
    doc: str

    def name(self, ns: str = DEFAULT_NAMESPACE) -> str:
        return self.pattern.format(ns=normalize_namespace(ns))


@dataclass(frozen=True)
class NodeParam:
    """A ROS parameter of a node that is not a model parameter (those are physics.params.SPECS)."""

    key: str
    kind: type  # float, int, bool or str
    default: Any
    unit: str
    doc: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()
    live: bool = False  # may change while the node runs

    @property
    def rule(self) -> Rule:
        """The :class:`rotor_twin.validate.Rule` of this parameter (one validator for model and
        node parameters)."""
        return Rule(
            self.kind, self.lo, self.hi, unit=self.unit, choices=tuple(self.choices) or None
        )

    def allowed(self) -> str:
        return self.rule.allowed()

    def coerce(self, value: Any) -> Any:
        """``value`` converted to this parameter's type, or ParameterError."""
        return self.rule.check(self.key, value)


# ----------------------------------------------------------------------------- names
_NS_RE = re.compile(r"^(/[A-Za-z][A-Za-z0-9_]*)+$")


def normalize_namespace(ns: str | None) -> str:
    """``"rotor_twin"`` / ``"/rotor_twin/"`` -> ``"/rotor_twin"``; ParameterError if invalid."""
    from rotor_twin.errors import ParameterError

    if ns is None:
        return DEFAULT_NAMESPACE
    if not isinstance(ns, str):
        raise ParameterError("namespace", ns, "allowed: a ROS namespace such as /rotor_twin")
    s = "/" + ns.strip().strip("/")
    if not _NS_RE.match(s) or "__" in s:
        raise ParameterError(
            "namespace",
            ns,
            "allowed: a ROS namespace such as /rotor_twin or /plant/rig_2 "
            "(letters, digits, '_'; each part starts with a letter)",
        )
    return s


def frame_id(ns: str, sensor: str) -> str:
    """Sensor frame: ``"rotor_twin/disk"`` for namespace ``/rotor_twin`` (no leading slash)."""
    return f"{normalize_namespace(ns).strip('/')}/{sensor}"


def twin_node_name(ns: str = DEFAULT_NAMESPACE) -> str:
    return f"{normalize_namespace(ns)}/{TWIN_NODE}"


def monitor_node_name(ns: str = DEFAULT_NAMESPACE) -> str:
    return f"{normalize_namespace(ns)}/{MONITOR_NODE}"


def twin_status_name(ns: str = DEFAULT_NAMESPACE) -> str:
    return f"{normalize_namespace(ns)}/{TWIN_NODE}: simulator"


def monitor_status_name(ns: str, sensor: str, fault: str) -> str:
    return f"{normalize_namespace(ns)}/{MONITOR_NODE}: {sensor}/{fault}"


def monitor_hardware_id(ns: str, sensor: str) -> str:
    """hardware_id of the monitor's statuses about ``sensor``: ``"/rig2/bearing_left"``
    (unique per rig, so that two rigs on one /diagnostics do not collide in an aggregator)."""
    return f"{normalize_namespace(ns)}/{sensor}"


def stream_status_name(ns: str = DEFAULT_NAMESPACE) -> str:
    return f"{normalize_namespace(ns)}/{MONITOR_NODE}: stream"


def parse_monitor_status_name(name: str) -> tuple[str, str, str] | None:
    """``"/ns/monitor: bearing_left/inner_race"`` -> ``("/ns", "bearing_left", "inner_race")``;
    None if ``name`` is not a monitor status name."""
    m = re.match(
        r"^(?P<ns>/\S*)/" + MONITOR_NODE + r": (?P<sensor>\w+)/(?P<fault>\w+)$", name or ""
    )
    return (m["ns"], m["sensor"], m["fault"]) if m else None


# ----------------------------------------------------------------------------- payloads
_T = Field(
    "t",
    "float64",
    "s",
    "simulation time of the sample (k / fs; contiguous across blocks, restarts at 0 after a reset)",
)
_XY = (
    Field("x", "float64", "m", "displacement, horizontal (absolute: static sag included)"),
    Field("y", "float64", "m", "displacement, vertical, up (absolute: static sag included)"),
)
_A = (
    Field(
        "ax",
        "float64",
        "m/s^2",
        "acceleration, horizontal (dynamic vibration, AC-coupled: gravity not included; sensor "
        "noise if enabled)",
    ),
    Field(
        "ay",
        "float64",
        "m/s^2",
        "acceleration, vertical (dynamic vibration, AC-coupled: gravity not included; sensor "
        "noise if enabled)",
    ),
)
_PHI = Field("shaft_angle", "float64", "rad", "unwrapped shaft angle phi (phi' = shaft speed)")
_BEARING_FIELDS = (_T, *_XY, *_A)
_DISK_FIELDS = (_T, *_XY, *_A, _PHI)

_SPECTRUM_FIELDS = (
    Field("frequency", "float32", "Hz", "envelope frequency of the bin"),
    Field(
        "amplitude",
        "float32",
        "(m/s^2)^2",
        "amplitude of the squared-envelope spectrum (Welch average over the window)",
    ),
    Field(
        "floor",
        "float32",
        "(m/s^2)^2",
        "noise floor the fault scores are measured against (moving median)",
    ),
)


def waveform_fields(sensor: str) -> tuple[Field, ...]:
    """The PointCloud2 fields of ``<ns>/<sensor>/waveform``, in memory order."""
    if sensor not in SENSORS:
        raise ValueError(f"sensor must be one of {SENSORS}, got {sensor!r}")
    return _DISK_FIELDS if sensor == "disk" else _BEARING_FIELDS


def spectrum_fields() -> tuple[Field, ...]:
    return _SPECTRUM_FIELDS


# ----------------------------------------------------------------------------- QoS
#: 100 messages cover >= 1 s for any block_s >= 0.01 s (5 s at the default 0.05 s).
WAVEFORM_QOS = Qos(
    "reliable",
    "volatile",
    100,
    "covers >= 1 s of blocks (block_s >= 0.01 s); viewers may subscribe best-effort",
)
#: IMU and joint states keep 5 s too: a sample the transport dropped (e.g. a shared-memory
#: segment full on a loaded machine) is resent by the reliable protocol only as long as the
#: writer still holds it, and repairs took up to 2 s in the 10-minute soak (docs/reliability.md);
#: with 1 s (the former depth) 10 IMU messages were lost in transport.
IMU_QOS = Qos(
    "reliable",
    "volatile",
    1250,
    "5 s at the default 250 Hz, so that the reliable protocol can still resend a sample the "
    "transport dropped; sensor-data (best-effort) subscribers are compatible",
)
JOINT_STATES_QOS = Qos("reliable", "volatile", 500, "5 s at the default 100 Hz (see imu)")
SPECTRUM_QOS = Qos("reliable", "volatile", 10, "5 s of updates at the default update_s = 0.5 s")
DIAGNOSTICS_QOS = Qos(
    "reliable",
    "transient_local",
    1,
    "publishers keep their latest array, so a transient-local subscriber (rotor-twin status) gets "
    "it at once; volatile subscribers (rqt_robot_monitor, aggregator) are compatible",
)


# ----------------------------------------------------------------------------- topics
TOPICS: tuple[Topic, ...] = (
    Topic(
        "waveform",
        "{ns}/{sensor}/waveform",
        "sensor_msgs/msg/PointCloud2",
        TWIN_NODE,
        SENSORS,
        rate="one block per block_s (default 0.05 s = 1280 samples at 25.6 kHz)",
        qos=WAVEFORM_QOS,
        frame="<ns>/<sensor>",
        doc="a block of full-rate samples: height 1, width = samples, is_dense, little-endian "
        "fields as listed (all FLOAT64, count 1, packed: point_step 40 for the bearings, 48 for "
        "the disk); header.stamp = ROS time of the first sample on the twin's real-time schedule; "
        "the block is published at its deadline (stamp + width / fs). Read the fields by name "
        "from msg.fields.",
    ),
    Topic(
        "imu",
        "{ns}/{sensor}/imu",
        "sensor_msgs/msg/Imu",
        TWIN_NODE,
        SENSORS,
        rate="imu_rate_hz (default 250 Hz), paced: one message per sample time, one block "
        "(block_s) after it; sent while a subscription is matched (checked each block)",
        qos=IMU_QOS,
        frame="<ns>/<sensor>",
        doc="linear_acceleration = (ax, ay + g, 0) m/s^2 in the sensor frame after an elliptic "
        "anti-aliasing low-pass (0.1 dB ripple up to 0.4 x imu_rate_hz, >= 80 dB above 0.5 x "
        "imu_rate_hz), sampled at t = m / imu_rate_hz: what an accelerometer measures, gravity "
        "included as REP 145 asks (+g = gravity_m_per_s2 on y, upward, at rest; "
        "the waveform topics' "
        "ax / ay are the dynamic vibration without gravity). orientation_covariance[0] = -1 and "
        "angular_velocity_covariance[0] = -1 (not provided); "
        "linear_acceleration_covariance all 0 (unknown). "
        "header.stamp = ROS time of the sample.",
    ),
    Topic(
        "joint_states",
        "{ns}/shaft/joint_states",
        "sensor_msgs/msg/JointState",
        TWIN_NODE,
        (),
        rate="joint_rate_hz (default 100 Hz), paced: one message per sample time, one block "
        "(block_s) after it; sent while a subscription is matched (checked each block)",
        qos=JOINT_STATES_QOS,
        frame="(none: header.frame_id empty)",
        doc="name = ['shaft']; position = [unwrapped shaft angle, rad]; velocity = [shaft speed, "
        "rad/s]; effort empty. header.stamp = ROS time of the sample.",
    ),
    Topic(
        "envelope_spectrum",
        "{ns}/{sensor}/envelope_spectrum",
        "sensor_msgs/msg/PointCloud2",
        MONITOR_NODE,
        BEARING_SENSORS,
        rate="at each monitor update (default every 0.5 s, after the first 4 s window)",
        qos=SPECTRUM_QOS,
        frame="<ns>/<sensor>",
        doc="squared-envelope spectrum of the sensor's vertical acceleration over the latest "
        "window, from the demodulation band with the strongest evidence: height 1, width = bins, "
        "fields FLOAT32 as listed. header.stamp = ROS time of the window's last sample.",
    ),
    Topic(
        "diagnostics",
        DIAGNOSTICS_TOPIC,
        "diagnostic_msgs/msg/DiagnosticArray",
        f"{TWIN_NODE}, {MONITOR_NODE}",
        (),
        rate="about 1 Hz per node; the monitor also publishes at once when an alarm changes",
        qos=DIAGNOSTICS_QOS,
        frame="",
        doc="the twin: one status '<ns>/twin: simulator'; the monitor: one status per (sensor, "
        "fault) '<ns>/monitor: <sensor>/<fault>' (level OK / WARN / ERROR, hardware_id = "
        "'<ns>/<sensor>', unique per rig) and one '<ns>/monitor: stream' (input rate, gaps; STALE "
        "without input).",
    ),
)
TOPIC = {t.key: t for t in TOPICS}


def waveform_topic(ns: str, sensor: str) -> str:
    return TOPIC["waveform"].name(ns, sensor)


def imu_topic(ns: str, sensor: str) -> str:
    return TOPIC["imu"].name(ns, sensor)


def joint_states_topic(ns: str) -> str:
    return TOPIC["joint_states"].name(ns)


def spectrum_topic(ns: str, sensor: str) -> str:
    return TOPIC["envelope_spectrum"].name(ns, sensor)


def topic_names(ns: str = DEFAULT_NAMESPACE) -> dict[str, str]:
    """``{topic name: message type}`` of every topic of one twin + monitor."""
    return {n: t.msg_type for t in TOPICS for n in t.names(ns)}


# ----------------------------------------------------------------------------- services
SERVICES: tuple[Service, ...] = (
    Service(
        "reset",
        "{ns}/twin/reset",
        "std_srvs/srv/Trigger",
        "back to the static equilibrium (of the current parameters) at t = 0; clears a runaway; "
        "the response comes after the reset happened",
    ),
    Service(
        "set_parameters",
        "{ns}/twin/set_parameters",
        "rcl_interfaces/srv/SetParameters",
        "standard parameter service (also set_parameters_atomically, get_parameters, "
        "list_parameters, describe_parameters); refusals carry the reason",
    ),
)
SERVICE = {s.key: s for s in SERVICES}


def reset_service(ns: str = DEFAULT_NAMESPACE) -> str:
    return SERVICE["reset"].name(ns)


def set_parameters_service(ns: str = DEFAULT_NAMESPACE) -> str:
    return SERVICE["set_parameters"].name(ns)
