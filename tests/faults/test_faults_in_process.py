"""Fault matrix, deterministic cases in process (the lockstep graph reproduces these runs sample for
sample: test_faults_graph.py compares one of them with `clamp compare`)."""
import math

import numpy as np
import pytest

from clamp_controller.lockstep import build_stepper
from clamp_controller.params import ControllerParams
from clamp_io.rack import is_lost_marker

from fault_helpers import column, dead_controller_run, events, finite, run

LOSS5 = dict(fault_command_loss_fraction=0.05, fault_measurement_loss_fraction=0.05)


@pytest.mark.parametrize('seed', [1, 7])
def test_five_percent_loss_both_ways_cycle_completes_losses_counted_exactly(seed):
    r, s, tr = run('cycle', io_rack=dict(LOSS5, fault_seed=seed))
    assert r.failure is None, r.failure
    assert s['limit_violations'] == []
    rows = r.recording.rows
    c = dict(zip(__import__('clamp_io.topics', fromlist=['x']).RACK_COUNTER_FIELDS, rows['/io/counters'][-1][1]))
    k_last = int(c['tick'])
    # command direction: every command the controller sent up to U_{k_last-1} either arrived or was dropped
    sent = sum(1 for _, p in rows['/controller/command'] if p[1] <= k_last - 1)
    assert c['commands_received'] + c['commands_dropped_injected'] == sent
    assert c['commands_dropped_injected'] > 0.03 * sent
    # the rack's sequence monitor counts exactly the injected drops (up to a trailing one not yet provable)
    assert 0 <= c['commands_dropped_injected'] - c['commands_lost'] <= 1
    assert c['commands_late'] == c['commands_duplicate'] == c['watchdog_trips'] == 0
    # measurement direction: one lost marker per dropped telegram, each seen by the controller
    markers = [p for _, p in rows['/io/measurement'] if is_lost_marker(p)]
    assert len(markers) == r.ticks - sum(1 for _, p in rows['/io/measurement'] if not is_lost_marker(p))
    assert len([m for m in markers if m[1] <= k_last]) == c['measurements_dropped_injected']
    lost_events = events(r, 'controller', 'measurement_lost')
    assert sorted(int(e['tick']) - 1 for e in lost_events) == sorted(int(m[1]) for m in markers)[:len(lost_events)]
    assert len(markers) - len(lost_events) <= 1     # a marker of the very last tick has no command after it


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_twenty_percent_loss_trips_or_completes_never_violates(seed):
    r, s, tr = run('closing', max_duration_s=6.0,
                   io_rack=dict(fault_command_loss_fraction=0.2, fault_measurement_loss_fraction=0.2, fault_seed=seed))
    tripped = bool(events(r, event='watchdog_trip'))
    assert tripped or r.failure is None
    assert s['limit_violations'] == []
    assert finite(tr.q_m) and finite(tr.v_mps)
    if tripped:   # the safe state is latched: valve 0 V to the end
        k_trip = min(int(e['tick']) for e in events(r, event='watchdog_trip'))
        valve = column(r.recording, '/io/valve', 2)
        rack_tripped = events(r, 'io_rack', 'watchdog_trip')
        if rack_tripped:
            assert np.all(valve[int(rack_tripped[0]['tick']):] == 0.0)
        cmd_valve = np.array([p[2] for _, p in r.recording.rows['/controller/command'] if p[1] > k_trip])
        if events(r, 'controller', 'watchdog_trip'):
            assert np.all(cmd_valve == 0.0)


@pytest.mark.parametrize('bad,counter', [('not_a_number', 'commands_rejected_nonfinite'),
                                         ('infinity', 'commands_rejected_nonfinite'),
                                         ('out_of_range', 'commands_rejected_range')])
