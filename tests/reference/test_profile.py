"""Zoned profile: ramp derivatives, phase sequence, zones, differential, rejection of bad parameters."""
import dataclasses
import math

import numpy as np
import pytest

from clamp_reference.errors import ProfileError, ScenarioError
from clamp_reference.profile import (PHASES, MachineLimits, PositionSCurve, ProfileGenerator, ProfileParams,
                                     TimeRamp)

from reference_helpers import PERIOD_S, follow_ideally


# ---------------------------------------------------------------- ramp derivatives
@pytest.mark.parametrize('shape', ['cycloid', 'linear'])
def test_time_ramp_a_is_the_derivative_of_v(shape):
    ramp = TimeRamp(t0_s=0.2, duration_s=0.25, v0_mps=-1.1, v1_mps=-0.66, shape=shape)
    h = 1e-6
    ts = np.linspace(0.2 + 2 * h, 0.45 - 2 * h, 501)
    numeric = np.array([(ramp.at(t + h)[0] - ramp.at(t - h)[0]) / (2 * h) for t in ts])
    analytic = np.array([ramp.at(t)[1] for t in ts])
    assert np.max(np.abs(numeric - analytic)) < 1e-5 * np.max(np.abs(analytic))
    # end values, and (cycloid) zero acceleration at both ends
    assert ramp.at(0.2)[0] == pytest.approx(-1.1) and ramp.at(0.45)[0] == pytest.approx(-0.66)
    assert ramp.at(1.0) == (pytest.approx(-0.66), 0.0)
    if shape == 'cycloid':
        assert abs(ramp.at(0.2)[1]) < 1e-12 and abs(ramp.at(0.45 - 1e-12)[1]) < 1e-6
        assert max(analytic) == pytest.approx(2 * 0.44 / 0.25, rel=1e-3)   # peak 2 dv / T


def test_position_s_curve_a_is_dv_dq_times_v():
    curve = PositionSCurve(q0_m=1.35, length_m=0.258, v0_mps=1.0, v1_mps=0.2)
    h = 1e-7
    for q in np.linspace(1.351, 1.607, 97):
        v, a = curve.at(q)
        dv_dq = (curve.at(q + h)[0] - curve.at(q - h)[0]) / (2 * h)
        assert a == pytest.approx(dv_dq * v, rel=1e-5, abs=1e-9)
    assert curve.at(1.0)[0] == 1.0 and curve.at(1.7)[0] == pytest.approx(0.2)


def test_generator_a_ref_matches_numerical_derivative_along_an_ideal_run(ideal_cycle, stock):
    """a_ref vs the central difference of v_ref, wherever three consecutive ticks share a segment."""
    v = np.array([r.v_ref_mps for _, _, r in ideal_cycle])
    a = np.array([r.a_ref_mps2 for _, _, r in ideal_cycle])
    seg = [r.phase + '/' + r.segment for _, _, r in ideal_cycle]
    numeric = (v[2:] - v[:-2]) / (2 * PERIOD_S)
    same = np.array([seg[i] == seg[i + 1] == seg[i + 2] for i in range(len(v) - 2)])
    err = np.abs(numeric - a[1:-1])[same]
    assert same.sum() > 0.9 * len(same)
    # time ramps: O(T^2) error; position laws v = -k (q - q_end): the ideal follower lags one tick, a
    # relative error of order k T (k_lock = 20 1/s: 2 %); bound 2 k T, at least 3 %
    bound = max(0.03, 2.0 * max(stock.k_lock, 1.0 / stock.d_pos_open * stock.v_open_low) * PERIOD_S)
    assert np.max(err) < bound * np.max(np.abs(a)), np.max(err)
    time_ramp = np.array([s.split('/')[1] in ('acc', 'dec1', 'dec2', 'clamp_acc', 'ease') for s in seg[1:-1]]) & same
    # central difference of v on a cycloidal time ramp: error T^2/6 |a''| ~ 3e-4 of max|a| at 0.1 s ramps
    assert np.max(np.abs(numeric - a[1:-1])[time_ramp]) < 1e-3 * np.max(np.abs(a))


