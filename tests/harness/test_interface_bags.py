"""Each clamp_interfaces message written to a bag and read back: the bag stores the definition (the .msg text of
clamp_io.messages), a reader that knows nothing of the project (rosbags' AnyReader with only the bag) gets every
field by name with the value written, and the harness's reader (bags.topic_table) names the same columns."""
import math
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader

from clamp_harness import bags
from clamp_harness.bags import BagRecorder
from clamp_harness.graph_result import _event_message
from clamp_harness.topic_table import project_topics
from clamp_io import cdr, messages, topics


def _rows(topic, k):
    n = len(topic.fields)
    row = [(-1) ** i * (i + 0.125) * (k + 1) if i % 4 != 3 else math.nan for i in range(n)]
    row[topic.fields.index('tick')] = float(k)
    if topic.tail:
        row += [1e-5 * (j + k) for j in range(k % 3)]
    return row


def test_each_message_written_then_read_with_every_field_named(tmp_path):
    bag = tmp_path / 'bag'
    specs = [s for s in project_topics() if topics.topic(s.name) in topics.INTERFACE_TOPICS]
    assert {s.msg_type for s in specs} == set(messages.definitions())
    written = {}
    with BagRecorder(bag, topics=specs) as rec:
        store = bags.typestore()
        for k in range(5):
            for spec in specs:
                topic = topics.topic(spec.name)
                if topic.is_row:
                    row = _rows(topic, k)
                    rec.write_raw(spec.name, k * 1_000_000, cdr.row_codec(topic).encode(row))
                else:
                    row = {'tick': k, 'source': 'io_rack', 'event': f'event_{k}', 'detail': {'count': k, 'x': 0.5}}
                    rec.write_raw(spec.name, k * 1_000_000, bytes(store.serialize_cdr(
                        _event_message(store, spec.msg_type, row), spec.msg_type)))
                written.setdefault(spec.name, []).append(row)
    with AnyReader([bag]) as reader:          # no project typestore: the definitions come from the bag
        stored = {c.topic: c.msgdef.data for c in reader.connections}
        got = {}
        for conn, _stamp, raw in reader.messages():
            got.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    for spec in specs:
        topic = topics.topic(spec.name)
        assert messages.definition(topic).strip().splitlines()[-1] in stored[spec.name], spec.name
        assert len(got[spec.name]) == 5, spec.name
        for msg, row in zip(got[spec.name], written[spec.name]):
            if topic.is_row:
                values = [getattr(msg, f) for f in topic.fields]
                if topic.tail:
                    values += list(getattr(msg, topic.tail))
                assert [str(v) for v in values] == [str(float(v)) for v in row], spec.name
                tick = int(row[topic.fields.index('tick')])
            else:
                assert (msg.tick, msg.source, msg.event) == (row['tick'], row['source'], row['event'])
                assert msg.detail == '{"count": %d, "x": 0.5}' % row['tick']
                tick = row['tick']
            assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == tick * 1_000_000, spec.name
    table = bags.topic_table(bag)
    for spec in specs:
        topic = topics.topic(spec.name)
        if topic.is_row:
            assert list(table[spec.name]['columns'])[:len(topic.fields)] == list(topic.fields), spec.name
            col = table[spec.name]['columns'][topic.fields[1]]
            assert np.array_equal(col, [r[1] for r in written[spec.name]], equal_nan=True)
    assert table[topics.SUPERVISOR_EVENTS.name]['ticks'] == [0, 1, 2, 3, 4]
    # CSV export: a row topic's columns are its fields, the events' are their fields
    files = {Path(f).name: Path(f) for f in bags.export_csv(bag, tmp_path / 'csv')}
    assert files['io__valve.csv'].read_text().splitlines()[0] == 't_s,stamp_ns,' + ','.join(topics.VALVE_FIELDS)
    events = files['supervisor__events.csv'].read_text().splitlines()
    assert events[0] == 't_s,stamp_ns,tick,source,event,detail'
    assert events[3].startswith('0.002,2000000,2,io_rack,event_2,')
