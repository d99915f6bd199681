"""The replica of the sidecar stock controller (clamp_controller.stock): against the recordings, held out, and its
parts. Thresholds: the issue's target (0.05 V RMS per phase) and the rules of docs/stock_controller.md."""
import json
import math

import numpy as np
import pytest

from clamp_controller.errors import ControllerParamError
from clamp_controller.lockstep import ControllerStepper, build_stepper
from clamp_controller.params import PARAMS, ControllerParams
from clamp_controller.stock import (REPLAY_PHASES, StockController, fit_switch_constants, phase_errors, replay,
                                    sidecar_values)
from clamp_controller.telegrams import ReferenceSample
from project_data import MEASUREMENTS

TARGET_RMS_V = 0.05                 # issue 13, must-show 1
DAC_STEP_V = 20.0 / 4096.0
T = 1e-3


def _sidecar(name='M01'):
    return json.loads((MEASUREMENTS / f'{name}.json').read_text())


def _params(**changes):
    values = {p.name: p.default for p in PARAMS}
    values.update(control_law='sidecar_stock', **changes)
    return ControllerParams(values)


def _ref(phase, v_ref=0.0, diff=False, k=0):
    return ReferenceSample(0, k, v_ref, 0.0, phase, diff, False)


# ---- against the recordings, held out ---------------------------------------------------------------------

@pytest.mark.parametrize('fit_ids, judge_ids', [(('M01', 'M03', 'M05'), ('M02', 'M04')),
                                                (('M02', 'M04'), ('M01', 'M03', 'M05'))])
def test_replica_reproduces_held_out_valve_command_per_phase(fit_ids, judge_ids):
    from clamp_analysis.measurement import load_measurement

    def samples(m):
        return (m.crosshead_position_m, m.reference_velocity_mps, m.phase, m.differential_on, m.valve_command_v)

    meas = {i: load_measurement(MEASUREMENTS / f'{i}.csv') for i in fit_ids + judge_ids}
    fitted = fit_switch_constants(ControllerParams(sidecar_values(meas[fit_ids[0]].sidecar)),
                                  [samples(meas[i]) for i in fit_ids])
    for i in judge_ids:
        params = ControllerParams({**sidecar_values(meas[i].sidecar), **{k: v for k, v in fitted.items()
                                                                         if k.startswith('stock_')}})
        q, v, ph, diff, u = samples(meas[i])
        err = phase_errors(u, replay(params, q, v, ph, diff), ph)
        assert set(err) == set(REPLAY_PHASES), i
        for phase, e in err.items():
            assert e['rms_v'] <= TARGET_RMS_V, (i, phase, e)


# ---- its parts --------------------------------------------------------------------------------------------

def test_gain_schedule_rules():
    ctrl = StockController(_params())
    # differential on: Kp_slow (|v|/v_sched_lo)^diff_exp, capped at Kp_diff
    assert ctrl.kp_schedule('closing', 0.48, True) == ('diff', pytest.approx(1.0 * 2.0 ** 2))
    assert ctrl.kp_schedule('closing', 0.12, True)[1] == pytest.approx(1.0)           # below v_sched_lo
    assert ctrl.kp_schedule('closing', 1.2, True)[1] == pytest.approx(20.0)           # 25 -> cap
    # differential off: linear in the speed, capped at Kp_max
    assert ctrl.kp_schedule('closing', 0.30, False) == ('closing', pytest.approx(1.25))
    assert ctrl.kp_schedule('closing', 0.66, False)[1] == pytest.approx(1.5)
    # easing and opening: the same line, capped at Kp_max_open (reached at 0.6 m/s)
    assert ctrl.kp_schedule('easing', 0.5, False) == ('opening', pytest.approx(0.5 / 0.24))
    assert ctrl.kp_schedule('opening', 1.0, False)[1] == pytest.approx(2.5)
    assert ctrl.kp_schedule('clamping', 0.5, False) == ('clamping', pytest.approx(1.5))


def test_pi_law_and_dac_on_a_still_crosshead():
    """v_est = 0 at rest: u_0 = Kp e, u_1 = Kp e + T Kp/Ti e (forward Euler), on the 20/4096 V DAC grid."""
    ctrl = StockController(_params())
    ctrl.reset(1.0)
    v_ref = -0.1                                      # below v_sched_lo: Kp = Kp_slow = 1, Ti = Ti_diff 0.15
    u0 = ctrl.step(0.0, 1.0, _ref('closing', v_ref, True))
    u1 = ctrl.step(T, 1.0, _ref('closing', v_ref, True))
    e = 0.0 - v_ref
    assert u0.u_pid_v == pytest.approx(1.0 * e)
    assert u1.u_pid_v == pytest.approx(1.0 * e + T * 1.0 / 0.15 * e)
    for c in (u0, u1):
        assert c.valve_v / DAC_STEP_V == pytest.approx(round(c.valve_v / DAC_STEP_V), abs=1e-9)
        assert abs(c.valve_v - c.u_pid_v) <= DAC_STEP_V / 2 + 1e-12


