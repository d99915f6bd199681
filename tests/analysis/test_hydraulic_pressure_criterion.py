"""The hydraulic channel fitted on the chamber pressures (hydraulic_channel.CRITERIA 'pressures', `clamp validate`'s
default) against the force F = p_A A_A - p_B A_B: synthetic recordings made from M02's motion and command with a
known supply droop (compensator_band_pa) and differential changeover (differential_changeover_time_constant_s).

The force is one linear combination of the two measured pressures, so it can only lose information: right after
the differential switch the droop and the changeover move p_A and p_B in a way that nearly cancels in the force
(on M02's 200 ms after the switch the force fit's (tau, band) correlation is about -0.8 and the pressure fit's
about +0.4). Where the machine has a third effect the fit holds at a wrong value (the real case: the recordings'
force fit put the changeover's and the droop's errors where they cancel, reports/stock_replica/pressure_twin/
refit.md), the force fit pushes the error into that ridge and misplaces the droop far more than the pressure fit.
Known limit (not asserted here): with the valve flow 5 % low and held at nominal, both fits misplace the droop
(force +150 %, pressures +60 %)."""
from dataclasses import replace

import numpy as np
import pytest

from clamp_analysis import hydraulic_channel as hc
from clamp_analysis.candidates import covariance
from clamp_analysis.measurement import load_measurement
from clamp_analysis.residuals import delayed, prepare
from clamp_analysis.validate import ValidationSettings
from clamp_analysis.errors import AnalysisError
from clamp_plant.spec import MachineSpec
from project_data import MEASUREMENTS, cut_recording

TAU = 'differential_changeover_time_constant_s'
BAND = 'compensator_band_pa'
TRUTH = {TAU: 0.04, BAND: 8.0e5}
START = {TAU: 0.08, BAND: 3.0e5}               # the search's situation: the changeover high, the droop default
ADC_STEP_PA = 250e5 / 4096                     # the sidecars: 12-bit ADC over 0..250 bar
NOISE_PA = 0.1e5


@pytest.fixture(scope='module')
def setup():
    spec = MachineSpec.load()
    return spec, prepare(load_measurement(MEASUREMENTS / 'M02.csv', spec), spec)


def synthetic(spec, p, truth, seed=None, mask=None):
    """M02's motion and command with pressures replayed from `truth` (sensor noise and 12-bit quantisation when
    `seed` is given), the force computed from them as the recordings' force is."""
    params, kw = hc._kwargs(truth)
    _, pa, pb = hc.replay(p, spec, params, **kw)
    if seed is not None:
        rng = np.random.default_rng(seed)
        pa, pb = (np.round((x + rng.normal(0.0, NOISE_PA, x.size)) / ADC_STEP_PA) * ADC_STEP_PA for x in (pa, pb))
    force = p.smooth(pa * spec.cylinder.area_a_m2 - pb * spec.cylinder.area_b_m2)
    return replace(p, force_n=force, p_a_pa=pa, p_b_pa=pb, mask=p.mask if mask is None else (mask & p.mask))


def switch_window(p, rows=200):
    d = delayed(np.asarray(p.differential_on, bool), p.command_delay)
    k0 = int(np.flatnonzero(~d & (np.arange(d.size) > 100))[0])
    m = np.zeros(d.size, bool)
    m[k0:k0 + rows] = True
    return m


def test_after_the_switch_the_force_nearly_confounds_droop_and_changeover(setup):
    """Noisy quantised pressures, the 200 ms after the switch only: the pressure fit recovers both within 1 %,
    and its parameter correlation is far weaker than the force fit's (whose two parameters trade off)."""
    spec, p = setup
    made = synthetic(spec, p, TRUTH, seed=7, mask=switch_window(p))
    scale = [np.subtract(*hc.bounds_of(k)[::-1]) for k in (TAU, BAND)]
    corr = {}
    for crit in hc.CRITERIA:
        th, names, J, r, segs = hc.joint_fit([made], spec, START, criterion=crit, decimation=1)
        assert names == [TAU, BAND] and sum(segs) == r.size
        cov, _ = covariance(J, r, scale, segments=segs)
        corr[crit] = cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1])
        if crit == 'pressures':
            assert th[TAU] == pytest.approx(TRUTH[TAU], rel=0.01)
            assert th[BAND] == pytest.approx(TRUTH[BAND], rel=0.01)
    assert abs(corr['force']) > 0.7
    assert abs(corr['pressures']) < 0.5
    assert abs(corr['force']) > abs(corr['pressures']) + 0.3


@pytest.mark.parametrize('third', [{'spool_time_constant_s': 0.007}, {'spool_time_constant_s': 0.014},
                                   {'bulk_modulus_pa': 0.7e9}, {'extra_delay_s': 0.002}],
                         ids=['spool_lag_7ms', 'spool_lag_14ms', 'bulk_0.7GPa', 'delay_2ms'])
