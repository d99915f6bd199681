"""The plant node's valve schedule (clamp_plant.schedule, pure): which telegram drives which period."""
import math

from clamp_plant.schedule import Rejected, ValveSchedule


def _v(k, valve, diff=0.0):
    return [float(k), float(k), valve, diff]


def test_lockstep_integrates_period_k_once_clock_k_and_v_k_are_in_in_tick_order():
    s = ValveSchedule(lockstep=True)
    assert s.on_valve(_v(0, 1.0)) == []                    # no /clock 0 yet
    assert s.on_valve(_v(2, 3.0)) == []
    assert s.on_clock(0) == [(0, 1.0, False)]
    assert s.on_clock(2) == []                             # V_1 missing: wait for it
    assert s.on_valve(_v(1, 2.0, 1.0)) == [(1, 2.0, True), (2, 3.0, False)]
    assert s.last_period == 2 and s.clock_tick == 2


def test_real_time_starts_at_the_first_telegram_holds_over_missing_periods_and_drops_old_ones():
    s = ValveSchedule(lockstep=False)
    assert s.on_valve(_v(5, 1.0)) == [(5, 1.0, False)]     # the plant's time starts at tick 5
    assert s.on_valve(_v(8, -2.0, 1.0)) == [(6, 1.0, False), (7, 1.0, False), (8, -2.0, True)]
    assert s.on_valve(_v(7, 9.0)) == []                   # already integrated (held): dropped
    assert s.on_valve(_v(9, 0.5)) == [(9, 0.5, False)]


def test_non_finite_telegram_is_rejected_and_counted_and_a_malformed_one_ignored():
    for lockstep in (True, False):
        s = ValveSchedule(lockstep)
        s.on_clock(3)
        assert s.on_valve(_v(0, math.nan)) == Rejected(0, 1)
        assert s.on_valve([math.inf, math.inf, 1.0, 0.0]) == Rejected(-1, 2)
        assert s.on_valve([0.0, 0.0, 1.0]) == []
        assert s.rejected_nonfinite == 2 and s.last_period == -1
        assert s.on_valve(_v(0, 1.0)) == [(0, 1.0, False)]
