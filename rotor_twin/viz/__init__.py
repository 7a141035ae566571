"""rerun visualisation of the twin: entity paths, the default blueprint, and a logger fed
numpy blocks (no ROS here; the bridge node ``rotor_twin.ros.viewer`` and the bag converter
drive it). See docs/viewer.md."""

from rotor_twin.viz import paths
from rotor_twin.viz.blueprint import default_blueprint
from rotor_twin.viz.config import SENSORS, VizConfig
from rotor_twin.viz.logger import TwinLogger

__all__ = ["TwinLogger", "VizConfig", "default_blueprint", "paths", "SENSORS"]
