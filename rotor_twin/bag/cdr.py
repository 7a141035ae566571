"""Decode CDR-serialized ROS 2 messages using the ``ros2msg`` schema stored in the bag.

No ROS installation needed: the schema text (the ``.msg`` definition of the type and its
dependencies, as rosbag2 writes it) tells the layout.  Messages decode to plain dicts;
numeric arrays become numpy arrays (``uint8[]``/``byte[]`` become ``bytes``), nested messages
become dicts, ``builtin_interfaces/Time`` stays a dict ``{"sec", "nanosec"}``.

>>> dec = Decoder.from_schema("std_msgs/msg/String", "string data")
>>> dec.decode(b"\\x00\\x01\\x00\\x00\\x03\\x00\\x00\\x00hi\\x00")
{'data': 'hi'}

Encoding (XCDR1, what rmw_fastrtps / rmw_cyclonedds write for ROS 2): a 4-byte
encapsulation header (``00 01`` little endian, ``00 00`` big endian), then fields in order,
each primitive aligned to its size (at most 8) relative to the end of that header; strings are
``uint32 length`` (including the NUL) + bytes; sequences ``uint32 count`` + elements.
"""

from __future__ import annotations

import re
import struct
from typing import Any

import numpy as np

from rotor_twin.bag.msgdefs import PRIMITIVES, SEPARATOR, normalize_type

__all__ = ["Decoder", "parse_schema", "CdrError"]

_SIZES = {
    "bool": 1,
    "byte": 1,
    "char": 1,
    "int8": 1,
    "uint8": 1,
    "int16": 2,
    "uint16": 2,
    "int32": 4,
    "uint32": 4,
    "int64": 8,
    "uint64": 8,
    "float32": 4,
    "float64": 8,
}
_DTYPES = {
    "bool": "?",
    "byte": "u1",
    "char": "u1",
    "int8": "i1",
    "uint8": "u1",
    "int16": "i2",
    "uint16": "u2",
    "int32": "i4",
    "uint32": "u4",
    "int64": "i8",
    "uint64": "u8",
    "float32": "f4",
    "float64": "f8",
}
_STRUCT = {
    "bool": "?",
    "byte": "B",
    "char": "B",
    "int8": "b",
    "uint8": "B",
    "int16": "h",
    "uint16": "H",
    "int32": "i",
    "uint32": "I",
    "int64": "q",
    "uint64": "Q",
    "float32": "f",
    "float64": "d",
}


class CdrError(ValueError):
    """The bytes do not match the message definition."""


def _fields(text: str, package: str) -> list:
    """``[(name, base, array)]`` of a ``.msg`` text; ``array`` is None, -1 (sequence) or N."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split(None, 1)
        if len(parts) < 2:
            continue
        tspec, rest = parts
        name = re.split(r"[\s=]", rest.strip(), maxsplit=1)[0]
        if re.match(r"^\w+\s*=", rest.strip()):
            continue  # constant
        m = re.match(r"^([^\[]+)(\[(<=)?(\d*)\])?$", tspec)
        if not m:
            raise CdrError(f"cannot parse field type {tspec!r}")
        base = re.sub(r"<=\d+$", "", m.group(1))
        if m.group(2) is None:
            array = None
        elif m.group(3) or not m.group(4):
            array = -1  # unbounded or bounded sequence
        else:
            array = int(m.group(4))
        if base not in PRIMITIVES:
            base = normalize_type(base if "/" in base else f"{package}/{base}")
        out.append((name, base, array))
    return out


def parse_schema(type_name: str, text: str) -> dict:
    """``{full type: fields}`` for the root type and every ``MSG:`` block in ``text``."""
    root = normalize_type(type_name)
    blocks = text.split(SEPARATOR)
    defs = {root: _fields(blocks[0], root.split("/")[0])}
    for block in blocks[1:]:
        block = block.lstrip("\n")
        head, _, body = block.partition("\n")
        if not head.startswith("MSG:"):
            continue  # IDL blocks are not supported
        full = normalize_type(head[4:].strip())
        defs[full] = _fields(body, full.split("/")[0])
    return defs


class _Reader:
    __slots__ = ("b", "i", "e")

    def __init__(self, b: bytes | bytearray | memoryview, little: bool) -> None:
        self.b = b
        self.i = 4
        self.e = "<" if little else ">"

    def align(self, n: int) -> None:
        r = (self.i - 4) % n
        if r:
            self.i += n - r

    def prim(self, t: str) -> Any:
        size = _SIZES[t]
        self.align(size)
        v = struct.unpack_from(self.e + _STRUCT[t], self.b, self.i)[0]
        self.i += size
        return v

    def string(self) -> str:
        n = self.prim("uint32")
        if self.i + n > len(self.b):
            raise CdrError("string runs past the end of the message")
        s = bytes(self.b[self.i : self.i + max(0, n - 1)]).decode("utf-8", "replace")
        self.i += n
        return s

    def prim_array(self, t: str, n: int) -> bytes | np.ndarray:
        size = _SIZES[t]
        if n and size > 1:
            self.align(size)
        end = self.i + n * size
        if end > len(self.b):
            raise CdrError("array runs past the end of the message")
        v: bytes | np.ndarray
        if t in ("uint8", "byte", "char"):
            v = bytes(self.b[self.i : end])
        else:
            v = np.frombuffer(self.b, dtype=self.e + _DTYPES[t], count=n, offset=self.i).copy()
        self.i = end
        return v


class Decoder:
    """Decode one message type from its schema definitions (see :func:`parse_schema`)."""

    def __init__(self, type_name: str, definitions: dict):
        self.type_name = normalize_type(type_name)
        self.definitions = definitions
        if self.type_name not in definitions:
            raise CdrError(f"no definition of {self.type_name}")

    @classmethod
    def from_schema(cls, type_name: str, text: str) -> Decoder:
        return cls(type_name, parse_schema(type_name, text))

    def decode(self, data: bytes | bytearray | memoryview) -> dict:
        if len(data) < 4:
            raise CdrError("message shorter than its CDR header")
        kind = data[1]
        if kind not in (0, 1):
            raise CdrError(f"unsupported CDR encapsulation {bytes(data[:2]).hex()}")
        r = _Reader(
            memoryview(data) if not isinstance(data, (bytes, bytearray)) else data, little=kind == 1
        )
        try:
            return self._msg(r, self.type_name)
        except struct.error as err:
            raise CdrError(f"message truncated ({err})") from None

    def _msg(self, r: _Reader, full: str) -> dict:
        try:
            fields = self.definitions[full]
        except KeyError:
            raise CdrError(f"schema lacks the definition of {full}") from None
        if not fields:
            r.prim("uint8")  # placeholder member of empty messages
            return {}
        out = {}
        for name, base, array in fields:
            if array is None:
                out[name] = self._one(r, base)
            else:
                n = r.prim("uint32") if array == -1 else array
                if base in _SIZES:
                    out[name] = r.prim_array(base, n)
                else:
                    out[name] = [self._one(r, base) for _ in range(n)]
        return out

    def _one(self, r: _Reader, base: str) -> Any:
        if base in _SIZES:
            return r.prim(base)
        if base == "string":
            return r.string()
        if base == "wstring":
            n = r.prim("uint32")
            r.align(4)
            v = np.frombuffer(r.b, dtype=r.e + "u4", count=n, offset=r.i)
            r.i += 4 * n
            return "".join(chr(c) for c in v if c)
        return self._msg(r, base)
