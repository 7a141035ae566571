"""The monitor's input messages taken serialized (``create_subscription(..., raw=True)``) and
read with numpy: no rclpy message objects per block.

A waveform block in the contract's layout (``contract.waveform_fields``: the twin's and a
replayed bag's) is read straight from its CDR bytes: the header stamp, the width, then the
points as a record array of ``contract.pointcloud.record_dtype`` over the bytes (a view, no
copy). Any other layout -- other fields, order or widths, big-endian data or CDR -- is
deserialized by rclpy and read by ``contract.pointcloud.decode``, as before.

CDR (XCDR1, little endian: encapsulation ``00 01 00 00``), offsets from the end of that
header, every primitive aligned to its size: ``header.stamp`` (int32 sec, uint32 nanosec),
``header.frame_id`` (uint32 length incl. NUL + bytes), uint32 height, uint32 width, the fields
(uint32 count; each: name string, uint32 offset, uint8 datatype, uint32 count), bool
is_bigendian, uint32 point_step, uint32 row_step, data (uint32 length + bytes), bool is_dense.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

from rotor_twin import contract as C
from rotor_twin.contract.pointcloud import decode, record_dtype
from rotor_twin.contract.topics import Field
from rotor_twin.errors import InputError

__all__ = ["WaveformReader", "fields_cdr"]

_U32 = struct.Struct("<I")
_HEAD = struct.Struct("<iII")  # stamp.sec, stamp.nanosec, frame_id length
_TWO_U32 = struct.Struct("<II")
_LITTLE = np.little_endian


def fields_cdr(fields: tuple[Field, ...]) -> tuple[bytes, bytes]:
    """CDR bytes of ``fields`` (packed, count 1) followed by ``is_bigendian`` (of this host),
    its padding and ``point_step``: what a PointCloud2 of that layout carries from its
    ``fields`` to its ``row_step`` (the block starts 4-aligned and every part keeps it so);
    and the mask of the bytes that matter (a serializer leaves the padding undefined)."""
    out: list[tuple[bytes, bool]] = [(_U32.pack(len(fields)), True)]
    off = 0
    for f in fields:
        name = f.name.encode() + b"\0"
        out += [(_U32.pack(len(name)) + name, True), (b"\0" * (-len(name) % 4), False)]
        out += [(_U32.pack(off) + bytes([f.pointfield_datatype]), True), (b"\0" * 3, False)]
        out.append((_U32.pack(1), True))
        off += f.size
    out += [(bytes([0 if _LITTLE else 1]), True), (b"\0" * 3, False), (_U32.pack(off), True)]
    data = b"".join(b for b, _ in out)
    mask = b"".join((b"\xff" if keep else b"\0") * len(b) for b, keep in out)
    return data, mask


class WaveformReader:
    """``read(raw) -> (stamp_ns, {field: 1-D array})`` of one sensor's serialized waveform.

    ``needed``: the columns returned (views into ``raw``); all of them with a foreign layout
    (the caller checks that what it needs is there). Raises InputError for a message that does
    not hold together (data shorter than width x point_step...)."""

    def __init__(self, sensor: str, needed: tuple[str, ...]) -> None:
        fields = C.waveform_fields(sensor)
        key, mask = fields_cdr(fields)
        self._key_len = len(key)
        self._key = int.from_bytes(key, "little")
        self._mask = int.from_bytes(mask, "little")
        self._dtype = record_dtype(fields)
        self._step = self._dtype.itemsize
        self._needed = tuple(n for n in needed if n in self._dtype.names)
        self._msg_cls: Any = None
        self.fast = 0  # messages read in the contract's layout
        self.slow = 0  # messages deserialized by rclpy

    def read(self, raw: bytes) -> tuple[int, dict[str, np.ndarray]]:
        if _LITTLE and len(raw) >= 16 and raw[1] == 1:
            sec, nsec, flen = _HEAD.unpack_from(raw, 4)
            p = 16 + flen
            p += -p % 4
            q = p + 8 + self._key_len
            if int.from_bytes(raw[p + 8 : q], "little") & self._mask == self._key:
                height, width = _TWO_U32.unpack_from(raw, p)
                _row_step, nbytes = _TWO_U32.unpack_from(raw, q)
                n = height * width
                if nbytes < n * self._step or len(raw) < q + 8 + n * self._step:
                    raise InputError(
                        f"PointCloud2: data has {nbytes} bytes, width x height x point_step "
                        f"needs {n * self._step}"
                    )
                rec = np.frombuffer(raw, dtype=self._dtype, count=n, offset=q + 8)
                self.fast += 1
                return sec * 1_000_000_000 + nsec, {k: rec[k] for k in self._needed}
        return self._read_slow(raw)

    def _read_slow(self, raw: bytes) -> tuple[int, dict[str, np.ndarray]]:
        from rclpy.serialization import deserialize_message

        if self._msg_cls is None:
            from sensor_msgs.msg import PointCloud2

            self._msg_cls = PointCloud2
        msg = deserialize_message(raw, self._msg_cls)
        self.slow += 1
        st = msg.header.stamp
        return st.sec * 1_000_000_000 + st.nanosec, decode(msg)
