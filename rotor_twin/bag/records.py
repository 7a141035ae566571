"""MCAP records: the opcodes, the primitives, and one type per record with one encoder and
one decoder (https://mcap.dev/spec; little endian; a record is ``opcode u8, length u64,
content``).

``Record.encode()`` gives the whole record (opcode, length, content); ``Record.decode(body)``
reads the content (without opcode and length).  Messages and chunks are the hot path:
:meth:`Message.encode_fields` / :data:`MESSAGE_FIELDS` and :class:`ChunkHead` encode and
decode them without building an object per message.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum

__all__ = [
    "MAGIC",
    "Opcode",
    "McapError",
    "Cursor",
    "record",
    "RECORD_HEAD",
    "MESSAGE_FIELDS",
    "Header",
    "Footer",
    "Schema",
    "Channel",
    "Message",
    "ChunkHead",
    "MessageIndex",
    "ChunkIndex",
    "Statistics",
    "Metadata",
    "MetadataIndex",
    "SummaryOffset",
    "DataEnd",
    "provisional_tail",
    "TAIL_BYTES",
    "compressor",
    "decompress",
]

MAGIC = b"\x89MCAP0\r\n"


class Opcode(IntEnum):
    HEADER = 0x01
    FOOTER = 0x02
    SCHEMA = 0x03
    CHANNEL = 0x04
    MESSAGE = 0x05
    CHUNK = 0x06
    MESSAGE_INDEX = 0x07
    CHUNK_INDEX = 0x08
    ATTACHMENT = 0x09
    ATTACHMENT_INDEX = 0x0A
    STATISTICS = 0x0B
    METADATA = 0x0C
    METADATA_INDEX = 0x0D
    SUMMARY_OFFSET = 0x0E
    DATA_END = 0x0F


class McapError(Exception):
    """The file is not an MCAP file, or a record is malformed."""


_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
#: opcode, content length
RECORD_HEAD = struct.Struct("<BQ")
#: a message's fields before its data: channel, sequence, log_time, publish_time
MESSAGE_FIELDS = struct.Struct("<HIQQ")
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_TIME_OFFSET = struct.Struct("<QQ")
_STATS_HEAD = struct.Struct("<QHIIII")
_SUMMARY_OFFSET = struct.Struct("<BQQ")


# --- primitives --------------------------------------------------------------------------------
def _str(s: str) -> bytes:
    b = s.encode("utf-8")
    return _U32.pack(len(b)) + b


def _bytes(b: bytes) -> bytes:
    return _U32.pack(len(b)) + b


def _str_map(d: dict[str, str]) -> bytes:
    body = b"".join(_str(str(k)) + _str(str(v)) for k, v in d.items())
    return _U32.pack(len(body)) + body


def record(op: Opcode, content: bytes) -> bytes:
    """A whole record: opcode, length, ``content``."""
    return RECORD_HEAD.pack(op, len(content)) + content


class Cursor:
    """Reads MCAP primitives from ``b`` starting at ``i``."""

    __slots__ = ("b", "i")

    def __init__(self, b: bytes | memoryview, i: int = 0) -> None:
        self.b, self.i = b, i

    def u8(self) -> int:
        v = self.b[self.i]
        self.i += 1
        return int(v)

    def u16(self) -> int:
        v = _U16.unpack_from(self.b, self.i)[0]
        self.i += 2
        return int(v)

    def u32(self) -> int:
        v = _U32.unpack_from(self.b, self.i)[0]
        self.i += 4
        return int(v)

    def u64(self) -> int:
        v = _U64.unpack_from(self.b, self.i)[0]
        self.i += 8
        return int(v)

    def raw(self, n: int) -> bytes:
        if self.i + n > len(self.b):
            raise McapError("record field runs past the record end")
        v = bytes(self.b[self.i : self.i + n])
        self.i += n
        return v

    def string(self) -> str:
        return self.raw(self.u32()).decode("utf-8", "replace")

    def bytes_(self) -> bytes:
        return self.raw(self.u32())

    def str_map(self) -> dict[str, str]:
        end = self.i + self.u32()
        out = {}
        while self.i < end:
            k = self.string()
            out[k] = self.string()
        return out

    def u16_u64_map(self) -> dict[int, int]:
        end = self.i + self.u32()
        out = {}
        while self.i < end:
            k = self.u16()
            out[k] = self.u64()
        return out


def _u16_u64_map(d: dict[int, int]) -> bytes:
    body = b"".join(_U16.pack(k) + _U64.pack(v) for k, v in sorted(d.items()))
    return _U32.pack(len(body)) + body


# --- records -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Header:
    profile: str
    library: str

    def encode(self) -> bytes:
        return record(Opcode.HEADER, _str(self.profile) + _str(self.library))

    @classmethod
    def decode(cls, body: bytes) -> Header:
        r = Cursor(body)
        return cls(r.string(), r.string())


@dataclass(frozen=True)
class Footer:
    summary_start: int
    summary_offset_start: int
    summary_crc: int

    #: a footer record is always 29 bytes: opcode, length (20), three fields
    LENGTH = 20

    def encode(self) -> bytes:
        return record(
            Opcode.FOOTER,
            _U64.pack(self.summary_start)
            + _U64.pack(self.summary_offset_start)
            + _U32.pack(self.summary_crc),
        )

    def encode_head(self) -> bytes:
        """The record without its CRC (the summary CRC covers these bytes too)."""
        return self.encode()[:-4]

    @classmethod
    def decode(cls, body: bytes) -> Footer:
        r = Cursor(body)
        return cls(r.u64(), r.u64(), r.u32())


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes

    def encode(self) -> bytes:
        return record(
            Opcode.SCHEMA,
            _U16.pack(self.id) + _str(self.name) + _str(self.encoding) + _bytes(self.data),
        )

    @classmethod
    def decode(cls, body: bytes) -> Schema:
        r = Cursor(body)
        sid = r.u16()
        return cls(sid, r.string(), r.string(), r.bytes_())


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict

    def encode(self) -> bytes:
        return record(
            Opcode.CHANNEL,
            _U16.pack(self.id)
            + _U16.pack(self.schema_id)
            + _str(self.topic)
            + _str(self.message_encoding)
            + _str_map(self.metadata),
        )

    @classmethod
    def decode(cls, body: bytes) -> Channel:
        r = Cursor(body)
        cid = r.u16()
        sid = r.u16()
        return cls(cid, sid, r.string(), r.string(), r.str_map())


@dataclass(frozen=True)
class Message:
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes

    #: bytes of a message record before its data (opcode, length, fields)
    HEAD_BYTES = 31

    @staticmethod
    def encode_fields(
        channel_id: int, sequence: int, log_time: int, publish_time: int, size: int
    ) -> bytes:
        """The record up to its data (the writer appends the data itself, uncopied)."""
        return _MESSAGE_HEAD.pack(
            Opcode.MESSAGE, 22 + size, channel_id, sequence & 0xFFFFFFFF, log_time, publish_time
        )

    def encode(self) -> bytes:
        return (
            self.encode_fields(
                self.channel_id, self.sequence, self.log_time, self.publish_time, len(self.data)
            )
            + self.data
        )

    @classmethod
    def decode(cls, body: bytes) -> Message:
        cid, seq, lt, pt = MESSAGE_FIELDS.unpack_from(body, 0)
        return cls(cid, seq, lt, pt, bytes(body[22:]))


@dataclass(frozen=True)
class ChunkHead:
    """A chunk record's fields before its records; ``records_at``: where they start."""

    start: int
    end: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    compressed_size: int
    records_at: int = 0

    def encode(self, compressed: bytes) -> bytes:
        body = (
            _CHUNK_HEAD.pack(self.start, self.end, self.uncompressed_size, self.uncompressed_crc)
            + _str(self.compression)
            + _U64.pack(len(compressed))
        )
        return RECORD_HEAD.pack(Opcode.CHUNK, len(body) + len(compressed)) + body + compressed

    @classmethod
    def decode(cls, body: bytes | memoryview) -> ChunkHead:
        r = Cursor(body)
        st, en, us, crc = r.u64(), r.u64(), r.u64(), r.u32()
        comp = r.string()
        cs = r.u64()
        return cls(st, en, us, crc, comp, cs, r.i)


