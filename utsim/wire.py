"""Protobuf wire format for struct-of-arrays messages, straight from numpy buffers.

A packed ``repeated float`` field is a tag, a varint length and little-endian
float32 bytes, so a frame of N UAVs encodes with a few ``tobytes()`` calls and no
per-UAV Python work. The output is ordinary protobuf: the classes generated from
``proto/utsim.proto`` parse it, and this module parses what they write.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np

from utsim.errors import WireError

VARINT = 0
FIXED64 = 1
LEN = 2
FIXED32 = 5

_F32 = np.dtype("<f4")


def varint(value: int) -> bytes:
    """Encode a non-negative integer as a protobuf varint."""
    if value < 0:
        raise WireError(f"varint cannot encode negative {value}")
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def _read_varint(buf: memoryview, pos: int) -> tuple[int, int]:
    result = 0
    shift = 0
    end = len(buf)
    while True:
        if pos >= end:
            raise WireError("truncated varint")
        byte = buf[pos]
        pos += 1
        result |= (byte & 0x7F) << shift
        if not byte & 0x80:
            if result >> 64:
                raise WireError("varint beyond 64 bits")
            return result, pos
        shift += 7
        if shift > 63:
            raise WireError("varint longer than 64 bits")


def _tag(field: int, wire_type: int) -> bytes:
    return varint((field << 3) | wire_type)


def uint_field(field: int, value: int) -> bytes:
    """A scalar uint32/uint64/bool field; proto3 omits zero values."""
    return _tag(field, VARINT) + varint(int(value)) if value else b""


def bytes_field(field: int, data: bytes) -> bytes:
    """A length-delimited field: string, bytes or an embedded message."""
    return _tag(field, LEN) + varint(len(data)) + data if data else b""


def string_field(field: int, text: str) -> bytes:
    return bytes_field(field, text.encode("utf-8"))


def repeated_strings(field: int, texts: Iterable[str]) -> bytes:
    tag = _tag(field, LEN)
    out = bytearray()
    for text in texts:
        data = text.encode("utf-8")
        out += tag + varint(len(data)) + data
    return bytes(out)


def packed_float(field: int, values: np.ndarray) -> bytes:
    """A packed repeated float field from any float array (flattened, as float32)."""
    data = np.ascontiguousarray(values, dtype=_F32).tobytes()
    return bytes_field(field, data)


def _varints(values: np.ndarray) -> bytes:
    """Vectorized varint encoding of a uint64 array."""
    v = np.ascontiguousarray(values, dtype=np.uint64).ravel()
    if v.size == 0:
        return b""
    top = int(v.max())
    if top < 0x80:
        return v.astype(np.uint8).tobytes()
    width = (top.bit_length() + 6) // 7
    # An (N, width) matrix of 7-bit groups, the continuation bit on all but each value's last, filled one
    # column at a time: numpy then loops over the N values (broadcasting (N, 1) against (width,) loops over
    # the `width` bytes of one value at a time, 5 times slower at 18,000 two-byte values).
    groups = np.empty((v.size, width), np.uint8)
    more = np.zeros((v.size, width), bool)  # byte k of the value is not its last
    for k in range(width):
        groups[:, k] = v >> np.uint64(7 * k)  # the low 8 bits; bit 7 is the continuation bit, set below
        if k + 1 < width:
            np.greater_equal(v, np.uint64(1) << np.uint64(7 * (k + 1)), out=more[:, k])
    flat = groups.reshape(-1)
    flat &= 0x7F
    flat |= more.reshape(-1).view(np.uint8) << 7
    if more[:, width - 2].all():  # every value takes `width` bytes (a fleet's ids, message ids): nothing to cut
        return flat.tobytes()
    keep = np.empty((v.size, width), bool)
    keep[:, 0] = True
    keep[:, 1:] = more[:, :-1]
    return flat[keep.reshape(-1)].tobytes()


class _Repeats:
    """The last few large varint arrays coded, by content: a fleet's ids repeat tick after tick.

    Looking an array up costs a copy and a hash of its bytes, a tenth of coding it again.
    """

    MIN_VALUES, KEEP = 1024, 16

    def __init__(self) -> None:
        self._coded: dict[bytes, bytes] = {}
        self._decoded: dict[bytes, np.ndarray] = {}
        self._lock = threading.Lock()  # zenoh callbacks code on their own threads

    def encode(self, values: np.ndarray) -> bytes:
        key = values.astype(np.uint64, copy=False).tobytes()
        data = self._recall(self._coded, key)
        if data is None:
            data = self._keep(self._coded, key, _varints(values))
        return data

    def decode(self, data: memoryview) -> np.ndarray:
        key = bytes(data)
        values = self._recall(self._decoded, key)
        if values is None:
            values = self._keep(self._decoded, key, _decode_varints(data))
        return values.copy()  # callers may change what they get

    def _recall(self, table: dict[bytes, Any], key: bytes) -> Any:
        """The entry of `key`, made the newest (what repeats every tick is never the one dropped)."""
        with self._lock:
            value = table.pop(key, None)
            if value is not None:
                table[key] = value
            return value

    def _keep(self, table: dict[bytes, Any], key: bytes, value: Any) -> Any:
        with self._lock:
            while len(table) >= self.KEEP:
                del table[next(iter(table))]
            table[key] = value
        return value


_REPEATS = _Repeats()


def packed_uint(field: int, values: np.ndarray) -> bytes:
    """A packed repeated uint32/uint64 field."""
    values = np.asarray(values)
    if values.size < _Repeats.MIN_VALUES or int(values.max()) < 0x80:  # small, or a byte a value: fast anyway
        return bytes_field(field, _varints(values))
    return bytes_field(field, _REPEATS.encode(values))


_SHIFTS = np.arange(10, dtype=np.uint64) * np.uint64(7)
"""Shift of the 7 bits of byte k of a varint (read-only)."""
_SHIFTS.flags.writeable = False


def _decode_varints(data: memoryview) -> np.ndarray:
    raw = np.frombuffer(data, dtype=np.uint8)
    if raw.size == 0:
        return np.zeros(0, dtype=np.uint64)
    if raw[-1] & 0x80:
        raise WireError("truncated packed varint array")
    ends = (raw < 0x80).nonzero()[0]
    if ends.size == raw.size:
        return raw.astype(np.uint64)
    starts = np.empty_like(ends)
    starts[0] = 0
    starts[1:] = ends[:-1] + 1
    extra = ends - starts  # bytes of each value after its first
    most = int(extra.max())
    if most >= 10:
        raise WireError("varint longer than 64 bits in packed array")
    payload = raw & np.uint8(0x7F)
    # No boolean masks of the values still going at each byte position: over a 1,500-UAV
    # run's messages those took 0.49 ms a tick, the two ways below 0.29 ms.
    if most == 1:  # ids below 16,384: a value's second byte, if any, is its last
        out = payload[starts].astype(np.uint64)
        out |= np.where(extra > 0, payload[ends], np.uint8(0)).astype(np.uint64) << np.uint64(7)
        return out
    # Longer values (message ids, sim times): each byte shifted by its place in its value,
    # then OR-ed per value: the same few numpy calls however long the values are.
    first = np.zeros(raw.size, dtype=np.intp)
    first[starts] = starts
    place = np.arange(raw.size) - np.maximum.accumulate(first)
    return np.bitwise_or.reduceat(payload.astype(np.uint64) << _SHIFTS[place], starts)


Field = tuple[int, int, int | memoryview]


def fields(data: bytes | memoryview) -> Iterator[Field]:
    """Yield (field number, wire type, value) for every field; LEN values are memoryviews.

    One-byte keys, lengths and scalars (field numbers below 16, strings shorter than 128
    bytes) are read in line, without a call: a Transmissions of 2,763 messages and 1,271
    texts is mostly such fields, and walking it took 1.05 ms with a call per varint, 0.47 ms so.
    """
    buf = memoryview(data)
    pos = 0
    end = len(buf)
    while pos < end:
        key = buf[pos]
        if key < 0x80:
            pos += 1
        else:
            key, pos = _read_varint(buf, pos)
        field, wire_type = key >> 3, key & 7
        if field == 0:
            raise WireError("field number 0")
        if wire_type == LEN:
            if pos < end and buf[pos] < 0x80:
                length = buf[pos]
                pos += 1
            else:
                length, pos = _read_varint(buf, pos)
            if pos + length > end:
                raise WireError(f"field {field} claims {length} bytes, {end - pos} left")
            yield field, wire_type, buf[pos : pos + length]
            pos += length
        elif wire_type == VARINT:
            if pos < end and buf[pos] < 0x80:
                value = buf[pos]
                pos += 1
            else:
                value, pos = _read_varint(buf, pos)
            yield field, wire_type, value
        elif wire_type == FIXED64:
            if pos + 8 > end:
                raise WireError("truncated fixed64")
            yield field, wire_type, int.from_bytes(buf[pos : pos + 8], "little")
            pos += 8
        elif wire_type == FIXED32:
            if pos + 4 > end:
                raise WireError("truncated fixed32")
            yield field, wire_type, int.from_bytes(buf[pos : pos + 4], "little")
            pos += 4
        else:
            raise WireError(f"unsupported wire type {wire_type} for field {field}")


def as_floats(value: int | memoryview) -> np.ndarray:
    """A packed float field's value as a float32 array (a copy, safe to keep)."""
    if not isinstance(value, memoryview):
        raise WireError("expected a packed float field")
    if len(value) % 4:
        raise WireError(f"packed float field of {len(value)} bytes is not a multiple of 4")
    return np.frombuffer(value, dtype=_F32).copy()