def test_a_third_effect_held_wrong_misplaces_the_droop_on_the_force(setup, third):
    """The machine with droop + changeover + a third effect, the fit with the third at its default: the force fit's
    droop is off by more than 30 % (the error went into the ridge), the pressure fit's by less than 25 % and less
    than half the force fit's; the changeover within 12 % on the pressures."""
    spec, p = setup
    made = synthetic(spec, p, {**TRUTH, **third})
    err = {}
    for crit in hc.CRITERIA:
        th = hc.joint_fit([made], spec, START, criterion=crit)[0]
        err[crit] = (th[TAU] / TRUTH[TAU] - 1.0, th[BAND] / TRUTH[BAND] - 1.0)
    assert abs(err['force'][1]) > 0.30
    assert abs(err['pressures'][1]) < 0.25
    assert abs(err['pressures'][1]) < 0.5 * abs(err['force'][1])
    assert abs(err['pressures'][0]) < 0.12


def test_the_pressure_search_names_the_three_effects_and_the_joint_refit_recovers_them(setup):
    """Droop + changeover + spool lag at once, noisy quantised pressures over the whole recording: the greedy
    search on the pressures (four candidates: the three and the valve flow) adds the three, and the joint refit on
    the pressures puts each within 3 % of its true value. The greedy search holds the earlier parameters fixed, so
    after the three a fourth (the valve flow) can still earn its in-sample gain from the greedy point's mismatch;
    the joint refit then takes it back to its neutral value (flow scale 1 within 1 %)."""
    spec, p = setup
    truth = {**TRUTH, 'spool_time_constant_s': 0.007}
    made = synthetic(spec, p, truth, seed=11)
    cands = [c for c in hc.HYDRAULIC_CANDIDATES if c[0] in ('spool_lag', 'differential_changeover', 'pump_droop',
                                                             'valve_flow')]
    res = hc.search([made], [], spec, log=lambda m: None, criterion='pressures', candidates=cands)
    assert set(truth) <= set(res['theta']) <= set(truth) | {'flow_scale'}
    assert all(e['criterion'] == 'pressures' for e in res['effects'])
    th = hc.joint_fit([made], spec, res['theta'], criterion='pressures')[0]
    for k, v in truth.items():
        assert th[k] == pytest.approx(v, rel=0.03), k
    assert th.get('flow_scale', 1.0) == pytest.approx(1.0, rel=0.01)
    assert res['final']['fit_pressure_rms_bar'] < 0.5 * res['baseline']['fit_pressure_rms_bar']


def test_the_criterion_is_checked():
    with pytest.raises(ValueError, match='criterion'):
        hc.channel_sse([], None, {}, criterion='flow')
    with pytest.raises(AnalysisError, match='hydraulic criterion'):
        ValidationSettings(hydraulic_refit_criterion='forces')
    assert ValidationSettings().hydraulic_search_criterion == 'pressures'
    assert ValidationSettings().hydraulic_refit_criterion == 'pressures'


def test_validate_fits_the_hydraulic_channel_on_the_pressures(tmp_path):
    """run_validation on 3 s of M01 (held out: 3 s of M02): the hydraulic stage's progress lines name the
    criterion, every hydraulic effect in effects_added has channel 'actuator' and criterion 'pressures', and the
    held-out chamber pressures of the fitted replay are closer to the measured ones than the untuned replay's (both
    chambers: p_B's untuned RMS on the recordings is ~11 bar, the differential changeover's signature)."""
    from clamp_analysis.validate import run_validation
    lines = []
    s = run_validation([cut_recording(tmp_path, 'M01', 3000)], [cut_recording(tmp_path, 'M02', 3000)], log=lines.append,
                       settings=ValidationSettings(max_effects=2))
    assert any(m.startswith('[stage] hydraulic channel: greedy search (pressures)') for m in lines)
    assert any(m.startswith('[stage] hydraulic channel: joint refit (pressures)') for m in lines)
    hyd = [e for e in s['effects_added'] if e.get('actuator_model') == 'hydraulic']
    assert hyd
    assert all(e['channel'] == 'actuator' and e['criterion'] == 'pressures' for e in hyd)
    rb = s['hydraulic_pressures']['rms_bar']
    assert s['hydraulic_pressures']['held_out'] is True
    assert rb['fitted']['pressure_rms_bar'] < 0.6 * rb['untuned']['pressure_rms_bar']
    assert rb['fitted']['p_b_rms_bar'] < rb['untuned']['p_b_rms_bar']
    assert s['channels']['actuator']['criterion'] == {'search': 'pressures', 'joint_refit': 'pressures'}
