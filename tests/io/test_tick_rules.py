"""The tick rules every node shares (clamp_io.schedule): the clock-to-tick conversion and the real-time due rule."""
from clamp_io.schedule import MeasurementTicks, clock_tick


def test_clock_tick_is_exact_in_integer_nanoseconds():
    period_ns = 1_000_000
    for k in (0, 1, 7, 999, 1000, 1001, 14_999, 123_456_789):
        ns = k * period_ns
        assert clock_tick(ns // 1_000_000_000, ns % 1_000_000_000, period_ns) == k
    assert clock_tick(0, 1_499_999, period_ns) == 1          # a stamp off the grid goes to the nearest tick
    assert clock_tick(0, 1_500_001, period_ns) == 2


def test_a_measurement_makes_the_next_tick_due_once_and_skipped_ticks_are_not_caught_up():
    due = MeasurementTicks()
    assert due.on_measurement_seq(0) == 1                     # M_0 arrived in period 0: tick 1 is due
    assert due.on_measurement_seq(1.0) == 2                   # seq as the float of a Float64MultiArray
    assert due.on_measurement_seq(1) is None                  # a duplicate: nothing new is due
    assert due.on_measurement_seq(5) == 6                     # a stall skipped M_2..M_4: only tick 6
    assert due.on_measurement_seq(3) is None                  # a late, older telegram computes nothing
    assert due.last_tick == 6


def test_the_first_measurement_starts_the_loop_wherever_it_comes():
    due = MeasurementTicks()
    assert due.on_measurement_seq(41) == 42
