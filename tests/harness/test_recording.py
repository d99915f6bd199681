"""The in-process recording (clamp_harness.loop.Recording): rows and flat float columns read back as rows."""
import math

import pytest

from clamp_harness.loop import Recording


def test_columns_read_back_as_rows_in_order_after_what_is_there_and_only_once():
    rec = Recording()
    rec.add('/io/valve', 0, [0.0, 0.0, 1.5, 0.0])
    col = rec.column('/io/valve', 4)
    col.stamps.append(1_000_000)
    col.values.extend([1.0, 1.0, -2.0, 1.0])
    col.stamps.append(2_000_000)
    col.values.extend([2.0, 2.0, math.nan, 0.0])
    rows = rec.rows['/io/valve']
    assert [s for s, _ in rows] == [0, 1_000_000, 2_000_000]
    assert rows[1][1] == [1.0, 1.0, -2.0, 1.0] and math.isnan(rows[2][1][2])
    assert len(rec.rows['/io/valve']) == 3                   # read twice: nothing doubled
    rec.add('/io/valve', 3_000_000, [3.0, 3.0, 0.0, 0.0])    # rows and columns may alternate
    col.stamps.append(4_000_000)
    col.values.extend([4.0, 4.0, 0.5, 0.0])
    assert [s for s, _ in rec.rows['/io/valve']] == [0, 1_000_000, 2_000_000, 3_000_000, 4_000_000]
    assert rec.counts() == {'/io/valve': 5}


def test_joint_state_column_gives_the_position_velocity_effort_triple():
    rec = Recording()
    col = rec.column('/plant/state', 6, joint_state=True)
    col.stamps.append(5)
    col.values.extend((1.6, 0.9, -0.5, -0.2, 1e4, 0.0))
    assert rec.rows['/plant/state'] == [(5, ([1.6, 0.9], [-0.5, -0.2], [1e4, 0.0]))]


def test_a_topic_keeps_its_width_and_unrecorded_topics_read_empty():
    rec = Recording()
    assert rec.column('/clock', 1) is rec.column('/clock', 1)
    with pytest.raises(ValueError, match='/clock is recorded with 1 values'):
        rec.column('/clock', 2)
    assert rec.rows['/nothing'] == []


def test_a_message_of_another_width_is_named_when_the_recording_is_read():
    rec = Recording()
    col = rec.column('/plant/forces', 4)
    col.stamps.append(0)
    col.values.extend([0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match='/plant/forces holds 3 values for 1 messages of 4'):
        rec.rows