# ---------------------------------------------------------------- phase sequence and zones
def _transitions(run):
    phases = [r.phase for _, _, r in run]
    return [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]


def test_full_cycle_phase_sequence_and_zones(ideal_cycle, stock):
    assert _transitions(ideal_cycle) == ['closing', 'clamping', 'hold', 'easing', 'opening', 'done']
    t = np.array([x[0] for x in ideal_cycle])
    q = np.array([x[1] for x in ideal_cycle])
    refs = [x[2] for x in ideal_cycle]
    v = np.array([r.v_ref_mps for r in refs])
    phase = np.array([r.phase for r in refs])
    closing = phase == 'closing'
    assert np.all(v[closing] <= 0.0) and np.all(v[phase == 'opening'] >= 0.0)
    assert np.min(v) == pytest.approx(-stock.v_fast) and np.max(v) == pytest.approx(stock.v_open)
    lim = stock.limits
    # the reference speed is at the zone limits before the zones are reached
    assert np.all(np.abs(v[closing & (q <= lim.x_mp_m)]) <= stock.v_mp + 1e-12)
    assert np.all(np.abs(v[closing & (q <= lim.x_dk_m)]) <= stock.v_dk + 1e-12)
    # differential: on from the start, off from the deceleration to v_dk on, never again
    diff = np.array([r.differential_on for r in refs])
    assert diff[0] and not diff[q <= stock.q_dec2].any()
    first_off = int(np.argmin(diff))
    assert np.all(diff[:first_off]) and not np.any(diff[first_off:])
    # hold: v = 0, the lock is the position-loop target, it lasts t_hold
    hold = phase == 'hold'
    assert np.all(v[hold] == 0.0)
    assert all(r.target_position_m == stock.q_lock for r, h in zip(refs, hold) if h)
    assert (t[hold][-1] - t[hold][0] + PERIOD_S) == pytest.approx(stock.t_hold, abs=1.5 * PERIOD_S)
    assert all(r.target_position_m is None for r, p in zip(refs, phase) if p in ('closing', 'easing'))
    # done: at the open position, target kept, flagged done
    assert refs[-1].done and refs[-1].target_position_m == stock.q_open
    assert q[-1] == pytest.approx(stock.q_open, abs=stock.pos_tolerance + 1e-6)
    assert [p for p in PHASES if p in set(phase)] == ['closing', 'clamping', 'hold', 'easing', 'opening', 'done']


def test_closing_and_opening_scenarios(stock):
    closing = follow_ideally(stock, 'closing', stock.q_open)
    assert _transitions(closing) == ['closing', 'clamping', 'hold', 'done']
    assert closing[-1][2].target_position_m == stock.q_lock
    opening = follow_ideally(stock, 'opening', stock.q_lock)
    assert _transitions(opening) == ['easing', 'opening', 'done']
    assert opening[0][2].v_ref_mps == pytest.approx(stock.v_ease0)


def test_contact_flag_starts_clamping(stock):
    gen = ProfileGenerator(stock, 'closing')
    gen.step(0.0, 1.62)
    ref = gen.step(0.001, 0.25, die_kiss_contact=True)   # above the position trigger
    assert ref.phase == 'clamping' and not ref.differential_on


def test_deceleration_triggers_at_the_tuned_point(stock):
    """Moving q_dec1 later moves the start of the deceleration to that position."""
    for q_dec1, q_dec2 in ((0.75, 0.50), (0.70, 0.45)):
        run = follow_ideally(stock.with_decel_points(q_dec1=q_dec1, q_dec2=q_dec2), 'closing', stock.q_open)
        for name, point in (('dec1', q_dec1), ('dec2', q_dec2)):
            first = next(q for _, q, r in run if r.segment == name)
            assert point - stock.v_fast * PERIOD_S * 1.01 < first <= point


