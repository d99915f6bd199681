"""The lock declared at d_pos_lock while the lock law goes on in the hold (profile ``d_lock_law_end``) and the final
opening positioning gain (``k_open_pos``), fvc5: the flow-valve chain's reference declares the lock where the stock's
does (3 mm) and keeps the approach it had (the lock law down to 0.5 mm, then v_ref 0 and the position loop).

Criteria: v_ref continuous at the clamping -> hold switch (the lock law's own value: no step but the law's own change
over one tick), the law ends at d_lock_law_end (then v_ref 0 and target q_lock for the rest of the hold), the hold time
still t_hold from the switch, an ideal follower at the lock within the 1.0 +- 0.25 mm tolerance; the same motion as the
hold declared at d_lock_law_end itself, only the hold's start earlier; bad values refused naming the parameter."""
import dataclasses
import math

import numpy as np
import pytest

from clamp_reference.errors import ProfileError
from clamp_reference.profile import ProfileGenerator

from reference_helpers import PERIOD_S, follow_ideally


@pytest.fixture(scope='module')
def law(stock):
    return dataclasses.replace(stock, d_pos_lock=0.003, d_lock_law_end=0.0005, v_clamp=0.42)


def _first(run, phase):
    return next(i for i, (_, _, r) in enumerate(run) if r.phase == phase)


def test_v_ref_is_continuous_at_the_hold_switch(law):
    run = follow_ideally(law, 'closing', law.q_open)
    i = _first(run, 'hold')
    before, first = run[i - 1][2], run[i][2]
    assert before.phase == 'clamping' and before.segment == 'lock'
    d_m = run[i][1] - law.q_lock                      # the measured distance at the switch: <= d_pos_lock
    assert 0.0 < d_m <= law.d_pos_lock
    assert first.v_ref_mps == pytest.approx(-law.k_lock * d_m, rel=1e-12)
    assert first.target_position_m == law.q_lock
    # one tick of the law: |dv| = k |v| T (2 % at 20 1/s); without the law in the hold it steps by all of |v| (60 mm/s)
    assert abs(first.v_ref_mps - before.v_ref_mps) <= 1.05 * law.k_lock * PERIOD_S * abs(before.v_ref_mps)
    stock_like = follow_ideally(dataclasses.replace(law, d_lock_law_end=0.0), 'closing', law.q_open)
    j = _first(stock_like, 'hold')
    assert stock_like[j][2].v_ref_mps == 0.0 and abs(stock_like[j - 1][2].v_ref_mps) > 0.05


def test_the_law_ends_at_d_lock_law_end_and_the_hold_lasts_t_hold(law):
    run = follow_ideally(law, 'cycle', law.q_open)
    i = _first(run, 'hold')
    hold = [(q, r) for _, q, r in run[i:] if r.phase == 'hold']
    moving = np.array([r.v_ref_mps != 0.0 for _, r in hold])
    end = int(np.argmin(moving))
    assert moving[:end].all() and not moving[end:].any()
    # while it moves, the law on the measurement; it ends at the first measurement within d_lock_law_end
    for q, r in hold[:end]:
        assert q - law.q_lock > law.d_lock_law_end
        assert r.v_ref_mps == pytest.approx(-law.k_lock * (q - law.q_lock), rel=1e-12)
    assert hold[end][0] - law.q_lock <= law.d_lock_law_end
    assert all(r.target_position_m == law.q_lock for _, r in hold)
    # law from 3 mm to 0.5 mm: ln(6) / k = 90 ms, the rest of the 1 s hold stands
    assert end * PERIOD_S == pytest.approx(math.log(law.d_pos_lock / law.d_lock_law_end) / law.k_lock, abs=0.005)
    assert len(hold) * PERIOD_S == pytest.approx(law.t_hold, abs=1.5 * PERIOD_S)
    # the ideal follower stands where the law ended: 0.5 mm from q_lock (the controller's position loop finishes it)
    assert abs(hold[-1][0] - law.q_lock) <= law.d_lock_law_end


