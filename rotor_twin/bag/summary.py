"""An MCAP summary section: what a reader finds at the end of a closed file (schemas,
channels, statistics, chunk and metadata indexes, and the summary offsets pointing at each
group), encoded by the writer and decoded by the reader in one place."""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

from rotor_twin.bag.records import (
    MAGIC,
    RECORD_HEAD,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    McapError,
    MetadataIndex,
    Opcode,
    Schema,
    Statistics,
    SummaryOffset,
)

__all__ = ["Summary"]


@dataclass
class Summary:
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    metadata_indexes: list[MetadataIndex] = field(default_factory=list)
    statistics: Statistics | None = None

    def statistics_from(
        self, counts: dict[int, int], start: int | None, end: int | None
    ) -> Statistics:
        """Statistics of these records and ``counts`` (messages per channel)."""
        return Statistics(
            sum(counts.values()),
            len(self.schemas),
            len(self.channels),
            0,
            len(self.metadata_indexes),
            len(self.chunk_indexes),
            start or 0,
            end or 0,
            dict(counts),
        )

    def encode_tail(self, data_end_at: int, data_crc: int) -> bytes:
        """Everything from ``data_end_at`` (where the data section ends) to the end of the
        file: DataEnd, the summary groups, the summary offsets, the Footer, the magic."""
        data_end = DataEnd(data_crc).encode()
        summary_start = data_end_at + len(data_end)
        groups: list[tuple[Opcode, bytes]] = [
            (Opcode.SCHEMA, b"".join(s.encode() for s in self.schemas.values())),
            (Opcode.CHANNEL, b"".join(c.encode() for c in self.channels.values())),
            (Opcode.STATISTICS, self.statistics.encode() if self.statistics else b""),
            (Opcode.CHUNK_INDEX, b"".join(c.encode() for c in self.chunk_indexes)),
            (Opcode.METADATA_INDEX, b"".join(m.encode() for m in self.metadata_indexes)),
        ]
        summary = b""
        offsets = b""
        pos = summary_start
        for op, blob in groups:
            if not blob:
                continue
            offsets += SummaryOffset(op, pos, len(blob)).encode()
            summary += blob
            pos += len(blob)
        summary += offsets
        head = Footer(summary_start, pos, 0).encode_head()
        crc = zlib.crc32(head, zlib.crc32(summary))
        return data_end + summary + Footer(summary_start, pos, crc).encode() + MAGIC

    @classmethod
    def decode(cls, blob: bytes) -> Summary:
        """The summary section's records (``blob``: from the summary start to the footer);
        McapError if a record is cut."""
        out = cls()
        i = 0
        while i < len(blob):
            if i + RECORD_HEAD.size > len(blob):
                raise McapError("summary record truncated")
            op, n = RECORD_HEAD.unpack_from(blob, i)
            body = blob[i + RECORD_HEAD.size : i + RECORD_HEAD.size + n]
            if len(body) < n:
                raise McapError("summary record truncated")
            i += RECORD_HEAD.size + n
            if op == Opcode.SCHEMA:
                s = Schema.decode(body)
                out.schemas[s.id] = s
            elif op == Opcode.CHANNEL:
                c = Channel.decode(body)
                out.channels[c.id] = c
            elif op == Opcode.CHUNK_INDEX:
                out.chunk_indexes.append(ChunkIndex.decode(body))
            elif op == Opcode.STATISTICS:
                out.statistics = Statistics.decode(body)
            elif op == Opcode.METADATA_INDEX:
                out.metadata_indexes.append(MetadataIndex.decode(body))
        return out
