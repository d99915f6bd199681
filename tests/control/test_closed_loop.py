"""Closed-loop behaviour of the tuned controller on the plant (in-process runs, ~1 s each)."""
import pytest

from clamp_harness.loop import run_in_process
from clamp_harness.scenarios import RunOptions
from clamp_harness.summary import run_summary, run_trace

STOCK_START = {'plant': {'initial_position_m': 1.62245}}


def _run(scenario='closing', overrides=None, **kw):
    r = run_in_process(scenario, RunOptions(max_duration_s=kw.pop('max_duration_s', 6.0),
                                            overrides=overrides or STOCK_START, **kw))
    return r, run_summary(r, end_position_m=0.00283)


@pytest.fixture(scope='module')
def pid_only():
    # the stock controller: its PID output stays continuous in volts when the differential switches
    return _run(use_ff=False, overrides={**STOCK_START, 'controller': {'force_continuous_switch': False}})


@pytest.fixture(scope='module')
def pid_ff():
    return _run(use_ff=True)


def test_pid_only_stock_closing_completes_in_the_thesis_band(pid_only):
    r, s = pid_only
    assert r.failure is None
    assert 2.55 <= s['duration_s'] <= 2.65          # issue band; thesis simulation 2.58868 s
    assert s['limit_violations'] == []


def test_clamp_force_settles_within_two_percent(pid_only, pid_ff):
    for _, s in (pid_only, pid_ff):
        assert abs(s['clamp_force_settled_n'] - 12.0e6) <= 0.02 * 12.0e6


def test_cycle_lock_position_within_tolerance_and_opening_completes():
    """Full cycle (1 s hold): the lock settles at 1.0 +- 0.15 mm, then easing and opening complete."""
    r, s = _run('cycle', overrides={}, max_duration_s=10.0)
    assert r.failure is None and s['limit_violations'] == []
    assert abs(s['lock_position_m'] - 0.001) <= 0.15e-3
    assert abs(s['clamp_force_settled_n'] - 12.0e6) <= 0.02 * 12.0e6
    assert 0.0 < s['duration_s'] < 8.0


def test_lock_position_is_held_near_the_stretched_toggle(pid_ff):
    _, s = pid_ff
    lo, hi = s['lock_position_range_m']
    assert 0.0 < lo and hi < 0.002      # stays between stretched toggle and 2 mm, no snap-through


def test_feedforward_cuts_rms_velocity_error_and_time(pid_only, pid_ff):
    _, s0 = pid_only
    _, s1 = pid_ff
    assert s1['rms_velocity_error_mps'] < 0.8 * s0['rms_velocity_error_mps']
    assert s1['duration_s'] < s0['duration_s']
    assert s1['limit_violations'] == []


def test_heaviest_mold_pid_only_has_no_violation():
    r, s = _run(use_ff=False, mold_mass_kg=15000.0)
    assert r.failure is None
    assert s['limit_violations'] == []
    assert s['speed_at_mold_protection_mps'] <= 0.68 and s['speed_at_die_kiss_mps'] <= 0.24


def test_obstacle_stops_before_threshold_plus_ten_percent():
    overrides = {'plant': {'obstacle_stiffness_n_per_m': 50e6, 'obstacle_gap_m': 0.02}}
    r, s = _run(overrides=overrides, max_duration_s=3.0)
    assert s['stopped'] and 'obstacle' in s['controller_events']
    tr = run_trace(r)
    zone = (tr.phase == 'closing') & (tr.q_m <= 0.41)     # supervised from x_mp until die-kiss
    peak_cylinder_force_n = float(tr.cylinder_force_n[zone].max())
    assert peak_cylinder_force_n > 80e3                   # the obstacle was really pushed against
    assert peak_cylinder_force_n < 1.1 * 80e3
    # standstill and held (no bounce back at speed) at the end
    assert abs(tr.v_mps[-1]) < 0.01 and s['limit_violations'] == []


def test_half_clamp_force_and_apl_force_over_the_run():
    """Issue 2, must-show 5: at 50 % the clamp force settles at 6000 kN +- 2 %; the total APL force (eq. 2.7)
    is recorded over the run: about the cylinder force in free motion, about the clamp force when clamped."""
    import numpy as np
    r, s = _run('closing', overrides={}, clamp_percent=50.0)
    assert r.failure is None and s['limit_violations'] == []
    assert abs(s['clamp_force_settled_n'] - 6.0e6) <= 0.02 * 6.0e6
    forces = np.array([p for _, p in r.recording.rows['/plant/forces']])
    clamp, apl, cyl = forces[:, 1], forces[:, 2], forces[:, 3]
    free = clamp == 0.0
    assert np.max(np.abs(apl[free])) < 400e3                     # free motion: of the order of the cylinder force
    assert np.max(np.abs(apl[free] - cyl[free])) < 0.5 * np.max(np.abs(cyl[free]))
    clamped = clamp > 5.0e6
    assert np.max(np.abs(apl[clamped] - clamp[clamped]) / clamp[clamped]) < 0.03
