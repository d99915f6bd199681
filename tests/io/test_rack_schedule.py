"""The io_rack node's schedule (clamp_io.schedule, pure): which inputs tick k runs with."""
import math

from clamp_io.schedule import RackSchedule


def _y(k, q=1.0, force=100.0):
    return [float(k), q, math.nan, math.nan, force]          # topics.ANALOG_FIELDS, thesis actuator


def _u(k, valve=1.0):
    return [float(k), float(k), valve, 0.0]                  # topics.COMMAND_FIELDS


def test_lockstep_tick_k_is_due_once_clock_y_k_and_u_k_minus_1_are_in_whatever_the_order():
    s = RackSchedule(lockstep=True)
    assert s.on_analog(_y(0)) == (None, None)               # no /clock 0 yet
    assert s.on_clock(0) == 0                               # tick 0 needs no command
    analog, commands, analog_tick = s.inputs(0)
    assert analog == _y(0)[1:] and commands == [] and analog_tick is None
    assert s.on_clock(1) is None                            # Y_1 and U_0 missing
    assert s.on_command(_u(0)) is None
    assert s.on_analog(_y(1, q=0.9)) == (1, None)
    analog, commands, _ = s.inputs(1)
    assert analog[0] == 0.9 and [c.tick for c in commands] == [0]
    assert s.inputs(1) is None and s.on_clock(1) is None    # duplicates
    assert s.last_tick == 1


def test_lockstep_rejected_analog_sample_is_counted_and_the_held_one_stands_in():
    s = RackSchedule(lockstep=True)
    s.on_analog(_y(0, q=1.5))
    s.on_clock(0)
    s.inputs(0)
    s.on_command(_u(0))
    s.on_clock(1)
    assert s.on_analog(_y(1, q=math.nan)) == (1, 1)          # due, rejected once
    analog, _, _ = s.inputs(1)
    assert analog[0] == 1.5 and s.analog_rejected == 1


def test_real_time_takes_the_newest_sample_and_reports_its_tick_once_the_plant_steps():
    s = RackSchedule(lockstep=False)
    assert s.on_analog(_y(0)) == (None, None) and s.on_command(_u(0)) is None
    assert s.inputs(0)[2] is None                           # y(t_0) repeated before the first step
    s.on_analog(_y(3, q=0.8))
    analog, commands, analog_tick = s.inputs(5)
    assert analog[0] == 0.8 and analog_tick == 3 and [c.tick for c in commands] == [0]
    assert s.on_command(_u(6)) is None
    assert s.inputs(6)[1] == []                             # U_6 waits for tick 7
    assert [c.tick for c in s.inputs(7)[1]] == [6]


def test_malformed_input_is_counted_and_dropped():
    s = RackSchedule(lockstep=True)
    assert s.on_analog([0.0, 1.0]) == (None, None)
    assert s.on_command([0.0]) is None
    assert s.malformed == 2
