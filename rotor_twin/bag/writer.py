"""Write a rosbag2 bag directory: ``metadata.yaml`` + ``NAME_0.mcap``, ``NAME_1.mcap``, ...

>>> w = BagWriter("recordings/run1", compression="zstd")            # doctest: +SKIP
>>> t = w.add_topic("/chatter", "std_msgs/msg/String", offered_qos_profiles=[qos.profile_dict()])
>>> w.write(t, log_time_ns, publish_time_ns, cdr_bytes)              # doctest: +SKIP
>>> w.flush()        # commit the chunk and refresh metadata.yaml (call at least once a second)
>>> w.close()        # summary sections + final metadata.yaml

Each MCAP file: profile ``ros2``, one ``ros2msg`` schema per type (the ``.msg`` text with its
dependencies), one channel per topic (``cdr``; metadata ``offered_qos_profiles`` (YAML) and
``topic_type_hash`` (RIHS01), as rosbag2 does), chunks compressed with zstd / lz4 / none.
``metadata.yaml`` is written when the bag is created, rewritten (atomically) on every
:meth:`BagWriter.flush` and when a topic is added, and finalised by :meth:`BagWriter.close`,
so a killed bag always has a metadata file naming its files and topics.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from rotor_twin import __version__
from rotor_twin.bag import metadata as _md
from rotor_twin.bag import msgdefs
from rotor_twin.bag import qos as _qos
from rotor_twin.bag.mcap_writer import COMPRESSIONS, McapWriter
from rotor_twin.errors import InputError

__all__ = ["BagWriter", "Topic", "prepare_directory", "MIN_FREE_BYTES"]

#: refuse to start a recording with less free space than this on the target device
MIN_FREE_BYTES = 16 << 20


@dataclass
class Topic:
    index: int
    name: str
    type: str
    offered_qos_profiles: list
    type_description_hash: str
    schema_encoding: str
    schema_text: str
    channel_ids: list = field(default_factory=list)  # per file (None before it was added there)


@dataclass
class _File:
    path: str  # relative name
    writer: McapWriter | None
    counts: dict = field(default_factory=dict)  # channel id -> committed messages (closed files)
    start: int | None = None
    end: int | None = None
    first_log_time: int | None = None  # of the first message written (pending included)

    def committed(self) -> tuple[dict, int | None, int | None]:
        if self.writer is not None:
            return dict(self.writer.counts), self.writer.start_time, self.writer.end_time
        return self.counts, self.start, self.end


def prepare_directory(path: str | Path, min_free_bytes: int = MIN_FREE_BYTES) -> Path:
    """Create the (new or empty) bag directory; InputError with one line if it cannot be used."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise InputError(f"output {str(p)!r}: exists and is not a directory")
        if any(p.iterdir()):
            raise InputError(
                f"output {str(p)!r}: already exists and is not empty (choose another --out)"
            )
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(
            f"output {str(p)!r}: cannot create the directory ({err.strerror or err})"
        ) from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise InputError(f"output {str(p)!r}: directory is not writable")
    try:
        free = shutil.disk_usage(p).free
    except OSError:
        free = None
    if free is not None and free < min_free_bytes:
        raise InputError(
            f"output {str(p)!r}: only {free / 2**20:.1f} MiB free on the device "
            f"(need at least {min_free_bytes / 2**20:.0f} MiB)"
        )
    return p


