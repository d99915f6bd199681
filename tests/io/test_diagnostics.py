"""The ~1 Hz diagnostics aggregate (clamp_io.diagnostics, pure) built from a node's StepTimer and counters."""
import math

import pytest

from clamp_io import diagnostics, topics
from clamp_io.timing import StepTimer


def _run(timer, ticks, step_s=100e-6, start=0):
    for k in range(start, start + ticks):
        timer.record(k, 0.0, step_s)


def test_running_node_reports_its_rate_totals_and_last_window():
    timer = StepTimer('plant')                       # windows of topics.TIMING_LOCKSTEP_EVERY = 50 ticks
    agg = diagnostics.Aggregate('/m1/plant')
    first = agg.status(10.0, 'forming', timer)
    assert first.level == diagnostics.OK and first.value('state') == 'forming' and first.value('last_tick') == '-1'
    _run(timer, 1000, step_s=120e-6)                 # 1000 ticks in the next 2 s
    s = agg.status(12.0, 'running', timer)
    assert s.name == '/m1/plant' and s.level == diagnostics.OK
    assert s.value('tick_rate_hz') == '500' and s.value('steps') == '1000' and s.value('last_tick') == '999'
    assert s.value('steps_over_500us') == '0' and s.value('missed_ticks') == '0'
    assert s.value('window_ticks') == '50' and float(s.value('window_worst_step_s')) == pytest.approx(120e-6)
    assert [k for k, _ in s.values][:len(diagnostics.KEYS)] == list(diagnostics.KEYS)
    assert 'running at 500 ticks/s' in s.message


def test_over_budget_and_missed_ticks_since_the_last_status_warn_once():
    timer = StepTimer('controller')
    agg = diagnostics.Aggregate('/controller')
    _run(timer, 100)
    agg.status(1.0, 'running', timer)
    timer.record(100, 0.0, 800e-6)                   # one step over the 500 us budget
    timer.record(103, 0.0, 100e-6)                   # ticks 101, 102 missed
    s = agg.status(2.0, 'running', timer)
    assert s.level == diagnostics.WARN
    assert '1 step(s) over 500 us' in s.message and '2 tick(s) missed' in s.message
    assert s.value('steps_over_500us') == '1' and s.value('missed_ticks') == '2'
    _run(timer, 50, start=104)
    assert agg.status(3.0, 'running', timer).level == diagnostics.OK     # nothing new: OK again, totals kept
    assert agg.status(4.0, 'running', timer).value('missed_ticks') == '2'


def test_rack_counters_rising_warn_and_a_fault_is_an_error():
    agg = diagnostics.Aggregate('/io_rack')
    counters = {n: 0 for n in topics.RACK_COUNTER_FIELDS if n not in ('tick', 'faulted')}
    s = agg.status(1.0, 'running', StepTimer('io_rack'), extra=counters)
    assert s.level == diagnostics.OK and s.value('commands_lost') == '0'
    s = agg.status(2.0, 'running', StepTimer('io_rack'), extra={**counters, 'commands_lost': 3})
    assert s.level == diagnostics.WARN and 'commands_lost +3' in s.message
    state = diagnostics.life_state(True, False, 'watchdog latched')
    s = agg.status(3.0, state, StepTimer('io_rack'), extra={**counters, 'watchdog_trips': 1},
                   fault='watchdog latched')
    assert state == 'faulted' and s.level == diagnostics.ERROR and s.message == 'faulted: watchdog latched'


def test_an_untimed_node_gives_its_tick_and_values_and_states_are_ordered():
    agg = diagnostics.Aggregate('/reference')
    s = agg.status(1.0, 'done', last_tick=2650.0, extra={'phase': 'done'})
    assert s.value('last_tick') == '2650' and s.value('phase') == 'done' and s.value('tick_rate_hz') == 'nan'
    assert 'steps' not in dict(s.values) and s.level == diagnostics.OK
    assert diagnostics.life_state(False, False, None) == 'forming'
    assert diagnostics.life_state(True, False, None) == 'running'
    assert diagnostics.life_state(True, True, None) == 'done'
    with pytest.raises(ValueError, match='state must be one of'):
        agg.status(2.0, 'asleep')


def test_the_topic_table_row_is_the_standard_message_and_not_recorded():
    t = topics.topic('/diagnostics')
    assert t.msg_type == 'diagnostic_msgs/msg/DiagnosticArray' and t.rate_hz == 1.0 and not t.recorded
    assert t.fields == diagnostics.KEYS
    from clamp_harness.topic_table import project_topics
    assert '/diagnostics' not in {s.name for s in project_topics()}
    assert math.isclose(1.0 / diagnostics.PERIOD_S, t.rate_hz)
