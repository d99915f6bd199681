"""Flatten messages (rosbags dataclasses or rclpy messages, same attribute names) to named numbers.

Used for CSV export, bag comparison and the lockstep tick bookkeeping. The loop topics are clamp_interfaces
messages (clamp_io.topics, clamp_io.messages): a row message's values are its fields by name (then its tail, named
`<tail>_<i>`), the header left out (its stamp is the tick's t_k); the event message is its fields with the detail
as JSON text. Float64MultiArray (older bags, other graphs): see topic_table for the layout convention.
"""
from __future__ import annotations

import json
import math
import struct
from types import SimpleNamespace
from typing import Any, Sequence

from clamp_io import cdr
from clamp_io import topics as io_topics
from clamp_io.errors import CdrError

from .topic_table import CLOCK, FLOAT64_ARRAY, JOINT_STATE, STRING, TICK_FIELD

NS_PER_TICK = 1_000_000  # T = 1 ms (DESIGN.md, the tick schedule)


def array_labels(msg: Any, fields: Sequence[str] | None = None) -> list[str]:
    """Column names of a Float64MultiArray's data (see topic_table for the convention)."""
    count = len(msg.data)
    dims = list(msg.layout.dim)
    if fields and len(fields) == count:
        return list(fields)
    if fields and len(fields) < count and not dims:   # the table's fields are a required prefix
        return list(fields) + [f'data_{i}' for i in range(len(fields), count)]
    if fields and len(fields) > count and not dims:   # a message that ends after a prefix of the layout
        return list(fields[:count])
    if len(dims) == 1 and ',' in dims[0].label:
        labels = [s.strip() for s in dims[0].label.split(',')]
        if len(labels) == count:
            return labels
    if dims and len(dims) == count and all(int(d.size) == 1 for d in dims):
        return [d.label or f'data_{i}' for i, d in enumerate(dims)]
    return [f'data_{i}' for i in range(count)]


def row_labels(topic, count: int) -> list[str]:
    """Names of a row of `count` values of a row topic (clamp_io.topics): its fields, then `<tail>_<i>`."""
    n = len(topic.fields)
    return list(topic.fields[:count]) + [f'{topic.tail or "data"}_{i}' for i in range(count - n)]


def named_row(msg: Any) -> tuple[list[str], list]:
    """(names, values) of a row message (a rosbags or rclpy message) from its own definition, the header left out:
    each float64 field by its name, a float64[] field as `<name>_<i>`. A bag stores the definitions it was written
    with, so a bag of an older table (a field renamed) still reads with the names it was recorded under."""
    if hasattr(msg, '__dataclass_fields__'):
        names = [n for n in msg.__dataclass_fields__ if not n.startswith('__')]
    else:
        names = list(msg.get_fields_and_field_types())
    labels, values = [], []
    for name in names:
        if name == 'header':
            continue
        value = getattr(msg, name)
        if isinstance(value, (int, float)):
            labels.append(name)
            values.append(value)
        else:
            for i, item in enumerate(value):
                labels.append(f'{name}_{i}')
                values.append(item)
    return labels, values


def row_values(topic, msg: Any) -> list:
    """The row of a row message (a rosbags or rclpy message, or the stand-in of `parse_raw`), in the order of the
    message's definition (the table's, for a message of this table)."""
    data = getattr(msg, 'data', None)
    if data is not None and not hasattr(msg, 'header'):        # parse_raw's stand-in: the row itself
        return list(data)
    return named_row(msg)[1]


def event_payload(msg: Any) -> dict:
    """A clamp_interfaces/msg/SupervisorEvent as the event dict of the in-process loop ({tick, source, event,
    detail}, the detail parsed from its JSON text; kept as text if it is not JSON)."""
    try:
        detail = json.loads(msg.detail)
    except ValueError:
        detail = msg.detail
    return {'tick': int(msg.tick), 'source': msg.source, 'event': msg.event, 'detail': detail}


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _walk(prefix: str, value: Any, out: dict[str, float]) -> None:
    if isinstance(value, bool):
        out[prefix] = float(value)
    elif isinstance(value, (int, float)):
        out[prefix] = float(value)
    elif isinstance(value, str):
        return
    elif hasattr(value, '__dataclass_fields__') or hasattr(value, 'get_fields_and_field_types'):
        names = (list(value.__dataclass_fields__) if hasattr(value, '__dataclass_fields__')
                 else list(value.get_fields_and_field_types()))
        for name in names:
            if name.startswith('__'):
                continue
            _walk(f'{prefix}/{name}' if prefix else name, getattr(value, name), out)
    else:
        try:
            items = list(value)
        except TypeError:
            return
        for i, item in enumerate(items):
            _walk(f'{prefix}/{i}', item, out)


