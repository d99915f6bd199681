"""IoRack: tick delays exactly as the schedule (DESIGN.md step 1), command safety, watchdog, faults."""
import math

import numpy as np
import pytest

from clamp_io import topics
from clamp_io.errors import NonFiniteValueError, RackConfigError
from clamp_io.rack import IoRack, RackConfig, analog_vector, make_command

POS = topics.MEASUREMENT_FIELDS.index('crosshead_position_m') - 2
PA = topics.MEASUREMENT_FIELDS.index('p_a_pa') - 2
PB = topics.MEASUREMENT_FIELDS.index('p_b_pa') - 2
F = topics.MEASUREMENT_FIELDS.index('cylinder_force_n') - 2
LSB_Q = 2.0 / 4096


class ClosedLoop:
    """Drives the rack exactly by the schedule: Y_{k-1} -> M_k, U_{k-1} -> V_k."""

    def __init__(self, rack, plant_position, controller):
        self.rack, self.plant_position, self.controller = rack, plant_position, controller

    def run(self, n):
        outs, last_cmd = [], None
        for k in range(n):
            y_prev = analog_vector(self.plant_position(k - 1), 10e5, 20e5)   # Y_{k-1} = y(t_k)
            out = self.rack.step(k, y_prev, last_cmd)
            outs.append(out)
            last_cmd = self.controller(k)                                   # U_k, used at tick k+1
        return outs


def test_position_step_delay_exact_in_ticks():
    k_step = 10
    # the plant's output Y_j jumps at j = k_step
    loop = ClosedLoop(IoRack(), lambda j: 1.5 if j >= k_step else 0.5, lambda k: None)
    outs = loop.run(20)
    pos = [o.measurement.values[POS] for o in outs]
    assert all(o.measurement.seq == o.measurement.tick == k for k, o in enumerate(outs))
    first = next(k for k, p in enumerate(pos) if p > 1.0)
    assert first == k_step + 1          # Y_k (= y(t_{k+1})) shows up in M_{k+1}
    assert pos[first] == pytest.approx(1.5, abs=LSB_Q / 2)


def test_command_delay_exact_in_ticks():
    k_cmd = 7   # the controller's command U_k changes at k = k_cmd
    loop = ClosedLoop(IoRack(), lambda j: 1.0, lambda k: make_command(k, k, 4.0 if k >= k_cmd else 0.0, 0))
    outs = loop.run(15)
    valve = [o.valve_v for o in outs]
    first = next(k for k, v in enumerate(valve) if v != 0.0)
    assert first == k_cmd + 1           # U_k reaches the valve as V_{k+1}
    assert valve[first] == pytest.approx(4.0, abs=20 / 4096 / 2)
    assert outs[first].valve_telegram.tick == first and outs[first].valve_telegram.values[0] == valve[first]


def test_round_trip_controller_sees_its_effect_two_ticks_later():
    # the "1 ms + 1 ms" of section 2.6: U_k -> V_{k+1}; a plant reacting instantly puts it into
    # Y_{k+1} = y(t_{k+2}); that is in M_{k+2}, which the controller uses at tick k+3.
    rack = IoRack()
    valve_seen = {}
    last_cmd, y = None, 0.2
    for k in range(12):
        out = rack.step(k, analog_vector(y, 0.0, 0.0), last_cmd)
        valve_seen[k] = out
        y = 1.0 if out.valve_v > 0 else 0.2                # plant: Y_k from V_k
        last_cmd = make_command(k, k, 5.0 if k >= 3 else 0.0, 0)
    first_m = next(k for k, o in valve_seen.items() if o.measurement.values[POS] > 0.5)
    assert first_m == 3 + 2


def test_pressure_channels_and_force_fallback():
    rack = IoRack()
    m = rack.step(0, analog_vector(0.8, 120e5, 35.3e5, 123456.0), None).measurement
    assert m.values[PA] == pytest.approx(120e5, abs=250e5 / 4096 / 2)
    assert m.values[PB] == pytest.approx(35.3e5, abs=250e5 / 4096 / 2)
    assert math.isnan(m.values[F])
    m = rack.step(1, analog_vector(0.8, cylinder_force_n=-123456.0), None).measurement
    assert math.isnan(m.values[PA]) and math.isnan(m.values[PB])
    assert m.values[F] == pytest.approx(-123456.0, abs=4e6 / 4096 / 2)
    m = rack.step(2, analog_vector(2.5, 300e5, -1e5), None).measurement   # saturation
    assert m.values[POS] == pytest.approx(2.0 - LSB_Q) and m.values[PB] == 0.0
    with pytest.raises(NonFiniteValueError, match='crosshead_position_m'):
        rack.step(3, analog_vector(float('nan'), 0.0, 0.0), None)
    with pytest.raises(NonFiniteValueError, match='p_b_pa'):
        rack.step(4, analog_vector(1.0, 0.0, float('nan')), None)


