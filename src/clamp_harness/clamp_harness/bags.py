"""Bags: rosbag2 (MCAP storage) recording, crash recovery (reindex), reading, CSV export, comparison.

Writing uses rosbags' rosbag2 Writer (version 8, MCAP storage plugin) with a storage class that closes
small chunks (at most `chunk_span_ns` of data or `chunk_bytes`) and flushes each to the OS at once, so
that a SIGKILL of the recording process loses at most the open chunk. `reindex()` scans the MCAP
records sequentially (no summary section needed), keeps every complete chunk and rewrites an indexed
MCAP file plus metadata.yaml (like `ros2 bag reindex`).
"""
from __future__ import annotations

import csv
import json
import math
import shutil
import struct
import zlib
from collections import defaultdict
from io import BytesIO
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_mcap import McapWriter, PendingChunk
from rosbags.typesys import Stores, get_typestore

from clamp_io import topics as io_topics

from .errors import BagExistsError, BagFormatError, TopicError
from .fields import event_text, flatten, tick_of
from .topic_table import (GRAPH_DONE_TOPIC, GRAPH_READY_TOPIC, RUN_CONFIG_TOPIC, STRING, TIMING_TOPIC, TopicSpec,
                          project_topics,
                          with_run_config)

MCAP_MAGIC = b'\x89MCAP0\r\n'
DEFAULT_CHUNK_SPAN_NS = 100_000_000   # 0.1 s of data per chunk
DEFAULT_CHUNK_BYTES = 256 * 1024
# topics whose content is wall-clock dependent: not part of a determinism comparison by default
COMPARE_IGNORED_TOPICS = (RUN_CONFIG_TOPIC, TIMING_TOPIC, GRAPH_READY_TOPIC, GRAPH_DONE_TOPIC)   # of the graph, not of the run
_NO_TIME = 2**63 - 1
# an MCAP Message record: opcode 0x05, record length, channel id, sequence (0), log time, publish time
_MESSAGE_RECORD = struct.Struct('<BQHIQQ')
_MESSAGE_FIELDS_BYTES = 22
COMPLETE_KEY = 'clamp.complete'      # metadata custom data: 'true' when the recorded run reached its end
REINDEX_HINT = 'the bag looks truncated (recorder killed?): run `clamp reindex {bag}` to recover it'


@lru_cache(maxsize=1)
def typestore():
    """The ROS 2 Jazzy type store (message definitions, hashes, CDR serialization) with the clamp_interfaces
    messages registered from their .msg text (clamp_io.messages: what src/clamp_interfaces/msg/ holds), so a bag
    written here stores each definition with its connection."""
    from clamp_io import messages  # noqa: PLC0415
    from rosbags.typesys import get_types_from_msg  # noqa: PLC0415
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for name, text in messages.definitions().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


SCHEMA_TABLE = Path(__file__).with_name('data') / 'bag_schemas.json'


def schema_table_of(store) -> dict[str, Any]:
    """{msg_type: {msgdef, rihs01}} of the project's recorded message types from a type store (what
    `BagRecorder.open` writes as the MCAP schemas), with the rosbags version it came from."""
    msg_types = sorted({t.msg_type for t in with_run_config(project_topics())})
    return {'rosbags': _rosbags_version(), 'store': 'ros2_jazzy',
            'types': {m: {'msgdef': store.generate_msgdef(m, ros_version=2)[0], 'rihs01': store.hash_rihs01(m)}
                      for m in msg_types}}


@lru_cache(maxsize=1)
def _schemas() -> dict[str, dict[str, str]]:
    """The message definitions and hashes of the project's message types, read from `SCHEMA_TABLE` (made by
    `schema_table_of(typestore())`; tests/harness/test_bag_fast_write.py checks it against the type store) so
    that writing a bag does not load rosbags' Jazzy type store (~0.1 s of `clamp simulate`'s start). Empty
    when the table was made with another rosbags version (then the type store answers)."""
    try:
        table = json.loads(SCHEMA_TABLE.read_text())
    except (OSError, ValueError):
        return {}
    return table['types'] if table.get('rosbags') == _rosbags_version() else {}


def _rosbags_version() -> str:
    from importlib.metadata import version  # noqa: PLC0415
    return version('rosbags')


