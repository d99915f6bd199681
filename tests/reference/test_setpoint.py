"""Lockstep rule R_k = ref(M_{k-1}, t_k) and the /reference/setpoint layout."""
import math

import pytest

from clamp_io import topics
from clamp_reference.profile import ProfileGenerator
from clamp_reference.setpoint import SETPOINT_FIELDS, ReferenceStepper, phases_agree_with_topic_table


def _meas(seq, q):
    data = [math.nan] * len(topics.MEASUREMENT_FIELDS)
    data[topics.MEASUREMENT_FIELDS.index('seq')] = seq
    data[topics.MEASUREMENT_FIELDS.index('tick')] = seq
    data[topics.MEASUREMENT_FIELDS.index('crosshead_position_m')] = q
    return data


def test_layout_extends_the_topic_table():
    assert SETPOINT_FIELDS[:len(topics.REFERENCE_FIELDS)] == topics.REFERENCE_FIELDS
    assert 'target_position_m' in SETPOINT_FIELDS
    assert phases_agree_with_topic_table()


def test_tick_k_waits_for_the_measurement_of_tick_k_minus_1(stock):
    st = ReferenceStepper(ProfileGenerator(stock, 'closing'), 1e-3, stock.q_open)
    out = st.on_clock(0)                     # tick 0 needs no measurement
    assert len(out) == 1 and out[0][SETPOINT_FIELDS.index('tick')] == 0
    assert st.on_clock(1) == []            # tick 1 needs M_0
    out = st.on_measurement(_meas(0, 1.62))
    assert [o[SETPOINT_FIELDS.index('tick')] for o in out] == [1]
    phase = out[0][SETPOINT_FIELDS.index('phase_code')]
    assert topics.PHASE_NAMES[int(phase)] == 'closing'
    assert math.isnan(out[0][SETPOINT_FIELDS.index('target_position_m')])
    # a measurement that arrives before its clock tick is used at the next tick
    st.on_measurement(_meas(1, 0.70))          # below q_dec1: the deceleration must start at tick 2
    out = st.on_clock(2)
    assert len(out) == 1 and st.last_reference.segment == 'dec1'


def test_lost_measurement_uses_the_previous_one(stock):
    st = ReferenceStepper(ProfileGenerator(stock, 'closing'), 1e-3, stock.q_open)
    st.on_clock(0)
    st.on_measurement(_meas(0, 1.62))
    st.on_clock(1)
    assert st.on_clock(2) == []            # waits for M_1 ...
    out = st.on_measurement(_meas(2, 1.61))    # ... which is lost: M_2 arrived
    assert len(out) == 1 and st.stale_ticks == 1
    out = st.on_clock(3)                   # tick 3 uses M_2
    assert len(out) == 1 and st.stale_ticks == 1


def test_every_phase_decodes_with_the_topic_table(stock):
    """Every transported phase_code is valid for clamp_io.topics.phase_name (done travels in 'done')."""
    from clamp_reference.setpoint import pack_setpoint
    from reference_helpers import follow_ideally
    run = follow_ideally(stock, 'cycle', stock.q_open)
    seen = set()
    for k, (_, _, ref) in enumerate(run):
        data = pack_setpoint(k, k, ref)
        name = topics.phase_name(data[SETPOINT_FIELDS.index('phase_code')])
        assert name == ref.phase or (ref.phase == 'done' and data[SETPOINT_FIELDS.index('done')] == 1.0)
        seen.add(ref.phase)
    assert seen == {'closing', 'clamping', 'hold', 'easing', 'opening', 'done'}


def _command(tick, hold_request):
    layout = topics.COMMAND_FIELDS + topics.COMMAND_DIAGNOSTIC_FIELDS
    data = [0.0] * len(layout)
    data[layout.index('seq')] = data[layout.index('tick')] = tick
    data[layout.index('hold_request')] = 1.0 if hold_request else 0.0
    return data


def _to_clamping(gen, p, k=0):
    """From tick k: the position jumps to the clamping trigger after 5 ticks; returns the tick after clamping
    started."""
    k0, q = k, p.q_open
    while gen.phase != 'clamping':
        gen.step(k * 1e-3, q if k < k0 + 5 else p.q_contact + p.clamp_margin)
        k += 1
    return k


def test_a_hold_request_on_the_command_telegram_starts_the_hold_from_the_controllers_tick(stock):
    """hold_by_controller: the position trigger d_pos_lock is off (q <= q_lock the fallback); the hold starts at
    the next setpoint after the controller's request of tick j, and the hold time counts from t_j (easing at
    t_j + t_hold). A telegram without the request, or one that ends after the prefix, changes nothing."""
    from dataclasses import replace
    p = replace(stock, hold_by_controller=1.0)
    st = ReferenceStepper(ProfileGenerator(p, 'cycle'), 1e-3, p.q_open)
    k = _to_clamping(st.generator, p)
    q_inside = p.q_lock + 0.5 * p.d_pos_lock                # inside d_pos_lock: no hold without the request
    st.generator.step(k * 1e-3, q_inside)
    assert st.generator.phase == 'clamping'
    st.on_command(_command(k, False))
    st.on_command(_command(k, True)[:len(topics.COMMAND_FIELDS)])
    corrupted = _command(k, True)
    corrupted[topics.COMMAND_FIELDS.index('tick')] = math.nan
    st.on_command(corrupted)
    assert st.generator.step((k + 1) * 1e-3, q_inside).phase == 'clamping'
    j = k + 1
    st.on_command(_command(j, True))
    assert st.generator.step((j + 1) * 1e-3, q_inside).phase == 'hold'
    n = int(round(p.t_hold / 1e-3))
    assert st.generator.step((j + n - 1) * 1e-3, p.q_lock).phase == 'hold'
    assert st.generator.step((j + n) * 1e-3, p.q_lock).phase == 'easing'


def test_without_hold_by_controller_the_position_trigger_stays_and_a_request_outside_clamping_is_ignored(stock):
    gen = ProfileGenerator(stock, 'cycle')
    gen.step(0.0, stock.q_open)
    gen.request_hold(0.0)                                   # closing: ignored
    assert gen.step(1e-3, stock.q_open).phase == 'closing'
    k = _to_clamping(gen, stock, 2)
    assert gen.step(k * 1e-3, stock.q_lock + 0.5 * stock.d_pos_lock).phase == 'hold'   # d_pos_lock as before
    from dataclasses import replace
    p = replace(stock, hold_by_controller=1.0)
    gen = ProfileGenerator(p, 'cycle')
    k = _to_clamping(gen, p)
    assert gen.step(k * 1e-3, p.q_lock + 1e-5).phase == 'clamping'
    assert gen.step((k + 1) * 1e-3, p.q_lock).phase == 'hold'                        # the fallback
