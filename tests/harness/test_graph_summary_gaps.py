"""The run summary of a graph's bag reads its per-tick topics by tick, not by position: a real-time bag may miss
messages (the recorder lost them, a node skipped a tick), and taken in order the rows after a gap belong to later
ticks. Seen: 39 /plant/forces messages lost at tick 985 put the die-kiss contact 39 ms late, and the crosshead's
clamping speed after the contact counted as a die-kiss violation."""
from clamp_harness.graph_result import bag_from_recording, recording_from_bag, summary_from_bag, tick_aligned
from clamp_harness.loop import simulate
from clamp_io import topics


def test_tick_aligned_places_rows_at_their_tick_and_holds_over_gaps():
    rows = [(0, [0.0, 10.0]), (1, [1.0, 11.0]), (4, [4.0, 14.0]), (3, [3.0, 13.0])]   # 2 missing, 3/4 swapped
    out, filled = tick_aligned(rows, lambda _, p: int(p[0]))
    assert [p[1] for _, p in out] == [10.0, 11.0, 11.0, 13.0, 14.0] and filled == 1


def test_a_bag_with_lost_force_and_state_messages_has_the_summary_of_the_complete_one(tmp_path):
    full = tmp_path / 'full'
    simulate('closing', bag=full)
    rec = recording_from_bag(full)
    lost = {topics.PLANT_FORCES.name: range(900, 940), topics.PLANT_STATE.name: range(1500, 1510)}
    gapped = type(rec)()
    for topic, rows in rec.rows.items():
        for i, (stamp, payload) in enumerate(rows):
            if i not in lost.get(topic, ()):
                gapped.add(topic, stamp, payload)
    bag_from_recording(gapped, tmp_path / 'gapped')
    values = {}
    a = summary_from_bag(full, 'closing', values)
    b = summary_from_bag(tmp_path / 'gapped', 'closing', values)
    assert a['limit_violations'] == [] and b['limit_violations'] == []
    for key in ('speed_at_die_kiss_mps', 'speed_at_mold_protection_mps', 'duration_s', 'lock_position_m'):
        assert abs(a[key] - b[key]) <= 1e-3 * abs(a[key]), (key, a[key], b[key])
