"""The replica of the sidecar stock controller (control_law: sidecar_stock) in the in-process loop on the fitted
hydraulic twin, driven by the recording's sidecar profile: a cycle that finishes, with the closing and opening
durations of the recording within the issue's 3 % (on the ADC position, both sides)."""
import json
from pathlib import Path

import numpy as np
import pytest

from clamp_controller.stock import StockController, sidecar_values
from clamp_harness.loop import InProcessGraph, run_in_process
from clamp_harness.scenarios import RunOptions, node_values
from clamp_io import topics
from clamp_reference.params import from_sidecar_profile
from clamp_reference.setpoint import SETPOINT_FIELDS
from project_data import MEASUREMENTS, load_benchmark

ROOT = Path(__file__).resolve().parents[2]
MODEL_A = ROOT / 'reports' / 'validation' / 'split_A' / 'fitted_model.json'     # fitted on M01, M03, M05
KEY = 'differential_changeover_time_constant_s'
DURATION_TOLERANCE = 0.03                                                       # issue 13, must-show 1
END_TOL_M = 0.002


def _durations(q, phase):
    closing = np.flatnonzero(q <= END_TOL_M)[0] * 1e-3
    easing = np.flatnonzero(phase == 'easing')[0]
    opened = np.flatnonzero((np.arange(q.size) > easing) & (q >= 1.62 - END_TOL_M))[0]
    return closing, (opened - easing) * 1e-3


SWITCH_TOLERANCE_S = 0.020                                                      # issue 13, must-show 1


def _split_a_lock_lead_margin(sc):
    """The hold trigger's margin fitted on split A's recordings (M01, M03, M05), as the twin."""
    from clamp_analysis.measurement import load_measurement
    from clamp_controller.params import ControllerParams
    from clamp_controller.stock import fit_lock_lead
    recs = [load_measurement(MEASUREMENTS / f'{r}.csv') for r in ('M01', 'M03', 'M05')]
    fit = fit_lock_lead(ControllerParams(sidecar_values(sc)), [(m.crosshead_position_m, m.phase) for m in recs])
    return fit['stock_d_lock_lead_m']


def _options(rid):
    sc = json.loads((MEASUREMENTS / f'{rid}.json').read_text())
    controller = {**sidecar_values(sc), 'stock_d_lock_lead_m': _split_a_lock_lead_margin(sc)}
    return sc, RunOptions(mold_mass_kg=sc['mold_mass_kg'], clamp_percent=sc['clamp_percent'], actuator='hydraulic',
                          max_duration_s=sc['duration_s'] + 2.0,
                          overrides={'plant': {'fitted_model': str(MODEL_A)},
                                     'reference': from_sidecar_profile(sc['profile'], hold_by_controller=True),
                                     'controller': controller})


def test_the_in_process_graph_builds_the_replica():
    values = node_values('cycle', RunOptions(overrides={'controller': {'control_law': 'sidecar_stock'}}))
    assert isinstance(InProcessGraph(values).controller.controller, StockController)


@pytest.mark.parametrize('rid', ['M02', 'M04'])          # held out from the twin's fit (split A)
def test_closed_loop_cycle_durations_match_the_held_out_recording(rid):
    sc, opts = _options(rid)
    res = run_in_process('cycle', opts)
    assert res.failure is None
    rows = res.recording.rows
    m = np.array([p for _, p in rows[topics.IO_MEASUREMENT.name]])
    s = np.array([p for _, p in rows[topics.REFERENCE_SETPOINT.name]])
    q = m[np.argsort(m[:, 1]), topics.MEASUREMENT_FIELDS.index('crosshead_position_m')]
    phase = np.array([topics.PHASE_NAMES[int(c)] for c in
                      s[np.argsort(s[:, 1]), SETPOINT_FIELDS.index('phase_code')]])
    rec = np.genfromtxt(MEASUREMENTS / f'{rid}.csv', delimiter=',', names=True, dtype=None, encoding=None)
    rec_closing, rec_opening = _durations(np.asarray(rec['crosshead_position_m'], dtype=float),
                                          np.asarray(rec['phase'], dtype=str))
    closing, opening = _durations(q, phase)
    assert abs(closing - rec_closing) <= DURATION_TOLERANCE * rec_closing, (closing, rec_closing)
    assert abs(opening - rec_opening) <= DURATION_TOLERANCE * rec_opening, (opening, rec_opening)
    # the hold comes from the replica's own trigger (hold_request; the reference follows): the hold, easing and
    # opening switches within the 20 ms of the recording's (they came 23-26 ms early with the
    # reference's position trigger)
    rec_phase = np.asarray(rec['phase'], dtype=str)
    for name in ('hold', 'easing', 'opening'):
        t_rec = np.flatnonzero(rec_phase == name)[0] * 1e-3
        t_twin = np.flatnonzero(phase == name)[0] * 1e-3
        assert abs(t_twin - t_rec) <= SWITCH_TOLERANCE_S, (name, t_twin, t_rec)


