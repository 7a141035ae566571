"""Thin rclpy nodes around the simulator and the monitor; the topic contract is in
:mod:`rotor_twin.contract` (see ``msgs_docs/``).

Importing this package does not import rclpy. :func:`safe_environment` applies the
defaults every entry point uses before ``rclpy.init``: DDS discovery stays on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless the user set the variable, and with
Fast DDS (the default middleware) the writers repair losses within 0.1 s and participants
re-announce themselves every second (:data:`FASTDDS_PROFILE`) unless the user names his own
profiles file.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["safe_environment", "FASTDDS_PROFILE"]

#: rotor_twin's Fast DDS profile. Participants announce themselves every 1 s (Fast DDS: 3 s):
#: a subscriber running before a twin started sometimes became known to it only at its next
#: periodic announcement, so the twin's first blocks of up to 3 s never reached it (one start
#: in three, issue 13's start-up figures). Reliable writers send a heartbeat every 100 ms
#: (Fast DDS: 3 s). A sample dropped by a reader's full transport queue (a reader stalled
#: while 3.7 MB/s of waveforms kept coming) is resent only after the writer's next heartbeat;
#: the paced IMU and joint states are too small to carry one, so with 3 s they arrived seconds
#: late and, at load >= 4, some were lost for good (docs/reliability.md).
FASTDDS_PROFILE = Path(__file__).with_name("fastdds_profile.xml")
_PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
_PROFILE_FILES = ("DEFAULT_FASTRTPS_PROFILES.xml", "DEFAULT_FASTDDS_PROFILES.xml")


def _user_has_fastdds_profile(env: dict) -> bool:
    if any(env.get(v) for v in _PROFILE_VARS):
        return True
    # Fast DDS also reads a profiles file of these names in the working directory
    return any(os.path.exists(f) for f in _PROFILE_FILES)


def safe_environment(env: dict | None = None) -> dict:
    """The defaults of every rotor_twin node, set in ``env`` (default ``os.environ``) where
    the user set nothing; returns the mapping.

    * ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless set (and not empty);
    * with Fast DDS (``RMW_IMPLEMENTATION`` unset or ``rmw_fastrtps_*``):
      ``FASTRTPS_DEFAULT_PROFILES_FILE`` = :data:`FASTDDS_PROFILE` unless the user names a
      profiles file (either variable, or ``DEFAULT_FASTRTPS_PROFILES.xml`` in the working
      directory). ``ROTOR_TWIN_DDS_PROFILE=0`` keeps Fast DDS's own defaults.
    """
    env = os.environ if env is None else env
    if not env.get("ROS_AUTOMATIC_DISCOVERY_RANGE"):
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    rmw = env.get("RMW_IMPLEMENTATION", "").strip()
    if (
        (not rmw or rmw.startswith("rmw_fastrtps"))
        and env.get("ROTOR_TWIN_DDS_PROFILE", "1").strip() != "0"
        and not _user_has_fastdds_profile(env)
    ):
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
    return env