# ----------------------------------------------------------------------------------------- writing
class _ChunkedMcapWriter(McapWriter):
    """rosbags' MCAP writer with small chunks, each flushed to the OS when closed."""

    chunk_span_ns = DEFAULT_CHUNK_SPAN_NS
    chunk_bytes = DEFAULT_CHUNK_BYTES

    def write(self, connection, timestamp, data) -> None:  # noqa: ANN001 (rosbags signature)
        chunk = self.chunk
        if chunk.msgs and abs(timestamp - chunk.message_start_time) >= self.chunk_span_ns:
            self.close_chunk()
            chunk = self.chunk
        # McapWriter.write (rosbags 0.11) with the record header packed at once: the same bytes and bookkeeping
        cid = connection.id
        if timestamp < self.message_start_time:
            self.message_start_time = timestamp
        if timestamp > self.message_end_time:
            self.message_end_time = timestamp
        self.channel_stats[cid] += 1
        if timestamp < chunk.message_start_time:
            chunk.message_start_time = timestamp
        if timestamp > chunk.message_end_time:
            chunk.message_end_time = timestamp
        bio = chunk.bio
        chunk.msgs[cid].append((timestamp, bio.tell()))
        bio.write(_MESSAGE_RECORD.pack(0x05, _MESSAGE_FIELDS_BYTES + len(data), cid, 0, timestamp, timestamp))
        bio.write(data)
        if bio.tell() > 2**20 or (chunk.msgs and bio.tell() >= self.chunk_bytes):
            self.close_chunk()

    def write_many(self, items) -> None:
        """`write` of each (connection, timestamp, data) in order, in one loop: the same records, chunk boundaries
        and bookkeeping (a whole recording written at once; a chunk's records joined and written when it closes,
        their offsets counted instead of asked from the buffer)."""
        span, limit, pack = self.chunk_span_ns, self.chunk_bytes, _MESSAGE_RECORD.pack
        head = _MESSAGE_RECORD.size                     # opcode, record length and the message fields
        stats = self.channel_stats
        lo, hi = self.message_start_time, self.message_end_time
        chunk = self.chunk
        bio, msgs, c_lo, c_hi = chunk.bio, chunk.msgs, chunk.message_start_time, chunk.message_end_time
        pos, parts = bio.tell(), []
        try:
            for connection, timestamp, data in items:
                if msgs and abs(timestamp - c_lo) >= span:
                    chunk, bio, msgs, c_lo, c_hi, pos = self._roll_chunk(parts, c_lo, c_hi)
                    parts = []
                cid = connection.id
                if timestamp < lo:
                    lo = timestamp
                if timestamp > hi:
                    hi = timestamp
                stats[cid] += 1
                if timestamp < c_lo:
                    c_lo = timestamp
                if timestamp > c_hi:
                    c_hi = timestamp
                msgs[cid].append((timestamp, pos))
                n = len(data)
                parts.append(pack(0x05, _MESSAGE_FIELDS_BYTES + n, cid, 0, timestamp, timestamp))
                parts.append(data)
                pos += head + n
                if pos > 2**20 or pos >= limit:         # (msgs holds this message)
                    chunk, bio, msgs, c_lo, c_hi, pos = self._roll_chunk(parts, c_lo, c_hi)
                    parts = []
        finally:
            bio.write(b''.join(parts))
            chunk.message_start_time, chunk.message_end_time = c_lo, c_hi
            self.message_start_time, self.message_end_time = lo, hi

    def _roll_chunk(self, parts: list, start_ns: int, end_ns: int) -> tuple:
        """write_many's chunk boundary: the pending records written, the chunk's times set and the chunk closed; the
        new chunk's (chunk, buffer, msgs, start, end, offset) for the loop's locals."""
        chunk = self.chunk
        chunk.bio.write(b''.join(parts))
        chunk.message_start_time, chunk.message_end_time = start_ns, end_ns
        self.close_chunk()
        chunk = self.chunk
        return (chunk, chunk.bio, chunk.msgs, chunk.message_start_time, chunk.message_end_time, chunk.bio.tell())

    def close_chunk(self) -> None:
        """McapWriter.close_chunk (rosbags 0.11) with each record packed at once (the same bytes: the chunk, a
        message index per channel, the chunk index kept for the summary), then flushed to the OS."""
        chunk = self.chunk
        start, end = chunk.message_start_time, chunk.message_end_time
        raw = chunk.bio.getvalue()
        compressed = self.compressor(raw)
        compression = self.compression.encode()
        comp = struct.pack('<I', len(compression)) + compression
        record = b''.join((struct.pack('<QQQI', start, end, len(raw), 0), comp, struct.pack('<Q', len(compressed)),
                           compressed))
        bio = self.bio
        chunk_start = bio.tell()
        bio.write(struct.pack('<BQ', 0x06, len(record)))
        bio.write(record)
        chunk_end = bio.tell()
        offsets = []
        for cid, entries in chunk.msgs.items():
            offsets.append((cid, bio.tell()))
            flat = [v for entry in entries for v in entry]
            body = struct.pack(f'<HI{len(flat)}Q', cid, 16 * len(entries), *flat)
            bio.write(struct.pack('<BQ', 0x07, len(body)))
            bio.write(body)
        index = BytesIO()
        index.write(struct.pack('<QQQQI', start, end, chunk_start, chunk_end - chunk_start, 10 * len(offsets)))
        for cid, offset in offsets:
            index.write(struct.pack('<HQ', cid, offset))
        index.write(struct.pack('<Q', bio.tell() - chunk_end) + comp + struct.pack('<QQ', len(compressed), len(raw)))
        self.chunks.append(index)
        self.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))
        bio.flush()

    def flush_chunk(self) -> None:
        """Close the open chunk if it holds messages (makes them survive a SIGKILL)."""
        if self.chunk.msgs:
            self.close_chunk()


