"""A tolerant MCAP reader (no ROS imports).

Uses the summary when there is one, else scans the data section record by record and stops
cleanly at a truncated tail (a file cut anywhere is readable up to its last complete
chunk).  Messages come out in log-time order (chunks are decoded lazily, one at a time when
they do not overlap, optionally a few ahead in a worker thread).
"""

from __future__ import annotations

import heapq
import os
import struct
import zlib
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np

from rotor_twin.bag.records import (
    MAGIC,
    MESSAGE_FIELDS,
    RECORD_HEAD,
    Channel,
    ChunkHead,
    ChunkIndex,
    Footer,
    Header,
    McapError,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Opcode,
    Schema,
    decompress,
)
from rotor_twin.bag.summary import Summary

__all__ = ["McapFile", "McapError", "Schema", "Channel", "ChunkIndex", "RawMessage"]

#: (channel id, log_time, publish_time, sequence, data)
RawMessage = tuple[int, int, int, int, bytes]
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_FOOTER_BYTES = RECORD_HEAD.size + Footer.LENGTH + len(MAGIC)  # 37


class McapFile:
    """Read one MCAP file; tolerant of a missing summary and of a truncated tail.

    Attributes
    ----------
    profile, library : str
    schemas, channels : dict
        By id.
    chunks : list of ChunkIndex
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

    def __init__(self, path: str | Path) -> None:
        self.path = os.fspath(path)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunks: list[ChunkIndex] = []
        self.metadata: dict[str, dict] = {}
        self.problems: list[str] = []
        self.complete = False
        self.truncated = False
        self.statistics: dict | None = None
        self.profile = self.library = ""
        self.data_start = self.data_end = 0
        self._size = 0
        self._loose: list[tuple[int, int]] = []  # (log_time, offset) of messages outside chunks
        self._prefetched: dict[int, Future] = {}  # chunk offset -> Future of _decode_chunk
        self._pool: ThreadPoolExecutor | None = None
        self.worker_init: Callable[[], None] | None = None  # run first in the prefetch thread
        self._f = open(self.path, "rb")  # noqa: SIM115 - closed by close()
        try:
            self._open()
        except BaseException:
            self._f.close()
            raise

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._prefetched.clear()
        self._f.close()

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def size(self) -> int:
        return self._size

    # -- opening
    def read_at(self, offset: int, n: int) -> bytes:
        """``n`` bytes at ``offset`` (fewer at the end of the file); thread-safe."""
        return os.pread(self._f.fileno(), n, offset)  # no shared file position

    def _open(self) -> None:
        f = self._f
        f.seek(0, 2)
        self._size = size = f.tell()
        head = self.read_at(0, 9)
        if head[:8] != MAGIC:
            raise McapError("not an MCAP file (bad magic)" if head else "empty file")
        if len(head) < 9 or head[8] != Opcode.HEADER:
            raise McapError("MCAP header record missing")
        (hlen,) = _U64.unpack(self.read_at(9, 8))
        if 17 + hlen > size:
            raise McapError("MCAP header truncated")
        hdr = Header.decode(self.read_at(17, hlen))
        self.profile, self.library = hdr.profile, hdr.library
        self.data_start = 17 + hlen
        self.data_end = size
        summary_start = None
        fb = _FOOTER_BYTES
        if size >= self.data_start + fb:
            tail = self.read_at(size - fb, fb)
            if (
                tail[-8:] == MAGIC
                and tail[0] == Opcode.FOOTER
                and _U64.unpack_from(tail, 1)[0] == Footer.LENGTH
            ):
                summary_start = Footer.decode(tail[RECORD_HEAD.size :]).summary_start
                self.data_end = size - fb
        if summary_start:
            try:
                self._read_summary(summary_start, size - fb)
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

    def _read_summary(self, start: int, end: int) -> None:
        sm = Summary.decode(self.read_at(start, end - start))
        self.schemas.update(sm.schemas)
        self.channels.update(sm.channels)
        self.chunks.extend(sm.chunk_indexes)
        if sm.statistics is not None:
            st = sm.statistics
            self.statistics = {
                "message_count": st.message_count,
                "start": st.start,
                "end": st.end,
                "counts": dict(st.counts),
            }
        for mi in sm.metadata_indexes:
            rec = self.read_at(mi.offset, mi.length)
            if len(rec) == mi.length and rec[0] == Opcode.METADATA:
                m = Metadata.decode(rec[RECORD_HEAD.size :])
                self.metadata[m.name] = m.metadata

    def records(self, start: int | None = None, end: int | None = None) -> Iterator[tuple]:
        """``(offset, opcode, content length)`` of the whole records of the data section from
        ``start`` (default: its beginning) up to ``end`` (default: its end)."""
        pos = self.data_start if start is None else start
        end = self.data_end if end is None else end
        while pos + RECORD_HEAD.size <= end:
            op, n = RECORD_HEAD.unpack(self.read_at(pos, RECORD_HEAD.size))
            if op == 0 or pos + RECORD_HEAD.size + n > end:
                return
            yield pos, op, n
            pos += RECORD_HEAD.size + n

    def _scan(self, summary_known: bool = False) -> None:
        """Walk the data section; stop at the first incomplete record."""
        pos = self.data_start
        end = self.data_end
        last = None  # the chunk the message indexes belong to
        hs = RECORD_HEAD.size
        while pos < end:
            if pos + hs > end:
                self.truncated = True
                break
            op, n = RECORD_HEAD.unpack(self.read_at(pos, hs))
            if op in (Opcode.FOOTER, Opcode.DATA_END) and pos + hs + n <= end:
                break
            if op == 0 or pos + hs + n > end:
                self.truncated = True
                break
            body_at = pos + hs
            if op == Opcode.CHUNK:
                head = self.read_at(body_at, 32)
                clen = _U32.unpack_from(head, 28)[0]
                ch = ChunkHead.decode(self.read_at(body_at, 32 + clen + 8))
                last = ChunkIndex(
                    pos,
                    hs + n,
                    ch.start,
                    ch.end,
                    ch.compression,
                    ch.compressed_size,
                    ch.uncompressed_size,
                    {},
                    {},
                    0,
                )
                self.chunks.append(last)
            elif op == Opcode.MESSAGE_INDEX and last is not None:
                b = self.read_at(body_at, 6)
                cid = _U16.unpack_from(b, 0)[0]
                last.index_offsets[cid] = pos
                assert last.counts is not None
                last.counts[cid] = _U32.unpack_from(b, 2)[0] // MessageIndex.ENTRY_BYTES
                last.index_length = pos + hs + n - (last.offset + last.length)
            elif op == Opcode.MESSAGE:
                last = None
                _cid, _seq, t = struct.unpack("<HIQ", self.read_at(body_at, 14))
                self._loose.append((t, pos))
            else:
                if op != Opcode.MESSAGE_INDEX:
                    last = None
                if not summary_known:
                    if op == Opcode.SCHEMA:
                        s = Schema.decode(self.read_at(body_at, n))
                        self.schemas[s.id] = s
                    elif op == Opcode.CHANNEL:
                        c = Channel.decode(self.read_at(body_at, n))
                        self.channels[c.id] = c
                    elif op == Opcode.METADATA:
                        m = Metadata.decode(self.read_at(body_at, n))
                        self.metadata[m.name] = m.metadata
            pos += hs + n
        if not summary_known:
            self.data_end = pos
        if self.truncated:
            self.problems.append(
                f"truncated: ignored {self._size - pos} byte(s) after offset {pos}"
            )
        # chunks written by other tools may hold channel records or lack message indexes
        for ci in self.chunks:
            if not ci.counts:
                ci.counts = None
        if any(ci.counts is None for ci in self.chunks):
            for ci in self.chunks:
                if ci.counts is None:
                    counts: defaultdict[int, int] = defaultdict(int)
                    for cid, *_ in self._chunk_messages(ci, register=True):
                        counts[cid] += 1
                    ci.counts = dict(counts)

    def metadata_records(self) -> list[MetadataIndex]:
        """Where the Metadata records of the data section are (found by scanning)."""
        out = []
        for pos, op, n in self.records():
            if op == Opcode.METADATA:
                name = Metadata.decode(self.read_at(pos + RECORD_HEAD.size, n)).name
                out.append(MetadataIndex(pos, RECORD_HEAD.size + n, name))
        return out

    def data_crc(self) -> int:
        """CRC-32 of the file's bytes up to :attr:`data_end` (the data section's CRC)."""
        crc = 0
        pos = 0
        while pos < self.data_end:
            b = self.read_at(pos, min(self.data_end - pos, 1 << 20))
            if not b:
                break
            crc = zlib.crc32(b, crc)
            pos += len(b)
        return crc

    @property
    def has_loose_messages(self) -> bool:
        """Whether messages lie outside chunks (not indexable by a Chunk Index)."""
        return bool(self._loose)

    # -- summary values
    def message_counts(self) -> dict[int, int]:
        """``{channel id: count}`` of the readable messages."""
        counts: defaultdict[int, int] = defaultdict(int)
        if self.complete and self.statistics and self.statistics["counts"]:
            return dict(self.statistics["counts"])
        for c in self.chunks:
            for cid, n in (c.counts or {}).items():
                counts[cid] += n
        for _t, off in self._loose:
            cid = _U16.unpack(self.read_at(off + 9, 2))[0]
            counts[cid] += 1
        return dict(counts)

    def time_range(self) -> tuple[int | None, int | None]:
        """``(first, last)`` message log time in ns, or ``(None, None)``."""
        ts = [c.start for c in self.chunks] + [t for t, _ in self._loose]
        te = [c.end for c in self.chunks] + [t for t, _ in self._loose]
        if self.complete and self.statistics and self.statistics["message_count"]:
            return self.statistics["start"], self.statistics["end"]
        return (min(ts), max(te)) if ts else (None, None)

    def chunk_compressions(self) -> set[str]:
        return {c.compression for c in self.chunks}

    # -- messages
    def chunk_message_offsets(self, c: ChunkIndex) -> dict[int, list]:
        """``{channel: [(log_time, offset in the uncompressed chunk)]}`` of chunk ``c``, from
        its records (to write its message indexes again)."""
        out: defaultdict[int, list] = defaultdict(list)
        for cid, lt, off in self._chunk_messages(c, offsets=True):
            out[cid].append((lt, off))
        return dict(out)

    def _chunk_messages(self, c: ChunkIndex, register: bool = False, offsets: bool = False) -> list:
        """Decode one chunk: list of (channel, log_time, publish_time, sequence, data).

        With ``offsets``: list of (channel, log_time, offset in the uncompressed chunk).
        """
        raw = self._decoded(c)
        if raw is None:
            return []
        return self._parse_records(c, raw, register, offsets)

    def _parse_records(
        self, c: ChunkIndex, raw: bytes, register: bool = False, offsets: bool = False
    ) -> list:
        out: list = []
        i, n = 0, len(raw)
        hs, mh = RECORD_HEAD.size, Message.HEAD_BYTES
        while i + hs <= n:
            op, ln = RECORD_HEAD.unpack_from(raw, i)
            if i + hs + ln > n:
                self.problems.append(f"chunk at offset {c.offset}: truncated record inside")
                break
            if op == Opcode.MESSAGE:
                cid, seq, lt, pt = MESSAGE_FIELDS.unpack_from(raw, i + hs)
                out.append(
                    (cid, lt, i) if offsets else (cid, lt, pt, seq, raw[i + mh : i + hs + ln])
                )
            elif register and op == Opcode.SCHEMA:
                s = Schema.decode(raw[i + hs : i + hs + ln])
                self.schemas.setdefault(s.id, s)
            elif register and op == Opcode.CHANNEL:
                ch = Channel.decode(raw[i + hs : i + hs + ln])
                self.channels.setdefault(ch.id, ch)
            i += hs + ln
        return out

    def _loose_messages(self) -> list[RawMessage]:
        out = []
        for _t, off in self._loose:
            _op, ln = RECORD_HEAD.unpack(self.read_at(off, RECORD_HEAD.size))
            m = Message.decode(self.read_at(off + RECORD_HEAD.size, ln))
            out.append((m.channel_id, m.log_time, m.publish_time, m.sequence, m.data))
        return out

    def _decoded(self, c: ChunkIndex) -> bytes | None:
        """The uncompressed records of chunk ``c`` (None if unreadable; noted in problems)."""
        fut = self._prefetched.pop(c.offset, None)
        raw, problem = fut.result() if fut is not None else self._decode_chunk(c)
        if problem:
            self.problems.append(problem)
        return raw

    def _decode_chunk(self, c: ChunkIndex) -> tuple[bytes | None, str | None]:
        """``(raw or None, problem or None)``; safe in a worker thread (read, decompression and
        CRC run without the GIL)."""
        rec = self.read_at(c.offset, c.length)
        if len(rec) < c.length or rec[0] != Opcode.CHUNK:
            return None, f"chunk at offset {c.offset}: not readable"
        h = ChunkHead.decode(memoryview(rec)[RECORD_HEAD.size :])
        at = RECORD_HEAD.size + h.records_at
        usize, crc, comp, csize = (
            h.uncompressed_size,
            h.uncompressed_crc,
            h.compression,
            h.compressed_size,
        )
        body = memoryview(rec)[at : at + csize]
        try:
            raw = decompress(comp, body, usize) if comp else rec[at : at + csize]
        except McapError:
            raise
        except Exception as err:  # noqa: BLE001 - a corrupt chunk is reported, not fatal
            return None, f"chunk at offset {c.offset}: cannot decompress ({err})"
        if crc and zlib.crc32(raw) != crc:
            return None, f"chunk at offset {c.offset}: CRC mismatch, skipped"
        return raw, None

    def _prefetch(self, c: ChunkIndex) -> None:
        if c.offset in self._prefetched:
            return
        if self._pool is None:
            self._pool = ThreadPoolExecutor(
                max_workers=1, thread_name_prefix="mcap-decode", initializer=self.worker_init
            )
        self._prefetched[c.offset] = self._pool.submit(self._decode_chunk, c)

    def _index_entries(
        self, c: ChunkIndex, want: set | None
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """``(times, offsets)`` of the chunk's messages from its Message Index records, sorted
        by time (None when the chunk has no complete index)."""
        if not c.index_offsets or not c.index_length:
            return None
        blob = self.read_at(c.offset + c.length, c.index_length)
        if len(blob) < c.index_length:
            return None
        parts = []
        i = 0
        while i + MessageIndex.HEAD_BYTES <= len(blob):
            op, n = RECORD_HEAD.unpack_from(blob, i)
            if op != Opcode.MESSAGE_INDEX or i + 9 + n > len(blob):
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

    def _chunk_stream(
        self,
        c: ChunkIndex,
        want: set | None,
        lo: int,
        hi: int,
        on_start: Callable[[], None] | None = None,
    ) -> Iterator[tuple]:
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
            for t, off in zip(*idx, strict=True):
                t, off = int(t), int(off)
                if not lo <= t < hi:
                    continue
                if off + Message.HEAD_BYTES > len(raw) or raw[off] != Opcode.MESSAGE:
                    idx = None
                    break
                ln = _U64.unpack_from(raw, off + 1)[0]
                cid, seq, lt, pt = MESSAGE_FIELDS.unpack_from(raw, off + 9)
                yield (cid, lt, pt, seq, raw[off + Message.HEAD_BYTES : off + 9 + ln])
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
        self,
        channels: Iterable[int] | None = None,
        start: int | None = None,
        end: int | None = None,
        prefetch: int = 0,
    ) -> Iterator[RawMessage]:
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

        def ahead(k: int) -> Callable[[], None] | None:
            return (
                (lambda: self._prefetch(chunks[k + prefetch]))
                if prefetch > 0 and k + prefetch < len(chunks)
                else None
            )

        sources: list[Iterator[tuple]] = [
            self._chunk_stream(c, want, lo, hi, ahead(k)) for k, c in enumerate(chunks)
        ]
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
