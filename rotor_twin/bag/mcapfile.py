"""MCAP files: a crash-safe chunked writer and a tolerant reader (no ROS imports).

Format: https://mcap.dev/spec (records are ``opcode u8, length u64, content``; little endian).

Writer (:class:`McapWriter`)
    Messages are collected in a chunk in memory and committed by :meth:`McapWriter.flush`
    (the recorder calls it at least once a second) or when the chunk reaches ``chunk_bytes``.
    Every commit writes, in one ``pwrite``, the new records followed by a provisional
    ``DataEnd + Footer(summary_start=0) + magic`` tail, which the next commit overwrites.
    So at any moment (barring a kill inside that one write call) the file on disk is a
    complete, valid MCAP without a summary section: readers that scan (``rosbags``, the
    ``mcap`` library, :class:`McapFile`) open it.  :meth:`McapWriter.close` replaces the tail
    with the real summary (schemas, channels, statistics, chunk and metadata indexes,
    summary offsets) and a footer with its CRC.

Reader (:class:`McapFile`)
    Uses the summary when there is one, else scans the data section record by record and
    stops cleanly at a truncated tail (a file cut anywhere is readable up to its last
    complete chunk).  Messages come out in log-time order (chunks are decoded lazily, one
    at a time when they do not overlap).  :func:`repair` turns a summary-less or truncated
    file into a complete one in place.
"""

from __future__ import annotations

import heapq
import os
import struct
import zlib
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "MAGIC",
    "McapWriter",
    "McapFile",
    "McapError",
    "Schema",
    "Channel",
    "ChunkInfo",
    "repair",
    "COMPRESSIONS",
]

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = (
    1,
    2,
    3,
    4,
    5,
    6,
    7,
)
OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA = 8, 9, 10, 11, 12
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 13, 14, 15

#: --compression choices -> MCAP chunk compression names
COMPRESSIONS = {"zstd": "zstd", "lz4": "lz4", "none": ""}

_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log_time, publish_time
_MSG_FIELDS = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_TIME_OFF = struct.Struct("<QQ")


class McapError(Exception):
    """The file is not an MCAP file, or a record is malformed."""


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict


@dataclass
class ChunkInfo:
    """Where a chunk is and what it holds (from a Chunk Index or from scanning)."""

    offset: int  # of the chunk record (its opcode byte)
    length: int  # of the chunk record (opcode + length + content)
    start: int  # message log times
    end: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    counts: dict = field(default_factory=dict)  # channel id -> messages (None: unknown)
    index_offsets: dict = field(default_factory=dict)  # channel id -> offset of its Message Index
    index_length: int = 0


# --- encoding helpers --------------------------------------------------------------------------


def _str(s: str) -> bytes:
    b = s.encode("utf-8")
    return _U32.pack(len(b)) + b


def _bytes(b: bytes) -> bytes:
    return _U32.pack(len(b)) + b


def _map_str(d: dict) -> bytes:
    body = b"".join(_str(str(k)) + _str(str(v)) for k, v in d.items())
    return _U32.pack(len(body)) + body


def _record(op: int, content: bytes) -> bytes:
    return _REC.pack(op, len(content)) + content


def _tail(data_crc: int) -> bytes:
    """Provisional end of file: DataEnd + Footer without summary + magic (50 bytes)."""
    return (
        _record(OP_DATA_END, _U32.pack(data_crc))
        + _record(OP_FOOTER, _U64.pack(0) + _U64.pack(0) + _U32.pack(0))
        + MAGIC
    )


def _compressor(name: str, level: int | None):
    if name == "zstd":
        import zstandard

        c = zstandard.ZstdCompressor(level=1 if level is None else int(level))
        return c.compress
    if name == "lz4":
        import lz4.frame

        lvl = 0 if level is None else int(level)
        return lambda raw: lz4.frame.compress(raw, compression_level=lvl)
    if name == "":
        return None
    raise ValueError(f"unknown MCAP chunk compression {name!r}")


def _decompress(name: str, data: bytes, size: int) -> bytes:
    if name == "":
        return data
    if name == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if name == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise McapError(f"unsupported chunk compression {name!r}")


