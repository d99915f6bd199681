"""The bag's fast write path gives the bytes of the rosbags path it replaces: clamp_io.cdr's serialization
equals rosbags' serializer for each message kind the in-process bag writes, and the packed MCAP records of
bags._ChunkedMcapWriter (Message records, one at a time and in a batch; chunk, message index and chunk index
records) and the schemas from bags.SCHEMA_TABLE equal rosbags' McapWriter with the Jazzy type store (a whole
bag, byte for byte)."""
import json

import numpy as np
import pytest
from rosbags.rosbag2.storage_mcap import McapWriter

from clamp_harness import bags
from clamp_harness.bags import BagRecorder, typestore
from clamp_harness.topic_table import CLOCK, FLOAT64_ARRAY, JOINT_STATE, STRING, project_topics
from clamp_io import cdr


def _rosbags_bytes(msgtype, **kw):
    return bytes(typestore().serialize_cdr(typestore().types[msgtype](**kw), msgtype))


def test_direct_cdr_equals_the_rosbags_serializer():
    t = typestore().types
    layout = t['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0)
    for values in ([1.5], [0.1, -2.0, 3e300, 7.0, 1e-310]):     # (an empty one: graph_result uses rosbags)
        assert cdr.float64_array(values) == _rosbags_bytes(FLOAT64_ARRAY, layout=layout,
                                                           data=np.asarray(values, dtype=np.float64))
    stamp = t['builtin_interfaces/msg/Time'](sec=12, nanosec=345000000)
    assert cdr.clock(12, 345000000) == _rosbags_bytes(CLOCK, clock=stamp)
    for text in ('', 'abc', '{"k": "\u00e9 v"}'):
        assert cdr.string(text) == _rosbags_bytes(STRING, data=text)
    names = ['q', 'v_longer_name', 'x']
    header = t['std_msgs/msg/Header'](stamp=stamp, frame_id='')
    p, v, e = [1.0, 2.0, 3.0], [-0.5, 0.0, 0.25], [1e6, 2e6, -3e6]
    assert cdr.JointStateEncoder(names).encode(12, 345000000, p, v, e) == _rosbags_bytes(
        JOINT_STATE, header=header, name=names, position=np.asarray(p), velocity=np.asarray(v),
        effort=np.asarray(e))


def test_row_codec_equals_the_rosbags_serializer_of_each_interface_message():
    """Each clamp_interfaces row message (typestore registered from the .msg text): clamp_io.cdr.RowCodec's bytes
    are rosbags' serialization of the message filled by field name (tails of 0, 1 and 3 values)."""
    from clamp_io import topics
    t = typestore().types
    for topic in topics.INTERFACE_TOPICS:
        if not topic.is_row:
            continue
        for extra in ((0, 1, 3) if topic.tail else (0,)):
            n = len(topic.fields)
            row = [float(i) * 1.5 - 2.0 for i in range(n)] + [0.001 * j for j in range(extra)]
            row[topic.fields.index('tick')] = 1234.0
            kw = dict(zip(topic.fields, row[:n]))
            if topic.tail:
                kw[topic.tail] = np.asarray(row[n:], dtype=np.float64)
            header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=1, nanosec=234000000),
                                              frame_id='')
            assert cdr.row_codec(topic).encode(row) == _rosbags_bytes(topic.msg_type, header=header, **kw), \
                (topic.name, extra)


class _RosbagsPathWriter(bags._ChunkedMcapWriter):
    """The chunking of _ChunkedMcapWriter with rosbags' own McapWriter.write for each message."""

    def write(self, connection, timestamp, data):
        pending = self.chunk
        if pending.msgs and abs(timestamp - pending.message_start_time) >= self.chunk_span_ns:
            self.close_chunk()
        McapWriter.write(self, connection, timestamp, data)
        if self.chunk.msgs and self.chunk.bio.tell() >= self.chunk_bytes:
            self.close_chunk()

    def close_chunk(self):
        McapWriter.close_chunk(self)
        self.bio.flush()


def _write_bag(path, reference: bool, monkeypatch):
    if reference:
        monkeypatch.setitem(bags._ClampWriter.STORAGE_PLUGINS, next(iter(bags._ClampWriter.STORAGE_PLUGINS)),
                            _RosbagsPathWriter)
        monkeypatch.setattr(bags, '_schemas', lambda: {})          # the schemas from the type store
    from clamp_io import topics as io_topics
    written = [t for t in project_topics() if io_topics.topic(t.name).is_row and not io_topics.topic(t.name).tail][:3]
    codecs = {spec.name: cdr.row_codec(io_topics.topic(spec.name)) for spec in written}
    rng = np.random.default_rng(7)
    batch = []
    with BagRecorder(path, topics=project_topics(), chunk_bytes=4096) as rec:   # every message type's schema
        for k in range(600):
            for spec in written:
                row = rng.normal(size=len(spec.fields)).tolist()
                row[spec.fields.index('tick')] = float(k)
                data = codecs[spec.name].encode(row)
                if reference:
                    rec._writer.write(rec._connections[spec.name], k * 1_000_000, data)
                    rec.counts[spec.name] += 1
                elif k < 300:
                    rec.write_raw(spec.name, k * 1_000_000, data)
                else:
                    batch.append((k * 1_000_000, spec.name, data))
        rec.write_raw_many(batch)
    monkeypatch.undo()
    return path


def test_schema_table_is_the_type_stores():
    """bags.SCHEMA_TABLE (what a bag is written with, instead of loading the type store) is what the installed
    rosbags' Jazzy store gives; regenerate it with bags.schema_table_of(bags.typestore()) after a rosbags update."""
    table = json.loads(bags.SCHEMA_TABLE.read_text())
    assert table == bags.schema_table_of(typestore())
    recorded = {t.msg_type for t in bags.with_run_config(project_topics())}
    assert {CLOCK, JOINT_STATE, STRING} <= recorded and any(m.startswith('clamp_interfaces/') for m in recorded)
    assert set(table['types']) == recorded
    assert bags._schemas() == table['types']


def test_fast_mcap_records_equal_the_rosbags_writer(tmp_path, monkeypatch):
    fast = _write_bag(tmp_path / 'a' / 'bag', False, monkeypatch)
    ref = _write_bag(tmp_path / 'b' / 'bag', True, monkeypatch)
    assert (fast / 'bag.mcap').read_bytes() == (ref / 'bag.mcap').read_bytes()
    assert (fast / 'metadata.yaml').read_text() == (ref / 'metadata.yaml').read_text()
    stamps, _ = bags.read_bag(fast)['/plant/analog']
    assert len(stamps) == 600


@pytest.mark.parametrize('topic', ['/nope'])
def test_unknown_topic_still_named(tmp_path, topic):
    with BagRecorder(tmp_path / 'bag', topics=[t for t in project_topics() if t.name == '/plant/analog']) as rec:
        with pytest.raises(bags.TopicError, match='/nope'):
            rec.write_raw(topic, 0, cdr.float64_array([1.0]))
