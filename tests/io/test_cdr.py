"""The hand-written CDR of clamp_io.cdr against rclpy's own (de)serialization of the standard types."""
import math

import pytest

from clamp_io import cdr
from clamp_io.errors import CdrError

from rclpy import serialization


@pytest.mark.parametrize('n', [0, 1, 2, 5, 20])
def test_float64_array_both_ways(n):
    from std_msgs.msg import Float64MultiArray
    values = [i * 0.37 - 1.0 for i in range(n)] + ([math.nan, math.inf] if n else [])
    back = serialization.deserialize_message(cdr.float64_array(values), Float64MultiArray)
    assert list(back.data)[:n] == values[:n] and list(back.layout.dim) == [] and back.layout.data_offset == 0
    assert [v for v in back.data[n:] if not math.isnan(v)] == [math.inf][:len(values) - n - 1]
    read = cdr.float64_values(serialization.serialize_message(Float64MultiArray(data=values)))
    assert read[:n] == values[:n] and len(read) == len(values)


@pytest.mark.parametrize('labels', [['a'], ['ab', 'cde'], ['', 'x' * 7, 'yyyy']])
def test_float64_values_reads_any_layout(labels):
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    msg = Float64MultiArray(data=[1.5, -2.0, 3.25])
    msg.layout.dim = [MultiArrayDimension(label=s, size=3, stride=3) for s in labels]
    msg.layout.data_offset = 7
    assert cdr.float64_values(serialization.serialize_message(msg)) == [1.5, -2.0, 3.25]


@pytest.mark.parametrize('fields,n', [(('seq', 'tick', 'valve_v'), 3), (('seq', 'tick', 'valve_v', 'x_m'), 2),
                                      (('q',), 1), (('abcdefg', 'h'), 2), (('a',), 2), (('a', 'b'), 0)])
def test_labelled_rows_are_what_rclpy_reads(fields, n):
    """A row written with its field names: rclpy reads the values and one dimension labelled with the names of
    the values sent (none for a row longer than the layout or an empty one), and our reader reads it back."""
    from std_msgs.msg import Float64MultiArray
    values = [0.25 * i - 3.0 for i in range(n)]
    raw = cdr.Float64ArrayEncoder(fields).encode(values)
    back = serialization.deserialize_message(raw, Float64MultiArray)
    assert list(back.data) == values
    if 0 < n <= len(fields):
        assert [(d.label, d.size, d.stride) for d in back.layout.dim] == [(','.join(fields[:n]), n, n)]
    else:
        assert list(back.layout.dim) == []
    assert back.layout.data_offset == 0
    assert cdr.float64_values(raw) == values
    assert cdr.Float64ArrayEncoder(fields).encode(values) == raw     # cached layout: the same bytes again


def test_float64_values_names_what_is_wrong():
    good = cdr.float64_array([1.0, 2.0])
    with pytest.raises(CdrError, match='shorter'):
        cdr.float64_values(good[:10])
    with pytest.raises(CdrError, match='2 values announced, 1 present'):
        cdr.float64_values(good[:-8])
    with pytest.raises(CdrError, match='encapsulation'):
        cdr.float64_values(b'\x00\x07' + good[2:])


