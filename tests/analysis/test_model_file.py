import json

import pytest

from clamp_plant.model_file import ModelFileError, load_fitted_model, save_fitted_model
from clamp_plant.spec import default_spec_path

EFF = [{'name': 'coulomb_lsp', 'class': 'CoulombFriction', 'category': 'coulomb_friction', 'channel': 'mechanics',
        'parameters': {'body': 'lsp', 'force_n': 10000.0, 'v_eps_mps': 0.005},
        'fitted_parameters': {'friction_coefficient': 0.0694}, 'uncertainty': {'friction_coefficient': 0.002},
        'weight_proportional': {'force_n': 0.0694}},
       {'name': 'stiffness_error', 'class': None, 'category': 'stiffness_error', 'parameters': {'linear_stiffness_scale': 1.2},
        'uncertainty': {'linear_stiffness_scale': 0.1},
        'spec_changes': {'compliance.linear_stiffness_scale': 1.2}}]
PROV = {'recordings': ['M01.csv'], 'command': 'clamp validate M01.csv', 'date': '2024-01-01T00:00:00+00:00'}


def test_roundtrip(tmp_path):
    p = save_fitted_model(tmp_path / 'm.json', default_spec_path(), EFF, PROV)
    spec, effects, meta = load_fitted_model(p, mold_mass_kg=5000.0)
    assert effects[0].force_n == pytest.approx(0.0694 * (spec.bodies.lsp.mass_kg + 5000.0) * 9.81)
    assert meta['provenance']['package_version']
    assert not meta['spec_file_changed']
    s0, _, _ = load_fitted_model(p)
    assert spec.compliance.tie_bar_stiffness_n_per_m == pytest.approx(1.2 * 8.0e9)


@pytest.mark.parametrize('mutate,key', [
    (lambda d: d.update(extra=1), 'extra'),
    (lambda d: d.pop('provenance'), 'provenance'),
    (lambda d: d.update(version=99), 'version'),
    (lambda d: d['effects'][0].update(colour='red'), 'effects[0].colour'),
    (lambda d: d['effects'][0].update(category='magic'), 'effects[0].category'),
    (lambda d: d['effects'][0]['parameters'].update(force_n=float('nan')) or None, 'effects[0].parameters.force_n'),
    (lambda d: d['effects'][1]['spec_changes'].update(bogus=1.0), 'spec_changes.bogus'),
    (lambda d: d['provenance'].pop('command'), 'provenance.command'),
])
def test_strict_keys(tmp_path, mutate, key):
    p = save_fitted_model(tmp_path / 'm.json', default_spec_path(), EFF, PROV)
    d = json.loads(p.read_text())
    mutate(d)
    p.write_text(json.dumps(d))
    with pytest.raises(ModelFileError, match=key.replace('[', r'\[').replace(']', r'\]')):
        load_fitted_model(p)