def _pwrite_all(fd: int, data: bytes, offset: int) -> None:
    view = memoryview(data)
    while view:
        n = os.pwrite(fd, view, offset)
        if n <= 0:
            raise OSError(28, "No space left on device")
        view = view[n:]
        offset += n


# --- writer ------------------------------------------------------------------------------------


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
        path,
        compression: str = "zstd",
        chunk_bytes: int = 4 << 20,
        profile: str = "ros2",
        library: str = "rotor_twin",
        level: int | None = None,
        _resume=None,
    ):
        self.path = os.fspath(path)
        self.compression = compression
        self._compress = _compressor(compression, level)
        self.chunk_bytes = int(chunk_bytes)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunk_infos: list[ChunkInfo] = []
        self.metadata_index: list[tuple] = []  # (offset, length, name)
        self.counts = defaultdict(int)  # committed messages per channel
        self.message_count = 0  # committed
        self.start_time = None  # committed message log times
        self.end_time = None
        self.closed = False
        self.broken = None  # OSError that stopped the writer
        self._reset_chunk()
        if _resume is not None:
            self._fd, self._pos, self._crc = _resume
            return
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0
        self._crc = 0
        try:
            self._commit(MAGIC + _record(OP_HEADER, _str(profile) + _str(library)))
        except BaseException:
            os.close(self._fd)
            raise

    # -- state
    def _reset_chunk(self):
        self._chunk = bytearray()
        self._index: dict[int, list] = defaultdict(list)
        self._chunk_start = None
        self._chunk_end = None

    @property
    def pending_messages(self) -> int:
        return sum(len(v) for v in self._index.values())

    @property
    def pending_bytes(self) -> int:
        return len(self._chunk)

    @property
    def size(self) -> int:
        """Bytes committed to the file (without the 50-byte provisional tail)."""
        return self._pos

    def _check(self):
        if self.closed:
            raise ValueError("MCAP writer is closed")
        if self.broken is not None:
            raise self.broken

    def _commit(self, data: bytes) -> None:
        """Write ``data`` at the end of the committed part, followed by a fresh tail."""
        crc = zlib.crc32(data, self._crc)
        try:
            _pwrite_all(self._fd, data + _tail(crc), self._pos)
        except OSError as err:
            self.broken = err
            self._restore_tail()
            raise
        self._pos += len(data)
        self._crc = crc

    def _restore_tail(self):
        """After a failed write: put the previous valid tail back (it overwrites allocated blocks)."""
        try:
            _pwrite_all(self._fd, _tail(self._crc), self._pos)
            os.ftruncate(self._fd, self._pos + 50)
        except OSError:
            pass

    # -- records
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        self._check()
        sid = len(self.schemas) + 1
        self._commit(
            _record(OP_SCHEMA, _U16.pack(sid) + _str(name) + _str(encoding) + _bytes(data))
        )
        self.schemas[sid] = Schema(sid, name, encoding, bytes(data))
        return sid

    def add_channel(
        self, topic: str, schema_id: int, message_encoding: str, metadata: dict | None = None
    ) -> int:
        self._check()
        cid = len(self.channels) + 1
        md = {str(k): str(v) for k, v in (metadata or {}).items()}
        self._commit(
            _record(
                OP_CHANNEL,
                _U16.pack(cid)
                + _U16.pack(schema_id)
                + _str(topic)
                + _str(message_encoding)
                + _map_str(md),
            )
        )
        self.channels[cid] = Channel(cid, schema_id, topic, message_encoding, md)
        return cid

    def write_message(
        self, channel_id: int, log_time: int, publish_time: int, data, sequence: int = 0
    ) -> None:
        """Add a message to the open chunk (committed by :meth:`flush` or when the chunk is full)."""
        self._check()
        offset = len(self._chunk)
        self._chunk += _MSG_HEAD.pack(
            OP_MESSAGE, 22 + len(data), channel_id, sequence & 0xFFFFFFFF, log_time, publish_time
        )
        self._chunk += data
        self._index[channel_id].append((log_time, offset))
        if self._chunk_start is None or log_time < self._chunk_start:
            self._chunk_start = log_time
        if self._chunk_end is None or log_time > self._chunk_end:
            self._chunk_end = log_time
        if len(self._chunk) >= self.chunk_bytes:
            self.flush()

    def flush(self) -> int:
        """Commit the open chunk (if any) to the file; returns the number of messages committed."""
        self._check()
        if not self._index:
            return 0
        raw = bytes(self._chunk)
        comp = self._compress(raw) if self._compress else raw
        body = (
            _CHUNK_HEAD.pack(self._chunk_start, self._chunk_end, len(raw), zlib.crc32(raw))
            + _str(self.compression)
            + _U64.pack(len(comp))
        )
        chunk = _REC.pack(OP_CHUNK, len(body) + len(comp)) + body + comp
        info = ChunkInfo(
            self._pos,
            len(chunk),
            self._chunk_start,
            self._chunk_end,
            self.compression,
            len(comp),
            len(raw),
        )
        pos = self._pos + len(chunk)
        parts = [chunk]
        for cid in sorted(self._index):
            entries = sorted(self._index[cid])
            arr = b"".join(_TIME_OFF.pack(t, o) for t, o in entries)
            rec = _record(OP_MESSAGE_INDEX, _U16.pack(cid) + _U32.pack(len(arr)) + arr)
            info.index_offsets[cid] = pos
            info.counts[cid] = len(entries)
            pos += len(rec)
            parts.append(rec)
        info.index_length = pos - self._pos - len(chunk)
        self._commit(b"".join(parts))
        n = 0
        for cid, c in info.counts.items():
            self.counts[cid] += c
            n += c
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
        rec = _record(OP_METADATA, _str(name) + _map_str(data))
        offset = self._pos
        self._commit(rec)
        self.metadata_index.append((offset, len(rec), name))

    def close(self, metadata: dict | None = None) -> None:
        """Commit the open chunk, add ``metadata`` records ({name: {k: v}}), write the summary."""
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

    def _write_summary(self):
        data_end = _record(OP_DATA_END, _U32.pack(self._crc))
        summary_start = self._pos + len(data_end)
        groups = []  # (opcode, bytes)
        groups.append(
            (
                OP_SCHEMA,
                b"".join(
                    _record(
                        OP_SCHEMA,
                        _U16.pack(s.id) + _str(s.name) + _str(s.encoding) + _bytes(s.data),
                    )
                    for s in self.schemas.values()
                ),
            )
        )
        groups.append(
            (
                OP_CHANNEL,
                b"".join(
                    _record(
                        OP_CHANNEL,
                        _U16.pack(c.id)
                        + _U16.pack(c.schema_id)
                        + _str(c.topic)
                        + _str(c.message_encoding)
                        + _map_str(c.metadata),
                    )
                    for c in self.channels.values()
                ),
            )
        )
        counts = b"".join(_U16.pack(cid) + _U64.pack(n) for cid, n in sorted(self.counts.items()))
        stats = (
            struct.pack(
                "<QHIIII",
                self.message_count,
                len(self.schemas),
                len(self.channels),
                0,
                len(self.metadata_index),
                len(self.chunk_infos),
            )
            + _U64.pack(self.start_time or 0)
            + _U64.pack(self.end_time or 0)
            + _U32.pack(len(counts))
            + counts
        )
        groups.append((OP_STATISTICS, _record(OP_STATISTICS, stats)))
        groups.append((OP_CHUNK_INDEX, b"".join(_chunk_index(c) for c in self.chunk_infos)))
        groups.append(
            (
                OP_METADATA_INDEX,
                b"".join(
                    _record(OP_METADATA_INDEX, _U64.pack(o) + _U64.pack(n) + _str(name))
                    for o, n, name in self.metadata_index
                ),
            )
        )
        summary = b""
        offsets = b""
        pos = summary_start
        for op, blob in groups:
            if not blob:
                continue
            offsets += _record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, pos, len(blob)))
            summary += blob
            pos += len(blob)
        summary_offset_start = pos
        summary += offsets
        footer_head = (
            _REC.pack(OP_FOOTER, 20) + _U64.pack(summary_start) + _U64.pack(summary_offset_start)
        )
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        final = data_end + summary + footer_head + _U32.pack(crc) + MAGIC
        try:
            _pwrite_all(self._fd, final, self._pos)
            os.ftruncate(self._fd, self._pos + len(final))
        except OSError as err:
            self.broken = err
            self._restore_tail()
            raise
        self._pos += len(final)


