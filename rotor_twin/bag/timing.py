"""How late messages were recorded: ``log_time - header.stamp`` per topic of a bag.

The recorder's log time is the DDS receive time; a message whose first field is a
``std_msgs/Header`` carries the time its data belongs to.  The difference is the delay from
the data to the bag (for the twin's blocks it includes the block length: a block is
published once its last sample is computed, and a publisher behind its schedule adds its
own lateness; ``after_publish_p99_ms`` leaves that out).  ``scripts/bench_record.py`` and
``scripts/soak.py`` report it; a recorder that falls behind shows here (docs/recording.md).
"""

from __future__ import annotations

import struct
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from rotor_twin.bag.reader import BagReader

__all__ = ["Lateness", "has_header", "header_stamp_ns", "lateness"]

_HEADER_TYPES = ("std_msgs/Header", "std_msgs/msg/Header", "Header")
_STAMP = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")


@dataclass(frozen=True)
class Lateness:
    """``log_time - header.stamp`` of one topic's messages, in ms."""

    topic: str
    count: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    #: p99 of ``log_time - publish_time`` (the publisher's source time stamp): the delay
    #: after the publish call, without the publisher's own lateness
    after_publish_p99_ms: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


def has_header(schema: str) -> bool:
    """Whether the ``ros2msg`` definition's first field is a ``std_msgs/Header``."""
    for line in schema.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        return line.split()[0] in _HEADER_TYPES
    return False


def header_stamp_ns(data: bytes) -> int:
    """The header stamp (ns) of a CDR message whose first field is a ``std_msgs/Header``."""
    # the 4-byte encapsulation header: byte 1 is 0x01 for little-endian CDR
    sec, nsec = (_STAMP if data[1] & 1 else _STAMP_BE).unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


def lateness(
    path: str | Path, skip_s: float = 0.0, since_ns: int | None = None, until_ns: int | None = None
) -> dict[str, Lateness]:
    """Per topic with a header: the percentiles of ``log_time - header.stamp``.

    ``skip_s``: ignore the messages logged in the first ``skip_s`` seconds of the bag
    (start-up, while the publishers are still being discovered); ``since_ns`` /
    ``until_ns``: only messages logged in that interval (absolute log times).
    """
    out: dict[str, Lateness] = {}
    with BagReader(path) as bag:
        topics = [n for n, t in bag.topics.items() if has_header(t.schema or "")]
        if not topics:
            return out
        delays: dict[str, list[int]] = {n: [] for n in topics}
        after: dict[str, list[int]] = {n: [] for n in topics}
        t0: int | None = None
        for m in bag.messages(topics=topics):
            if t0 is None:
                t0 = m.log_time
            if m.log_time - t0 < skip_s * 1e9 or len(m.data) < 12:
                continue
            if (since_ns is not None and m.log_time < since_ns) or (
                until_ns is not None and m.log_time > until_ns
            ):
                continue
            stamp = header_stamp_ns(m.data)
            if stamp:  # 0: the publisher left the header unset
                delays[m.topic].append(m.log_time - stamp)
                after[m.topic].append(m.log_time - m.publish_time)
    for name in sorted(delays):
        d = np.asarray(delays[name], dtype=np.float64) / 1e6
        if d.size == 0:
            continue
        out[name] = Lateness(
            name,
            int(d.size),
            round(float(np.percentile(d, 50)), 2),
            round(float(np.percentile(d, 99)), 2),
            round(float(d.max()), 2),
            round(float(np.percentile(np.asarray(after[name], dtype=np.float64), 99)) / 1e6, 2),
        )
    return out