def test_the_motion_is_the_late_holds_the_hold_starts_earlier(law):
    """The reference's velocity with the law in the hold is the one of a hold declared at d_lock_law_end (as the
    flow-valve profile had before, d_pos_lock 0.5 mm): tick for tick through clamping and the law; the hold (and so
    the easing, t_hold after it) starts ln(d_pos_lock / d_lock_law_end) / k_lock earlier."""
    late = dataclasses.replace(law, d_pos_lock=law.d_lock_law_end, d_lock_law_end=0.0)
    a, b = follow_ideally(law, 'cycle', law.q_open), follow_ideally(late, 'cycle', law.q_open)
    end_a = next(i for i, (_, _, r) in enumerate(a) if r.phase == 'hold' and r.v_ref_mps == 0.0)
    end_b = _first(b, 'hold')
    assert end_a == end_b
    assert [r.v_ref_mps for _, _, r in a[:end_a]] == [r.v_ref_mps for _, _, r in b[:end_b]]
    earlier_s = (_first(b, 'easing') - _first(a, 'easing')) * PERIOD_S
    assert earlier_s == pytest.approx(math.log(law.d_pos_lock / law.d_lock_law_end) / law.k_lock, abs=0.005)


def test_d_lock_law_end_must_be_below_d_pos_lock(stock):
    with pytest.raises(ProfileError, match='d_lock_law_end'):
        dataclasses.replace(stock, d_pos_lock=0.003, d_lock_law_end=0.003)


def test_the_final_opening_law_with_k_open_pos(stock):
    times = {}
    for k_open in (0.0, 20.0):
        params = dataclasses.replace(stock, k_open_pos=k_open)
        gen = ProfileGenerator(params, 'opening')
        q, refs = params.q_lock, []
        for k in range(20000):
            r = gen.step(k * PERIOD_S, q)
            refs.append((q, r))
            q += r.v_ref_mps * PERIOD_S
            if r.done:
                break
        pos = [(q_m, r) for q_m, r in refs if r.segment == 'position']
        gain = k_open or params.v_open_low / params.d_pos_open
        for q_m, r in pos:
            assert r.v_ref_mps == pytest.approx(min(params.v_open_low, gain * (params.q_open - q_m)), rel=1e-12)
            assert r.target_position_m == params.q_open
        # continuous where the S-curve hands over (it ends at v_open_low at q_open - d_pos_open)
        i = next(i for i, (_, r) in enumerate(refs) if r.segment == 'position')
        assert refs[i][1].v_ref_mps == pytest.approx(refs[i - 1][1].v_ref_mps, abs=2e-3)
        times[k_open] = sum(1 for q_m, _ in pos if params.q_open - q_m > 0.002) * PERIOD_S
    # from q_open - d_pos_open (12 mm) to 2 mm before q_open: the linear law ln(6) / 16.7 = 0.107 s; at 20 1/s
    # v_open_low to 10 mm, then ln(5) / 20: 0.010 + 0.080 = 0.090 s
    assert times[0.0] == pytest.approx(math.log(6.0) / (stock.v_open_low / stock.d_pos_open), abs=0.003)
    assert times[20.0] == pytest.approx((0.012 - 0.010) / 0.2 + math.log(5.0) / 20.0, abs=0.003)


def test_the_new_parameters_default_to_the_stock_reference(stock):
    # the table's defaults are the stock (sidecar) reference: the hold stands at q_lock from its start
    assert stock.d_lock_law_end == 0.0 and stock.k_open_pos == 0.0
    hold = [r for _, _, r in follow_ideally(stock, 'cycle', stock.q_open) if r.phase == 'hold']
    assert hold and all(r.v_ref_mps == 0.0 and r.target_position_m == stock.q_lock for r in hold)