def test_dac_limits_and_closing_cap():
    ctrl = StockController(_params())
    ctrl.reset(1.0)
    big = ctrl.step(0.0, 1.0, _ref('closing', -2.0, True))        # differential on: +-10 V, top code 2047
    assert big.valve_v == pytest.approx(2047 * DAC_STEP_V)
    ctrl = StockController(_params())
    ctrl.reset(1.0)
    for k in range(50):                                              # differential off: the 5 V closing cap
        c = ctrl.step(k * T, 1.0, _ref('closing', -2.0, False))
        assert c.valve_v <= 5.0 + 1e-12
    assert c.valve_v == pytest.approx(5.0)
    ctrl = StockController(_params())
    ctrl.reset(1.0)
    assert ctrl.step(0.0, 1.0, _ref('opening', 5.0)).valve_v == pytest.approx(-10.0)   # 2.5 x 5 m/s: limited


def test_differential_switch_relaxes_the_integral_part():
    """At rest with e = 0 the output is the integral part: after the switch it relaxes from I to s I with tau."""
    p = _params(stock_diff_switch_scale=0.7, stock_tau_switch_s=0.06)
    ctrl = StockController(p)
    ctrl.reset(1.0)
    ctrl.step(0.0, 1.0, _ref('closing', 0.0, True))
    ctrl.pid.reset(integral=4.0)
    ctrl.step(T, 1.0, _ref('closing', 0.0, True))
    n = 60
    for k in range(n):
        c = ctrl.step((2 + k) * T, 1.0, _ref('closing', 0.0, False))
    expected = 4.0 * (0.7 + 0.3 * math.exp(-n * T / 0.06))
    assert c.u_pid_v + c.u_ff_v == pytest.approx(expected, rel=1e-9)


def test_hold_soft_stop_then_easing_from_an_empty_integrator():
    p = _params()
    ctrl = StockController(p)
    ctrl.reset(0.003)
    for k in range(20):
        last = ctrl.step(k * T, 0.003, _ref('clamping', -0.1))
    u = last.u_pid_v
    for k in range(5):
        c = ctrl.step((20 + k) * T, 0.003, _ref('hold'))
        u *= math.exp(-T / p.stock_tau_soft_stop_s)
        assert c.u_pid_v == pytest.approx(u, rel=1e-12)
    c = ctrl.step(25 * T, 0.003, _ref('easing', 0.02))
    assert c.u_pid_v == pytest.approx(-1.0 * 0.02, abs=1e-3)      # Kp_slow e, I = 0 (v_est ~ 0 at rest)
    assert c.valve_v == pytest.approx(-4 * DAC_STEP_V)


def test_final_opening_positioning_is_bumpless_and_ends_in_a_soft_stop():
    p = _params()
    ctrl = StockController(p)
    q_entry = p.stock_q_open_m - p.stock_d_pos_open_m
    ctrl.reset(q_entry - 0.001)
    for k in range(30):
        before = ctrl.step(k * T, q_entry - 0.001, _ref('opening', 0.2))
    entry = ctrl.step(30 * T, q_entry, _ref('opening', 0.2))
    assert entry.segment == 'positioning'
    # u = Kp_slow kx_open (q - q_open) + bias, bias = last command - P: the command is continuous
    assert entry.u_pid_v + entry.u_ff_v == pytest.approx(before.u_pid_v, abs=1e-12)
    after = ctrl.step(31 * T, q_entry, _ref('opening', 0.0))
    assert after.segment == 'soft_stop'
    assert after.u_pid_v == pytest.approx((entry.u_pid_v + entry.u_ff_v) * math.exp(-T / p.stock_tau_soft_stop_s))


def test_phase_errors_per_phase():
    err = phase_errors([0.0, 0.0, 1.0, 1.0], [0.0, 0.3, 1.0, 0.6], ['closing', 'closing', 'hold', 'hold'])
    assert err['closing']['rms_v'] == pytest.approx(math.sqrt(0.09 / 2))
    assert err['hold']['max_abs_v'] == pytest.approx(0.4)
    assert set(err) == {'closing', 'hold'}


# ---- sidecar loader and selection -------------------------------------------------------------------------