def _chunk_index(c: ChunkInfo) -> bytes:
    offs = b"".join(_U16.pack(cid) + _U64.pack(o) for cid, o in sorted(c.index_offsets.items()))
    return _record(
        OP_CHUNK_INDEX,
        _U64.pack(c.start)
        + _U64.pack(c.end)
        + _U64.pack(c.offset)
        + _U64.pack(c.length)
        + _U32.pack(len(offs))
        + offs
        + _U64.pack(c.index_length)
        + _str(c.compression)
        + _U64.pack(c.compressed_size)
        + _U64.pack(c.uncompressed_size),
    )


# --- reader ------------------------------------------------------------------------------------


class _Buf:
    """Cursor over bytes with MCAP primitive readers."""

    __slots__ = ("b", "i")

    def __init__(self, b, i=0):
        self.b, self.i = b, i

    def u8(self):
        v = self.b[self.i]
        self.i += 1
        return v

    def u16(self):
        v = _U16.unpack_from(self.b, self.i)[0]
        self.i += 2
        return v

    def u32(self):
        v = _U32.unpack_from(self.b, self.i)[0]
        self.i += 4
        return v

    def u64(self):
        v = _U64.unpack_from(self.b, self.i)[0]
        self.i += 8
        return v

    def raw(self, n):
        if self.i + n > len(self.b):
            raise McapError("record field runs past the record end")
        v = bytes(self.b[self.i : self.i + n])
        self.i += n
        return v

    def string(self):
        return self.raw(self.u32()).decode("utf-8", "replace")

    def bytes_(self):
        return self.raw(self.u32())

    def str_map(self):
        end = self.i + self.u32()
        out = {}
        while self.i < end:
            k = self.string()
            out[k] = self.string()
        return out


