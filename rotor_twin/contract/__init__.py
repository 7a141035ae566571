"""The ROS-free topic contract: names, types, fields, QoS, frames, services, parameters.

``io``, ``bag``, ``viz`` and ``ros`` all import this package; it imports neither rclpy nor
message packages at import time. :mod:`rotor_twin.contract.topics` defines names, payloads,
QoS, topics and services, :mod:`rotor_twin.contract.nodes` the nodes' parameters and
diagnostic values, :mod:`rotor_twin.contract.pointcloud` the PointCloud2 <-> numpy layout,
and :mod:`rotor_twin.contract.docs` generates ``msgs_docs/`` from them.
"""

from rotor_twin.contract.nodes import *  # noqa: F403
from rotor_twin.contract.nodes import __all__ as _nodes_all
from rotor_twin.contract.topics import *  # noqa: F403
from rotor_twin.contract.topics import __all__ as _topics_all

__all__ = [*_topics_all, *_nodes_all]
