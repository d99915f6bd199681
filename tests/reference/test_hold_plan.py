"""The hold that continues the lock law (profile ``hold_plan``) and the final opening positioning gain (``k_open_pos``),
fvc5: the reference of the flow-valve chain declares the lock at the stock's d_pos_lock (3 mm) and keeps approaching.

Criteria: v_ref continuous at the clamping -> hold switch (the lock law's own value, within one tick's change of the
law), the planned trajectory lands on q_lock (an ideal follower ends within the 0.25 mm lock tolerance, here within
5 % of the distance left at the switch), v_ref is the time derivative of the planned target, the hold time is still
t_hold from the switch, and with a quantised measurement (the 0.49 mm ADC) the plan has no steps where the
position law has them."""
import dataclasses
import math

import numpy as np
import pytest

from clamp_reference.profile import ProfileGenerator

from reference_helpers import PERIOD_S, follow_ideally

ADC_STEP_M = 0.4883e-3        # the position ADC's step (the project's 12-bit position over the stroke)


@pytest.fixture(scope='module')
def planned(stock):
    return dataclasses.replace(stock, hold_plan=1.0, d_pos_lock=0.003, k_lock=25.0, v_clamp=0.42)


def _hold_switch(run):
    i = next(i for i, (_, _, r) in enumerate(run) if r.phase == 'hold')
    return i, run[i - 1][2], run[i][2]


def test_v_ref_is_continuous_at_the_hold_switch(planned):
    run = follow_ideally(planned, 'closing', planned.q_open)
    i, before, first = _hold_switch(run)
    assert before.phase == 'clamping' and before.segment == 'lock'
    # the lock law's value at the switch: |v| = k_lock D, D the measured distance to q_lock (<= d_pos_lock)
    d_m = run[i][1] - planned.q_lock
    assert 0.0 < d_m <= planned.d_pos_lock
    assert first.v_ref_mps == pytest.approx(-planned.k_lock * d_m, rel=1e-9)
    # one tick of the law: |dv| = k |v| T (2.5 % at 25 1/s); the stock hold steps by all of |v| (75 mm/s here)
    assert abs(first.v_ref_mps - before.v_ref_mps) <= 1.05 * planned.k_lock * PERIOD_S * abs(before.v_ref_mps)
    stock_run = follow_ideally(dataclasses.replace(planned, hold_plan=0.0), 'closing', planned.q_open)
    _, b0, f0 = _hold_switch(stock_run)
    assert f0.v_ref_mps == 0.0 and abs(b0.v_ref_mps) > 0.05


def test_the_plan_lands_on_the_lock_position_and_v_ref_is_its_derivative(planned):
    run = follow_ideally(planned, 'cycle', planned.q_open)
    i, _, _ = _hold_switch(run)
    hold = [(t, q, r) for t, q, r in run[i:] if r.phase == 'hold']
    target = np.array([r.target_position_m for _, _, r in hold])
    v = np.array([r.v_ref_mps for _, _, r in hold])
    moving = v != 0.0
    assert moving[0] and moving.sum() > 50
    # v_ref = d target / dt (central difference of the exponential: relative error (k T)^2 / 6)
    dt = np.gradient(target[moving], PERIOD_S)[1:-1]
    assert np.max(np.abs(dt - v[moving][1:-1])) < 1e-3 * np.max(np.abs(v))
    # the plan ends within 1 % of D of q_lock, then the stock hold: v 0, target q_lock for the rest of the hold
    d0 = target[0] - planned.q_lock
    end = int(np.argmin(moving))
    assert not moving[end:].any() and np.all(target[end:] == planned.q_lock)
    assert abs(v[end - 1]) <= planned.k_lock * 0.011 * d0
    assert (len(hold) - end) * PERIOD_S > 0.7          # a constant-reference stretch of > 0.7 s in the 1 s hold
    # the ideal follower (q += v_ref T) is at the lock: D is the measurement of the tick before (one tick, k T D, short
    # of where the follower is) and the follower's Euler sum adds k T D / 2: 3.75 % of D at 25 1/s (0.11 mm of 3 mm),
    # inside the 1.0 +- 0.25 mm tolerance
    q_end = run[i + len(hold)][1]
    assert abs(q_end - planned.q_lock) < 0.05 * d0
    # the hold time is still t_hold from the switch
    assert len(hold) * PERIOD_S == pytest.approx(planned.t_hold, abs=1.5 * PERIOD_S)


