"""QoS profiles as rosbag2 stores them (metadata version 9: lower-case policy names).

A profile is a plain dict::

    {"history": "unknown", "depth": 0, "reliability": "reliable", "durability": "volatile",
     "deadline": {"sec": 9223372036, "nsec": 854775807}, "lifespan": {...},
     "liveliness": "automatic", "liveliness_lease_duration": {...},
     "avoid_ros_namespace_conventions": False}

which is what ``ros2 bag record`` writes for each publisher it saw (``offered_qos_profiles``),
both in ``metadata.yaml`` (a YAML list) and in each MCAP channel's metadata (the same list
dumped to a YAML string).  No rclpy import here: :func:`from_rclpy` duck-types the profile.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import yaml

__all__ = [
    "INFINITE",
    "profile_dict",
    "from_rclpy",
    "dumps",
    "loads",
    "HISTORY",
    "RELIABILITY",
    "DURABILITY",
    "LIVELINESS",
]

#: RMW_DURATION_INFINITE as rosbag2 writes it (2**63 - 1 ns split into sec / nsec)
INFINITE = {"sec": 9223372036, "nsec": 854775807}

# rmw enum values (rclpy.qos *Policy) -> rosbag2 v9 names
HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
RELIABILITY = {
    0: "system_default",
    1: "reliable",
    2: "best_effort",
    3: "unknown",
    4: "best_available",
}
DURABILITY = {
    0: "system_default",
    1: "transient_local",
    2: "volatile",
    3: "unknown",
    4: "best_available",
}
LIVELINESS = {
    0: "system_default",
    1: "automatic",
    3: "manual_by_topic",
    4: "unknown",
    5: "best_available",
}


def _time(ns: int) -> dict:
    ns = int(ns)
    if ns >= 2**63 - 1 or ns < 0:
        return dict(INFINITE)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def profile_dict(
    history: str = "unknown",
    depth: int = 0,
    reliability: str = "reliable",
    durability: str = "volatile",
    deadline_ns: int = 2**63 - 1,
    lifespan_ns: int = 2**63 - 1,
    liveliness: str = "automatic",
    liveliness_lease_ns: int = 2**63 - 1,
    avoid_ros_namespace_conventions: bool = False,
) -> dict:
    """A profile dict in rosbag2's key order."""
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": _time(deadline_ns),
        "lifespan": _time(lifespan_ns),
        "liveliness": liveliness,
        "liveliness_lease_duration": _time(liveliness_lease_ns),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


def _name(table: dict[int, str], value: object) -> str:
    v = getattr(value, "value", value)
    return table.get(int(v), "unknown") if isinstance(v, int) else str(v).lower()


def from_rclpy(qos: Any) -> dict:
    """Profile dict of an ``rclpy.qos.QoSProfile`` (e.g. ``TopicEndpointInfo.qos_profile``)."""
    return profile_dict(
        history=_name(HISTORY, qos.history),
        depth=qos.depth,
        reliability=_name(RELIABILITY, qos.reliability),
        durability=_name(DURABILITY, qos.durability),
        deadline_ns=qos.deadline.nanoseconds,
        lifespan_ns=qos.lifespan.nanoseconds,
        liveliness=_name(LIVELINESS, qos.liveliness),
        liveliness_lease_ns=qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions,
    )


class YamlDumper(yaml.SafeDumper):
    """SafeDumper without anchors/aliases (rosbag2's files have none)."""

    def ignore_aliases(self, _data: object) -> bool:
        return True


if getattr(yaml, "__with_libyaml__", False):

    class FastYamlDumper(yaml.CSafeDumper):
        """:class:`YamlDumper` on libyaml's emitter: the same text, ~6x faster (the recorder
        rewrites metadata.yaml twice a second and holds the GIL while it does)."""

        def ignore_aliases(self, _data: object) -> bool:
            return True

else:  # PyYAML built without libyaml
    FastYamlDumper = YamlDumper  # type: ignore[misc, assignment]


def dumps(profiles: Iterable[dict] | None) -> str:
    """The YAML string stored as ``offered_qos_profiles`` in MCAP channel metadata."""
    if not profiles:
        return ""
    return yaml.dump(
        list(profiles), Dumper=YamlDumper, sort_keys=False, default_flow_style=False
    ).rstrip("\n")


_INT_TABLES = {
    "history": HISTORY,
    "reliability": RELIABILITY,
    "durability": DURABILITY,
    "liveliness": LIVELINESS,
}


def loads(value: str | list | None) -> list:
    """Profiles from a YAML string or list, normalised to v9 names (v8 integer enums accepted)."""
    if not value:
        return []
    items = yaml.safe_load(value) if isinstance(value, str) else value
    if not isinstance(items, list):
        return []
    out = []
    for item in items:
        if not isinstance(item, dict):
            continue
        d = dict(item)
        for key, table in _INT_TABLES.items():
            if isinstance(d.get(key), int):
                d[key] = table.get(d[key], "unknown")
        out.append(d)
    return out
