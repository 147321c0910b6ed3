"""Columns of numbers from a topic of fixed-layout messages, in one numpy view.

A per-step topic of the graph (``JointState`` with constant names, ``AccelStamped``) has the
same byte layout in every message:
same length, the same non-padding bytes between the stamp and the values. Then the whole topic
is read as one ``(messages, bytes)`` array and the stamps and values are views into it, which
is what lets a 1-hour bag score in a few seconds (decoding 250 000 messages one by one with
rosbags takes about 3× as long, docs/architecture.md).

This is not a second decoder of the messages: it only locates the values in the first message
(:func:`layout`, a walk over the header and, for a JointState, the names), and
:func:`vectorised` is accepted only where the one decoder (:class:`uwoc_ros.bag.decode.Decoder`
and the contract's unpack functions) reads the same stamps and values from the first and the
last message; anything else (another layout, a changed one, a mismatch) is decoded message by
message by the one decoder.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import struct

import numpy as np

NS_PER_S = 1_000_000_000
_U32 = struct.Struct('<I')
_CDR_HEADER = 4      # encapsulation: representation id and options
_STAMP_END = 12      # the header's stamp (int32 sec, uint32 nanosec) follows the encapsulation
#: The values read per type: (first double after the header, count; None: a JointState's
#: position array).
_DOUBLES = {
    'geometry_msgs/msg/AccelStamped': (5, 1),                   # accel.angular.z
    'sensor_msgs/msg/JointState': None,                         # position[]
}
FIXED_LAYOUT_TYPES = tuple(_DOUBLES)


@dataclass(frozen=True)
class Layout:
    """Where the values sit in a message, and which bytes must equal the first message's."""

    names: tuple[str, ...]
    offset: int
    count: int
    fixed: np.ndarray         # byte indices that must not differ between messages


def _aligned(pos: int, size: int) -> int:
    return pos + (-(pos - _CDR_HEADER)) % size


def _string_end(data: bytes, pos: int, spans: list[tuple[int, int]]) -> tuple[int, str]:
    """End of the CDR string at ``pos`` (4-aligned uint32 length with the NUL, then bytes)."""
    pos = _aligned(pos, 4)
    (length,) = _U32.unpack_from(data, pos)
    end = pos + 4 + length
    if end > len(data):
        raise ValueError('string runs past the end of the message')
    spans.append((pos, end))
    return end, data[pos + 4:end - 1].decode('utf-8') if length else ''


def layout(type_name: str, data: bytes) -> Layout:
    """The layout of one message of a fixed-layout type (little-endian CDR).

    Raises
    ------
    ValueError
        For another type, or a message that is not little-endian CDR or ends early.
    """
    if type_name not in _DOUBLES:
        raise ValueError(f'{type_name} is not a fixed-layout type ({", ".join(_DOUBLES)})')
    if len(data) < _STAMP_END + 4 or data[1] != 1:
        raise ValueError('not a little-endian CDR message')
    spans: list[tuple[int, int]] = []
    pos, _ = _string_end(data, _STAMP_END, spans)                   # header.frame_id
    names: list[str] = []
    if _DOUBLES[type_name] is None:
        pos = _aligned(pos, 4)
        (count,) = _U32.unpack_from(data, pos)
        spans.append((pos, pos + 4))
        pos += 4
        for _ in range(count):
            pos, name = _string_end(data, pos, spans)
            names.append(name)
        pos = _aligned(pos, 4)
        (count,) = _U32.unpack_from(data, pos)
        spans.append((pos, pos + 4))
        offset = _aligned(pos + 4, 8)
    else:
        first, count = _DOUBLES[type_name]
        offset = _aligned(pos, 8) + 8 * first
    if offset + 8 * count > len(data):
        raise ValueError('values run past the end of the message')
    fixed = np.concatenate([np.arange(a, b) for a, b in spans] + [np.arange(_CDR_HEADER)])
    return Layout(tuple(names), offset, count, fixed.astype(np.intp))


def vectorised(type_name: str, datas: Sequence[bytes]
               ) -> tuple[np.ndarray, tuple[str, ...], np.ndarray] | None:
    """(stamps ns (M,), names, values (M, F)) of messages that all share the first one's
    layout, read as one array; None when they do not (or the type is not fixed-layout)."""
    if not datas or type_name not in _DOUBLES:
        return None
    try:
        found = layout(type_name, datas[0])
    except (ValueError, struct.error, IndexError):
        return None
    length = len(datas[0])
    if any(len(d) != length for d in datas):
        return None
    block = np.frombuffer(b''.join(datas), np.uint8).reshape(len(datas), length)
    prefix = block[:, found.fixed]          # padding bytes are undefined: not compared
    if not (prefix == prefix[0]).all():
        return None
    sec = block[:, 4:8].copy().view('<i4')[:, 0].astype(np.int64)
    nanosec = block[:, 8:12].copy().view('<u4')[:, 0].astype(np.int64)
    values = block[:, found.offset:found.offset + 8 * found.count].copy().view('<f8')
    return sec * NS_PER_S + nanosec, found.names, values.astype(float)
