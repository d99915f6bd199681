"""The project's topic table."""
import pytest

from clamp_io import topics
from clamp_io.errors import TopicError


def test_table_consistent():
    names = [t.name for t in topics.TOPICS]
    assert len(names) == len(set(names))
    for t in topics.TOPICS:
        assert t.name.startswith('/') and t.qos in topics.QOS_PROFILES and t.publisher
        assert t.msg_type.count('/msg/') == 1
        assert len(set(t.fields)) == len(t.fields)
        if t.msg_type == topics.FLOAT64_MULTI_ARRAY:
            assert 'tick' in t.fields
    for fields in (topics.MEASUREMENT_FIELDS, topics.VALVE_FIELDS, topics.COMMAND_FIELDS, topics.REFERENCE_FIELDS):
        assert fields[:2] == ('seq', 'tick')    # telegram layout: pack/unpack
    assert topics.topic('/io/measurement').fields == topics.MEASUREMENT_FIELDS
    assert topics.field_index(topics.ANALOG_FIELDS, 'p_b_pa') == 3
    assert topics.phase_name(topics.phase_code('hold')) == 'hold'
    assert topics.SUPERVISOR_EVENTS.latched and not topics.IO_VALVE.latched


def test_unknown_names_suggest():
    with pytest.raises(TopicError, match="did you mean '/io/measurement'"):
        topics.topic('/io/measurements')
    with pytest.raises(TopicError, match="'valve'"):
        topics.field_index(topics.VALVE_FIELDS, 'valve')
    with pytest.raises(TopicError, match='phase_code'):
        topics.phase_name(99)
    with pytest.raises(TopicError, match='QoS'):
        topics.qos_profile('fast')


def test_qos_profiles_build_with_rclpy():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    loop = topics.qos_profile('loop')
    assert loop.reliability == ReliabilityPolicy.RELIABLE and loop.depth == 100
    assert loop.history == HistoryPolicy.KEEP_LAST and loop.durability == DurabilityPolicy.VOLATILE
    assert topics.qos_profile('events').durability == DurabilityPolicy.TRANSIENT_LOCAL


def test_core_modules_do_not_import_rclpy():
    import subprocess
    import sys
    code = ('import sys, clamp_io.converters, clamp_io.telegram, clamp_io.rack, clamp_io.topics, '
            'clamp_io.params, clamp_io.paramtable; assert "rclpy" not in sys.modules')
    subprocess.run([sys.executable, '-c', code], check=True)