def test_sidecar_values_take_the_sidecar_gains():
    sc = _sidecar()
    values = sidecar_values(sc)
    pid = sc['controller']['pid']
    assert values['control_law'] == 'sidecar_stock'
    assert values['stock_kp_diff'] == pid['Kp_diff'] and values['stock_ti_sched_s'] == pid['Ti_sched']
    assert values['stock_kx_open_per_s'] == sc['profile']['kx_open']
    assert 'stock_diff_switch_scale' not in values                      # the fitted default stays
    kept = sidecar_values(sc, keep_sidecar_switch=True)
    assert kept['stock_diff_switch_scale'] == pid['diff_switch_scale']
    assert kept['stock_tau_switch_s'] == pid['tau_switch']


@pytest.mark.parametrize('mutate, words', [
    (lambda sc: sc['controller']['pid'].update(Kd=0.1), "unknown key(s) ['Kd']"),
    (lambda sc: sc['controller']['pid'].pop('Ti_sched'), "lacks ['Ti_sched']"),
    (lambda sc: sc['controller']['pid'].update(Kp_diff='fast'), 'controller.pid.Kp_diff'),
    (lambda sc: sc['controller']['pid'].update(Td=0.01), 'stock_td_s'),
    (lambda sc: sc['sensors']['valve_dac'].update(bits=16), 'valve_dac'),
    (lambda sc: sc['io_timing'].update(period_s=0.002), 'period_s'),
    (lambda sc: sc['controller'].update(velocity_estimate='SVF 50 Hz'), 'velocity_estimate'),
    (lambda sc: sc['profile'].pop('kx_open'), "'kx_open'"),
    (lambda sc: sc.pop('controller'), "'controller' block"),
])
def test_sidecar_values_refuse_what_the_replica_does_not_implement(mutate, words):
    sc = _sidecar()
    mutate(sc)
    with pytest.raises(ControllerParamError) as info:
        sidecar_values(sc)
    assert words in str(info.value)
    assert '\n' not in str(info.value)


def test_control_law_is_checked_and_selects_the_replica():
    with pytest.raises(ControllerParamError, match='control_law'):
        ControllerParams({'control_law': 'stock'})
    values = {p.name: p.default for p in PARAMS}
    stepper = build_stepper({**values, 'control_law': 'sidecar_stock'})
    assert isinstance(stepper, ControllerStepper) and isinstance(stepper.controller, StockController)
    assert not isinstance(build_stepper(values).controller, StockController)          # project = default
    assert ControllerParams().control_law == 'project'


def test_stepper_runs_the_replica_on_the_telegrams_of_the_previous_tick():
    """Through the ControllerStepper (node and in-process loop): U_k = replica(M_{k-1}, R_{k-1})."""
    from clamp_io import topics
    values = {p.name: p.default for p in PARAMS}
    stepper = build_stepper({**values, 'control_law': 'sidecar_stock'})
    twin = StockController(_params())
    positions = [1.62, 1.62, 1.6195, 1.619, 1.618, 1.6165]
    v_refs = [0.0, -0.01, -0.03, -0.06, -0.1, -0.15]
    for k, (q, v) in enumerate(zip(positions, v_refs)):
        out = stepper.on_clock(k)
        m = {'seq': k, 'tick': k, 'crosshead_position_m': q, 'p_a_pa': 1e6, 'p_b_pa': 2e6, 'cylinder_force_n': 0.0}
        r = {'seq': k, 'tick': k, 'v_ref_mps': v, 'a_ref_mps2': 0.0, 'phase_code': topics.phase_code('closing'),
             'differential_on': 1.0, 'done': 0.0, 'target_position_m': math.nan}
        (tick, _, cmd), = out                       # tick k is due at once: M_{k-1}, R_{k-1} are in
        assert tick == k
        if k > 0:
            expected = twin.step(k * T, positions[k - 1], _ref('closing', v_refs[k - 1], True))
            assert cmd.valve_v == expected.valve_v and cmd.u_pid_v == expected.u_pid_v
        assert stepper.on_measurement([float(m[f]) for f in topics.MEASUREMENT_FIELDS]) == []
        assert stepper.on_reference([float(r[f]) for f in topics.REFERENCE_FIELDS]) == []


# ---- the hold trigger (docs/stock_controller.md rule 14) --------------------------------------------------

def _recorded_hold(meas):
    return int(np.flatnonzero(np.asarray(meas.phase) == 'hold')[0])


@pytest.mark.parametrize('fit_ids, judge_ids', [(('M01', 'M03', 'M05'), ('M02', 'M04')),
                                                (('M02', 'M04'), ('M01', 'M03', 'M05'))])
