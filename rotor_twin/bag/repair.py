"""Make a killed recording complete: summaries for its MCAP files, a fresh metadata.yaml.

A killed writer leaves a valid summary-less MCAP (``bag/mcap_writer.py``), possibly with a
cut tail or with its last chunk's message indexes missing.  :func:`repair_file` keeps every
whole record, writes the missing message indexes again and closes the file with a summary
(through the writer's public :meth:`McapWriter.resume`); :func:`repair_bag` does that for
every file of a bag and rebuilds ``metadata.yaml``.
"""

from __future__ import annotations

from pathlib import Path

from rotor_twin.bag import metadata as _md
from rotor_twin.bag.mcap_reader import McapFile
from rotor_twin.bag.mcap_writer import McapWriter
from rotor_twin.bag.summary import Summary
from rotor_twin.errors import InputError

__all__ = ["repair_bag", "repair_file"]


def repair_file(path: str | Path) -> bool:
    """Make a summary-less or truncated MCAP file complete in place; False if it already was."""
    with McapFile(path) as mf:
        if mf.complete:
            return False
        end = mf.data_end
        chunks = [c for c in mf.chunks if c.offset + c.length <= end]
        summary = Summary(dict(mf.schemas), dict(mf.channels), chunks, mf.metadata_records())
        w = McapWriter.resume(
            mf.path, end, mf.data_crc(), summary, mf.message_counts(), mf.time_range()
        )
        last = chunks[-1] if chunks else None
        if last is not None and not last.index_offsets and last.offset + last.length == end:
            # killed while writing the last chunk's message indexes: write them again
            last.counts = {}
            records = w.message_indexes(last, mf.chunk_message_offsets(last), end)
            if records:
                w.commit(records)
        if mf.has_loose_messages or any(not c.index_offsets for c in w.chunk_infos):
            w.chunk_infos = []  # readers then scan (a chunk index needs message indexes)
        w.close()
        return True


def repair_bag(path: str | Path) -> list[str]:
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
            per_file = bag.file_stats()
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