def test_reset_restarts(stock):
    gen = ProfileGenerator(stock, 'cycle')
    a = [gen.step(k * 1e-3, 1.62).v_ref_mps for k in range(50)]
    gen.reset()
    b = [gen.step(10 + k * 1e-3, 1.62).v_ref_mps for k in range(50)]
    assert a == pytest.approx(b, abs=1e-12) and a[-1] < -0.01


# ---------------------------------------------------------------- rejection
BAD = [
    ('q_dec1', 0.40),        # inside the mold protection zone it must protect
    ('q_dec2', 0.26),        # after die-kiss
    ('v_fast', 1.40),        # above the pump flow with the differential (~1.32 m/s)
    ('v_mp', 0.70),          # above the mold protection limit 0.68
    ('v_dk', 0.25),          # above the die-kiss limit 0.24
    ('v_clamp', 0.70),       # above the pump flow without the differential (~0.66 m/s)
    ('v_open', 1.40),        # above the pump flow into A_B
    ('t_dec1', 0.0),         # non-positive time
    ('t_hold', -1.0),
    ('t_dec1', 0.5),         # 0.44 m needed, only 0.25 m to q_dec2
    ('t_dec2', 0.6),         # 0.27 m needed, only 0.23 m to die-kiss
    ('t_acc_open', 2.0),     # 1.5 m needed, 1.165 m from the release to q_open_dec
    ('q_open_dec', 1.61),    # after q_open - d_pos_open
    ('q_diff_off', 0.30),    # differential still on in the mold protection zone
    ('q_open', 1.80),        # beyond the stroke
    ('q_contact', 0.27),
    ('v_fast', float('nan')),
]


@pytest.mark.parametrize('name,value', BAD)
def test_bad_parameters_are_rejected_naming_them(limits, name, value):
    with pytest.raises(ProfileError) as info:
        ProfileParams(limits=limits, **{name: value})
    assert info.value.parameter == name
    assert repr(name) in str(info.value)
    assert isinstance(info.value, ValueError)


def test_speed_limit_comes_from_the_spec(spec):
    """1.4 m/s is refused with 900 l/min but accepted with a 1300 l/min pump."""
    big = dataclasses.replace(spec, hydraulics=dataclasses.replace(spec.hydraulics,
                                                                  pump_max_flow_m3s=1300e-3 / 60))
    lim = MachineLimits.from_spec(big)
    a_rod = math.pi / 4 * spec.cylinder.rod_diameter_m ** 2       # A_A - A_B
    assert lim.max_speed_differential_mps == pytest.approx(1300e-3 / 60 / a_rod)
    assert ProfileParams(limits=lim, v_fast=1.4, t_dec1=0.2).v_fast == 1.4
    with pytest.raises(ProfileError, match='v_fast'):
        ProfileParams(limits=MachineLimits.from_spec(spec), v_fast=1.4, t_dec1=0.2)
    assert MachineLimits.from_spec(spec).max_speed_differential_mps == pytest.approx(1.32, abs=0.01)
    assert MachineLimits.from_spec(spec).max_speed_closing_mps == pytest.approx(0.66, abs=0.01)


def test_with_decel_points_revalidates(stock):
    moved = stock.with_decel_points(q_dec1=0.70, q_dec2=0.45, q_open_dec=1.40)
    assert moved.decel_points_m == {'q_dec1': 0.70, 'q_dec2': 0.45, 'q_open_dec': 1.40}
    assert stock.q_dec1 == 0.75                                   # original untouched
    with pytest.raises(ProfileError) as info:
        stock.with_decel_points(q_dec2=0.25)
    assert info.value.parameter == 'q_dec2'