class _ClampWriter(Writer):
    STORAGE_PLUGINS = {StoragePlugin.MCAP: _ChunkedMcapWriter}


def _memoize_qos_dump() -> None:
    """rosbags' Writer (0.11, version 8) turns each connection's QoS profiles into YAML text with ruamel.yaml twice,
    in add_connection and in close: ~30% of writing a cycle's bag. The text is a function of the profiles alone,
    so it is kept per profile list (the same text; installed once on rosbags' writer module)."""
    from rosbags.rosbag2 import writer as module  # noqa: PLC0415
    dump = module.dump_qos_v8
    if getattr(dump, 'memoized', False):
        return
    memo: dict[str, str] = {}

    def dump_qos_v8(qos):
        key = repr(qos)          # Qos dataclasses: every field in the repr
        text = memo.get(key)
        if text is None:
            text = memo[key] = dump(qos)
        return text
    dump_qos_v8.memoized = True
    module.dump_qos_v8 = dump_qos_v8


def _qos(spec: TopicSpec) -> Qos:
    zero = QosTime(0, 0)
    return Qos(
        QosHistory.KEEP_LAST, spec.depth, QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL if spec.latched else QosDurability.VOLATILE,
        zero, zero, QosLiveliness.AUTOMATIC, zero, False)