@dataclass(frozen=True)
class MessageIndex:
    channel_id: int
    entries: list  # (log_time, offset in the uncompressed chunk), sorted

    #: bytes of a message index record without its entries
    HEAD_BYTES = 15
    ENTRY_BYTES = 16

    def encode(self) -> bytes:
        arr = b"".join(_TIME_OFFSET.pack(t, o) for t, o in self.entries)
        return record(Opcode.MESSAGE_INDEX, _U16.pack(self.channel_id) + _bytes(arr))

    @classmethod
    def decode(cls, body: bytes) -> MessageIndex:
        r = Cursor(body)
        cid = r.u16()
        arr = r.bytes_()
        return cls(cid, [_TIME_OFFSET.unpack_from(arr, i) for i in range(0, len(arr), 16)])


@dataclass
class ChunkIndex:
    """Where a chunk is and what it holds (a Chunk Index record, or found by scanning)."""

    offset: int  # of the chunk record (its opcode byte)
    length: int  # of the chunk record (opcode + length + content)
    start: int  # message log times
    end: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    counts: dict | None = field(default_factory=dict)  # channel id -> messages (None: unknown)
    index_offsets: dict = field(default_factory=dict)  # channel id -> its Message Index offset
    index_length: int = 0

    def encode(self) -> bytes:
        return record(
            Opcode.CHUNK_INDEX,
            _U64.pack(self.start)
            + _U64.pack(self.end)
            + _U64.pack(self.offset)
            + _U64.pack(self.length)
            + _u16_u64_map(self.index_offsets)
            + _U64.pack(self.index_length)
            + _str(self.compression)
            + _U64.pack(self.compressed_size)
            + _U64.pack(self.uncompressed_size),
        )

    @classmethod
    def decode(cls, body: bytes) -> ChunkIndex:
        r = Cursor(body)
        st, en, off, ln = r.u64(), r.u64(), r.u64(), r.u64()
        offsets = r.u16_u64_map()
        ilen = r.u64()
        comp = r.string()
        cs, us = r.u64(), r.u64()
        # message counts from the index record sizes (15 + 16 n bytes each)
        order = sorted(offsets.items(), key=lambda kv: kv[1])
        bounds = [o for _, o in order] + [off + ln + ilen]
        counts = {
            cid: max(0, (nxt - o - MessageIndex.HEAD_BYTES) // MessageIndex.ENTRY_BYTES)
            for (cid, o), nxt in zip(order, bounds[1:], strict=True)
        }
        return cls(off, ln, st, en, comp, cs, us, counts, offsets, ilen)


@dataclass(frozen=True)
class Statistics:
    message_count: int
    schema_count: int
    channel_count: int
    attachment_count: int
    metadata_count: int
    chunk_count: int
    start: int
    end: int
    counts: dict  # channel id -> messages

    def encode(self) -> bytes:
        return record(
            Opcode.STATISTICS,
            _STATS_HEAD.pack(
                self.message_count,
                self.schema_count,
                self.channel_count,
                self.attachment_count,
                self.metadata_count,
                self.chunk_count,
            )
            + _U64.pack(self.start)
            + _U64.pack(self.end)
            + _u16_u64_map(self.counts),
        )

    @classmethod
    def decode(cls, body: bytes) -> Statistics:
        r = Cursor(body)
        mc, sc, cc, ac, mdc, chc = r.u64(), r.u16(), r.u32(), r.u32(), r.u32(), r.u32()
        st, en = r.u64(), r.u64()
        return cls(mc, sc, cc, ac, mdc, chc, st, en, r.u16_u64_map())


@dataclass(frozen=True)
class Metadata:
    name: str
    metadata: dict

    def encode(self) -> bytes:
        return record(Opcode.METADATA, _str(self.name) + _str_map(self.metadata))

    @classmethod
    def decode(cls, body: bytes) -> Metadata:
        r = Cursor(body)
        return cls(r.string(), r.str_map())


@dataclass(frozen=True)
class MetadataIndex:
    offset: int
    length: int
    name: str

    def encode(self) -> bytes:
        return record(
            Opcode.METADATA_INDEX, _U64.pack(self.offset) + _U64.pack(self.length) + _str(self.name)
        )

    @classmethod
    def decode(cls, body: bytes) -> MetadataIndex:
        r = Cursor(body)
        return cls(r.u64(), r.u64(), r.string())


@dataclass(frozen=True)
class SummaryOffset:
    group_opcode: int
    group_start: int
    group_length: int

    def encode(self) -> bytes:
        return record(
            Opcode.SUMMARY_OFFSET,
            _SUMMARY_OFFSET.pack(self.group_opcode, self.group_start, self.group_length),
        )

    @classmethod
    def decode(cls, body: bytes) -> SummaryOffset:
        return cls(*_SUMMARY_OFFSET.unpack_from(body, 0))


@dataclass(frozen=True)
class DataEnd:
    data_section_crc: int

    def encode(self) -> bytes:
        return record(Opcode.DATA_END, _U32.pack(self.data_section_crc))

    @classmethod
    def decode(cls, body: bytes) -> DataEnd:
        return cls(_U32.unpack_from(body, 0)[0])


def provisional_tail(data_crc: int) -> bytes:
    """What a writer keeps after its last commit: DataEnd + a Footer without summary + magic
    (:data:`TAIL_BYTES`), so that the file is a complete MCAP without a summary section."""
    return DataEnd(data_crc).encode() + Footer(0, 0, 0).encode() + MAGIC


TAIL_BYTES = len(provisional_tail(0))


# --- chunk compression -------------------------------------------------------------------------
def compressor(name: str, level: int | None) -> Callable[[bytes], bytes] | None:
    """The compress function of an MCAP chunk compression (None for ``""``)."""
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


def decompress(name: str, data: bytes | memoryview, size: int) -> bytes:
    if name == "":
        return bytes(data)
    if name == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if name == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise McapError(f"unsupported chunk compression {name!r}")
