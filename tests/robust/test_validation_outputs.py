"""The validation's outputs agree with each other (issue 16): an interrupted stage says so in every file written,
the parameters in `effects_added` are the model file's, the report shows the model of the headline figure."""
import json

import pytest

from clamp_analysis.validate import ValidationSettings, run_validation
from clamp_harness.plots import residual_waterfall
from project_data import cut_recording
from robust_helpers import SRC


def test_sigint_in_the_hydraulic_stage_is_recorded_in_the_model_file(tmp_path):
    def log(msg):
        if msg.startswith('hydraulic actuator channel'):
            raise KeyboardInterrupt          # what SIGINT raises in the main thread
    s = run_validation([cut_recording(tmp_path, 'M01', 3000, SRC)], [], model_out=tmp_path / 'fm.json', log=log,
                       settings=ValidationSettings(max_effects=2))
    prov = json.loads((tmp_path / 'fm.json').read_text())['provenance']
    assert s['interrupted'] is True and s['complete'] is False
    assert prov['interrupted'] is True and prov['complete'] is False
    assert 'hydraulic_effects' not in s


def test_effects_added_carry_the_parameters_of_the_model_file(tmp_path):
    s = run_validation([cut_recording(tmp_path, 'M01', 3000, SRC)], [cut_recording(tmp_path, 'M02', 3000, SRC)], model_out=tmp_path / 'fm.json',
                       log=lambda m: None, settings=ValidationSettings(max_effects=3))
    doc = json.loads((tmp_path / 'fm.json').read_text())
    in_file = {(e['name'], e.get('actuator', 'thesis')): e['fitted_parameters'] for e in doc['effects']}
    named = [e for e in s['effects_added'] if e['category'] != 'unexplained']
    assert named
    for e in named:
        key = (e['name'], e.get('actuator_model') or 'thesis')
        assert in_file[key] == pytest.approx(e['parameters']), e['name']
    if s['channels']['actuator'].get('model') == 'hydraulic':      # the headline actuator model's effects listed
        assert {e['name'] for e in s['hydraulic_effects']} <= {e['name'] for e in named
                                                              if e.get('actuator_model') == 'hydraulic'}
    fig = residual_waterfall(s)                  # the report's waterfall: one bar per added effect, in order
    mech = fig['panels'][0]['series'][0]
    assert mech['x'] == ['baseline'] + [e['name'] for e in named if e['channel'] == 'mechanics']
    assert mech['y'][0] == s['channels']['mechanics']['before']
    model = s['channels']['actuator'].get('model', 'thesis')
    assert model in fig['panels'][1]['title'] or model == 'thesis'


def test_the_actuator_plots_draw_the_hydraulic_model_the_headline_figure_comes_from(tmp_path, monkeypatch):
    from clamp_analysis import report
    drawn = {}
    real = report.write_plots

    def spy(*args, **kwargs):
        drawn.update(kwargs)
        return real(*args, **kwargs)
    monkeypatch.setattr(report, 'write_plots', spy)
    s = run_validation([cut_recording(tmp_path, 'M01', 3000, SRC)], [], report_dir=tmp_path / 'rep',
                       log=lambda m: None, settings=ValidationSettings(max_effects=2))
    assert s['channels']['actuator'].get('model') == 'hydraulic'       # the recordings' headline model
    assert drawn['actuator_headline'] == 'hydraulic'
    theta = drawn['hydraulic_theta']
    # the parameters drawn are those of the hydraulic effects after the joint refit (what the headline RMS is of)
    assert theta and {k: v for e in s['hydraulic_effects'] for k, v in e['parameters'].items()} == theta
    assert (tmp_path / 'rep' / 'M01_actuator.png').stat().st_size > 10_000
