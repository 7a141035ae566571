"""Make a killed recording complete: summaries for its MCAP files, a fresh metadata.yaml."""

from __future__ import annotations

from pathlib import Path

from rotor_twin.bag import metadata as _md
from rotor_twin.bag.mcapfile import repair as repair_file
from rotor_twin.errors import InputError

__all__ = ["repair_bag"]


def repair_bag(path) -> list:
    """Repair ``path`` (bag directory or .mcap file) in place; returns the files changed.

    Each MCAP file without a summary gets one (a truncated tail is cut off at the last
    complete record); for a directory, ``metadata.yaml`` is rebuilt from the files (counts,
    times, topics with their QoS and type hashes), keeping its ``custom_data``.
    """
    from rotor_twin.bag.reader import BagReader

    p = Path(path)
    if not p.exists():
        raise InputError(f"bag {str(path)!r}: no such file or directory")
    with BagReader(p) as bag:
        files = bag.files
    changed = []
    for f in files:
        try:
            if repair_file(f):
                changed.append(f.name)
        except OSError as err:
            raise InputError(f"{f}: cannot repair ({err.strerror or err})") from None
    if p.is_dir():
        with BagReader(p) as bag:
            old = bag.meta or {}
            per_file = []
            for mf in bag._files:
                start, end = mf.time_range()
                per_file.append(
                    {
                        "path": Path(mf.path).name,
                        "start": start,
                        "end": end,
                        "message_count": sum(mf.message_counts().values()),
                    }
                )
            topics = [
                {
                    "name": t.name,
                    "type": t.type,
                    "offered_qos_profiles": t.offered_qos_profiles,
                    "type_description_hash": t.type_description_hash,
                    "message_count": t.message_count,
                }
                for t in bag.topics.values()
            ]
            custom = dict(old.get("custom_data") or {})
            custom["rotor_twin.repaired"] = ",".join(changed) or "none"
            doc = _md.build(
                topics,
                per_file,
                custom,
                old.get("ros_distro") or "jazzy",
                old.get("compression_format", "") or "",
                old.get("compression_mode", "") or "",
            )
        try:
            _md.write(p, doc)
        except OSError as err:
            raise InputError(f"{p}: cannot write metadata.yaml ({err.strerror or err})") from None
        changed.append(_md.FILENAME)
    return changed
