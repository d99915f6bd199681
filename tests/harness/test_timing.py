"""Timing figures from known lateness / round-trip samples."""
import numpy as np
import pytest

from clamp_harness.timing import lockstep_timing, realtime_timing


def test_realtime_late_ticks_count_ticks_with_any_late_node():
    ticks = [0, 0, 1, 1, 2, 2, 3]
    lateness = [0.1e-3, 0.6e-3, 0.2e-3, 0.3e-3, 0.7e-3, 0.9e-3, 0.0]
    out = realtime_timing(ticks, lateness, ticks=4, wall_s=0.004)
    assert out['late_ticks'] == 2            # ticks 0 and 2
    assert out['realtime_factor'] == pytest.approx(1.0)
    dev = np.abs(np.array(lateness) - np.median(lateness))
    assert out['p99_jitter_ms'] == pytest.approx(np.percentile(dev, 99) * 1e3)


def test_lockstep_round_trips():
    trips = [1e-3] * 98 + [2e-3, 3e-3]
    out = lockstep_timing(trips, wall_s=0.5)
    assert out['ticks'] == 100 and out['late_ticks'] == 2
    assert out['ticks_per_s'] == pytest.approx(200.0)
    assert out['realtime_factor'] == pytest.approx(0.2)
