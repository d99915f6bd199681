"""After the scenario (clamp_io.lifecycle.DoneRule, IoRack.hold) and the real-time CPU plan: pure, no rclpy."""
import json

import pytest

from clamp_io import lifecycle
from clamp_io.lifecycle import DONE_LINGER_S, DoneRule, describe_setup, planned_cpu
from clamp_io.rack import IoRack, RackConfig, analog_vector, make_command


def _report(rule, now=0.0):
    msg = rule.report(now)
    return None if msg is None else json.loads(msg)


def test_the_reference_reports_first_the_rack_holds_from_the_next_tick_then_plant_and_controller_report():
    ref, rack, plant, ctrl = (DoneRule(n, 'exit') for n in ('reference', 'io_rack', 'plant', 'controller'))
    for r in (rack, plant, ctrl):
        assert r.report(0.0) is None and r.hold_from is None
    ref.on_own_done(2917)
    msg = ref.report(0.0)
    assert json.loads(msg) == {'node': 'reference', 'tick': 2917}
    plant.on_report(msg)
    ctrl.on_report(msg)
    assert plant.report(0.0) is None and ctrl.report(0.0) is None     # not before the valve is safe
    rack.on_report(msg)
    assert rack.hold_from == 2918
    rack_msg = rack.report(0.0)
    assert json.loads(rack_msg) == {'node': 'io_rack', 'tick': 2917}
    for r in (plant, ctrl, ref):
        r.on_report(rack_msg)
    assert _report(plant) == {'node': 'plant', 'tick': 2917}
    assert _report(ctrl) == {'node': 'controller', 'tick': 2917}
    assert ref.report(0.0) is None                                    # once


def test_exit_only_after_the_rack_holds_and_the_linger_hold_never_exits():
    ctrl = DoneRule('controller', 'exit')
    ctrl.on_report(json.dumps({'node': 'reference', 'tick': 10}))
    assert ctrl.report(1.0) is None and not ctrl.exit_due(100.0)
    ctrl.on_report(json.dumps({'node': 'io_rack', 'tick': 10}))
    assert ctrl.report(1.0) is not None
    assert not ctrl.exit_due(1.0 + DONE_LINGER_S / 2) and ctrl.exit_due(1.0 + DONE_LINGER_S)
    held = DoneRule('controller', 'hold')
    held.on_report(json.dumps({'node': 'io_rack', 'tick': 10}))
    assert held.report(1.0) is not None and not held.exit_due(1e9)


def test_malformed_reports_are_ignored_and_a_bad_choice_is_refused():
    rule = DoneRule('io_rack')
    for bad in ('', 'nope', '{}', json.dumps({'node': 'reference'}), json.dumps({'node': 'reference', 'tick': 'x'})):
        rule.on_report(bad)
    assert rule.hold_from is None and rule.report(0.0) is None
    with pytest.raises(ValueError, match='on_done must be one of hold, exit'):
        DoneRule('plant', 'stop')


def test_rack_hold_gives_0_v_from_its_tick_no_watchdog_trip_no_fault():
    rack = IoRack(RackConfig())
    outs = []
    for k in range(40):
        cmd = make_command(k - 1, k - 1, 3.0, True) if 1 <= k <= 22 else None    # the controller stops at 21
        if k == 20:
            rack.hold(21)
        outs.append(rack.step(k, analog_vector(1.0, 10e5, 20e5), cmd))
    assert outs[20].valve_v != 0.0 and outs[20].differential_on
    assert all(o.valve_v == 0.0 and not o.differential_on for o in outs[21:])
    assert not any(o.events for o in outs) and not any(o.faulted for o in outs)
    assert rack.counters['watchdog_trips'] == 0 and rack.holding
    assert all(o.measurement is not None for o in outs[21:])       # still measuring


def test_without_hold_the_same_silence_trips_the_watchdog():
    rack = IoRack(RackConfig())
    events = []
    for k in range(40):
        cmd = make_command(k - 1, k - 1, 3.0, True) if 1 <= k <= 22 else None
        events += rack.step(k, analog_vector(1.0, 10e5, 20e5), cmd).events
    assert 'watchdog_trip' in events


def test_cpu_plan_the_watched_pairs_share_the_loop_cpu_reference_the_other():
    assert {planned_cpu(n, 2) for n in ('io_rack', 'plant', 'controller', lifecycle.CONTAINER_NODE)} == {0}
    assert {planned_cpu(n, 2) for n in ('reference', 'harness')} == {1}
    assert planned_cpu('io_rack', 1) is None and planned_cpu('someone', 4) is None


def test_setup_line_says_what_the_host_refused():
    assert describe_setup(50, 50, 0, True) == 'SCHED_FIFO 50, pinned to CPU 0'
    refused = describe_setup(50, 0, 0, False)
    assert 'SCHED_FIFO 50 refused by the host' in refused and 'pinning to CPU 0 refused' in refused
    assert describe_setup(0, 0, None, False).startswith('normal priority')
