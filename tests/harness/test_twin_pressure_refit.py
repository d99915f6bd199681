"""The twins the stock replica's closed loop is judged on (benchmarks/twin_pressure_refit.py): the differential
changeover time constant and the supply droop refitted on the chamber pressures of one split, judged on the other
(issue 13 must-show 1, the speeds at 0.41 / 0.27 m)."""
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from clamp_plant.model_file import load_fitted_model
from project_data import MEASUREMENTS, load_benchmark

ROOT = Path(__file__).resolve().parents[2]
REFIT = ROOT / 'reports' / 'stock_replica' / 'pressure_twin'
VALIDATE = ROOT / 'reports' / 'validation'
KEY_TAU = 'differential_changeover_time_constant_s'
KEY_BAND = 'compensator_band_pa'
SPEED_TOLERANCE_MPS = 0.02                                                      # issue 13, must-show 1


def _hydraulic(doc):
    out = {}
    for e in doc['effects']:
        out.update(e.get('hydraulic_parameters') or {})
    return out


@pytest.mark.parametrize('split', ['A', 'B'])
def test_refit_file_is_the_validate_file_with_the_two_parameters_replaced(split):
    """The refit file loads as a fitted model, names the validate file it was derived from by its current
    sha256 (a refit of an older fit is stale), holds each refit parameter once, and leaves every other effect of
    the validate file as it was."""
    path = REFIT / f'split_{split}' / 'fitted_model.json'
    source = VALIDATE / f'split_{split}' / 'fitted_model.json'
    doc, src = json.loads(path.read_text()), json.loads(source.read_text())
    prov = doc['provenance']
    assert prov['complete'] is True
    assert prov['derived_from']['sha256'] == hashlib.sha256(source.read_bytes()).hexdigest()
    assert prov['refit']['recordings'] == {'A': ['M01', 'M03', 'M05'], 'B': ['M02', 'M04']}[split]
    _, _, meta = load_fitted_model(path)
    hyd = meta['hydraulic_parameters']
    assert 0.03 < hyd[KEY_TAU] < 0.1 and 1e5 < hyd[KEY_BAND] < 20e5
    assert sum(KEY_TAU in (e.get('hydraulic_parameters') or {}) for e in doc['effects']) == 1
    assert sum(KEY_BAND in (e.get('hydraulic_parameters') or {}) for e in doc['effects']) == 1
    rest = [e for e in doc['effects'] if not {KEY_TAU, KEY_BAND} & set(e.get('hydraulic_parameters') or {})]
    assert rest == [e for e in src['effects'] if not {KEY_TAU, KEY_BAND} & set(e.get('hydraulic_parameters') or {})]


def test_pressure_fit_recovers_known_parameters_from_a_synthetic_recording():
    """`fit` on pressures replayed with known parameters (the recording's motion and command, the pressures
    replaced by the replay's) recovers them from validate's values: the fit works on the pressures, not on
    its own starting point."""
    from dataclasses import replace
    from clamp_analysis import hydraulic_channel as hc
    from clamp_analysis.measurement import load_measurement
    from clamp_analysis.residuals import prepare
    from clamp_plant.spec import MachineSpec
    refit = load_benchmark('twin_pressure_refit')
    spec = MachineSpec.load()
    p = prepare(load_measurement(MEASUREMENTS / 'M04.csv', spec), spec)
    theta0 = load_benchmark('twin_high_flow_evidence').theta_of(VALIDATE / 'split_B' / 'fitted_model.json')
    truth = {**theta0, KEY_TAU: 0.045, KEY_BAND: 9.0e5}
    params, kw = hc._kwargs(truth)
    _, pa, pb = hc.replay(p, spec, params, **kw)
    synthetic = replace(p, p_a_pa=pa, p_b_pa=pb)
    theta, se, _ = refit.fit(spec, [synthetic], theta0, refit.FIT_KEYS)
    assert abs(theta[KEY_TAU] - 0.045) < 0.02 * 0.045, theta
    assert abs(theta[KEY_BAND] - 9.0e5) < 0.02 * 9.0e5, theta
    assert all(s is not None and s > 0 for s in se.values())


