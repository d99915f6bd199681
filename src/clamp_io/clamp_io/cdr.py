"""The serialized (CDR) form of the message types the 1 kHz loop carries, written and read directly.

Why: in real time every node's CPU per tick is mostly message handling (measured on this machine, two rclpy
processes on one CPU: a Float64MultiArray of 20 values costs the publisher 48 us and the subscriber 41 us as
a Python message, 37 us and 29 us as bytes), and the rack, the plant and the controller share one CPU.
rclpy publishes `bytes` as a serialized message and hands raw subscriptions the bytes, so the nodes skip
the Python message classes; the bytes are the message type's CDR, so every other ROS tool (the recorder,
`ros2 topic echo`, rosbags) sees ordinary clamp_interfaces messages (a row: `RowCodec`) and
sensor_msgs/JointState. Float64MultiArray (the loop's type before clamp_interfaces) is still read and written
for bags of other graphs and older bags.

Format (OMG CDR, as rmw_fastrtps_cpp writes it): a 4-byte encapsulation header (0x00 0x01 = little endian,
then two option bytes), then the fields in order; a primitive of size n sits at an offset (from the end of
the header) that is a multiple of n; a sequence is a uint32 count then its elements; a string is a uint32
length counting its terminating NUL, then the bytes and the NUL. Padding is written as zeros.

    Clock (rosgraph_msgs): clock {int32 sec, uint32 nanosec};   String (std_msgs): string data
    Float64MultiArray: layout.dim (sequence of {string label, uint32 size, uint32 stride}),
                       layout.data_offset (uint32), data (sequence of float64)
    JointState:        header {stamp {int32 sec, uint32 nanosec}, string frame_id}, name (sequence of
                       string), position, velocity, effort (sequences of float64)
    a clamp_interfaces row (clamp_io.topics, Topic.is_row): header {stamp, frame_id}, the fields (float64 each),
                       then, for a topic with a `tail`, that float64[] sequence

Pure: no rclpy import. tests/io/test_cdr.py checks both directions against rclpy's own serialization.
"""
from __future__ import annotations

import math
import struct
from typing import Sequence

from clamp_io.errors import CdrError

HEADER_LE = b'\x00\x01\x00\x00'     # CDR_LE encapsulation, no options
_ENDIAN = {0: '>', 1: '<'}          # encapsulation kind (second byte): CDR_BE, CDR_LE
_NO_LAYOUT = b'\x00' * 8            # empty dim sequence, data_offset 0
_ARRAY_STRUCTS: dict[int, struct.Struct] = {}


def _array_struct(n: int) -> struct.Struct:
    s = _ARRAY_STRUCTS.get(n)
    if s is None:
        # body: dim count (0) + data_offset (0) = 8 bytes, data count at 8, pad to 16, n doubles
        s = _ARRAY_STRUCTS[n] = struct.Struct(f'<4s8sI4x{n}d')
    return s


def float64_array(values: Sequence[float]) -> bytes:
    """A std_msgs/msg/Float64MultiArray with an empty layout and `values` as data, serialized."""
    return _array_struct(len(values)).pack(HEADER_LE, _NO_LAYOUT, len(values), *values)


class Float64ArrayEncoder:
    """Float64MultiArray rows of one topic serialized with their field names: layout.dim holds one dimension whose
    label is the comma-separated names of the values sent (a prefix of the table's layout when the row is shorter),
    size = stride = the count, so `ros2 topic echo` and every bag reader show what each value is (the same
    convention `clamp_harness.fields.array_labels` reads). A row longer than the layout, or an empty one, goes
    without a label. The label part is built once per row length."""

    def __init__(self, fields: Sequence[str]):
        self.fields = tuple(fields)
        self._prefix: dict[int, tuple[bytes, struct.Struct]] = {}

    def _layout(self, n: int) -> tuple[bytes, struct.Struct]:
        if n == 0 or n > len(self.fields):
            return HEADER_LE + _NO_LAYOUT + struct.pack('<I', n) + b'\x00' * 4, struct.Struct(f'<{n}d')
        label = ','.join(self.fields[:n]).encode() + b'\x00'
        body = struct.pack('<II', 1, len(label)) + label            # dim count, string length, label + NUL
        body += b'\x00' * (-len(body) % 4) + struct.pack('<IIII', n, n, 0, n)   # size, stride, data_offset, count
        body += b'\x00' * (-len(body) % 8)                          # the doubles sit on 8 (from the header's end)
        return HEADER_LE + body, struct.Struct(f'<{n}d')

    def encode(self, values: Sequence[float]) -> bytes:
        n = len(values)
        entry = self._prefix.get(n)
        if entry is None:
            entry = self._prefix[n] = self._layout(n)
        return entry[0] + entry[1].pack(*values)