def test_unknown_scenario_and_key(stock, limits):
    with pytest.raises(ScenarioError, match='sideways'):
        ProfileGenerator(stock, 'sideways')
    with pytest.raises(ProfileError, match='v_fats'):
        ProfileParams.from_values({'v_fats': 1.0}, limits)


# ---------------------------------------------------------------- the zone rules: one rule for both zones, an override
def _speed_at(trace, position_m) -> float:
    """|v_ref| of an ideally followed closing at the first tick whose measured position is at or past position_m."""
    return next(abs(ref.v_ref_mps) for _, q, ref in trace if q <= position_m)


def test_die_kiss_ramp_may_finish_inside_the_zone_when_the_reference_is_at_the_limit_there(limits):
    """The die-kiss zone limits the speed from x_dk on (section 2.2.2), as the mold protection zone does: a
    ramp to v_dk that ends a little inside the zone is accepted when the ideally followed reference is at or
    below 0.24 m/s at 0.27 m, and refused (naming t_dec2) when it is above."""
    q_dec2 = 0.4177                    # (v_mp + v_dk) / 2 t_dec2 = 155.7 mm: the ramp ends 2 mm inside the zone
    accepted = ProfileParams(limits=limits, q_dec1=0.5945, q_dec2=q_dec2)
    trace = follow_ideally(accepted, 'closing', 1.62)
    assert q_dec2 - 0.5 * (0.64 + 0.225) * 0.36 < limits.x_dk_m                # the ramp is unfinished at the zone
    assert _speed_at(trace, limits.x_dk_m) <= limits.v_dk_limit_mps + 2e-3     # one tick of the ideal follower
    late = 0.405
    trace_late = follow_ideally(ProfileParams(limits=limits, q_dec1=0.5945, q_dec2=late, allow_zone_violation=1.0),
                                'closing', 1.62)
    assert _speed_at(trace_late, limits.x_dk_m) > limits.v_dk_limit_mps       # this one really is too fast there
    with pytest.raises(ProfileError) as info:
        ProfileParams(limits=limits, q_dec1=0.5945, q_dec2=late)
    assert info.value.parameter == 't_dec2'


def test_the_ramp_to_v_dk_must_still_end_before_the_clamping_trigger(limits):
    """Waived zone rules keep the physics: the ramp to v_dk must fit before q_contact + clamp_margin."""
    with pytest.raises(ProfileError) as info:      # 0.2595 m needed, 0.5 - 0.1781 = 0.3219 m to the trigger
        ProfileParams(limits=limits, t_dec2=0.8, allow_zone_violation=1.0)
    assert info.value.parameter == 't_dec2'


def test_zone_override_is_off_by_default_and_lets_a_late_profile_run_into_both_zones(limits):
    """Table 4-1 run 3 ("deceleration started too late"): refused unless allow_zone_violation = 1; with it the
    ideally followed reference itself enters both zones above their limits."""
    late = {'q_dec1': 0.5645, 'q_dec2': 0.3957}     # the tuned points (30 / 20 mm) moved 30 mm later
    assert ProfileParams(limits=limits).allow_zone_violation == 0.0
    with pytest.raises(ProfileError):
        ProfileParams(limits=limits, **late)
    bad = ProfileParams(limits=limits, allow_zone_violation=1.0, **late)
    trace = follow_ideally(bad, 'closing', 1.62)
    assert _speed_at(trace, limits.x_mp_m) > limits.v_mp_limit_mps
    assert _speed_at(trace, limits.x_dk_m) > limits.v_dk_limit_mps
    assert trace[-1][2].done                        # the bad profile still runs to its end
    for inside in ({'q_dec1': 0.40, 'q_dec2': 0.35}, {'q_dec2': 0.26, 't_dec2': 0.1}):   # points inside the zones
        with pytest.raises(ProfileError):
            ProfileParams(limits=limits, **inside)
        assert ProfileParams(limits=limits, allow_zone_violation=1.0, **inside).q_dec2 == inside['q_dec2']