class BagWriter:
    """A rosbag2 directory with MCAP storage, split by size and/or duration.

    Parameters
    ----------
    path : str or Path
        The bag directory (created; must not exist or be empty).
    compression : ``"zstd"``, ``"lz4"`` or ``"none"``
        MCAP chunk compression (rosbag2's ``metadata.yaml`` compression fields stay empty:
        that is rosbag2's file/message compression, which this is not).
    split_size : int, optional
        Start a new file once the current one holds this many bytes.
    split_duration_ns : int, optional
        Start a new file once the current one spans this much log time.
    chunk_bytes : int
        Commit a chunk when it reaches this size even before :meth:`flush`.
    custom_data : dict
        Written to ``custom_data`` (values become strings).

    Raises
    ------
    InputError
        The directory cannot be created or written, or the device is (nearly) full.
    """

    def __init__(
        self,
        path: str | Path,
        compression: str = "zstd",
        split_size: int | None = None,
        split_duration_ns: int | None = None,
        chunk_bytes: int = 4 << 20,
        custom_data: dict | None = None,
        ros_distro: str | None = None,
        min_free_bytes: int = MIN_FREE_BYTES,
        compression_level: int | None = None,
    ) -> None:
        if compression not in COMPRESSIONS:
            raise InputError(f"compression = {compression!r}: one of {', '.join(COMPRESSIONS)}")
        self.path = prepare_directory(path, min_free_bytes)
        self.name = self.path.name
        self.compression = compression
        self._chunk_compression = COMPRESSIONS[compression]
        self._level = compression_level
        self.split_size = int(split_size) if split_size else None
        self.split_duration_ns = int(split_duration_ns) if split_duration_ns else None
        self.chunk_bytes = int(chunk_bytes)
        self.ros_distro = ros_distro or os.environ.get("ROS_DISTRO") or "jazzy"
        self.custom_data = {
            "rotor_twin.version": __version__,
            "rotor_twin.chunk_compression": compression,
        }
        self.custom_data.update({str(k): str(v) for k, v in (custom_data or {}).items()})
        self.topics: list[Topic] = []
        self._by_name: dict[str, Topic] = {}
        self._files: list[_File] = []
        self._schema_ids: dict = {}  # (file index, type) -> schema id
        self._last_log_time = 0
        self.reordered = 0  # messages whose log time was raised to keep order
        self.closed = False
        try:
            self._open_file()
            self.write_metadata()
        except OSError as err:
            raise InputError(
                f"output {str(self.path)!r}: cannot write ({err.strerror or err})"
            ) from None

    # -- topics and files
    def add_topic(
        self,
        name: str,
        type_name: str,
        offered_qos_profiles: Iterable[dict] = (),
        type_description_hash: str | None = None,
        definition: tuple | None = None,
    ) -> Topic:
        """Register a topic (idempotent for the same name); returns its handle for :meth:`write`."""
        if name in self._by_name:
            return self._by_name[name]
        enc, text = definition if definition is not None else msgdefs.message_definition(type_name)
        h = type_description_hash if type_description_hash else msgdefs.type_hash(type_name)
        t = Topic(
            len(self.topics),
            name,
            type_name,
            _qos.loads(list(offered_qos_profiles)),
            h or "",
            enc,
            text,
        )
        self.topics.append(t)
        self._by_name[name] = t
        self._add_channel(len(self._files) - 1, t)
        self.write_metadata()
        return t

    def topic(self, name: str) -> Topic | None:
        return self._by_name.get(name)

    def _add_channel(self, fi: int, t: Topic) -> None:
        f = self._files[fi]
        assert f.writer is not None, "channels are added to the open file only"
        key = (fi, t.type)
        if key not in self._schema_ids:
            self._schema_ids[key] = f.writer.add_schema(
                t.type, t.schema_encoding, t.schema_text.encode("utf-8")
            )
        md = {
            "offered_qos_profiles": _qos.dumps(t.offered_qos_profiles),
            "topic_type_hash": t.type_description_hash,
        }
        cid = f.writer.add_channel(t.name, self._schema_ids[key], "cdr", md)
        while len(t.channel_ids) <= fi:
            t.channel_ids.append(None)
        t.channel_ids[fi] = cid

    def _open_file(self) -> None:
        fi = len(self._files)
        rel = f"{self.name}_{fi}.mcap"
        w = McapWriter(
            self.path / rel,
            compression=self._chunk_compression,
            chunk_bytes=self.chunk_bytes,
            library=f"rotor_twin {__version__}",
            level=self._level,
        )
        self._files.append(_File(rel, w))
        for t in self.topics:
            self._add_channel(fi, t)

    def _close_file(self, f: _File) -> None:
        if f.writer is None:
            return
        w = f.writer
        try:
            w.close(
                {
                    "rosbag2": {
                        "ROS_DISTRO": self.ros_distro,
                        "serialized_metadata": _md.dumps(self._doc()),
                    }
                }
            )
        finally:
            f.counts, f.start, f.end = dict(w.counts), w.start_time, w.end_time
            f.writer = None

    def _roll(self) -> None:
        self._close_file(self._files[-1])
        self._open_file()
        self.write_metadata()

    # -- writing
    def write(
        self, topic: Topic, log_time: int, publish_time: int, data: bytes, sequence: int = 0
    ) -> None:
        """Queue one serialized message in the open chunk (OSError on a write failure)."""
        if self.closed:
            raise ValueError("bag is closed")
        if log_time < self._last_log_time:
            log_time = self._last_log_time
            self.reordered += 1
        self._last_log_time = log_time
        f = self._files[-1]
        w = f.writer
        assert w is not None, "the last file is open until close()"
        if f.first_log_time is None:
            f.first_log_time = log_time
        elif (self.split_size and w.size + w.pending_bytes >= self.split_size) or (
            self.split_duration_ns and log_time - f.first_log_time >= self.split_duration_ns
        ):
            self._roll()
            f = self._files[-1]
            w = f.writer
            assert w is not None
            f.first_log_time = log_time
        w.write_message(
            topic.channel_ids[len(self._files) - 1], log_time, publish_time, data, sequence
        )

    def flush(self) -> int:
        """Commit the open chunk and refresh metadata.yaml; returns messages committed."""
        n = self._files[-1].writer.flush() if self._files[-1].writer is not None else 0
        self.write_metadata()
        return n

    @property
    def written(self) -> int:
        """Messages committed to disk so far."""
        return sum(sum(f.committed()[0].values()) for f in self._files)

    @property
    def pending(self) -> int:
        w = self._files[-1].writer if self._files else None
        return w.pending_messages if w is not None else 0

    @property
    def bytes_written(self) -> int:
        total = 0
        for f in self._files:
            if f.writer is not None:
                total += f.writer.size
            else:
                try:
                    total += (self.path / f.path).stat().st_size
                except OSError:
                    pass
        return total

    @property
    def files(self) -> list:
        return [f.path for f in self._files]

    # -- metadata
    def _doc(self) -> dict:
        counts = [0] * len(self.topics)
        files = []
        for fi, f in enumerate(self._files):
            c, start, end = f.committed()
            files.append(
                {"path": f.path, "start": start, "end": end, "message_count": sum(c.values())}
            )
            for t in self.topics:
                if fi < len(t.channel_ids) and t.channel_ids[fi] is not None:
                    counts[t.index] += c.get(t.channel_ids[fi], 0)
        topics = [
            {
                "name": t.name,
                "type": t.type,
                "offered_qos_profiles": t.offered_qos_profiles,
                "type_description_hash": t.type_description_hash,
                "message_count": counts[t.index],
            }
            for t in self.topics
        ]
        return _md.build(topics, files, self.custom_data, self.ros_distro)

    def set_custom(self, **values: object) -> None:
        """Update ``custom_data`` entries (strings) for the next metadata write (thread-safe:
        the mapping is replaced, never mutated)."""
        self.custom_data = {**self.custom_data, **{str(k): str(v) for k, v in values.items()}}

    def write_metadata(self) -> None:
        _md.write(self.path, self._doc())

    def close(self) -> None:
        """Commit everything, write the summary of the open file and the final metadata.yaml.

        Raises OSError if the disk refuses (what was committed before stays readable).
        """
        if self.closed:
            return
        self.closed = True
        err = None
        try:
            self._close_file(self._files[-1])
        except OSError as e:
            err = e
        try:
            self.write_metadata()
        except OSError as e:
            err = err or e
        if err is not None:
            raise err

    def abort(self) -> None:
        """Stop without the summary (after a write failure): keep what was committed."""
        if self.closed:
            return
        self.closed = True
        f = self._files[-1]
        if f.writer is not None:
            w = f.writer
            f.counts, f.start, f.end = dict(w.counts), w.start_time, w.end_time
            try:
                w.abort()
            except OSError:
                pass
            f.writer = None
        try:
            self.write_metadata()
        except OSError:
            pass