def _align(pos: int, n: int) -> int:
    """`pos` (a buffer offset) moved up to a multiple of n counted from the end of the header."""
    return pos + (-(pos - 4)) % n


def float64_values(buf: bytes) -> list:
    """The data of a serialized std_msgs/msg/Float64MultiArray (any layout, either byte order), as floats.
    Raises CdrError naming what was wrong when `buf` is not one."""
    b = memoryview(buf)
    if len(b) < 16:
        raise CdrError(f'Float64MultiArray: {len(b)} bytes is shorter than the smallest message (16)')
    if b[0] != 0 or b[1] not in _ENDIAN:
        raise CdrError(f'Float64MultiArray: unknown encapsulation {bytes(b[:2]).hex()} (want CDR 0001 or 0000)')
    e = _ENDIAN[b[1]]
    try:
        if b[1] == 1 and b[4:12] == _NO_LAYOUT:          # what every node of the project sends
            (n,) = struct.unpack_from('<I', b, 12)
            pos = 20
        else:
            (ndim,) = struct.unpack_from(e + 'I', b, 4)
            pos = 8
            for _ in range(ndim):
                (length,) = struct.unpack_from(e + 'I', b, pos)
                pos = _align(pos + 4 + length, 4) + 8      # label, then size and stride
            pos = _align(pos, 4) + 4                      # data_offset
            (n,) = struct.unpack_from(e + 'I', b, pos)
            pos = _align(pos + 4, 8)
        if pos + 8 * n > len(b):
            raise CdrError(f'Float64MultiArray: {n} values announced, {max(0, (len(b) - pos) // 8)} present')
        return list(struct.unpack_from(f'{e}{n}d', b, pos))
    except struct.error as exc:
        raise CdrError(f'Float64MultiArray: truncated message ({exc})') from None


def _string(s: str) -> bytes:
    raw = s.encode() + b'\x00'
    return struct.pack('<I', len(raw)) + raw


_TIME = struct.Struct('<4siI')


def clock(sec: int, nanosec: int) -> bytes:
    """A rosgraph_msgs/msg/Clock, serialized."""
    return _TIME.pack(HEADER_LE, sec, nanosec)


def string(text: str) -> bytes:
    """A std_msgs/msg/String, serialized."""
    return HEADER_LE + _string(text)


class JointStateEncoder:
    """sensor_msgs/msg/JointState with fixed joint names and an empty frame_id, serialized; the name block is
    built once, so a 1 kHz publisher only packs the stamp and the three value sequences."""

    def __init__(self, names: Sequence[str], frame_id: str = ''):
        if not names:
            raise CdrError('JointState: at least one joint name')
        self.n = len(names)
        head = bytearray(HEADER_LE)
        head += b'\x00' * 8                          # stamp, packed per message
        head += _string(frame_id)
        head += b'\x00' * ((-(len(head) - 4)) % 4)
        head += struct.pack('<I', self.n)
        for name in names:
            head += _string(name)
            head += b'\x00' * ((-(len(head) - 4)) % 4)
        self._head_tail = bytes(head[12:])           # after the stamp
        # position count at the current offset, then doubles on 8; each later count lands on a multiple of 4
        pos = len(head)
        fmt = '<'
        for _ in range(3):
            pad = (-(pos - 4)) % 4
            fmt += f'{pad}xI'
            pos += pad + 4
            pad = (-(pos - 4)) % 8
            fmt += f'{pad}x{self.n}d'
            pos += pad + 8 * self.n
        self._values = struct.Struct(fmt)
        self._stamp = struct.Struct('<iI')

    def encode(self, sec: int, nanosec: int, position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float]) -> bytes:
        n = self.n
        if not (len(position) == len(velocity) == len(effort) == n):
            raise CdrError(f'JointState: {n} joints, got {len(position)}/{len(velocity)}/{len(effort)} values')
        return b''.join((HEADER_LE, self._stamp.pack(sec, nanosec), self._head_tail,
                         self._values.pack(n, *position, n, *velocity, n, *effort)))


_ROW_HEAD = struct.Struct('<4siII4x')     # encapsulation, stamp sec, nanosec, frame_id length (1), NUL + pad
_ROW_HEAD_BYTES = _ROW_HEAD.size        # 20: the first float64 sits on 16 from the header's end
_NS_PER_TICK = 1_000_000
_INF = float('inf')


