"""A crash-safe, chunked MCAP writer (no ROS imports).

Messages are collected in a chunk in memory and committed by :meth:`McapWriter.flush` (the
recorder calls it at least once a second) or when the chunk reaches ``chunk_bytes``.  Every
commit writes, in one ``pwrite``, the new records followed by a provisional
``DataEnd + Footer(summary_start=0) + magic`` tail (:func:`records.provisional_tail`),
which the next commit overwrites.  So at any moment (barring a kill inside that one write
call) the file on disk is a complete, valid MCAP without a summary section: readers that
scan (``rosbags``, the ``mcap`` library, :class:`~rotor_twin.bag.mcap_reader.McapFile`)
open it.  :meth:`McapWriter.close` replaces the tail with the real summary
(:class:`~rotor_twin.bag.summary.Summary`) and a footer with its CRC.

:meth:`McapWriter.resume` continues a file a killed writer left (``bag/repair.py``).
"""

from __future__ import annotations

import os
import zlib
from collections import defaultdict
from pathlib import Path

from rotor_twin.bag.records import (
    MAGIC,
    TAIL_BYTES,
    Channel,
    ChunkHead,
    ChunkIndex,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    compressor,
    provisional_tail,
)
from rotor_twin.bag.summary import Summary

__all__ = ["McapWriter", "COMPRESSIONS"]

#: --compression choices -> MCAP chunk compression names
COMPRESSIONS = {"zstd": "zstd", "lz4": "lz4", "none": ""}


def _pwrite_all(fd: int, data: bytes, offset: int) -> None:
    view = memoryview(data)
    while view:
        n = os.pwrite(fd, view, offset)
        if n <= 0:
            raise OSError(28, "No space left on device")
        view = view[n:]
        offset += n