@pytest.mark.parametrize('policy, expected_after_reject', [('hold', 3.0), ('safe', 0.0)])
def test_nonfinite_and_out_of_range_commands_rejected(policy, expected_after_reject):
    rack = IoRack(RackConfig(nan_policy=policy, watchdog_periods=100))
    a = analog_vector(1.0, 0.0, 0.0)
    assert rack.step(0, a, make_command(0, 0, 3.0, 1)).valve_v == pytest.approx(3.0, abs=0.003)
    for k, bad in [(1, math.nan), (2, math.inf), (3, -math.inf)]:
        out = rack.step(k, a, make_command(k, k, bad, 0))
        assert out.valve_v == pytest.approx(expected_after_reject, abs=0.003)
        assert 'command_rejected_nonfinite' in out.events
    out = rack.step(4, a, make_command(4, 4, 10.5, 0))
    assert out.valve_v == pytest.approx(expected_after_reject, abs=0.003)
    rack.step(5, a, make_command(5, 5, 1.0, math.nan))
    rack.step(6, a, make_command(6, 6, 1.0, 0.5))                # differential must be 0/1
    out = rack.step(7, a, make_command(7, 7, -10.0, 0))          # exactly full scale is valid
    assert out.valve_v == -10.0 and not out.differential_on
    c = rack.counters
    assert c['commands_rejected_nonfinite'] == 4 and c['commands_rejected_range'] == 2
    assert c['commands_received'] == 8 and c['watchdog_trips'] == 0


@pytest.mark.parametrize('n', [1, 5, 12])
def test_watchdog_trips_after_n_periods_latches_and_resets(n):
    rack = IoRack(RackConfig(watchdog_periods=n))
    a = analog_vector(1.0, 0.0, 0.0)
    for k in range(10):
        assert not rack.step(k, a, make_command(k, k, 2.0, 1)).faulted
    last_good = 9
    trip = None
    for k in range(10, 10 + n + 3):
        out = rack.step(k, a, None)
        if out.faulted and trip is None:
            trip = k
            assert out.valve_v == 0.0 and not out.differential_on and 'watchdog_trip' in out.events
        elif trip is None:
            assert out.valve_v == pytest.approx(2.0, abs=0.003)       # lost telegrams: hold
    assert trip == last_good + n
    # latched: valid commands do not release it
    k = 10 + n + 3
    out = rack.step(k, a, make_command(k, k, 5.0, 1))
    assert out.faulted and out.valve_v == 0.0
    rack.reset()
    assert not rack.faulted
    if n > 1:
        out = rack.step(k + 1, a, None)
        assert not out.faulted and out.valve_v == 0.0        # after reset: 0 V until a new command
    out = rack.step(k + 2, a, make_command(k + 2, k + 2, 5.0, 1))
    assert not out.faulted and out.valve_v == pytest.approx(5.0, abs=0.003) and out.differential_on
    assert rack.counters['watchdog_trips'] == 1
    # and it trips again n periods after that command
    outs = [rack.step(j, a, None) for j in range(k + 3, k + 3 + n)]
    assert [o.faulted for o in outs] == [False] * (n - 1) + [True]
    assert rack.counters['watchdog_trips'] == 2


def test_watchdog_armed_by_an_established_stream_and_rejections_count_as_missing():
    from clamp_io.rack import WATCHDOG_ARM_COMMANDS
    rack = IoRack(RackConfig(watchdog_periods=3))
    a = analog_vector(1.0, 0.0, 0.0)
    for k in range(20):
        assert not rack.step(k, a, None).faulted
    rack.step(20, a, make_command(0, 20, 1.0, 0))          # one command, then silence: not armed yet
    assert not any(rack.step(k, a, None).faulted for k in range(21, 40))
    n = WATCHDOG_ARM_COMMANDS
    for i, k in enumerate(range(40, 40 + n)):              # an established stream arms it
        rack.step(k, a, make_command(1 + i, k, 1.0, 0))
    k0 = 40 + n
    outs = [rack.step(k, a, make_command(1 + n + k - k0, k, math.nan, 0)) for k in range(k0, k0 + 4)]
    assert [o.faulted for o in outs] == [False, False, True, True]


