"""Read a rosbag2 bag directory (MCAP storage) or a single ``.mcap`` file.

>>> with BagReader("recordings/run1") as bag:                          # doctest: +SKIP
...     print(bag.info()["message_count"])
...     for m in bag.messages(topics=["/rotor_twin/bearing_left/waveform"]):
...         m.topic, m.log_time, m.data                                   # raw CDR bytes
...         bag.decode(m)                                                  # -> dict

Tolerant: a bag whose recorder was killed (files without summary, a truncated last chunk,
a stale or missing ``metadata.yaml``) opens with what is on disk; what was tolerated is in
:attr:`BagReader.problems`.  Counts and times come from the MCAP files themselves, not from
``metadata.yaml``.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterable, Iterator
from typing import Any
from dataclasses import dataclass, field
from pathlib import Path

from rotor_twin.bag import metadata as _md
from rotor_twin.bag import qos as _qos
from rotor_twin.bag.cdr import CdrError, Decoder
from rotor_twin.bag.mcap_reader import McapError, McapFile
from rotor_twin.errors import InputError

__all__ = ["BagReader", "BagMessage", "TopicSummary", "open_bag", "format_info"]


@dataclass(frozen=True)
class BagMessage:
    topic: str
    type: str
    log_time: int  # ns (receive time)
    publish_time: int  # ns (source time stamp)
    data: bytes  # CDR, with its encapsulation header
    sequence: int = 0


@dataclass
class TopicSummary:
    name: str
    type: str
    message_count: int = 0
    serialization_format: str = "cdr"
    offered_qos_profiles: list = field(default_factory=list)
    type_description_hash: str = ""
    schema_encoding: str = ""
    schema: str = ""


class BagReader:
    """Open a bag directory or an ``.mcap`` file (InputError if it is neither)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.problems: list[str] = []
        self.meta: dict | None = None
        self._files: list[McapFile] = []
        if not self.path.exists():
            raise InputError(f"bag {str(path)!r}: no such file or directory")
        if self.path.is_dir():
            paths = self._directory_files()
        elif self.path.suffix.lower() == ".mcap":
            paths = [self.path]
        else:
            raise InputError(f"bag {str(path)!r}: not a bag directory or .mcap file")
        for p in paths:
            try:
                mf = McapFile(p)
            except (McapError, OSError) as err:
                self.problems.append(f"{p.name}: cannot read ({err})")
                continue
            if mf.profile != "ros2":
                self.problems.append(f"{p.name}: MCAP profile {mf.profile!r} (expected 'ros2')")
            self.problems.extend(f"{p.name}: {msg}" for msg in mf.problems)
            self._files.append(mf)
        if not self._files:
            self.close()
            raise InputError(
                f"bag {str(path)!r}: no readable .mcap file"
                + (f" ({self.problems[0]})" if self.problems else "")
            )
        self._index_topics()
        self._decoders: dict = {}

    def _directory_files(self) -> list[Path]:
        d = self.path
        listed = []
        if (d / _md.FILENAME).is_file():
            try:
                self.meta = _md.read(d)
            except InputError as err:
                self.problems.append(str(err))
            if self.meta is not None:
                if self.meta.get("storage_identifier", "mcap") != "mcap":
                    raise InputError(
                        f"bag {str(d)!r}: storage {self.meta.get('storage_identifier')!r} "
                        "is not supported (only mcap)"
                    )
                for rel in self.meta.get("relative_file_paths") or []:
                    p = d / Path(str(rel)).name
                    if p.is_file():
                        listed.append(p)
                    else:
                        self.problems.append(f"metadata.yaml lists {rel!r}, which is missing")
        else:
            self.problems.append("no metadata.yaml (reading the .mcap files in the directory)")
        others = sorted((p for p in d.glob("*.mcap") if p not in listed), key=_file_order)
        if others and self.meta is not None:
            self.problems.append(f"not in metadata.yaml: {', '.join(p.name for p in others)}")
        if not listed and not others:
            raise InputError(f"bag {str(d)!r}: no .mcap file in the directory")
        return listed + others

    def _index_topics(self) -> None:
        self.topics: dict[str, TopicSummary] = {}
        self._chan: list[dict] = []  # per file: channel id -> (topic, type)
        md_topics = {}
        if self.meta:
            for t in self.meta.get("topics_with_message_count") or []:
                tm = t.get("topic_metadata") or {}
                if tm.get("name"):
                    md_topics[tm["name"]] = tm
        for mf in self._files:
            counts = mf.message_counts()
            cmap = {}
            for cid, ch in mf.channels.items():
                schema = mf.schemas.get(ch.schema_id)
                tname = schema.name if schema else ""
                cmap[cid] = (ch.topic, tname)
                ts = self.topics.get(ch.topic)
                if ts is None:
                    md = md_topics.get(ch.topic, {})
                    q = ch.metadata.get("offered_qos_profiles") or md.get("offered_qos_profiles")
                    ts = TopicSummary(
                        ch.topic,
                        tname or md.get("type", ""),
                        0,
                        ch.message_encoding,
                        _qos.loads(q),
                        ch.metadata.get("topic_type_hash")
                        or md.get("type_description_hash", "")
                        or "",
                        schema.encoding if schema else "",
                        schema.data.decode("utf-8", "replace") if schema else "",
                    )
                    self.topics[ch.topic] = ts
                ts.message_count += counts.get(cid, 0)
            self._chan.append(cmap)

    # -- context
    def close(self) -> None:
        for mf in self._files:
            mf.close()
        self._files = []

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- summary
    @property
    def files(self) -> list:
        return [Path(mf.path) for mf in self._files]

    @property
    def complete(self) -> bool:
        """Every file was closed properly (has its summary)."""
        return all(mf.complete for mf in self._files)

    def time_range(self) -> tuple[int | None, int | None]:
        lo = [a for a, _ in (mf.time_range() for mf in self._files) if a is not None]
        hi = [b for _, b in (mf.time_range() for mf in self._files) if b is not None]
        return (min(lo), max(hi)) if lo else (None, None)

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    def file_stats(self) -> list[dict]:
        """Per MCAP file, as ``metadata.yaml`` lists them: ``path`` (the name), ``start``,
        ``end`` (log times, ns) and ``message_count``."""
        out = []
        for mf in self._files:
            start, end = mf.time_range()
            out.append(
                {
                    "path": Path(mf.path).name,
                    "start": start,
                    "end": end,
                    "message_count": sum(mf.message_counts().values()),
                }
            )
        return out

    def info(self) -> dict:
        """What ``rotor-twin inspect`` prints, as a dict."""
        start, end = self.time_range()
        size = 0
        for p in self.files:
            try:
                size += p.stat().st_size
            except OSError:
                pass
        if self.path.is_dir() and (self.path / _md.FILENAME).is_file():
            size += (self.path / _md.FILENAME).stat().st_size
        comps = sorted({c or "none" for mf in self._files for c in mf.chunk_compressions()})
        meta = self.meta or {}
        return {
            "path": str(self.path),
            "files": [p.name for p in self.files],
            "size_bytes": size,
            "storage_identifier": "mcap",
            "ros_distro": meta.get("ros_distro")
            or next(
                (
                    mf.metadata.get("rosbag2", {}).get("ROS_DISTRO")
                    for mf in self._files
                    if mf.metadata.get("rosbag2")
                ),
                None,
            ),
            "start_ns": start,
            "end_ns": end,
            "duration_ns": (end - start) if start is not None and end is not None else 0,
            "message_count": self.message_count,
            "chunk_compression": comps,
            "compression_format": meta.get("compression_format", "") or "",
            "compression_mode": meta.get("compression_mode", "") or "",
            "complete": self.complete,
            "custom_data": meta.get("custom_data") or {},
            "topics": [
                {
                    "name": t.name,
                    "type": t.type,
                    "message_count": t.message_count,
                    "serialization_format": t.serialization_format,
                    "type_description_hash": t.type_description_hash,
                    "offered_qos_profiles": t.offered_qos_profiles,
                }
                for t in sorted(self.topics.values(), key=lambda t: t.name)
            ],
            "problems": list(self.problems),
        }

    # -- messages
    def messages(
        self,
        topics: Iterable[str] | None = None,
        start: int | None = None,
        end: int | None = None,
        prefetch: int = 0,
        worker_init: Callable[[], None] | None = None,
    ) -> Iterator[BagMessage]:
        """Yield :class:`BagMessage` in log-time order over all files.

        ``topics``: names to keep (None: all); ``start``/``end``: absolute log times in ns;
        ``prefetch``: chunks decompressed ahead by a worker thread (see McapFile.messages);
        ``worker_init``: a callable run first in each file's worker thread (e.g. to set its
        scheduling policy).
        """
        want = None if topics is None else set(topics)
        gens = []
        for fi, mf in enumerate(self._files):
            cmap = self._chan[fi]
            ids = [cid for cid, (tp, _) in cmap.items() if want is None or tp in want]
            if not ids:
                continue
            if worker_init is not None:
                mf.worker_init = worker_init
            gens.append(self._file_messages(mf, cmap, ids, start, end, fi, prefetch))
        if len(gens) == 1:
            yield from gens[0]
            return
        for _key, m in heapq.merge(*gens, key=None):
            yield m

    def _file_messages(
        self,
        mf: McapFile,
        cmap: dict,
        ids: list[int],
        start: int | None,
        end: int | None,
        fi: int,
        prefetch: int = 0,
    ) -> Iterator[Any]:
        single = len(self._files) == 1
        for k, (cid, lt, pt, seq, data) in enumerate(mf.messages(ids, start, end, prefetch)):
            topic, tname = cmap[cid]
            m = BagMessage(topic, tname, lt, pt, data, seq)
            yield m if single else ((lt, fi, k), m)

    def decoder(self, topic: str) -> Decoder:
        """A CDR decoder for ``topic`` built from the schema stored in the bag."""
        d = self._decoders.get(topic)
        if d is None:
            t = self.topics.get(topic)
            if t is None:
                raise InputError(f"topic {topic!r}: not in the bag")
            if t.schema_encoding != "ros2msg" or not t.schema:
                raise InputError(f"topic {topic!r}: the bag has no ros2msg definition of {t.type}")
            try:
                d = Decoder.from_schema(t.type, t.schema)
            except (CdrError, ValueError) as err:
                raise InputError(
                    f"topic {topic!r}: cannot use the stored definition ({err})"
                ) from None
            self._decoders[topic] = d
        return d

    def decode(self, msg: BagMessage) -> dict:
        """The message as a dict (see :mod:`rotor_twin.bag.cdr`)."""
        return self.decoder(msg.topic).decode(msg.data)


