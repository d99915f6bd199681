"""Why a real-time run tripped (clamp_harness.rt_cause): host stall, node overrun, lost message, told apart from
the nodes' timing rows and the host's steal counter alone (no lockstep)."""
from clamp_harness.rt_cause import HOST_GAP_S, classify, classify_run, parse_steal, steal_in
from clamp_harness.timing import NODE_NAMES, TimingRow

RACK = NODE_NAMES.index('io_rack')
PLANT = NODE_NAMES.index('plant')
CONTROLLER = NODE_NAMES.index('controller')


def rows(rack_late_s=1e-4, rack_missed=0, plant_step_s=2e-4, controller_step_s=1e-4, upto=1200):
    """Timing rows every 50 ticks up to `upto`: the rack's (lateness per tick), the plant's and the controller's."""
    out = []
    for tick in range(49, upto, 50):
        out.append(TimingRow(RACK, tick, 1e-4, rack_late_s, 50, 0, rack_missed, (rack_late_s,) * 50))
        out.append(TimingRow(PLANT, tick, plant_step_s, 0.0, 50, int(plant_step_s > 5e-4), 0))
        out.append(TimingRow(CONTROLLER, tick, controller_step_s, 0.0, 50, 0, 0))
    return out


def test_on_time_rack_and_short_steps_make_it_a_lost_message_on_the_watched_link():
    c = classify(1152, 'controller', 'watchdog_trip', rows())
    assert c.cause == 'lost_message'
    assert '/io/measurement' in c.detail
    assert classify(1152, 'io_rack', 'watchdog_trip', rows()).detail.count('/controller/command') == 1


def test_a_node_step_longer_than_the_period_is_its_overrun_and_names_it():
    c = classify(1152, 'io_rack', 'analog_watchdog_trip', rows(plant_step_s=3e-3))
    assert c.cause == 'node_overrun'
    assert c.detail.startswith('plant step 3.00 ms')


def test_the_rack_held_off_without_host_steal_or_an_overrun_is_cpu_contention():
    assert classify(1152, 'controller', 'watchdog_trip', rows(rack_late_s=HOST_GAP_S + 1e-3)).cause == 'cpu_contention'
    assert classify(1152, 'controller', 'watchdog_trip', rows(rack_missed=3)).cause == 'cpu_contention'


def test_host_steal_around_the_trip_is_a_host_stall_even_with_the_rack_on_time():
    # steal sampled every 10 ms since the epoch; 20 ms stolen between 1.14 s and 1.16 s
    samples = [(t * 10_000_000, (0 if t * 10 < 1150 else 20_000_000)) for t in range(200)]
    assert steal_in(samples, 1_140_000_000, 1_160_000_000) == 0.02
    assert classify(1152, 'controller', 'watchdog_trip', rows(), samples).cause == 'host_stall'
    assert classify(1152, 'controller', 'watchdog_trip', rows(rack_missed=3, plant_step_s=3e-3),
                    samples).cause == 'host_stall'                # the host first: it explains the rest
    # the same steal long before the trip's window does not count
    early = [(t * 10_000_000, (0 if t * 10 < 300 else 20_000_000)) for t in range(200)]
    assert classify(1152, 'controller', 'watchdog_trip', rows(), early).cause == 'lost_message'


def test_rows_outside_the_window_before_the_trip_do_not_count():
    overrun_long_before = [TimingRow(PLANT, 449, 9e-3, 0.0, 50, 1, 0)]       # steps 400-449
    assert classify(1152, 'controller', 'watchdog_trip', rows() + overrun_long_before).cause == 'lost_message'
    assert classify(440, 'controller', 'watchdog_trip', rows() + overrun_long_before).cause == 'node_overrun'


def test_the_first_watchdog_trip_of_a_run_is_classified_and_none_without_one():
    faults = [{'tick': 40, 'source': 'controller', 'event': 'measurement_lost'},
              {'tick': 1164, 'source': 'io_rack', 'event': 'analog_watchdog_trip'},
              {'tick': 1152, 'source': 'controller', 'event': 'watchdog_trip'}]
    out = classify_run(faults, rows())
    assert (out['tick'], out['source'], out['cause']) == (1152, 'controller', 'lost_message')
    assert classify_run(faults[:1], rows()) is None


def test_steal_is_read_from_the_eighth_value_of_the_cpu_line():
    text = 'cpu  1 2 3 4 5 6 7 8 0 0\ncpu0 661932 18625 61238 253506 387 0 3922 2010 0 0\ncpu1 7 1 1 1 1 0 1 5 0 0\n'
    assert parse_steal(text, 0) == 2010 * 10_000_000
    assert parse_steal(text, 1) == 5 * 10_000_000
    assert parse_steal(text, 2) is None


def test_a_step_long_in_wall_time_but_short_in_cpu_time_was_held_off_not_an_overrun():
    held = [TimingRow(CONTROLLER, 1149, 2.4e-3, 0.0, 50, 1, 0, (), 0, 0.15e-3)]    # 2.4 ms wall, 0.15 ms CPU
    c = classify(1152, 'controller', 'watchdog_trip', rows() + held)
    assert c.cause == 'cpu_contention'
    own = [TimingRow(CONTROLLER, 1149, 2.4e-3, 0.0, 50, 1, 0, (), 0, 2.2e-3)]      # its own work: 2.2 ms CPU
    assert classify(1152, 'controller', 'watchdog_trip', rows() + own).detail.startswith('controller step 2.20 ms')


def test_without_a_rack_row_for_the_ticks_the_cause_does_not_claim_the_rack_was_on_time():
    only_nodes = [r for r in rows() if r.node_code != RACK]
    c = classify(452, 'io_rack', 'analog_watchdog_trip', only_nodes)
    assert c.cause == 'lost_message' and 'no rack timing row covers these ticks' in c.detail
    assert 'rack on time' not in c.detail
