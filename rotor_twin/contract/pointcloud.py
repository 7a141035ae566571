"""PointCloud2 <-> numpy for the contract's payloads (fast: one bytes copy each way).

:func:`decode` reads any PointCloud2-like object (an rclpy message, a message deserialized
by ``rosbags``...) from its own ``fields`` / ``point_step`` / ``is_bigendian``: nothing about
the layout is assumed, so a consumer needs only the message.

>>> import numpy as np
>>> from rotor_twin.contract.topics import waveform_fields
>>> f = waveform_fields("bearing_left")
>>> cols = {x.name: np.arange(3.0) for x in f}
>>> rec = pack(f, cols)
>>> rec.dtype.itemsize, rec["ax"].tolist()
(40, [0.0, 1.0, 2.0])
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import Any

import numpy as np

from rotor_twin.errors import InputError
from rotor_twin.contract.topics import POINTFIELD_DATATYPES, Field

__all__ = ["record_dtype", "pack", "to_pointcloud", "decode", "pointfields"]

_NP = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_LITTLE = sys.byteorder == "little"


def record_dtype(fields: tuple[Field, ...]) -> np.dtype[np.void]:
    """Packed structured dtype (native byte order) of ``fields`` in order."""
    return np.dtype([(f.name, "=" + _NP[POINTFIELD_DATATYPES[f.datatype]]) for f in fields])


def pack(fields: tuple[Field, ...], columns: Mapping[str, Any]) -> np.ndarray[Any, Any]:
    """Interleave ``columns[name]`` (equal-length 1-D arrays) into one record array."""
    dt = record_dtype(fields)
    n = len(columns[fields[0].name])
    rec = np.empty(n, dtype=dt)
    for f in fields:
        rec[f.name] = columns[f.name]
    return rec


def pointfields(fields: tuple[Field, ...]) -> list[Any]:
    """The ``sensor_msgs/PointField`` list of ``fields`` (packed, count 1)."""
    from sensor_msgs.msg import PointField

    out: list[Any] = []
    off = 0
    for f in fields:
        out.append(
            PointField(name=f.name, offset=off, datatype=POINTFIELD_DATATYPES[f.datatype], count=1)
        )
        off += f.size
    return out


def to_pointcloud(
    msg: Any,
    fields: tuple[Field, ...],
    rec: np.ndarray[Any, Any],
    pfields: list[Any] | None = None,
) -> Any:
    """Fill PointCloud2 ``msg`` (height 1, width = len(rec), dense) from record array ``rec``.

    ``pfields``: a prebuilt :func:`pointfields` list (saves building it per message).
    The header is left to the caller.
    """
    msg.height = 1
    msg.width = int(rec.shape[0])
    msg.fields = pfields if pfields is not None else pointfields(fields)
    msg.is_bigendian = not _LITTLE
    msg.point_step = rec.dtype.itemsize
    msg.row_step = rec.dtype.itemsize * msg.width
    msg.is_dense = True
    msg.data = rec.tobytes()
    return msg


def decode(msg: Any, copy: bool = False) -> dict[str, np.ndarray[Any, Any]]:
    """``{field name: 1-D numpy array}`` of a PointCloud2 (views into ``msg.data`` unless ``copy``).

    Raises InputError if the layout is inconsistent (fields past point_step, short data).
    """
    step = int(msg.point_step)
    n = int(msg.width) * int(msg.height)
    order = ">" if msg.is_bigendian else "<"
    names: list[str] = []
    formats: list[str | tuple[str, tuple[int]]] = []
    offsets: list[int] = []
    for f in msg.fields:
        code = _NP.get(int(f.datatype))
        if code is None:
            raise InputError(f"PointCloud2 field {f.name!r}: unknown datatype {f.datatype}")
        count = int(f.count) if f.count else 1
        names.append(f.name)
        formats.append(order + code if count == 1 else (order + code, (count,)))
        offsets.append(int(f.offset))
    dt = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    if step < 1 or any(
        o
        + np.dtype(fm if isinstance(fm, str) else fm[0]).itemsize
        * (1 if isinstance(fm, str) else fm[1][0])
        > step
        for o, fm in zip(offsets, formats, strict=True)
    ):
        raise InputError("PointCloud2: a field lies outside point_step")
    data = msg.data
    buf = data if isinstance(data, (bytes, bytearray, memoryview)) else memoryview(data)
    if len(buf) < n * step:
        raise InputError(
            f"PointCloud2: data has {len(buf)} bytes, width x height x point_step needs {n * step}"
        )
    rec = np.frombuffer(buf, dtype=dt, count=n)
    out: dict[str, np.ndarray[Any, Any]] = {}
    for name in names:
        col = rec[name]
        out[name] = col.copy() if copy else col
    return out