def _file_order(p: Path) -> tuple[int, str]:
    stem = p.stem
    tail = stem.rsplit("_", 1)[-1]
    return (int(tail) if tail.isdigit() else 1 << 30, p.name)


def open_bag(path: str | Path) -> BagReader:
    return BagReader(path)


def format_info(info: dict) -> str:
    """``ros2 bag info``-like text."""
    import datetime as _dt

    def stamp(ns: int | None) -> str:
        if ns is None:
            return "-"
        t = _dt.datetime.fromtimestamp(ns / 1e9)
        sec, frac = divmod(ns, 1_000_000_000)
        return f"{t:%b %d %Y %H:%M:%S}.{frac:09d} ({sec}.{frac:09d})"

    size = info["size_bytes"]
    hsize = (
        f"{size / 2**30:.2f} GiB"
        if size >= 2**30
        else f"{size / 2**20:.1f} MiB"
        if size >= 2**20
        else f"{size / 2**10:.1f} KiB"
    )
    comp = ", ".join(info["chunk_compression"]) or "none"
    lines = [
        f"Files:             {info['files'][0] if info['files'] else '-'}",
        *[f"                   {f}" for f in info["files"][1:]],
        f"Bag size:          {hsize}",
        "Storage id:        mcap",
        f"ROS Distro:        {info.get('ros_distro') or '-'}",
        f"Duration:          {info['duration_ns'] / 1e9:.9f}s",
        f"Start:             {stamp(info['start_ns'])}",
        f"End:               {stamp(info['end_ns'])}",
        f"Messages:          {info['message_count']}",
        f"Compression:       {comp} (MCAP chunks)"
        + (
            f"; bag {info['compression_format']}/{info['compression_mode']}"
            if info.get("compression_mode")
            else ""
        ),
        f"Closed properly:   {'yes' if info['complete'] else 'no (recovered what is on disk)'}",
    ]
    topics = info["topics"]
    w_name = max((len(t["name"]) for t in topics), default=0)
    w_type = max((len(t["type"]) for t in topics), default=0)
    for i, t in enumerate(topics):
        lead = "Topic information: " if i == 0 else "                   "
        lines.append(
            f"{lead}Topic: {t['name']:<{w_name}} | Type: {t['type']:<{w_type}} | "
            f"Count: {t['message_count']} | Serialization Format: {t['serialization_format']}"
        )
    if not topics:
        lines.append("Topic information: (none)")
    cd = info.get("custom_data") or {}
    stats = {}
    for k, v in cd.items():
        if not k.startswith("rotor_twin.") or k == "rotor_twin.version":
            continue
        key = k.split(".", 1)[1]
        if key.endswith("_params"):
            try:
                import json

                v = f"{len(json.loads(v))} values"
            except ValueError:
                v = "?"
        stats[key] = v
    if stats:
        lines.append("Recorder:          " + ", ".join(f"{k}={v}" for k, v in stats.items()))
    for p in info.get("problems") or []:
        lines.append(f"Note:              {p}")
    return "\n".join(lines)