def json_default(value: Any) -> Any:
    """JSON encoder fallback for numpy scalars/arrays, paths and dataclasses."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, '__dataclass_fields__'):
        return {k: getattr(value, k) for k in value.__dataclass_fields__}
    return str(value)


class BagRecorder:
    """Context manager recording one run into `bags/<run>/` (rosbag2, MCAP storage).

    Refuses an existing directory (BagExistsError, nothing written). Stores `run_config` and `machine`
    as a latched `/run/config` std_msgs/String JSON message at t = 0 and in metadata custom data.
    Stamps are nanoseconds of sim time (lockstep: k ms) or of log time since the run's epoch.
    """

    def __init__(self, path: str | Path, *, topics: Sequence[TopicSpec] | None = None,
                 run_config: Mapping[str, Any] | None = None, machine: Mapping[str, Any] | None = None,
                 chunk_span_ns: int = DEFAULT_CHUNK_SPAN_NS, chunk_bytes: int = DEFAULT_CHUNK_BYTES) -> None:
        if chunk_span_ns <= 0 or chunk_bytes <= 0:
            raise BagFormatError('chunk_span_ns and chunk_bytes must be positive')
        self.path = Path(path)
        self.topics = with_run_config(project_topics() if topics is None else topics)
        self.run_config = dict(run_config or {})
        self.machine = dict(machine or {})
        self._chunk_span_ns = int(chunk_span_ns)
        self._chunk_bytes = int(chunk_bytes)
        self._writer: _ClampWriter | None = None
        self._connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.complete = True       # written as metadata custom data `clamp.complete` at close

    def mark_incomplete(self) -> None:
        """The run stopped before its end (interrupted, failed): the bag says `clamp.complete: false`."""
        self.complete = False

    @staticmethod
    def check_new(path: str | Path) -> Path:
        """Raise BagExistsError if `path` exists (call before starting anything for a run)."""
        path = Path(path)
        if path.exists():
            raise BagExistsError(f'bag directory {path} exists already; choose another --bag')
        return path

    def __enter__(self) -> 'BagRecorder':
        self.open()
        return self

    def __exit__(self, exc_type, *exc: object) -> None:
        if exc_type is not None:
            self.mark_incomplete()
        self.close()

    @property
    def is_open(self) -> bool:
        return self._writer is not None

    def open(self) -> None:
        self.check_new(self.path)
        _memoize_qos_dump()
        writer = _ClampWriter(self.path, version=8, storage_plugin=StoragePlugin.MCAP)
        config_text = json.dumps({'run': self.run_config, 'machine': self.machine},
                                 default=json_default, sort_keys=True)
        writer.set_custom_data('clamp.run_config', json.dumps(self.run_config, default=json_default,
                                                              sort_keys=True))
        writer.set_custom_data('clamp.machine', json.dumps(self.machine, default=json_default,
                                                           sort_keys=True))
        writer.open()
        storage = writer.storage
        storage.chunk_span_ns = self._chunk_span_ns
        storage.chunk_bytes = self._chunk_bytes
        self._writer = writer
        schemas = _schemas()
        for spec in self.topics:
            known = schemas.get(spec.msg_type)
            if known is not None:       # the table of the store's definitions: the same schema records
                connection = writer.add_connection(spec.name, spec.msg_type, msgdef=known['msgdef'],
                                                   rihs01=known['rihs01'], offered_qos_profiles=[_qos(spec)])
            else:
                store = typestore()
                if spec.msg_type not in store.types:
                    raise TopicError(f'topic {spec.name}: message type {spec.msg_type} unknown to rosbags')
                connection = writer.add_connection(spec.name, spec.msg_type, typestore=store,
                                                   offered_qos_profiles=[_qos(spec)])
            self._connections[spec.name] = connection
            self.counts[spec.name] = 0
        from clamp_io.cdr import string  # noqa: PLC0415  (the bytes rosbags' serializer gives a String)
        self.write_raw(RUN_CONFIG_TOPIC, 0, string(config_text))
        storage.flush_chunk()  # schemas, channels and the config are on disk before the first tick

    def write_raw(self, topic: str, stamp_ns: int, data: bytes | memoryview) -> None:
        """Write an already CDR-serialized message (e.g. from an rclpy raw subscription)."""
        if self._writer is None:
            raise BagFormatError(f'bag {self.path} is not open')
        try:
            connection = self._connections[topic]
        except KeyError:
            raise TopicError(f'topic {topic!r} is not recorded in bag {self.path}') from None
        # rosbags' Writer.write (0.11) without its per-message scan of the connection list (the connection is
        # ours; no per-message compression): the storage, then what metadata.yaml reports (count, time span)
        writer = self._writer
        stamp = max(0, int(stamp_ns))
        writer.storage.write(connection, stamp, data)
        writer.counts[connection.id] += 1
        if stamp < writer.min_timestamp:
            writer.min_timestamp = stamp
        if stamp > writer.max_timestamp:
            writer.max_timestamp = stamp
        self.counts[topic] += 1

    def write_raw_many(self, items: Iterable[tuple[int, str, bytes]]) -> None:
        """`write_raw` of each (stamp_ns, topic, data) in order, in one loop (a whole recording at once: the same
        bytes and counts as one call per message, ~2x faster)."""
        if self._writer is None:
            raise BagFormatError(f'bag {self.path} is not open')
        writer, connections, counts = self._writer, self._connections, self.counts
        stats = writer.counts
        lo, hi = writer.min_timestamp, writer.max_timestamp
        batch = []
        for stamp_ns, topic, data in items:
            connection = connections.get(topic)
            if connection is None:
                writer.storage.write_many(batch)          # what came before it is written, as by write_raw
                writer.min_timestamp, writer.max_timestamp = lo, hi
                raise TopicError(f'topic {topic!r} is not recorded in bag {self.path}')
            stamp = stamp_ns if stamp_ns > 0 else 0
            batch.append((connection, stamp, data))
            stats[connection.id] += 1
            if stamp < lo:
                lo = stamp
            if stamp > hi:
                hi = stamp
            counts[topic] += 1
        writer.storage.write_many(batch)
        writer.min_timestamp, writer.max_timestamp = lo, hi

    def write(self, topic: str, stamp_ns: int, msg: Any) -> None:
        """Write a rosbags message object (typestore().types[msg_type](...))."""
        connection = self._connections.get(topic)
        if connection is None:
            raise TopicError(f'topic {topic!r} is not recorded in bag {self.path}')
        self.write_raw(topic, stamp_ns, typestore().serialize_cdr(msg, connection.msgtype))

    def write_array(self, topic: str, stamp_ns: int, values: Sequence[float],
                    labels: Sequence[str]) -> None:
        """Write a Float64MultiArray with one dimension labelled 'f1,f2,...' (topic_table convention)."""
        types = typestore().types
        dim = types['std_msgs/msg/MultiArrayDimension'](label=','.join(labels), size=len(values),
                                                         stride=len(values))
        layout = types['std_msgs/msg/MultiArrayLayout'](dim=[dim], data_offset=0)
        msg = types['std_msgs/msg/Float64MultiArray'](layout=layout,
                                                      data=np.asarray(values, dtype=np.float64))
        self.write(topic, stamp_ns, msg)

    def flush(self) -> None:
        """Close the open chunk now (its messages then survive a SIGKILL of this process)."""
        if self._writer is not None:
            self._writer.storage.flush_chunk()

    def close(self) -> None:
        """Finalize: last chunk, summary, footer, metadata.yaml. Idempotent."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.set_custom_data(COMPLETE_KEY, 'true' if self.complete else 'false')
            writer.close()


# ------------------------------------------------------------------------ sequential MCAP scanning
@dataclass
class McapScan:
    """What a sequential scan of one MCAP file found."""

    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)     # id -> name, enc, data
    channels: dict[int, tuple[int, str, str, dict[str, str]]] = field(default_factory=dict)
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)          # channel, log_time, data
    chunks: int = 0
    complete: bool = False         # a footer was found
    valid_end: int = 0             # file offset after the last complete record
    file_size: int = 0