class McapWriter:
    """Write an MCAP file with chunks, message indexes and a summary; crash-safe commits.

    Parameters
    ----------
    path : str or Path
        Created (must not exist).
    compression : ``"zstd"``, ``"lz4"`` or ``""``
        Chunk compression.
    chunk_bytes : int
        A chunk is committed when its uncompressed size reaches this (and on every
        :meth:`flush`).
    profile, library : str
        Header fields (``ros2`` for rosbag2 bags).
    """

    def __init__(
        self,
        path: str | Path,
        compression: str = "zstd",
        chunk_bytes: int = 4 << 20,
        profile: str = "ros2",
        library: str = "rotor_twin",
        level: int | None = None,
    ) -> None:
        self._setup(path, compression, chunk_bytes, level)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0
        self._crc = 0
        try:
            self.commit(MAGIC + Header(profile, library).encode())
        except BaseException:
            os.close(self._fd)
            raise

    def _setup(
        self, path: str | Path, compression: str, chunk_bytes: int, level: int | None
    ) -> None:
        self.path = os.fspath(path)
        self.compression = compression
        self._compress = compressor(compression, level)
        self.chunk_bytes = int(chunk_bytes)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunk_infos: list[ChunkIndex] = []
        self.metadata_index: list[MetadataIndex] = []
        self.counts: defaultdict[int, int] = defaultdict(int)  # committed messages per channel
        self.message_count = 0  # committed
        self.start_time: int | None = None  # committed message log times
        self.end_time: int | None = None
        self.closed = False
        self.broken: OSError | None = None  # the error that stopped the writer
        self._reset_chunk()

    @classmethod
    def resume(
        cls,
        path: str | Path,
        data_end: int,
        data_crc: int,
        summary: Summary,
        counts: dict[int, int],
        time_range: tuple[int | None, int | None],
    ) -> McapWriter:
        """Continue the file at ``path``, whose valid data section ends at ``data_end``
        (its CRC ``data_crc``) and holds what ``summary`` describes (schemas, channels, the
        chunk and metadata indexes) and ``counts`` messages per channel over ``time_range``.
        The next commit (or :meth:`close`) writes from ``data_end`` on."""
        w = cls.__new__(cls)
        w._setup(path, "", 1 << 62, None)
        w._fd = os.open(w.path, os.O_WRONLY)
        w._pos, w._crc = int(data_end), int(data_crc)
        w.schemas = dict(summary.schemas)
        w.channels = dict(summary.channels)
        w.chunk_infos = list(summary.chunk_indexes)
        w.metadata_index = list(summary.metadata_indexes)
        w.counts.update(counts)
        w.message_count = sum(counts.values())
        w.start_time, w.end_time = time_range
        return w

    # -- state
    def _reset_chunk(self) -> None:
        self._chunk = bytearray()
        self._index: defaultdict[int, list] = defaultdict(list)
        self._chunk_start: int | None = None
        self._chunk_end: int | None = None

    @property
    def pending_messages(self) -> int:
        return sum(len(v) for v in self._index.values())

    @property
    def pending_bytes(self) -> int:
        return len(self._chunk)

    @property
    def size(self) -> int:
        """Bytes committed to the file (without the provisional tail)."""
        return self._pos

    def _check(self) -> None:
        if self.closed:
            raise ValueError("MCAP writer is closed")
        if self.broken is not None:
            raise self.broken

    def commit(self, records: bytes) -> None:
        """Write whole ``records`` at the end of the committed part, followed by a fresh
        provisional tail (one ``pwrite``). OSError if the disk refuses: the previous tail
        is put back, the file stays valid, the writer is broken."""
        crc = zlib.crc32(records, self._crc)
        try:
            _pwrite_all(self._fd, records + provisional_tail(crc), self._pos)
        except OSError as err:
            self.broken = err
            self._restore_tail()
            raise
        self._pos += len(records)
        self._crc = crc

    def _restore_tail(self) -> None:
        """After a failed write: put the previous valid tail back (it overwrites allocated
        blocks); if even that fails the reader's scan still stops at the last whole record."""
        try:
            _pwrite_all(self._fd, provisional_tail(self._crc), self._pos)
            os.ftruncate(self._fd, self._pos + TAIL_BYTES)
        except OSError:
            pass

    # -- records
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        self._check()
        s = Schema(len(self.schemas) + 1, name, encoding, bytes(data))
        self.commit(s.encode())
        self.schemas[s.id] = s
        return s.id

    def add_channel(
        self, topic: str, schema_id: int, message_encoding: str, metadata: dict | None = None
    ) -> int:
        self._check()
        md = {str(k): str(v) for k, v in (metadata or {}).items()}
        c = Channel(len(self.channels) + 1, schema_id, topic, message_encoding, md)
        self.commit(c.encode())
        self.channels[c.id] = c
        return c.id

    def write_message(
        self, channel_id: int, log_time: int, publish_time: int, data: bytes, sequence: int = 0
    ) -> None:
        """Add a message to the open chunk (committed by :meth:`flush` or when the chunk is
        full)."""
        self._check()
        offset = len(self._chunk)
        self._chunk += Message.encode_fields(
            channel_id, sequence, log_time, publish_time, len(data)
        )
        self._chunk += data
        self._index[channel_id].append((log_time, offset))
        if self._chunk_start is None or log_time < self._chunk_start:
            self._chunk_start = log_time
        if self._chunk_end is None or log_time > self._chunk_end:
            self._chunk_end = log_time
        if len(self._chunk) >= self.chunk_bytes:
            self.flush()

    def message_indexes(self, chunk: ChunkIndex, index: dict[int, list], at: int) -> bytes:
        """The Message Index records of ``chunk`` (``index``: channel -> [(log_time, offset)])
        written at ``at``, right after the chunk; fills ``chunk``'s offsets and counts."""
        parts = []
        pos = at
        for cid in sorted(index):
            rec = MessageIndex(cid, sorted(index[cid])).encode()
            chunk.index_offsets[cid] = pos
            assert chunk.counts is not None
            chunk.counts[cid] = len(index[cid])
            pos += len(rec)
            parts.append(rec)
        chunk.index_length = pos - at
        return b"".join(parts)

    def flush(self) -> int:
        """Commit the open chunk (if any) to the file; returns the number of messages
        committed."""
        self._check()
        if not self._index:
            return 0
        assert self._chunk_start is not None and self._chunk_end is not None
        raw = bytes(self._chunk)
        comp = self._compress(raw) if self._compress else raw
        head = ChunkHead(
            self._chunk_start, self._chunk_end, len(raw), zlib.crc32(raw), self.compression, 0
        )
        chunk = head.encode(comp)
        info = ChunkIndex(
            self._pos,
            len(chunk),
            self._chunk_start,
            self._chunk_end,
            self.compression,
            len(comp),
            len(raw),
        )
        indexes = self.message_indexes(info, self._index, self._pos + len(chunk))
        self.commit(chunk + indexes)
        assert info.counts is not None
        n = sum(info.counts.values())
        for cid, c in info.counts.items():
            self.counts[cid] += c
        self.message_count += n
        self.start_time = (
            info.start if self.start_time is None else min(self.start_time, info.start)
        )
        self.end_time = info.end if self.end_time is None else max(self.end_time, info.end)
        self.chunk_infos.append(info)
        self._reset_chunk()
        return n

    def add_metadata(self, name: str, data: dict) -> None:
        """A Metadata record (name -> string map), indexed in the summary."""
        self._check()
        rec = Metadata(name, {str(k): str(v) for k, v in data.items()}).encode()
        offset = self._pos
        self.commit(rec)
        self.metadata_index.append(MetadataIndex(offset, len(rec), name))

    def close(self, metadata: dict | None = None) -> None:
        """Commit the open chunk, add ``metadata`` records ({name: {k: v}}), write the
        summary."""
        if self.closed:
            return
        try:
            if self.broken is None:
                self.flush()
                for name, data in (metadata or {}).items():
                    self.add_metadata(name, data)
                self._write_summary()
        finally:
            self.closed = True
            try:
                os.close(self._fd)
            except OSError:
                pass

    def abort(self) -> None:
        """Close without the summary (the file stays a valid summary-less MCAP)."""
        if not self.closed:
            self.closed = True
            os.close(self._fd)

    def summary(self) -> Summary:
        s = Summary(
            dict(self.schemas),
            dict(self.channels),
            list(self.chunk_infos),
            list(self.metadata_index),
        )
        s.statistics = s.statistics_from(self.counts, self.start_time, self.end_time)
        return s

    def _write_summary(self) -> None:
        final = self.summary().encode_tail(self._pos, self._crc)
        try:
            _pwrite_all(self._fd, final, self._pos)
            os.ftruncate(self._fd, self._pos + len(final))
        except OSError as err:
            self.broken = err
            self._restore_tail()
            raise
        self._pos += len(final)