def test_joint_state_encoder_matches_the_type():
    from sensor_msgs.msg import JointState
    enc = cdr.JointStateEncoder(['crosshead', 'lsp'])
    raw = enc.encode(3, 999_999_999, [1.0, 2.0], [3.0, -4.0], [5e6, 6e-3])
    msg = serialization.deserialize_message(raw, JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (3, 999_999_999, '')
    assert list(msg.name) == ['crosshead', 'lsp']
    assert (list(msg.position), list(msg.velocity), list(msg.effort)) == ([1.0, 2.0], [3.0, -4.0], [5e6, 6e-3])
    ref = JointState(name=['crosshead', 'lsp'], position=[1.0, 2.0], velocity=[3.0, -4.0], effort=[5e6, 6e-3])
    ref.header.stamp.sec, ref.header.stamp.nanosec = 3, 999_999_999
    assert len(raw) == len(serialization.serialize_message(ref))
    with pytest.raises(CdrError, match='2 joints'):
        enc.encode(0, 0, [1.0], [1.0], [1.0])


@pytest.mark.parametrize('names', [['q'], ['abc', 'de', 'fghij'], ['crosshead', 'lsp', 'x', 'yy']])
def test_joint_state_alignment_for_any_names(names):
    from sensor_msgs.msg import JointState
    n = len(names)
    values = [[float(i + j * n) for i in range(n)] for j in range(3)]
    msg = serialization.deserialize_message(cdr.JointStateEncoder(names).encode(1, 2, *values), JointState)
    assert list(msg.name) == names and [list(msg.position), list(msg.velocity), list(msg.effort)] == values


# ---- the clamp_interfaces row messages (clamp_io.topics, Topic.is_row) ----
def _row_topics():
    from clamp_io import topics
    return [t for t in topics.INTERFACE_TOPICS if t.is_row]


def _message(topic, row):
    """The rclpy message of a row, filled by field name (rclpy's own classes, not the codec)."""
    import importlib
    pkg, _, name = topic.msg_type.split('/')
    cls = getattr(importlib.import_module(f'{pkg}.msg'), name)
    n = len(topic.fields)
    msg = cls(**dict(zip(topic.fields, row[:n])))
    if topic.tail:
        setattr(msg, topic.tail, row[n:])
    k = row[topic.fields.index('tick')]
    if math.isfinite(k) and k >= 0:
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(k) * 1_000_000, 1_000_000_000)
    return msg


def _row(topic, tick, extra=0):
    vals = [tick if f == 'tick' else (0.25 * i - 3.0 if i % 3 else math.nan) for i, f in enumerate(topic.fields)]
    return [float(v) for v in vals] + [1e-4 * j for j in range(extra)]


@pytest.mark.parametrize('topic', _row_topics(), ids=lambda t: t.name)
@pytest.mark.parametrize('tick', [0.0, 1.0, 1234.0, 2.0 ** 40])
def test_row_codec_both_ways_with_rclpy(topic, tick):
    codec = cdr.row_codec(topic)
    for extra in ((0, 1, 7) if topic.tail else (0,)):
        row = _row(topic, tick, extra)
        back = serialization.deserialize_message(codec.encode(row), type(_message(topic, row)))
        got = [getattr(back, f) for f in topic.fields] + (list(getattr(back, topic.tail)) if topic.tail else [])
        assert len(got) == len(row)
        assert all(a == b or (math.isnan(a) and math.isnan(b)) for a, b in zip(got, row)), (got, row)
        assert back.header.stamp.sec * 10**9 + back.header.stamp.nanosec == int(tick) * 1_000_000
        assert back.header.frame_id == ''
        decoded = codec.decode(serialization.serialize_message(_message(topic, row)))
        assert [str(v) for v in decoded] == [str(v) for v in row]


def test_row_codec_reads_a_frame_id_and_names_what_is_wrong():
    from clamp_io import topics
    codec = cdr.row_codec(topics.IO_VALVE)
    msg = _message(topics.IO_VALVE, [3.0, 3.0, -1.5, 1.0])
    msg.header.frame_id = 'rack_frame'
    assert codec.decode(serialization.serialize_message(msg)) == [3.0, 3.0, -1.5, 1.0]
    good = codec.encode([3.0, 3.0, -1.5, 1.0])
    with pytest.raises(CdrError, match='/io/valve: 30 bytes is shorter'):
        codec.decode(good[:30])
    with pytest.raises(CdrError, match='encapsulation'):
        codec.decode(b'\x00\x07' + good[2:])
    with pytest.raises(CdrError, match='a row of 5 values, the message has 4 fields'):
        codec.encode([3.0, 3.0, -1.5, 1.0, 0.0])
    # a row of the first fields only (an imported measurement's command): NaN in the fields it lacks
    cmd = cdr.row_codec(topics.CONTROLLER_COMMAND)
    back = cmd.decode(cmd.encode([4.0, 4.0, 0.5, 0.0]))
    assert back[:4] == [4.0, 4.0, 0.5, 0.0] and all(math.isnan(v) for v in back[4:])


def test_a_non_finite_tick_is_sent_with_a_zero_stamp():
    from clamp_io import topics
    codec = cdr.row_codec(topics.IO_VALVE)
    for tick in (math.nan, math.inf, -1.0):
        raw = codec.encode([0.0, tick, 1.0, 0.0])
        assert raw[4:12] == b'\x00' * 8
        assert str(codec.decode(raw)[1]) == str(tick)