def _parse_schema(b):
    r = _Buf(b)
    sid = r.u16()
    return Schema(sid, r.string(), r.string(), r.bytes_())


def _parse_channel(b):
    r = _Buf(b)
    cid = r.u16()
    sid = r.u16()
    return Channel(cid, sid, r.string(), r.string(), r.str_map())


class McapFile:
    """Read one MCAP file; tolerant of a missing summary and of a truncated tail.

    Attributes
    ----------
    profile, library : str
    schemas, channels : dict
        By id.
    chunks : list of ChunkInfo
    metadata : dict
        ``{name: {key: value}}`` of the Metadata records.
    complete : bool
        The file has a valid footer and summary (closed properly).
    truncated : bool
        Bytes after the last complete record were ignored (a killed writer).
    data_end : int
        End of the usable data section.
    problems : list of str
        What was tolerated (e.g. "no summary section", a bad chunk CRC).
    """

    def __init__(self, path):
        self.path = os.fspath(path)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunks: list[ChunkInfo] = []
        self.metadata: dict[str, dict] = {}
        self.problems: list[str] = []
        self.complete = False
        self.truncated = False
        self.statistics = None
        self._loose: list[tuple] = []  # (log_time, offset) of messages outside chunks
        self._prefetched: dict = {}  # chunk offset -> Future of _decode_chunk
        self._pool = None
        self.worker_init = None  # callable run first in the prefetch thread
        self._f = open(self.path, "rb")
        try:
            self._open()
        except BaseException:
            self._f.close()
            raise

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._prefetched.clear()
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def size(self) -> int:
        return self._size

    # -- opening
    def _read_at(self, offset, n):
        return os.pread(self._f.fileno(), n, offset)  # thread-safe (no shared position)

    def _open(self):
        f = self._f
        f.seek(0, 2)
        self._size = size = f.tell()
        head = self._read_at(0, 9)
        if head[:8] != MAGIC:
            raise McapError("not an MCAP file (bad magic)" if head else "empty file")
        if len(head) < 9 or head[8] != OP_HEADER:
            raise McapError("MCAP header record missing")
        (hlen,) = _U64.unpack(self._read_at(9, 8))
        if 17 + hlen > size:
            raise McapError("MCAP header truncated")
        r = _Buf(self._read_at(17, hlen))
        self.profile, self.library = r.string(), r.string()
        self.data_start = 17 + hlen
        self.data_end = size
        summary_start = None
        if size >= self.data_start + 37:
            tail = self._read_at(size - 37, 37)
            if tail[-8:] == MAGIC and tail[0] == OP_FOOTER and _U64.unpack_from(tail, 1)[0] == 20:
                summary_start = _U64.unpack_from(tail, 9)[0]
                self.data_end = size - 37
        if summary_start:
            try:
                self._read_summary(summary_start, size - 37)
                self.complete = True
                self.data_end = summary_start
            except (McapError, struct.error, UnicodeDecodeError) as err:
                self.problems.append(f"unreadable summary ({err}); scanned the data section")
                self.schemas.clear()
                self.channels.clear()
                self.chunks.clear()
                summary_start = None
        if not self.complete:
            if self.data_end == size:
                self.problems.append("no footer (file not closed: the writer was killed?)")
            elif not summary_start:
                self.problems.append("no summary section (file not closed)")
            self._scan()
        elif self.statistics and self.statistics["message_count"] and not self.chunks:
            self._scan(summary_known=True)  # unchunked file: find the loose messages

    def _read_summary(self, start, end):
        blob = self._read_at(start, end - start)
        i = 0
        while i < len(blob):
            if i + 9 > len(blob):
                raise McapError("summary record truncated")
            op, n = _REC.unpack_from(blob, i)
            body = blob[i + 9 : i + 9 + n]
            if len(body) < n:
                raise McapError("summary record truncated")
            i += 9 + n
            if op == OP_SCHEMA:
                s = _parse_schema(body)
                self.schemas[s.id] = s
            elif op == OP_CHANNEL:
                c = _parse_channel(body)
                self.channels[c.id] = c
            elif op == OP_CHUNK_INDEX:
                r = _Buf(body)
                st, en, off, ln = r.u64(), r.u64(), r.u64(), r.u64()
                mlen = r.u32()
                offsets = {}
                stop = r.i + mlen
                while r.i < stop:
                    cid = r.u16()
                    offsets[cid] = r.u64()
                ilen = r.u64()
                comp = r.string()
                cs, us = r.u64(), r.u64()
                info = ChunkInfo(off, ln, st, en, comp, cs, us, {}, offsets, ilen)
                # message counts from the index record sizes (15 + 16 n bytes each)
                order = sorted(offsets.items(), key=lambda kv: kv[1])
                bounds = [o for _, o in order] + [off + ln + ilen]
                for (cid, o), nxt in zip(order, bounds[1:]):
                    info.counts[cid] = max(0, (nxt - o - 15) // 16)
                self.chunks.append(info)
            elif op == OP_STATISTICS:
                r = _Buf(body)
                mc = r.u64()
                r.u16(), r.u32(), r.u32(), r.u32(), r.u32()
                st, en = r.u64(), r.u64()
                n_bytes = r.u32()
                counts = {}
                stop = r.i + n_bytes
                while r.i < stop:
                    cid = r.u16()
                    counts[cid] = r.u64()
                self.statistics = {"message_count": mc, "start": st, "end": en, "counts": counts}
            elif op == OP_METADATA_INDEX:
                r = _Buf(body)
                off, ln = r.u64(), r.u64()
                rec = self._read_at(off, ln)
                if len(rec) == ln and rec[0] == OP_METADATA:
                    m = _Buf(rec, 9)
                    name = m.string()
                    self.metadata[name] = m.str_map()

    def _scan(self, summary_known=False):
        """Walk the data section; stop at the first incomplete record."""
        f = self._f
        pos = self.data_start
        end = self.data_end
        last = None  # the chunk the message indexes belong to
        while pos < end:
            if pos + 9 > end:
                self.truncated = True
                break
            op, n = _REC.unpack(self._read_at(pos, 9))
            if op in (OP_FOOTER, OP_DATA_END) and pos + 9 + n <= end:
                break
            if op == 0 or pos + 9 + n > end:
                self.truncated = True
                break
            body_at = pos + 9
            if op == OP_CHUNK:
                f.seek(body_at)
                head = f.read(28)
                st, en, us, _crc = _CHUNK_HEAD.unpack(head)
                clen = _U32.unpack(f.read(4))[0]
                comp = f.read(clen).decode("utf-8", "replace")
                cs = _U64.unpack(f.read(8))[0]
                last = ChunkInfo(pos, 9 + n, st, en, comp, cs, us, {}, {}, 0)
                self.chunks.append(last)
            elif op == OP_MESSAGE_INDEX and last is not None:
                b = self._read_at(body_at, n)
                cid = _U16.unpack_from(b, 0)[0]
                last.index_offsets[cid] = pos
                last.counts[cid] = _U32.unpack_from(b, 2)[0] // 16
                last.index_length = pos + 9 + n - (last.offset + last.length)
            elif op == OP_MESSAGE:
                last = None
                b = self._read_at(body_at, 14)
                _cid, _seq, t = struct.unpack("<HIQ", b)
                self._loose.append((t, pos))
            else:
                if op != OP_MESSAGE_INDEX:
                    last = None
                if not summary_known:
                    if op == OP_SCHEMA:
                        s = _parse_schema(self._read_at(body_at, n))
                        self.schemas[s.id] = s
                    elif op == OP_CHANNEL:
                        c = _parse_channel(self._read_at(body_at, n))
                        self.channels[c.id] = c
                    elif op == OP_METADATA:
                        m = _Buf(self._read_at(body_at, n))
                        name = m.string()
                        self.metadata[name] = m.str_map()
            pos += 9 + n
        if not summary_known:
            self.data_end = pos
        if self.truncated:
            self.problems.append(
                f"truncated: ignored {self._size - pos} byte(s) after offset {pos}"
            )
        # chunks written by other tools may hold channel records or lack message indexes
        for c in self.chunks:
            if not c.counts:
                c.counts = None
        if any(c.counts is None for c in self.chunks):
            for c in self.chunks:
                if c.counts is None:
                    counts = defaultdict(int)
                    for cid, *_ in self._chunk_messages(c, register=True):
                        counts[cid] += 1
                    c.counts = dict(counts)

    # -- summary values
    def message_counts(self) -> dict:
        """``{channel id: count}`` of the readable messages."""
        counts = defaultdict(int)
        if self.complete and self.statistics and self.statistics["counts"]:
            return dict(self.statistics["counts"])
        for c in self.chunks:
            for cid, n in (c.counts or {}).items():
                counts[cid] += n
        for _t, off in self._loose:
            cid = _U16.unpack(self._read_at(off + 9, 2))[0]
            counts[cid] += 1
        return dict(counts)

    def time_range(self):
        """``(first, last)`` message log time in ns, or ``(None, None)``."""
        ts = [c.start for c in self.chunks] + [t for t, _ in self._loose]
        te = [c.end for c in self.chunks] + [t for t, _ in self._loose]
        if self.complete and self.statistics and self.statistics["message_count"]:
            return self.statistics["start"], self.statistics["end"]
        return (min(ts), max(te)) if ts else (None, None)

    def chunk_compressions(self) -> set:
        return {c.compression for c in self.chunks}

    # -- messages
    def _chunk_messages(self, c: ChunkInfo, register=False, offsets=False):
        """Decode one chunk: list of (channel, log_time, publish_time, sequence, data).

        With ``offsets``: list of (channel, log_time, offset in the uncompressed chunk).
        """
        raw = self._decoded(c)
        if raw is None:
            return []
        return self._parse_records(c, raw, register, offsets)

    def _parse_records(self, c, raw, register=False, offsets=False):
        out = []
        i, n = 0, len(raw)
        while i + 9 <= n:
            op, ln = _REC.unpack_from(raw, i)
            if i + 9 + ln > n:
                self.problems.append(f"chunk at offset {c.offset}: truncated record inside")
                break
            if op == OP_MESSAGE:
                cid, seq, lt, pt = _MSG_FIELDS.unpack_from(raw, i + 9)
                out.append(
                    (cid, lt, i) if offsets else (cid, lt, pt, seq, raw[i + 31 : i + 9 + ln])
                )
            elif register and op == OP_SCHEMA:
                s = _parse_schema(raw[i + 9 : i + 9 + ln])
                self.schemas.setdefault(s.id, s)
            elif register and op == OP_CHANNEL:
                ch = _parse_channel(raw[i + 9 : i + 9 + ln])
                self.channels.setdefault(ch.id, ch)
            i += 9 + ln
        return out

    def _loose_messages(self):
        out = []
        for _t, off in self._loose:
            head = self._read_at(off, 9)
            _op, ln = _REC.unpack(head)
            b = self._read_at(off + 9, ln)
            cid, seq, lt, pt = _MSG_FIELDS.unpack_from(b, 0)
            out.append((cid, lt, pt, seq, b[22:]))
        return out

    def _decoded(self, c: ChunkInfo):
        """The uncompressed records of chunk ``c`` (None if unreadable; noted in problems)."""
        fut = self._prefetched.pop(c.offset, None)
        raw, problem = fut.result() if fut is not None else self._decode_chunk(c)
        if problem:
            self.problems.append(problem)
        return raw

    def _decode_chunk(self, c: ChunkInfo):
        """``(raw or None, problem or None)``; safe in a worker thread (read, decompression and
        CRC run without the GIL)."""
        rec = self._read_at(c.offset, c.length)
        if len(rec) < c.length or rec[0] != OP_CHUNK:
            return None, f"chunk at offset {c.offset}: not readable"
        r = _Buf(rec, 9)
        _st, _en, usize, crc = r.u64(), r.u64(), r.u64(), r.u32()
        comp = r.string()
        csize = r.u64()
        body = memoryview(rec)[r.i : r.i + csize]
        try:
            raw = _decompress(comp, body, usize) if comp else rec[r.i : r.i + csize]
        except McapError:
            raise
        except Exception as err:  # noqa: BLE001 - a corrupt chunk is reported, not fatal
            return None, f"chunk at offset {c.offset}: cannot decompress ({err})"
        if crc and zlib.crc32(raw) != crc:
            return None, f"chunk at offset {c.offset}: CRC mismatch, skipped"
        return raw, None

    def _prefetch(self, c: ChunkInfo):
        if c.offset in self._prefetched:
            return
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(
                max_workers=1, thread_name_prefix="mcap-decode", initializer=self.worker_init
            )
        self._prefetched[c.offset] = self._pool.submit(self._decode_chunk, c)

    def _index_entries(self, c: ChunkInfo, want):
        """``(times, offsets)`` of the chunk's messages from its Message Index records, sorted
        by time (None when the chunk has no complete index)."""
        if not c.index_offsets or not c.index_length:
            return None
        blob = self._read_at(c.offset + c.length, c.index_length)
        if len(blob) < c.index_length:
            return None
        parts = []
        i = 0
        while i + 15 <= len(blob):
            op, n = _REC.unpack_from(blob, i)
            if op != OP_MESSAGE_INDEX or i + 9 + n > len(blob):
                return None
            cid = _U16.unpack_from(blob, i + 9)[0]
            alen = _U32.unpack_from(blob, i + 11)[0]
            if want is None or cid in want:
                parts.append(
                    np.frombuffer(blob, dtype="<u8", count=2 * (alen // 16), offset=i + 15).reshape(
                        -1, 2
                    )
                )
            i += 9 + n
        if not parts:
            return np.empty(0, np.uint64), np.empty(0, np.uint64)
        e = np.concatenate(parts)
        order = np.lexsort((e[:, 1], e[:, 0]))
        return e[order, 0], e[order, 1]

    def _chunk_stream(self, c: ChunkInfo, want, lo, hi, on_start=None):
        """Messages of one chunk in time order, decoded only when first needed (the first
        item is a placeholder at the chunk's start time) and sliced lazily."""
        yield (None, c.start, 0, 0, None)
        if on_start is not None:
            on_start()
        raw = self._decoded(c)
        if raw is None:
            return
        idx = self._index_entries(c, want)
        if idx is not None:
            for t, off in zip(*idx):
                t, off = int(t), int(off)
                if not lo <= t < hi:
                    continue
                if off + 31 > len(raw) or raw[off] != OP_MESSAGE:
                    idx = None
                    break
                ln = _U64.unpack_from(raw, off + 1)[0]
                cid, seq, lt, pt = _MSG_FIELDS.unpack_from(raw, off + 9)
                yield (cid, lt, pt, seq, raw[off + 31 : off + 9 + ln])
            else:
                return
            self.problems.append(
                f"chunk at offset {c.offset}: message index does not match the chunk; "
                "rest of the chunk skipped"
            )
            return
        msgs = [
            m
            for m in self._parse_records(c, raw)
            if (want is None or m[0] in want) and lo <= m[1] < hi
        ]
        msgs.sort(key=lambda m: m[1])
        yield from msgs

    def messages(
        self, channels=None, start: int | None = None, end: int | None = None, prefetch: int = 0
    ):
        """Yield ``(channel_id, log_time, publish_time, sequence, data)`` in log-time order.

        ``channels``: iterable of channel ids (None: all); ``start``/``end``: log-time window
        ``[start, end)`` in ns.  Chunks are decompressed one at a time as the merge reaches
        them (several at once only where their time ranges overlap); with ``prefetch`` > 0 a
        worker thread decompresses that many chunks ahead (for a consumer on a schedule;
        ``self.worker_init``, if set before the first prefetch, runs first in that thread).
        """
        want = None if channels is None else set(channels)
        lo = -1 if start is None else start
        hi = 2**64 if end is None else end
        chunks = [
            c
            for c in self.chunks
            if c.end >= lo
            and c.start < hi
            and (want is None or not c.counts or any(c.counts.get(k) for k in want))
        ]
        chunks.sort(key=lambda c: (c.start, c.offset))
        self._prefetched.clear()
        if prefetch > 0:
            for c in chunks[:prefetch]:
                self._prefetch(c)

        def ahead(k):
            return (
                (lambda: self._prefetch(chunks[k + prefetch]))
                if prefetch > 0 and k + prefetch < len(chunks)
                else None
            )

        sources = [self._chunk_stream(c, want, lo, hi, ahead(k)) for k, c in enumerate(chunks)]
        if self._loose:
            loose = [
                m
                for m in self._loose_messages()
                if (want is None or m[0] in want) and lo <= m[1] < hi
            ]
            loose.sort(key=lambda m: m[1])
            sources.append(iter(loose))
        if len(sources) == 1:
            for m in sources[0]:
                if m[0] is not None:
                    yield m
            return
        for m in heapq.merge(*sources, key=lambda m: m[1]):
            if m[0] is not None:
                yield m


def repair(path) -> bool:
    """Make a summary-less or truncated MCAP file complete in place; False if it already was."""
    mf = McapFile(path)
    try:
        if mf.complete:
            return False
        end = mf.data_end
        counts = mf.message_counts()
        with open(mf.path, "rb") as f:  # data section CRC over the kept bytes
            crc = 0
            remaining = end
            while remaining:
                b = f.read(min(remaining, 1 << 20))
                if not b:
                    break
                crc = zlib.crc32(b, crc)
                remaining -= len(b)
        fd = os.open(mf.path, os.O_WRONLY)
        w = McapWriter(mf.path, compression="", _resume=(fd, end, crc))
        w.schemas = dict(mf.schemas)
        w.channels = dict(mf.channels)
        w.chunk_infos = [c for c in mf.chunks if c.offset + c.length <= end]
        w.counts.update(counts)
        w.message_count = sum(counts.values())
        w.start_time, w.end_time = mf.time_range()
        w.metadata_index = []
        last = w.chunk_infos[-1] if w.chunk_infos else None
        if last is not None and not last.index_offsets and last.offset + last.length == end:
            # killed while writing the last chunk's message indexes: write them again
            index = defaultdict(list)
            for cid, lt, off in mf._chunk_messages(last, offsets=True):
                index[cid].append((lt, off))
            recs = []
            pos = end
            for cid in sorted(index):
                arr = b"".join(_TIME_OFF.pack(t, o) for t, o in sorted(index[cid]))
                rec = _record(OP_MESSAGE_INDEX, _U16.pack(cid) + _U32.pack(len(arr)) + arr)
                last.index_offsets[cid] = pos
                last.counts[cid] = len(index[cid])
                pos += len(rec)
                recs.append(rec)
            last.index_length = pos - end
            if recs:
                w._commit(b"".join(recs))
        # metadata records kept in the data section are re-indexed by rescanning offsets
        pos = mf.data_start
        while pos < end:
            op, n = _REC.unpack(mf._read_at(pos, 9))
            if op == OP_METADATA:
                name = _Buf(mf._read_at(pos + 9, n)).string()
                w.metadata_index.append((pos, 9 + n, name))
            pos += 9 + n
        if mf._loose or any(not c.index_offsets for c in w.chunk_infos):
            w.chunk_infos = []  # readers then scan (a chunk index needs message indexes)
        w.close()
        return True
    finally:
        mf.close()