def flatten(msg_type: str, msg: Any, fields: Sequence[str] | None = None) -> dict[str, float]:
    """Named numeric values of one message (strings are left out)."""
    if msg_type == FLOAT64_ARRAY:
        return {label: float(v) for label, v in zip(array_labels(msg, fields), msg.data)}
    topic = io_topics.interface_topic(msg_type)
    if topic is not None and topic.is_row:
        if hasattr(msg, 'header'):
            labels, row = named_row(msg)
        else:                               # parse_raw's stand-in: the table's names
            row = list(msg.data)
            labels = row_labels(topic, len(row))
        return {label: float(v) for label, v in zip(labels, row)}
    if topic is not None:                   # the event: its tick (the text fields: `event_text`)
        return {'tick': float(msg.tick)}
    if msg_type == CLOCK:
        return {'clock_ns': float(_stamp_ns(msg.clock))}
    if msg_type == JOINT_STATE:
        out = {'stamp_ns': float(_stamp_ns(msg.header.stamp))}
        for attr in ('position', 'velocity', 'effort'):
            values = list(getattr(msg, attr))
            for i, value in enumerate(values):
                name = msg.name[i] if i < len(msg.name) else str(i)
                out[f'{name}/{attr}'] = float(value)
        return out
    if msg_type == STRING:
        return {}
    out: dict[str, float] = {}
    _walk('', msg, out)
    return out


def tick_of(msg_type: str, msg: Any, fields: Sequence[str] | None = None) -> int | None:
    """The tick number k a message belongs to (DESIGN.md Graph protocol), or None."""
    if msg_type == FLOAT64_ARRAY:
        labels = array_labels(msg, fields)
        if TICK_FIELD in labels:
            value = float(msg.data[labels.index(TICK_FIELD)])
            return int(round(value)) if math.isfinite(value) else None
        return None
    topic = io_topics.interface_topic(msg_type)
    if topic is not None:
        data = getattr(msg, 'data', None)
        value = float(data[topic.fields.index(TICK_FIELD)] if data is not None and not hasattr(msg, 'header')
                      else msg.tick)
        return int(round(value)) if math.isfinite(value) else None
    if msg_type == CLOCK:
        return int(round(_stamp_ns(msg.clock) / NS_PER_TICK))
    if msg_type == JOINT_STATE:
        return int(round(_stamp_ns(msg.header.stamp) / NS_PER_TICK))
    if msg_type == STRING:                  # /supervisor/events: JSON object with its tick
        try:
            value = json.loads(msg.data).get('tick')
        except (ValueError, AttributeError):
            return None
        return int(value) if isinstance(value, (int, float)) and math.isfinite(value) else None
    return None


_EMPTY_LAYOUT = SimpleNamespace(dim=(), data_offset=0)
_ROW_CODECS = {t.msg_type: cdr.row_codec(t) for t in io_topics.INTERFACE_TOPICS if t.is_row}


def event_text(msg: Any) -> str:
    """The event as one JSON object text {tick, source, event, detail} (CSV/MAT export, bag comparison)."""
    return json.dumps(event_payload(msg), sort_keys=True)


def parse_raw(msg_type: str, raw: bytes):
    """A light stand-in (same attributes the harness reads) parsed straight from little-endian CDR for
    the 1 kHz topics, or None (then the caller deserializes). A row message: SimpleNamespace(data=row) (RowCodec).
    Float64MultiArray with an empty layout:
    read by clamp_io.cdr (the nodes send it so).
    JointState: header stamp sec/nanosec at bytes 4..11."""
    if len(raw) < 12 or raw[1] != 1:            # not CDR little endian
        return None
    codec = _ROW_CODECS.get(msg_type)
    if codec is not None:                       # a row message: the row as `data` (row_values, tick_of read it)
        try:
            return SimpleNamespace(data=codec.decode(raw))
        except CdrError:
            return None
    if msg_type == FLOAT64_ARRAY:
        if raw[4:8] != b'\x00\x00\x00\x00':           # labelled dimensions: the caller deserializes
            return None
        try:
            return SimpleNamespace(layout=_EMPTY_LAYOUT, data=cdr.float64_values(raw))
        except CdrError:
            return None
    if msg_type == JOINT_STATE:
        sec, nanosec = struct.unpack_from('<iI', raw, 4)
        return SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec)))
    return None