@pytest.mark.parametrize('policy', ['hold', 'safe'])
def test_bad_valve_command_rejected_at_rack_counted_valve_holds(bad, counter, policy):
    k_bad = 700                                           # fast closing
    r, s, tr = run('closing', controller=dict(fault_bad_command_tick=k_bad, fault_bad_command_value=bad),
                   io_rack=dict(nan_policy=policy))
    assert r.failure is None and s['limit_violations'] == []
    cmd = {int(p[1]): p[2] for _, p in r.recording.rows['/controller/command']}
    assert not math.isfinite(cmd[k_bad]) or abs(cmd[k_bad]) > 10       # it really was sent
    valve = column(r.recording, '/io/valve', 2)
    # U_{k_bad} would be at the valve in tick k_bad + 1: rejected, the valve holds V_{k_bad} (or goes to 0 V)
    assert valve[k_bad + 1] == (valve[k_bad] if policy == 'hold' else 0.0)
    assert valve[k_bad + 2] == pytest.approx(cmd[k_bad + 1], abs=0.01)   # the next valid command is applied
    assert finite(valve) and finite(tr.q_m) and finite(tr.v_mps)      # never reached the plant state
    c = r.recording.rows['/io/counters'][-1][1]
    from clamp_io.topics import RACK_COUNTER_FIELDS as F
    assert c[F.index(counter)] == 1
    assert [e['tick'] for e in events(r, 'io_rack')] == [k_bad + 1]


@pytest.mark.parametrize('bad', ['not_a_number', 'infinity', 'minus_infinity'])
def test_bad_measurement_rejected_by_receivers_never_propagated(bad):
    r, s, tr = run('closing', io_rack=dict(fault_measurement_bad_tick=700, fault_measurement_bad_value=bad))
    assert r.failure is None and s['limit_violations'] == []
    rejected = events(r, 'controller', 'measurement_rejected_nonfinite')
    assert [e['tick'] for e in rejected] == [701]
    assert finite(tr.v_est_mps) and finite(tr.valve_v) and finite(tr.v_ref_mps)


@pytest.mark.parametrize('actuator', ['thesis', 'hydraulic'])
@pytest.mark.parametrize('n', [50, 200])
def test_frozen_position_sensor_during_fast_closing_detected_before_mold_protection_and_stopped(actuator, n):
    k0 = 700                                             # frozen for n ms from q ~ 0.9 m at 1.25 m/s
    r, s, tr = run('closing', actuator=actuator, max_duration_s=3.0,
                   io_rack=dict(fault_position_freeze_start_tick=k0, fault_position_freeze_ticks=n))
    faults = events(r, 'controller', 'sensor_fault')
    assert len(faults) == 1
    k = int(faults[0]['tick'])
    assert 20 <= k - k0 < 50                             # within the 50 ms freeze: 20 ms plausibility + decay
    assert tr.q_m[k] > 0.41                               # before the mold-protection zone (true position)
    assert s['stopped'] and s['limit_violations'] == []
    assert tr.q_m.min() > 0.41 and tr.clamp_force_n.max() == 0.0
    # at rest: the thesis actuator braked open loop (0 V is no force there), the hydraulic one held by its
    # closed valve (the oil column rings down)
    late = slice(-300, None)
    assert np.ptp(tr.q_m[late]) < (1e-3 if actuator == 'thesis' else 0.03)


def test_obstacle_in_mold_halts_before_threshold_plus_ten_percent():
    r, s, tr = run('closing', max_duration_s=3.0, plant=dict(obstacle_stiffness_n_per_m=50e6, obstacle_gap_m=0.02))
    assert [e['event'] for e in events(r, 'controller') if e['event'] == 'obstacle'] == ['obstacle']
    zone = (tr.phase == 'closing') & (tr.q_m <= 0.41)
    peak = float(tr.cylinder_force_n[zone].max())
    assert 80e3 < peak < 1.1 * 80e3
    assert abs(tr.v_mps[-1]) < 0.01 and s['limit_violations'] == []


@pytest.mark.parametrize('actuator', ['thesis', 'hydraulic'])
def test_dead_controller_rack_latches_zero_volts_within_five_periods(actuator):
    kill = 1000
    graph, rec = dead_controller_run(kill, actuator, after_ticks=3000)
    trips = [p for _, p in rec.rows['/supervisor/events'] if p['event'] == 'watchdog_trip']
    assert trips and trips[0]['source'] == 'io_rack'
    assert trips[0]['tick'] - (kill - 1) <= 5            # last valid command U_{kill-2} applied at kill-1
    valve = column(rec, '/io/valve', 2)
    assert np.all(valve[trips[0]['tick']:] == 0.0)
    assert graph.rack.faulted                            # latched
    q = np.array([p[0][0] for _, p in rec.rows['/plant/state']])
    assert abs(q[-1] - q[-500]) < 1e-3                   # at rest: < 1 mm in the last 0.5 s
    graph.rack.reset()                                   # explicit reset clears the latch
    assert not graph.rack.faulted


