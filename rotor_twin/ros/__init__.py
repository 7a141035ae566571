"""Thin rclpy nodes around the simulator and the monitor; the topic contract is in
:mod:`rotor_twin.contract` (see ``msgs_docs/``).

Importing this package does not import rclpy. :func:`safe_environment` applies the safe
defaults every entry point uses before ``rclpy.init``: DDS discovery stays on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless the user set the variable.
"""

from __future__ import annotations

import os

__all__ = ["safe_environment"]


def safe_environment(env: dict | None = None) -> dict:
    """Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in ``env`` (default ``os.environ``)
    unless it is already set; returns the mapping."""
    env = os.environ if env is None else env
    if not env.get("ROS_AUTOMATIC_DISCOVERY_RANGE"):
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env
