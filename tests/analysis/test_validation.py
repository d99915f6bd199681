"""Must-show 1 and 3 of issue 5: injected undeclared effects are named and removed; structure that no
candidate represents is reported as `unexplained` without adding an effect."""
import json

import pytest

import sim_helpers as h
from clamp_analysis.validate import ValidationSettings, run_validation
from clamp_plant.model_file import load_fitted_model

SETTINGS = ValidationSettings(savgol_window_s=0.101)
CHANNEL = {'coulomb': 'mechanics', 'mass': 'mechanics', 'posfric': 'mechanics', 'delay': 'actuator',
           'deadband': 'actuator'}


@pytest.mark.parametrize('key', ['coulomb', 'mass', 'posfric', 'delay', 'deadband'])
def test_injected_effect_is_named_and_removed(key):
    fit, hold = h.recordings(key)
    s = run_validation(fit, hold, log=lambda m: None, settings=SETTINGS)
    named = [e for e in s['effects_added'] if e['category'] != 'unexplained']
    assert named, s['effects_added']
    assert named[0]['category'] == h.INJECTED[key][0]
    assert named[0]['channel'] == CHANNEL[key]
    ch = s['holdout_channels'][CHANNEL[key]]
    assert ch['after'] <= 0.4 * ch['before'], ch                   # >= 60 % held-out reduction
    if CHANNEL[key] == 'mechanics':
        assert s['holdout']['rms_force_residual_after_n'] <= 0.4 * s['holdout']['rms_force_residual_before_n']


def test_injected_parameters_are_recovered():
    fit, hold = h.recordings('coulomb')
    s = run_validation(fit, hold, log=lambda m: None, settings=SETTINGS)
    e = s['effects_added'][0]
    lo, hi = e['ci95']['force_n']
    assert abs(e['parameters']['force_n'] - 25000.0) < 0.05 * 25000.0
    assert lo < e['parameters']['force_n'] < hi


def test_unstructured_residual_is_unexplained():
    fit, hold = h.recordings('sine')
    s = run_validation(fit, hold, log=lambda m: None, settings=SETTINGS)
    cats = [e['category'] for e in s['effects_added']]
    assert 'unexplained' in cats
    assert set(cats) == {'unexplained'}, cats                      # no wrong effect forced in
    assert s['final']['residual_white'] is False
    assert s['holdout']['rms_force_residual_after_n'] == pytest.approx(s['holdout']['rms_force_residual_before_n'])


def test_report_and_model_file_roundtrip(tmp_path):
    fit, hold = h.recordings('mass')
    s = run_validation(fit, hold, report_dir=tmp_path, log=lambda m: None, settings=SETTINGS, command='pytest')
    summary = json.loads((tmp_path / 'summary.json').read_text())
    for key in ('baseline', 'effects_added', 'final', 'holdout', 'channels'):
        assert key in summary
    assert summary['channels']['mechanics']['unit'] == 'N'
    assert list(tmp_path.glob('*.png'))
    spec, effects, meta = load_fitted_model(tmp_path / 'fitted_model.json')
    assert [type(e).__name__ for e in effects] == ['MassError']
    assert effects[0].dm_lsp == pytest.approx(s['effects_added'][0]['parameters']['lsp_kg'])
    assert meta['provenance']['command'] == 'pytest'
