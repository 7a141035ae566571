"""rosbag2 ``metadata.yaml`` (version 9, as ``ros2 bag record`` on Jazzy writes it).

::

    rosbag2_bagfile_information:
      version: 9
      storage_identifier: mcap
      duration: {nanoseconds: N}
      starting_time: {nanoseconds_since_epoch: N}
      message_count: N
      topics_with_message_count:
        - topic_metadata:
            name: /rotor_twin/bearing_left/waveform
            type: sensor_msgs/msg/PointCloud2
            serialization_format: cdr
            offered_qos_profiles: [ {history: unknown, depth: 0, reliability: reliable, ...} ]
            type_description_hash: RIHS01_...
          message_count: N
      compression_format: ""
      compression_mode: ""
      relative_file_paths: [NAME_0.mcap, ...]
      files: [ {path: NAME_0.mcap, starting_time: {...}, duration: {...}, message_count: N} ]
      custom_data: {key: value}      # strings only
      ros_distro: jazzy

Written atomically (temporary file + rename), so a reader never sees half a file.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import yaml

from rotor_twin.bag.qos import FastYamlDumper
from rotor_twin.errors import InputError

__all__ = ["VERSION", "build", "write", "read", "FILENAME"]

VERSION = 9
FILENAME = "metadata.yaml"


def _span(start: int | None, end: int | None) -> tuple[int, int]:
    if start is None or end is None:
        return 0, 0
    return int(start), int(end - start)


def build(
    topics: Iterable[dict],
    files: Iterable[dict],
    custom_data: dict | None = None,
    ros_distro: str = "jazzy",
    compression_format: str = "",
    compression_mode: str = "",
) -> dict:
    """The metadata document.

    ``topics``: iterable of dicts ``name, type, offered_qos_profiles (list), type_description_hash,
    message_count``; ``files``: dicts ``path, start, end (ns or None), message_count``.
    """
    files = list(files)
    starts = [f["start"] for f in files if f.get("start") is not None]
    ends = [f["end"] for f in files if f.get("end") is not None]
    start, duration = _span(min(starts) if starts else None, max(ends) if ends else None)
    info: dict = {
        "version": VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": int(sum(int(f.get("message_count", 0)) for f in files)),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t["name"],
                    "type": t["type"],
                    "serialization_format": "cdr",
                    "offered_qos_profiles": list(t.get("offered_qos_profiles") or []),
                    "type_description_hash": t.get("type_description_hash") or "",
                },
                "message_count": int(t.get("message_count", 0)),
            }
            for t in topics
        ],
        "compression_format": compression_format,
        "compression_mode": compression_mode,
        "relative_file_paths": [f["path"] for f in files],
        "files": [],
        "custom_data": {str(k): str(v) for k, v in (custom_data or {}).items()} or None,
        "ros_distro": ros_distro,
    }
    for f in files:
        fs, fd = _span(f.get("start"), f.get("end"))
        info["files"].append(
            {
                "path": f["path"],
                "starting_time": {"nanoseconds_since_epoch": fs},
                "duration": {"nanoseconds": fd},
                "message_count": int(f.get("message_count", 0)),
            }
        )
    return {"rosbag2_bagfile_information": info}


def dumps(doc: dict) -> str:
    return yaml.dump(
        doc, Dumper=FastYamlDumper, sort_keys=False, default_flow_style=False, allow_unicode=True
    )


def write(directory: str | Path, doc: dict) -> None:
    """Write ``directory/metadata.yaml`` atomically (OSError propagates)."""
    d = Path(directory)
    tmp = d / f".{FILENAME}.tmp"
    text = dumps(doc)
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
    os.replace(tmp, d / FILENAME)


def read(directory: str | Path) -> dict:
    """The ``rosbag2_bagfile_information`` mapping of ``directory/metadata.yaml``."""
    p = Path(directory) / FILENAME
    try:
        doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    except OSError as err:
        raise InputError(f"{p}: cannot read ({err.strerror or err})") from None
    except yaml.YAMLError as err:
        raise InputError(f"{p}: not valid YAML ({str(err).splitlines()[0]})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("rosbag2_bagfile_information"), dict):
        raise InputError(f"{p}: no rosbag2_bagfile_information mapping")
    return doc["rosbag2_bagfile_information"]