def test_injected_command_loss_counted_exactly():
    cfg = RackConfig(fault_command_loss_fraction=0.1, watchdog_periods=1000)
    rack = IoRack(cfg, rng=np.random.default_rng(99))
    a = analog_vector(1.0, 0.0, 0.0)
    applied, first_seq = 0, None
    for k in range(1, 4001):
        out = rack.step(k, a, make_command(k - 1, k - 1, (k % 7) - 3.0, 0))
        if out.valve_v == pytest.approx((k % 7) - 3.0, abs=0.003):
            applied += 1
            first_seq = k - 1 if first_seq is None else first_seq
    c = rack.counters
    assert c['commands_dropped_injected'] == rack.command_link.dropped
    assert 300 < c['commands_dropped_injected'] < 500
    # losses after the last received telegram cannot be seen yet (seq of the last sent = 3999)
    # nor those before the first one received (the stream's start is unknown to the rack)
    trailing = 4000 - rack.monitor.next_expected
    assert 0 <= trailing < 10 and 0 <= first_seq < 10
    assert c['commands_received'] + c['commands_lost'] + trailing + first_seq == 4000
    assert c['commands_lost'] + trailing + first_seq == c['commands_dropped_injected']
    assert applied == c['commands_received']


def test_delay_jitter_late_telegrams_not_applied():
    rack = IoRack(RackConfig(fault_delay_jitter_periods=3, watchdog_periods=1000), rng=np.random.default_rng(5))
    a = analog_vector(1.0, 0.0, 0.0)
    applied_seq = []
    for k in range(1, 2001):
        out = rack.step(k, a, make_command(k - 1, k - 1, ((k - 1) % 2000) / 200.0, 0))
        applied_seq.append(round(out.valve_v * 200))
    c = rack.counters
    assert c['commands_late'] > 100 and c['commands_duplicate'] == 0
    # applied commands never go backwards in time (late ones are discarded)
    assert all(b >= a_ for a_, b in zip(applied_seq, applied_seq[1:]))
    # measurement telegrams are jittered too: delivered seqs lag by 0..3 ticks
    rack2 = IoRack(RackConfig(fault_delay_jitter_periods=3), rng=np.random.default_rng(6))
    lags = [k - t.seq for k in range(500) for t in rack2.step(k, a, None).measurements]
    assert set(lags) == {0, 1, 2, 3}


def test_measurement_loss_fraction():
    rack = IoRack(RackConfig(fault_measurement_loss_fraction=0.25), rng=np.random.default_rng(3))
    a = analog_vector(1.0, 0.0, 0.0)
    got = sum(rack.step(k, a, None).measurement is not None for k in range(4000))
    assert got == 4000 - rack.counters['measurements_dropped_injected']
    assert 0.22 < 1 - got / 4000 < 0.28


def test_frozen_sensor_window_and_spike():
    cfg = RackConfig(fault_position_freeze_start_tick=10, fault_position_freeze_ticks=5,
                     fault_position_spike_tick=30, fault_position_spike_m=0.25)
    rack = IoRack(cfg)
    true = lambda j: 0.5 + 0.01 * j   # noqa: E731
    pos = [rack.step(k, analog_vector(true(k - 1), 0.0, 0.0), None).measurement.values[POS] for k in range(40)]
    for k in range(40):
        expected = true(k - 1)
        if 10 <= k < 15:
            expected = true(8)            # frozen at the last value before the window (M_9 = Y_8)
        if k == 30:
            expected += 0.25
        assert pos[k] == pytest.approx(expected, abs=LSB_Q / 2 + 1e-12), k


def test_same_seed_same_faults_and_bad_steps():
    cfg = RackConfig(fault_command_loss_fraction=0.3, fault_delay_jitter_periods=2)
    runs = []
    for _ in range(2):
        rack = IoRack(cfg)   # seeded by cfg.fault_seed
        runs.append([rack.step(k, None, make_command(k, k, 1.0, 0)).valve_v for k in range(300)])
    assert runs[0] == runs[1]
    rack = IoRack()
    rack.step(5, None, None)
    with pytest.raises(RackConfigError, match='increase'):
        rack.step(5, None, None)
    with pytest.raises(RackConfigError, match='analog'):
        rack.step(6, np.zeros(3), None)
    with pytest.raises(RackConfigError, match='watchdog_periods'):
        RackConfig(watchdog_periods=0)


def test_dead_plant_stops_the_measurements_after_the_max_age_then_the_analog_watchdog_latches():
    rack = IoRack(RackConfig(analog_watchdog_periods=5, analog_max_age_periods=2))
    y = analog_vector(1.0, 10e5, 20e5)
    last_arrival = 40
    outs = {}
    for k in range(60):
        arrival = min(k, last_arrival)           # the plant's samples stop at Y_40
        outs[k] = rack.step(k, y, make_command(k - 1, k - 1, 1.0, False) if k else None,
                             analog_tick=arrival)
    assert all(outs[k].measurement is not None for k in range(43))          # age 0..2: measured
    assert all(outs[k].measurement is None for k in range(43, 60))          # older: no telegram
    assert rack.counters['analog_missing'] == 17
    trips = [k for k, o in outs.items() if 'analog_watchdog_trip' in o.events]
    # the last new sample at tick 40, then 5 executed periods without one
    assert trips == [45] and all(outs[k].valve_v == 0.0 for k in range(45, 60))