def _stock_params_script():
    import importlib.util
    spec = importlib.util.spec_from_file_location('stock_params', ROOT / 'scripts' / 'stock_params.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_stock_params_file_sets_up_the_recordings_machine(tmp_path, capsys):
    out = tmp_path / 'stock.yaml'
    assert _stock_params_script().main([str(MEASUREMENTS / 'M03.json'), '--out', str(out)]) == 0
    values = node_values('cycle', RunOptions(params_file=str(out)))
    sc = json.loads((MEASUREMENTS / 'M03.json').read_text())
    assert values['controller']['control_law'] == 'sidecar_stock'
    assert values['controller']['stock_kp_max_open'] == sc['controller']['pid']['Kp_max_open']
    assert values['plant']['actuator'] == 'hydraulic'
    assert values['plant']['mold_mass_kg'] == sc['mold_mass_kg'] and values['plant']['clamp_percent'] == 60.0
    assert values['reference']['v_fast'] == sc['profile']['v_fast']
    bad = tmp_path / 'bad.json'
    bad.write_text(json.dumps({**sc, 'controller': {**sc['controller'], 'pid': {'Kp': 1.0}}}))
    assert _stock_params_script().main([str(bad), '--out', str(tmp_path / 'x.yaml')]) == 2
    err = capsys.readouterr().err.strip()
    assert 'unknown key' in err and '\n' not in err


def test_changeover_time_constant_fits_the_switch_and_the_model_copy_sets_it_exactly():
    """reports/stock_replica/closed_loop/diagnosis.md, finding 4: the twin with the differential changeover time
    (split A's model, fitted ~0.06 s) follows the recorded chamber pressures after the differential switch (open
    loop on the recorded valve command) far better than the same twin without it (tau 0: the instantaneous
    switch); stock_closed_loop.with_changeover at the fitted value is the fitted twin sample for sample."""
    from clamp_analysis.measurement import load_measurement
    from clamp_plant.build import build_plant
    diag = load_benchmark('stock_closed_loop_diagnosis')
    meas = load_measurement(MEASUREMENTS / 'M02.csv')                  # held out from split A's fit
    pv = diag.plant_values(meas, MODEL_A)
    rows = np.flatnonzero(diag.segments(meas.phase, meas.differential_on) == 'closing diff off')
    stop = int(rows[-1]) + 1
    fitted = json.loads(MODEL_A.read_text())
    (tau,) = [e['hydraulic_parameters'][KEY] for e in fitted['effects']
              if KEY in (e.get('hydraulic_parameters') or {})]
    assert 0.03 < tau < 0.1
    slow = diag.open_loop(meas, build_plant(pv), stop)
    same = diag.open_loop(meas, diag.changeover_plant(pv, tau), stop)
    assert np.array_equal(same['q'], slow['q']) and np.array_equal(same['p_b'], slow['p_b'])
    twin = diag.open_loop(meas, diag.changeover_plant(pv, 0.0), stop)

    def rms(run, key, column):
        e = run[key][rows] - column[rows] / 1e5
        return float(np.sqrt(np.mean(e * e)))
    for key, column in (('p_a', meas.p_a_pa), ('p_b', meas.p_b_pa)):
        assert rms(twin, key, column) > 10.0                             # without it: 13.5 / 24.9 bar
        assert rms(slow, key, column) < 0.5 * rms(twin, key, column)    # with it: ~1.5 / 4 bar