def test_the_plan_is_smooth_on_a_quantised_measurement(planned):
    """A follower whose measurement is the ADC level: the lock law in clamping steps with each 0.49 mm level (k x
    0.49 mm = 12 mm/s), the planned hold does not (its change per tick is k T |v|)."""
    gen = ProfileGenerator(planned, 'closing')
    q, meas, refs = planned.q_open, planned.q_open, []
    for k in range(20000):
        r = gen.step(k * PERIOD_S, meas)
        refs.append(r)
        meas = round(q / ADC_STEP_M) * ADC_STEP_M
        q += r.v_ref_mps * PERIOD_S
        if r.done:
            break
    v = np.array([r.v_ref_mps for r in refs])
    ph = np.array([r.phase for r in refs])
    seg = np.array([r.segment for r in refs])
    dv = np.abs(np.diff(v))
    lock = (seg[1:] == 'lock') & (seg[:-1] == 'lock')
    hold = (ph[1:] == 'hold') & (ph[:-1] == 'hold')
    switch = (ph[1:] == 'hold') & (ph[:-1] == 'clamping')
    assert dv[lock].max() > 0.8 * planned.k_lock * ADC_STEP_M                 # the position law's steps
    assert dv[hold].max() <= 1.05 * planned.k_lock * PERIOD_S * np.abs(v[1:][hold]).max() + 1e-12
    assert dv[switch].max() <= planned.k_lock * ADC_STEP_M + 1e-9             # at most one level of the law
    # the plan reaches the lock (true position) within the tolerance
    assert abs(q - planned.q_lock) < 0.25e-3


def test_the_final_opening_law_with_k_open_pos(stock):
    faster = dataclasses.replace(stock, k_open_pos=25.0)
    for params in (stock, faster):
        gen = ProfileGenerator(params, 'opening')
        q, refs = params.q_lock, []
        for k in range(20000):
            r = gen.step(k * PERIOD_S, q)
            refs.append((q, r))
            q += r.v_ref_mps * PERIOD_S
            if r.done:
                break
        pos = [(q, r) for q, r in refs if r.segment == 'position']
        gain = params.k_open_pos or params.v_open_low / params.d_pos_open
        for q_m, r in pos:
            assert r.v_ref_mps == pytest.approx(min(params.v_open_low, gain * (params.q_open - q_m)), rel=1e-12)
            assert r.target_position_m == params.q_open
        # continuous where the S-curve hands over (it ends at v_open_low at q_open - d_pos_open)
        i = next(i for i, (_, r) in enumerate(refs) if r.segment == 'position')
        assert refs[i][1].v_ref_mps == pytest.approx(refs[i - 1][1].v_ref_mps, abs=2e-3)
        params_time = sum(1 for q_m, _ in pos if params.q_open - q_m > 0.002) * PERIOD_S
        if params is stock:
            slow = params_time
    # from q_open - d_pos_open to 2 mm before q_open: the linear law ln(6) / 16.7 = 0.107 s, the faster one holds
    # v_open_low to 8 mm, then ln(4) / 25: 0.020 + 0.055 = 0.075 s
    assert slow == pytest.approx(math.log(6.0) / (stock.v_open_low / stock.d_pos_open), abs=0.003)
    assert params_time == pytest.approx((0.012 - 0.008) / 0.2 + math.log(4.0) / 25.0, abs=0.003)


def test_the_new_parameters_default_to_the_stock_reference(stock):
    # the table's defaults are the stock (sidecar) reference: the hold stands at q_lock from its start
    assert stock.hold_plan == 0.0 and stock.k_open_pos == 0.0
    hold = [r for _, _, r in follow_ideally(stock, 'cycle', stock.q_open) if r.phase == 'hold']
    assert hold and all(r.v_ref_mps == 0.0 and r.target_position_m == stock.q_lock for r in hold)