def as_uints(value: int | memoryview) -> np.ndarray:
    """A packed varint field's value as a uint64 array (a lone unpacked value is accepted)."""
    if isinstance(value, int):
        return np.array([value], dtype=np.uint64)
    if len(value) >= 2 * _Repeats.MIN_VALUES:  # large and of several bytes a value, like a fleet's ids
        return _REPEATS.decode(value)
    return _decode_varints(value)


def as_bytes(value: int | memoryview) -> bytes:
    """A length-delimited field's value (an embedded message, bytes)."""
    if not isinstance(value, memoryview):
        raise WireError("expected a length-delimited field")
    return bytes(value)


def as_view(value: int | memoryview) -> memoryview:
    """A length-delimited field's value without a copy (an embedded message to decode at once)."""
    if not isinstance(value, memoryview):
        raise WireError("expected a length-delimited field")
    return value


def as_str(value: int | memoryview) -> str:
    if not isinstance(value, memoryview):
        raise WireError("expected a string field")
    try:
        return str(value, "utf-8")  # straight from the view: no copy into bytes first
    except UnicodeDecodeError as exc:
        raise WireError(f"string field is not UTF-8: {exc}") from exc


def as_int(value: int | memoryview) -> int:
    if not isinstance(value, int):
        raise WireError("expected a scalar field")
    return value


def first_tick(data: bytes | memoryview) -> int:
    """Field 1 of a lockstep answer: its tick (0 when absent)."""
    for field, wire_type, value in fields(data):
        if field == 1 and wire_type == VARINT:
            return int(value)
    return 0