class RowCodec:
    """A clamp_interfaces row message (clamp_io.topics, `Topic.is_row`) from and to a row of floats: std_msgs/Header
    (stamp = t_k = tick * 1 ms of the row's `tick` field, 0 when that is not a finite number >= 0; empty frame_id),
    then the `n_fields` values as float64, then, with `tail`, the rest of the row as a float64[] sequence. A row
    shorter than the fields (but holding the tick: a recording of the first fields only, e.g. an imported
    measurement's command without the controller's terms) is sent with NaN in the fields it lacks. The bytes are
    the CDR rosbags gives for that message, and rclpy reads them (tests/io/test_cdr.py)."""

    def __init__(self, n_fields: int, tick_index: int, tail: bool = False, name: str = 'row'):
        if n_fields < 1 or not 0 <= tick_index < n_fields:
            raise CdrError(f'{name}: {n_fields} fields with the tick at {tick_index}')
        self.n_fields = n_fields
        self.tick_index = tick_index
        self.tail = tail
        self.name = name
        self._fixed = struct.Struct(f'<4siII4x{n_fields}d')
        self._values = struct.Struct(f'<{n_fields}d')
        self._min_bytes = _ROW_HEAD_BYTES + 8 * n_fields + (4 if tail else 0)
        self._tails: dict[int, struct.Struct] = {}

    def _stamp(self, values) -> tuple[int, int]:
        t = values[self.tick_index]
        if 0.0 <= t < _INF:
            return divmod(int(t) * _NS_PER_TICK, 1_000_000_000)
        return 0, 0

    def encode(self, values: Sequence[float]) -> bytes:
        n = self.n_fields
        if len(values) != n:
            if self.tick_index < len(values) < n:
                values = list(values) + [math.nan] * (n - len(values))
            elif not (self.tail and len(values) > n):
                raise CdrError(f'{self.name}: a row of {len(values)} values, the message has {n} fields'
                               + (' and a tail' if self.tail else ''))
        sec, nanosec = self._stamp(values)
        if not self.tail:
            return self._fixed.pack(HEADER_LE, sec, nanosec, 1, *values)
        m = len(values) - n
        tail = self._tails.get(m)
        if tail is None:     # count, then (when there are values) pad to 8 from the header's end
            tail = self._tails[m] = struct.Struct(f'<I4x{m}d' if m else '<I')
        return self._fixed.pack(HEADER_LE, sec, nanosec, 1, *values[:n]) + tail.pack(m, *values[n:])

    def decode(self, buf: bytes) -> list:
        """The row of a serialized message (any frame_id, either byte order); CdrError naming what was wrong."""
        b = memoryview(buf)
        if len(b) < self._min_bytes:
            raise CdrError(f'{self.name}: {len(b)} bytes is shorter than the message ({self._min_bytes})')
        if b[0] != 0 or b[1] not in _ENDIAN:
            raise CdrError(f'{self.name}: unknown encapsulation {bytes(b[:2]).hex()} (want CDR 0001 or 0000)')
        e = _ENDIAN[b[1]]
        n = self.n_fields
        try:
            (length,) = struct.unpack_from(e + 'I', b, 12)
            pos = _align(16 + length, 8)
            if e == '<' and pos == _ROW_HEAD_BYTES:          # what every node of the project sends
                row = list(self._values.unpack_from(b, pos))
            else:
                row = list(struct.unpack_from(f'{e}{n}d', b, pos))
            if not self.tail:
                return row
            pos += 8 * n
            (m,) = struct.unpack_from(e + 'I', b, pos)
            if m:
                pos = _align(pos + 4, 8)
                if pos + 8 * m > len(b):
                    raise CdrError(f'{self.name}: {m} tail values announced, {max(0, (len(b) - pos) // 8)} present')
                row.extend(struct.unpack_from(f'{e}{m}d', b, pos))
            return row
        except struct.error as exc:
            raise CdrError(f'{self.name}: truncated message ({exc})') from None


def row_codec(topic) -> RowCodec:
    """The RowCodec of a row topic of clamp_io.topics (`Topic.is_row`)."""
    if not topic.is_row:
        raise CdrError(f'{topic.name}: {topic.msg_type} is not a row message')
    return RowCodec(len(topic.fields), topic.fields.index('tick'), bool(topic.tail), topic.name)