def test_stopping_distance_thesis_coasts_hydraulic_held():
    dist = {}
    for actuator in ('thesis', 'hydraulic'):
        _, rec = dead_controller_run(1000, actuator, after_ticks=2500)
        q = np.array([p[0][0] for _, p in rec.rows['/plant/state']])
        dist[actuator] = q[1000] - q[-1]
    assert dist['thesis'] > 0.05                          # no force: coasts against friction
    assert 0 <= dist['hydraulic'] < 0.3 * dist['thesis']  # flow blocked: held after the valve closes


def test_controller_watchdog_latches_after_five_lost_measurements():
    from clamp_controller.params import PARAMS  # noqa: F401
    values = ControllerParams({'use_ff': False}).as_dict()
    stepper = build_stepper(values)
    nan = float('nan')
    ref = [0, 0, -0.5, 0.0, 1.0, 0.0, 0.0, nan]          # closing at 0.5 m/s
    out = []
    for k in range(30):
        out += stepper.on_clock(k)
        ref_k = list(ref)
        ref_k[0] = ref_k[1] = float(k)
        out += stepper.on_reference(ref_k[:len(__import__('clamp_io.topics', fromlist=['x']).REFERENCE_FIELDS)])
        pos = 1.0 - 0.0005 * k
        m = [float(k), float(k), pos, nan, nan, 0.0] if k < 10 else [float(k), float(k), nan, nan, nan, nan]
        out += stepper.on_measurement(m)
    kinds = [(k, e.kind) for k, _, cmd in out for e in cmd.events]
    trip = [k for k, kind in kinds if kind == 'watchdog_trip']
    assert trip == [15]                                  # M_9 is the last one: 5 periods old at tick 15
    assert all(data[2] == 0.0 for k, data, _ in out if k >= 15)
    assert stepper.faulted
    stepper.reset_watchdog()
    assert not stepper.faulted


@pytest.mark.parametrize('actuator', ['thesis', 'hydraulic'])
def test_valve_stuck_at_zero_volts_during_fast_closing(actuator):
    # the rack's output stage jams at 0 V from tick 700 (1.2 m/s): the plant sees 0 V whatever is commanded.
    # Hydraulic: 0 V blocks the flow, the crosshead stops and the controller flags the implausible standstill.
    # Thesis force source: 0 V is no force, it coasts through the mold-protection zone (reported violation,
    # the safety chain has no means left) and comes to rest by friction before die-kiss.
    r, s, tr = run('closing', actuator=actuator, max_duration_s=4.0,
                   io_rack=dict(fault_valve_stuck_start_tick=700, fault_valve_stuck_v=0.0))
    assert [e['tick'] for e in events(r, 'io_rack', 'valve_stuck')] == [700]
    valve = column(r.recording, '/io/valve', 2)
    assert np.all(valve[700:] == 0.0) and finite(tr.q_m)
    assert tr.clamp_force_n.max() == 0.0
    if actuator == 'hydraulic':
        # the blocked oil column rings down with friction as its only damping (40 t at j max, ~4.6 Hz, damping
        # ~0.02; with the flow-valve controller's planned profile the valve jams at q = 0.98 m, 1.1 m/s): held,
        # the ring below 5 % of the speed at the jam in the last 0.5 s
        assert np.abs(tr.v_mps[-500:]).max() < 0.05 * abs(tr.v_mps[699])
    else:
        assert abs(tr.v_mps[-1]) < 0.01
    if actuator == 'hydraulic':
        assert events(r, 'controller', 'sensor_fault') and s['limit_violations'] == [] and tr.q_m[-1] > 0.8
    else:
        assert [v['kind'] for v in s['limit_violations']] == ['mold_protection'] and tr.q_m[-1] > 0.2