def test_held_out_pressures_after_the_differential_switch_follow_the_refit_twin():
    """M03 (held out from split B) after the differential switch: with validate's split-B twin (force channel)
    the replayed p_A and p_B stay above the measured ones (means -1.7 / -3.2 bar over 200 ms); the refit twin
    (split B's pressures, M02 and M04) brings both means within 1 bar, with the force channel there no more than
    0.3 kN RMS worse (the force cannot tell the two parameters apart)."""
    from clamp_analysis.measurement import load_measurement
    from clamp_analysis.residuals import prepare
    from clamp_plant.spec import MachineSpec
    refit = load_benchmark('twin_pressure_refit')
    theta_of = load_benchmark('twin_high_flow_evidence').theta_of
    spec = MachineSpec.load()
    p = prepare(load_measurement(MEASUREMENTS / 'M03.csv', spec), spec)
    before = refit.switch_window(spec, p, theta_of(VALIDATE / 'split_B' / 'fitted_model.json'))
    after = refit.switch_window(spec, p, theta_of(REFIT / 'split_B' / 'fitted_model.json'))
    assert before['p_a_bar'] < -1.0 and before['p_b_bar'] < -2.0, before
    assert abs(after['p_a_bar']) < 1.0 and abs(after['p_b_bar']) < 1.0, after
    assert after['force_rms_kn'] < before['force_rms_kn'] + 0.3


@pytest.mark.parametrize('rid', ['M02', 'M03'])      # the misses before the refit; held out from the twin's split
def test_closed_loop_speeds_at_the_zone_starts_on_the_refit_twin(rid):
    """The replica in closed loop on the refit twin the recording is judged on (M02: split A's, M03: split B's):
    the speeds when passing 0.41 and 0.27 m within the issue's 0.02 m/s of the recording's (on validate's twins:
    M02 +0.0285 and M03 +0.0254 m/s at 0.41 m)."""
    from clamp_analysis.measurement import load_measurement
    cl = load_benchmark('stock_closed_loop')
    meas = load_measurement(MEASUREMENTS / f'{rid}.csv')
    margin = cl.lock_lead_fits({rid: meas})[rid][0]['stock_d_lock_lead_m']
    model = cl.MODEL_B if rid in cl.FITTED_ON_A else cl.MODEL_A
    assert model.is_relative_to(REFIT)
    twin, failure, _ = cl.run_twin(meas, model, None, {'stock_d_lock_lead_m': margin})
    assert failure is None
    checks, _ = cl.compare(meas, twin)
    for x in (0.41, 0.27):
        c = checks[f'speed_at_{x}_mps']
        assert abs(c['diff']) <= SPEED_TOLERANCE_MPS, (x, c)
    assert np.isfinite(checks['rms_position_m']['rms']) and checks['rms_position_m']['met']


def test_same_tick_reference_diagnostic_moves_the_controllers_reference_one_tick_earlier():
    """stock_closed_loop --diagnostic-same-tick-reference (the machine's timing, rule 1): the replica's first
    non-zero command of the closing comes one tick earlier than on the project's tick schedule (U_k from R_k
    instead of R_{k-1}), the recorded setpoints keep their ticks."""
    from dataclasses import replace
    from clamp_analysis.measurement import load_measurement
    from clamp_harness.loop import run_in_process
    cl = load_benchmark('stock_closed_loop')
    meas = load_measurement(MEASUREMENTS / 'M01.csv')
    opts = replace(cl.run_options(meas, cl.MODEL_B), max_duration_s=0.03)
    proj = cl.loop_columns(run_in_process('cycle', opts).recording)
    rec, failure = cl.run_same_tick_reference(opts)
    same = cl.loop_columns(rec)
    assert failure is not None and 'did not finish' in failure          # 30 ms of a cycle
    first = [int(np.flatnonzero(np.abs(np.nan_to_num(c['valve_v'])) > 0.0)[0]) for c in (proj, same)]
    assert first[1] == first[0] - 1, first
    n = min(proj['v_ref_mps'].size, same['v_ref_mps'].size)
    k = np.flatnonzero(np.isfinite(proj['v_ref_mps'][:n]))
    assert np.array_equal(proj['v_ref_mps'][k[:first[1]]], same['v_ref_mps'][k[:first[1]]])