def _str(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from('<I', buf, pos)
    return buf[pos + 4:pos + 4 + n].decode('utf8'), pos + 4 + n


def _map(buf: bytes, pos: int) -> tuple[dict[str, str], int]:
    (n,) = struct.unpack_from('<I', buf, pos)
    end, pos, out = pos + 4 + n, pos + 4, {}
    while pos < end:
        key, pos = _str(buf, pos)
        out[key], pos = _str(buf, pos)
    return out, end


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        from backports import zstd  # noqa: PLC0415 (rosbags' dependency on Python < 3.14)
        return zstd.decompress(data)
    if compression == 'lz4':
        from lz4.frame import decompress  # noqa: PLC0415
        return decompress(data)
    raise BagFormatError(f'unknown MCAP chunk compression {compression!r}')


def _records(buf: bytes, start: int, end: int):
    """Yield (opcode, body_start, body_end) of complete records in buf[start:end]; stops at a partial one."""
    pos = start
    while pos + 9 <= end:
        op = buf[pos]
        (length,) = struct.unpack_from('<Q', buf, pos + 1)
        body = pos + 9
        if body + length > end:
            return
        yield op, body, body + length
        pos = body + length


def _scan_inner(scan: McapScan, buf: bytes, op: int, a: int, b: int) -> None:
    if op == 0x03:        # Schema
        (sid,) = struct.unpack_from('<H', buf, a)
        name, pos = _str(buf, a + 2)
        enc, pos = _str(buf, pos)
        (n,) = struct.unpack_from('<I', buf, pos)
        scan.schemas[sid] = (name, enc, buf[pos + 4:pos + 4 + n])
    elif op == 0x04:      # Channel
        cid, sid = struct.unpack_from('<HH', buf, a)
        topic, pos = _str(buf, a + 4)
        enc, pos = _str(buf, pos)
        meta, pos = _map(buf, pos)
        scan.channels[cid] = (sid, topic, enc, meta)
    elif op == 0x05:      # Message
        cid, _seq, log_time, _pub = struct.unpack_from('<HIQQ', buf, a)
        scan.messages.append((cid, log_time, bytes(buf[a + 22:b])))


def scan_mcap(path: str | Path) -> McapScan:
    """Scan an MCAP file record by record (no summary section needed), keeping complete chunks only."""
    path = Path(path)
    buf = path.read_bytes()
    scan = McapScan(file_size=len(buf))
    if buf[:8] != MCAP_MAGIC:
        raise BagFormatError(f'{path} is not an MCAP file (bad magic)')
    scan.valid_end = 8
    for op, a, b in _records(buf, 8, len(buf)):
        if op == 0x02:    # Footer
            scan.complete = True
            scan.valid_end = b
            break
        if op == 0x06:    # Chunk: start, end, uncompressed size, crc, compression, records
            _start, _end, size, crc = struct.unpack_from('<QQQI', buf, a)
            compression, pos = _str(buf, a + 28)
            (clen,) = struct.unpack_from('<Q', buf, pos)
            inner = _decompress(buf[pos + 8:pos + 8 + clen], compression, size)
            if len(inner) != size or (crc and zlib.crc32(inner) != crc):
                break     # damaged chunk: stop, everything before it is kept
            for iop, ia, ib in _records(inner, 0, len(inner)):
                _scan_inner(scan, inner, iop, ia, ib)
            scan.chunks += 1
        elif op == 0x0F:  # DataEnd: the summary follows
            scan.valid_end = b
            continue
        else:
            _scan_inner(scan, buf, op, a, b)
        scan.valid_end = b
    return scan


def _bag_files(bag: Path) -> list[Path]:
    if not bag.is_dir():
        raise BagFormatError(f'bag {bag} is not a directory')
    files = sorted(bag.glob('*.mcap'))
    if not files:
        raise BagFormatError(f'bag {bag} holds no .mcap file')
    return files


def _run_config_custom_data(scans: Iterable[McapScan]) -> dict[str, str]:
    for scan in scans:
        topics = {cid: ch[1] for cid, ch in scan.channels.items()}
        for cid, _t, data in scan.messages:
            if topics.get(cid) == RUN_CONFIG_TOPIC:
                text = typestore().deserialize_cdr(data, STRING).data
                try:
                    config = json.loads(text)
                except json.JSONDecodeError:
                    return {}
                return {'clamp.run_config': json.dumps(config.get('run', {}), sort_keys=True),
                        'clamp.machine': json.dumps(config.get('machine', {}), sort_keys=True)}
    return {}


def reindex(bag: str | Path) -> dict[str, Any]:
    """Rebuild a bag whose recorder died: keep every complete chunk, write index, footer, metadata.yaml.

    Returns {bag, messages, topics: {topic: count}, recovered_chunks, files}.
    """
    bag = Path(bag)
    files = _bag_files(bag)
    scans = [scan_mcap(f) for f in files]
    store = typestore()
    tmp_parent = bag.parent / f'.{bag.name}.reindex'
    if tmp_parent.exists():
        shutil.rmtree(tmp_parent)
    tmp_parent.mkdir()
    tmp_bag = tmp_parent / bag.name
    writer = _ClampWriter(tmp_bag, version=8, storage_plugin=StoragePlugin.MCAP)
    for key, value in _run_config_custom_data(scans).items():
        writer.set_custom_data(key, value)
    writer.set_custom_data(COMPLETE_KEY, 'false')     # the recorder died: the run did not reach its end here
    writer.open()
    counts: dict[str, int] = defaultdict(int)
    connections: dict[tuple[str, str], Any] = {}
    total = 0
    try:
        for scan in scans:
            local: dict[int, Any] = {}
            for cid, (sid, topic, _enc, meta) in scan.channels.items():
                name, _senc, data = scan.schemas.get(sid, ('', '', b''))
                key = (topic, name)
                if key not in connections:
                    if name not in store.types:
                        raise BagFormatError(f'{bag}: topic {topic} has unknown type {name!r}')
                    qos = parse_qos(meta.get('offered_qos_profiles', ''))
                    connections[key] = writer.add_connection(
                        topic, name, msgdef=data.decode('utf8') or None,
                        rihs01=store.hash_rihs01(name), typestore=store, offered_qos_profiles=qos)
                local[cid] = connections[key]
            for cid, log_time, data in scan.messages:
                conn = local.get(cid)
                if conn is None:
                    continue
                writer.write(conn, log_time, data)
                counts[conn.topic] += 1
                total += 1
        writer.close()
    except BaseException:
        if writer.storage is not None:
            writer.abort()
        shutil.rmtree(tmp_parent, ignore_errors=True)
        raise
    for old in files:
        old.unlink()
    (bag / 'metadata.yaml').unlink(missing_ok=True)
    new_files = []
    for item in tmp_bag.iterdir():
        target = bag / item.name
        item.replace(target)
        new_files.append(str(target))
    shutil.rmtree(tmp_parent, ignore_errors=True)
    return {'bag': str(bag), 'messages': total, 'topics': dict(counts),
            'recovered_chunks': sum(s.chunks for s in scans),
            'was_complete': all(s.complete for s in scans), 'files': sorted(new_files)}


# ----------------------------------------------------------------------------------------- reading
def _open_reader(bag: Path):
    from rosbags.highlevel import AnyReader  # noqa: PLC0415
    if not (bag / 'metadata.yaml').exists():
        if bag.is_dir() and any(bag.glob('*.mcap')):
            raise BagFormatError(f'bag {bag} has no metadata.yaml (recorder died?): run `clamp reindex {bag}`')
        raise BagFormatError(f'{bag} is not a bag directory (no metadata.yaml)')
    return AnyReader([bag], default_typestore=typestore())


def read_bag(path: str | Path, topics: Sequence[str] | None = None) -> dict[str, tuple[np.ndarray, list]]:
    """topic -> (stamps_ns int64 ndarray, list of deserialized messages), in bag order."""
    bag = Path(path)
    stamps: dict[str, list[int]] = defaultdict(list)
    msgs: dict[str, list] = defaultdict(list)
    try:
        with _open_reader(bag) as reader:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            for conn in reader.connections:
                if topics is None or conn.topic in topics:
                    stamps[conn.topic]
                    msgs[conn.topic]
            for conn, stamp, raw in reader.messages(connections=conns):
                stamps[conn.topic].append(stamp)
                msgs[conn.topic].append(reader.deserialize(raw, conn.msgtype))
    except BagFormatError:
        raise
    except Exception as exc:  # rosbags raises its own errors on damaged bags
        raise _damaged(bag, exc) from exc
    return {t: (np.asarray(stamps[t], dtype=np.int64), msgs[t]) for t in stamps}


def _damaged(bag: Path, exc: Exception) -> BagFormatError:
    """The error of a bag rosbags cannot read; a damaged MCAP file (no footer, bad magic) gets the hint to
    `clamp reindex` it."""
    hint = ''
    for mcap in sorted(bag.glob('*.mcap')):
        try:
            complete = scan_mcap(mcap).complete
        except (BagFormatError, OSError, struct.error, ValueError):
            complete = False
        if not complete:
            hint = '; ' + REINDEX_HINT.format(bag=bag)
            break
    return BagFormatError(f'cannot read bag {bag}: {exc}{hint}')


def bag_types(path: str | Path) -> dict[str, str]:
    """topic -> message type of a bag."""
    bag = Path(path)
    try:
        with _open_reader(bag) as reader:
            return {c.topic: c.msgtype for c in reader.connections}
    except BagFormatError:
        raise
    except Exception as exc:  # rosbags raises its own errors on damaged bags
        raise _damaged(bag, exc) from exc


def bag_complete(path: str | Path) -> bool | None:
    """The bag's `clamp.complete` flag (None: a bag written before the flag existed)."""
    import yaml  # noqa: PLC0415
    meta = Path(path) / 'metadata.yaml'
    try:
        info = (yaml.safe_load(meta.read_text()) or {}).get('rosbag2_bagfile_information', {})
    except (OSError, yaml.YAMLError) as exc:
        raise BagFormatError(f'cannot read {meta}: {exc}') from exc
    value = (info.get('custom_data') or {}).get(COMPLETE_KEY)
    return None if value is None else value == 'true'


def run_config(path: str | Path) -> dict[str, Any]:
    """The run's /run/config JSON ({run, machine}) stored in the bag."""
    data = read_bag(path, [RUN_CONFIG_TOPIC]).get(RUN_CONFIG_TOPIC)
    if not data or not data[1]:
        return {}
    return json.loads(data[1][0].data)


def _fields_of(topic: str) -> tuple[str, ...] | None:
    for spec in project_topics():
        if spec.name == topic:
            return spec.fields
    return None


def topic_table(path: str | Path, topics: Sequence[str] | None = None) -> dict[str, dict[str, Any]]:
    """topic -> {type, stamps_ns, ticks (list, None where unknown), columns: {field: ndarray}}."""
    types = bag_types(path)
    data = read_bag(path, topics)
    out: dict[str, dict[str, Any]] = {}
    for topic, (stamps, msgs) in data.items():
        msg_type = types[topic]
        fields = _fields_of(topic)
        rows = [flatten(msg_type, m, fields) for m in msgs]
        names: list[str] = []
        for row in rows:
            for name in row:
                if name not in names:
                    names.append(name)
        columns = {n: np.array([row.get(n, math.nan) for row in rows], dtype=float) for n in names}
        ticks = [tick_of(msg_type, m, fields) for m in msgs]
        is_event = msg_type == io_topics.SUPERVISOR_EVENTS.msg_type
        text = [m.data for m in msgs] if msg_type == STRING else [event_text(m) for m in msgs] if is_event else None
        out[topic] = {'type': msg_type, 'stamps_ns': stamps, 'ticks': ticks, 'columns': columns, 'text': text,
                      'events': [{k: getattr(m, k) for k in io_topics.EVENT_KEYS} for m in msgs] if is_event else None}
    return out


# a column whose name ends with a unit suffix is a physical quantity (a float even when its values are whole)
_UNIT_SUFFIXES = ('_m', '_mps', '_mps2', '_pa', '_n', '_v', '_s', '_kg', '/position', '/velocity', '/effort')


def _column_name(name: str) -> str:
    """A column name MATLAB and pandas take as an identifier: `crosshead/position` -> `crosshead__position`."""
    out = ''.join(c if c.isalnum() or c == '_' else '_' for c in name.replace('/', '__'))
    return out if out and not out[0].isdigit() else f'c_{out}'


def _is_integer_column(name: str, values: np.ndarray) -> bool:
    finite = values[np.isfinite(values)]
    return (not name.endswith(_UNIT_SUFFIXES) and finite.size == values.size
            and bool(np.all(finite == np.round(finite))))


def export_columns(entry: dict[str, Any]) -> dict[str, np.ndarray]:
    """The export columns of one topic: `t_s` (stamp in s), `stamp_ns` (int), then every field once, named
    as identifiers (a message field named like the stamp, e.g. a JointState header stamp, becomes
    `header_stamp_ns`); integer-valued counters and flags as int64."""
    stamps = entry['stamps_ns'].astype(np.int64)
    cols: dict[str, np.ndarray] = {'t_s': stamps / 1e9, 'stamp_ns': stamps}
    for name, values in entry['columns'].items():
        key = _column_name(name)
        if key in cols:
            key = f'header_{key}' if key == 'stamp_ns' else f'{key}_2'
        cols[key] = values.astype(np.int64) if _is_integer_column(name, values) else values
    return cols


def _csv_cell(value: Any) -> str:
    if isinstance(value, (np.integer, int)):
        return str(int(value))
    value = float(value)
    return repr(value) if math.isfinite(value) else ('nan' if math.isnan(value) else repr(value))


def export_csv(bag: str | Path, out_dir: str | Path) -> list[str]:
    """One CSV per topic (`plant__analog.csv` for /plant/analog), see `export_columns`; String topics as
    `t_s, stamp_ns, data`, the events as `t_s, stamp_ns, tick, source, event, detail` (detail: JSON). Writes into `out_dir` (the caller stages it: clamp_harness.outputs)."""
    table = topic_table(bag)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for topic, entry in sorted(table.items()):
        target = out / (topic.strip('/').replace('/', '__') + '.csv')
        with target.open('w', newline='') as handle:
            writer = csv.writer(handle)
            stamps = entry['stamps_ns'].tolist()
            if entry.get('events') is not None:           # the event message: its fields by name
                writer.writerow(['t_s', 'stamp_ns', *io_topics.EVENT_KEYS])
                writer.writerows((repr(s / 1e9), s, *(e[k] for k in io_topics.EVENT_KEYS))
                                 for s, e in zip(stamps, entry['events']))
            elif entry['text'] is not None:
                writer.writerow(['t_s', 'stamp_ns', 'data'])
                writer.writerows((repr(s / 1e9), s, text) for s, text in zip(stamps, entry['text']))
            else:
                cols = export_columns(entry)
                writer.writerow(list(cols))
                arrays = list(cols.values())
                for i in range(len(stamps)):
                    writer.writerow([_csv_cell(c[i]) for c in arrays])
        files.append(str(target))
    return files


def export_mat(bag: str | Path, out_file: str | Path) -> list[str]:
    """The bag as one MATLAB file: a struct per topic (`plant__analog.t_s`, `.crosshead_position_m`, ...,
    see `export_columns`), String topics as cell arrays of text. `load('run.mat')` in MATLAB,
    `scipy.io.loadmat` in Python."""
    from scipy.io import savemat  # noqa: PLC0415
    table = topic_table(bag)
    data: dict[str, Any] = {}
    for topic, entry in sorted(table.items()):
        name = _column_name(topic.strip('/'))
        if entry['text'] is not None:
            data[name] = {'t_s': entry['stamps_ns'] / 1e9, 'stamp_ns': entry['stamps_ns'],
                          'data': np.array(entry['text'], dtype=object)}
        else:
            data[name] = export_columns(entry)
    with Path(out_file).open('wb') as handle:
        savemat(handle, data, long_field_names=True, do_compression=True)
    return [str(out_file)]


# --------------------------------------------------------------------------------------- comparing
def _keyed(entry: dict[str, Any]) -> dict[tuple[int, int], int]:
    """(tick or stamp, occurrence) -> row index; ticks when every message has one, else stamps."""
    ticks = entry['ticks']
    keys = ticks if ticks and all(t is not None for t in ticks) else entry['stamps_ns'].tolist()
    seen: dict[int, int] = defaultdict(int)
    out = {}
    for row, key in enumerate(keys):
        out[(int(key), seen[key])] = row
        seen[key] += 1
    return out


def compare_bags(a: str | Path, b: str | Path,
                 ignore_topics: Sequence[str] = COMPARE_IGNORED_TOPICS) -> dict[str, Any]:
    """Compare two bags sample by sample, aligned by tick (or stamp where a topic has no tick).

    identical is True only if both bags hold the same topics, the same sample keys per topic and every
    value is exactly equal (NaN equals NaN). signals: {topic/field: {rms, max_abs, samples}} over the
    common samples; missing_samples: {topic: n} samples present in only one bag.
    """
    ta, tb = topic_table(a), topic_table(b)
    identical = True
    signals: dict[str, dict[str, float]] = {}
    missing: dict[str, int] = {}
    topics = sorted((set(ta) | set(tb)) - set(ignore_topics))
    for topic in topics:
        if topic not in ta or topic not in tb:
            identical = False
            missing[topic] = len((ta.get(topic) or tb.get(topic))['stamps_ns'])
            continue
        ea, eb = ta[topic], tb[topic]
        ka, kb = _keyed(ea), _keyed(eb)
        common = sorted(set(ka) & set(kb))
        only = len(set(ka) ^ set(kb))
        if only:
            identical = False
            missing[topic] = only
        ia = np.array([ka[k] for k in common], dtype=int)
        ib = np.array([kb[k] for k in common], dtype=int)
        if ea['text'] is not None:
            if [ea['text'][i] for i in ia] != [eb['text'][i] for i in ib]:
                identical = False
            continue
        for name in sorted(set(ea['columns']) | set(eb['columns'])):
            if name not in ea['columns'] or name not in eb['columns']:
                identical = False
                signals[f'{topic}/{name}'] = {'rms': math.nan, 'max_abs': math.nan, 'samples': 0}
                continue
            va, vb = ea['columns'][name][ia], eb['columns'][name][ib]
            both_nan = np.isnan(va) & np.isnan(vb)
            diff = np.where(both_nan, 0.0, va - vb)
            if not np.array_equal(va, vb, equal_nan=True):
                identical = False
            finite = diff[np.isfinite(diff)]
            rms = float(np.sqrt(np.mean(finite**2))) if finite.size else 0.0
            max_abs = float(np.max(np.abs(finite))) if finite.size else 0.0
            if finite.size != diff.size:
                max_abs = math.inf
            signals[f'{topic}/{name}'] = {'rms': rms, 'max_abs': max_abs, 'samples': int(diff.size)}
    return {'identical': identical, 'signals': signals, 'missing_samples': missing,
            'ignored_topics': sorted(set(ignore_topics)), 'bag_a': str(a), 'bag_b': str(b)}