def test_lockstep_samples_have_no_age():
    rack = IoRack(RackConfig(analog_max_age_periods=0))
    out = rack.step(0, analog_vector(1.0, 10e5, 20e5), None)          # analog_tick None: taken at tick k
    assert out.measurement is not None


def test_a_rack_held_up_itself_keeps_measuring():
    # real time: the rack's own stall skips ticks; the sample that came in meanwhile is fresh for it
    rack = IoRack(RackConfig(analog_watchdog_periods=5, analog_max_age_periods=2))
    y = analog_vector(1.0, 10e5, 20e5)
    ticks = list(range(20)) + [27, 28, 35, 36]
    for k in ticks:
        out = rack.step(k, y, make_command(k - 1, k - 1, 1.0, False) if k else None, analog_tick=k - 1)
        assert out.measurement is not None and not out.events, k


def test_after_the_rack_was_held_up_the_plants_answer_to_its_last_valve_telegram_is_fresh():
    # real time: the rack's thread held off 7 and 6 periods (a host hold); the plant has answered every V the rack
    # sent (Y_{j+1} for V_j, j the last executed tick), so it is not behind: measured, no lost marker, no event
    rack = IoRack(RackConfig(analog_watchdog_periods=5, analog_max_age_periods=0))
    y = analog_vector(1.0, 10e5, 20e5)
    ticks = list(range(20)) + [27, 28, 35, 36, 37]
    last = None
    for k in ticks:
        answer = k if last is None else last + 1        # Y of the tick after the last executed one
        out = rack.step(k, y, make_command(k - 1, k - 1, 1.0, False) if k else None, analog_tick=answer)
        assert out.measurement is not None and out.measurement.seq == k and not out.events, k
        last = k
    # while a plant that stopped answering after the hold is still caught by the analog watchdog
    outs = [rack.step(k, y, make_command(k - 1, k - 1, 1.0, False), analog_tick=38) for k in range(45, 52)]
    assert [o.measurement is not None for o in outs[:1]] == [True]    # Y_38 answers V_37: fresh once
    assert ['analog_watchdog_trip' in o.events for o in outs].index(True) == 5


def test_a_plant_slower_than_real_time_falls_behind_and_trips_the_analog_watchdog():
    rack = IoRack(RackConfig(analog_watchdog_periods=5, analog_max_age_periods=0))
    y = analog_vector(1.0, 10e5, 20e5)
    trips, measured = [], []
    for k in range(60):
        j = k if k < 30 else 30 + (k - 30) * 2 // 3        # from tick 30 it takes 1.5 periods per step
        out = rack.step(k, y, make_command(k - 1, k - 1, 1.0, False) if k else None, analog_tick=j)
        trips += [k] if 'analog_watchdog_trip' in out.events else []
        measured += [k] if out.measurement is not None else []
    assert measured[:31] == list(range(31)) and 59 not in measured
    assert len(trips) == 1 and 30 < trips[0] <= 55


def test_split_due_keeps_a_command_of_tick_k_for_the_next_tick():
    from clamp_io.rack import split_due
    from clamp_io.telegram import Telegram
    cmds = [Telegram(4, 4, (1.0, 0.0)), Telegram(5, 5, (2.0, 0.0))]
    due, waiting = split_due(cmds, 5)
    assert [c.tick for c in due] == [4] and [c.tick for c in waiting] == [5]
    due, waiting = split_due(cmds, 6)
    assert [c.tick for c in due] == [4, 5] and waiting == []


def test_peers_behind_real_time_in_the_racks_thread_trip_the_analog_watchdog_at_its_periods():
    # composed: the tick's chain (plant, reference, controller in the rack's thread) is behind real time by the
    # periods inputs_late says; under analog_watchdog_periods the rack measures on, at it the watchdog latches
    rack = IoRack(RackConfig(analog_watchdog_periods=5, analog_max_age_periods=0))
    y = analog_vector(1.0, 10e5, 20e5)
    for k in range(20):
        out = rack.step(k, y, make_command(k - 1, k - 1, 1.0, False) if k else None, analog_tick=k)
    rack.inputs_late(4.9)
    out = rack.step(20, y, make_command(19, 19, 1.0, False), analog_tick=20)
    assert out.measurement is not None and not out.events         # behind, but less than the watchdog's periods
    rack.inputs_late(5.0)
    out = rack.step(21, y, make_command(20, 20, 1.0, False), analog_tick=21)
    assert 'analog_watchdog_trip' in out.events and out.valve_v == 0.0
    # and from the first ticks, before the analog stream is established (a peer slow from the start)
    rack = IoRack(RackConfig(analog_watchdog_periods=5, analog_max_age_periods=0))
    rack.inputs_late(5.0)
    out = rack.step(3, y, None, analog_tick=3)
    assert 'analog_watchdog_trip' in out.events