def test_hold_trigger_margin_fitted_on_one_split_puts_the_hold_at_the_held_out_recorded_row(fit_ids, judge_ids):
    """The margin d fitted on one split (t_lock_lead the sidecar's 0.02 s) puts the hold of each held-out
    recording within 5 rows of its recorded hold row (the closed-loop target is 20 ms); a position threshold alone
    (t_lock_lead 0) fits no single d to all five recordings (hold at 2.93 mm in M01/M02/M04/M05, 2.44 mm in M03)."""
    from clamp_analysis.measurement import load_measurement
    from clamp_controller.stock import fit_lock_lead, lock_lead_interval, predicted_hold_row
    meas = {i: load_measurement(MEASUREMENTS / f'{i}.csv') for i in fit_ids + judge_ids}
    base = ControllerParams(sidecar_values(meas[fit_ids[0]].sidecar))
    assert base.stock_t_lock_lead_s == meas[fit_ids[0]].sidecar['profile']['t_lock_lead']
    fit = fit_lock_lead(base, [(meas[i].crosshead_position_m, meas[i].phase) for i in fit_ids])
    assert fit['lo_m'] <= fit['stock_d_lock_lead_m'] < fit['hi_m']
    judged = base.replace(stock_d_lock_lead_m=fit['stock_d_lock_lead_m'])
    for i in fit_ids:                                            # exact on the recordings it was fitted on
        assert predicted_hold_row(judged, meas[i].crosshead_position_m, meas[i].phase) == _recorded_hold(meas[i])
    for i in judge_ids:
        row = predicted_hold_row(judged, meas[i].crosshead_position_m, meas[i].phase)
        assert row is not None and abs(row - _recorded_hold(meas[i])) <= 5, (i, row, _recorded_hold(meas[i]))
    everything = [(m.crosshead_position_m, m.phase) for m in meas.values()]
    lo, hi = lock_lead_interval(base.replace(stock_t_lock_lead_s=0.0), everything)
    assert not lo < hi


def test_hold_trigger_switches_the_replica_to_a_soft_stop_and_asks_the_reference():
    """In clamping: the first tick with q + t_lock_lead v_est <= q_lock + d is a soft stop from the last command
    with hold_request set (on the telegram too); the request stays while the reference still says clamping and
    ends when it says hold (the soft stop goes on); before that tick the PI runs. The expected tick is the rule
    evaluated on an estimator of the same kind fed the same positions."""
    from clamp_controller.estimators import Stork
    from clamp_controller.telegrams import encode_command
    from clamp_io import topics
    p = _params(stock_t_lock_lead_s=0.02, stock_q_lock_m=0.001, stock_d_lock_lead_m=1e-4)
    ctrl = StockController(p)
    ref_est = Stork(T, p.stork_position_hz, p.stork_velocity_hz)
    q0, v = 0.006, -0.1                                    # 0.1 m/s towards the lock
    ctrl.reset(q0)
    ref_est.reset(q0)
    expected, last_u = None, None
    for k in range(60):
        q = q0 + v * k * T
        fires = q + 0.02 * ref_est.step(q) <= 0.001 + 1e-4
        c = ctrl.step(k * T, q, _ref('clamping', -0.05))
        if expected is None and fires:
            expected = k
            assert c.hold_request and c.segment == 'soft_stop'
            assert c.u_pid_v == pytest.approx(last_u * math.exp(-T / p.stock_tau_soft_stop_s), rel=1e-12)
            data = encode_command(k, c)
            assert data[len(topics.COMMAND_FIELDS) + topics.COMMAND_DIAGNOSTIC_FIELDS.index('hold_request')] == 1.0
        elif expected is None:
            assert not c.hold_request and c.segment == 'clamping'
        else:
            assert c.hold_request and c.segment == 'soft_stop'   # latched while the reference says clamping
        last_u = c.u_pid_v
        if expected is not None and k >= expected + 3:
            break
    assert expected is not None and 0.0015 < q0 + v * expected * T < 0.004   # ~20 ms before the lock at 0.1 m/s
    c = ctrl.step((k + 1) * T, q0 + v * (k + 1) * T, _ref('hold'))
    assert not c.hold_request and c.segment == 'soft_stop'
    assert c.u_pid_v == pytest.approx(last_u * math.exp(-T / p.stock_tau_soft_stop_s), rel=1e-12)


def test_sidecar_values_take_the_hold_trigger_profile_keys():
    sc = _sidecar('M03')
    values = sidecar_values(sc)
    assert values['stock_t_lock_lead_s'] == sc['profile']['t_lock_lead']
    assert values['stock_q_lock_m'] == sc['profile']['q_lock']
    assert 'stock_d_lock_lead_m' not in values                           # inferred, not a sidecar key
