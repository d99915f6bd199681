"""Bad input of the tuning chain: one line on stderr, exit 2, nothing written (clamp tune / simulate / launch).

A fitted-model file of another machine, another actuator or another format version; a params file whose plant and
controller sections name different actuators; a tuned params file whose provenance margins are below its targets
(or whose targets are below the margin definition's), whose fitted-model digest differs from the --fitted-model
given or from the file its plant loads, tuned for another actuator or another machine. Every case is refused
before a cycle runs (no simulation here: the refusals come first)."""
import copy
import json
from pathlib import Path

import pytest
import yaml

from clamp_harness.cli import main
from clamp_harness.scenarios import PROVENANCE_SECTION, RunOptions
from clamp_harness.tune import tuned_params, write_tuned_params

ROOT = Path(__file__).resolve().parents[2]
MODEL_A = ROOT / 'reports' / 'validation' / 'split_A' / 'fitted_model.json'
MODEL_B = ROOT / 'reports' / 'validation' / 'split_B' / 'fitted_model.json'


def _refused(capsys, argv, *not_written):
    capsys.readouterr()
    code = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1, err
    for path in not_written:
        assert not Path(path).exists(), f'{path} was written'
    return lines[0]


def _model(tmp_path, edit, name='model.json'):
    doc = json.loads(MODEL_A.read_text())
    edit(doc)
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def _tune(tmp_path, *extra):
    out = tmp_path / 'out.yaml'
    return ['tune', 'closing', '--cycles', '2', '--write-params', str(out), *extra], out


def test_fitted_model_of_another_machine(tmp_path, capsys):
    def heavier(doc):
        doc['machine_spec']['copy']['bodies']['crosshead']['mass'] *= 1.5
    argv, out = _tune(tmp_path, '--actuator', 'hydraulic', '--fitted-model', str(_model(tmp_path, heavier)))
    assert 'another machine' in _refused(capsys, argv, out)


def test_fitted_model_for_another_actuator(tmp_path, capsys):
    def thesis_only(doc):               # drop the hydraulic channel: the file was fitted for the thesis actuator only
        doc['effects'] = [e for e in doc['effects'] if e.get('actuator') != 'hydraulic'
                          and 'hydraulic_parameters' not in e]
    argv, out = _tune(tmp_path, '--actuator', 'hydraulic', '--fitted-model', str(_model(tmp_path, thesis_only)))
    line = _refused(capsys, argv, out)
    assert 'fitted for thesis' in line and 'hydraulic' in line


def test_fitted_model_of_another_version(tmp_path, capsys):
    def version_2(doc):
        doc['version'] = 2
    argv, out = _tune(tmp_path, '--actuator', 'hydraulic', '--fitted-model', str(_model(tmp_path, version_2)))
    assert "unsupported 'version' 2" in _refused(capsys, argv, out)


def test_params_file_that_mixes_actuators(tmp_path, capsys):
    mixed = tmp_path / 'mixed.yaml'
    mixed.write_text(yaml.safe_dump({'plant': {'ros__parameters': {'actuator': 'thesis'}},
                                     'controller': {'ros__parameters': {'actuator': 'hydraulic'}}}))
    argv, out = _tune(tmp_path, '--params', str(mixed))
    assert "plant actuator 'thesis' but controller actuator 'hydraulic'" in _refused(capsys, argv, out)
    bag = tmp_path / 'bag'
    assert 'controller actuator' in _refused(capsys, ['simulate', 'closing', '--params', str(mixed), '--bag',
                                                      str(bag)], bag)


# --------------------------------------------------------------------------------------- tuned files
def _summary(margins):
    """A tuning summary as tune.tune returns it (the loader's checks are under test, not the tuner)."""
    row = {'cycle': 3, 'duration_s': 2.7, 'decel_points_m': {'q_dec1': 0.84, 'q_dec2': 0.45},
           'margins_m': dict(margins), 'robust_margins_m': dict(margins), 'violations': 0, 'corner_violations': 0}
    return {'cycles': [row], 'targets_m': {'mold_protection': 0.030, 'die_kiss': 0.020}, 'converged': True,
            'violations': 0, 'robust': True, 'tolerance_m': 0.002}


@pytest.fixture
def tuned_file(tmp_path):
    opts = RunOptions(actuator='hydraulic', fitted_model=str(MODEL_A), mold_mass_kg=0.0)
    doc = tuned_params('closing', opts, _summary({'mold_protection': 0.031, 'die_kiss': 0.021}), verify=False)
    return write_tuned_params(tmp_path / 'tuned.yaml', doc), doc


def _edited(tmp_path, doc, edit):
    doc = copy.deepcopy(doc)
    edit(doc[PROVENANCE_SECTION]['ros__parameters'])
    return write_tuned_params(tmp_path / 'edited.yaml', doc)


def test_tuned_file_with_margins_below_the_targets(tmp_path, capsys, tuned_file):
    _, doc = tuned_file

    def low(prov):
        prov['margins_reached_m']['die_kiss'] = 0.012
    path = _edited(tmp_path, doc, low)
    bag = tmp_path / 'bag'
    for command in ('simulate', 'launch'):
        line = _refused(capsys, [command, 'closing', '--params', str(path), '--bag', str(bag)], bag)
        assert 'margins reached below the targets' in line and 'die_kiss 12.0 mm' in line
    argv, out = _tune(tmp_path, '--params', str(path))
    assert 'margins reached below the targets' in _refused(capsys, argv, out)


def test_tuned_file_with_targets_below_the_definition(tmp_path, capsys, tuned_file):
    _, doc = tuned_file

    def lowered(prov):                 # margins "reached" only because the targets were lowered
        prov['targets_m']['mold_protection'] = 0.010
        prov['margins_reached_m']['mold_protection'] = 0.011
    bag = tmp_path / 'bag'
    line = _refused(capsys, ['simulate', 'closing', '--params', str(_edited(tmp_path, doc, lowered)), '--bag',
                             str(bag)], bag)
    assert 'targets below the project margin definition' in line


def test_tuned_file_with_another_fitted_model(tmp_path, capsys, tuned_file):
    path, _ = tuned_file
    argv, out = _tune(tmp_path, '--params', str(path), '--fitted-model', str(MODEL_B))
    assert 'tuned on the fitted model' in _refused(capsys, argv, out)
    changed = tmp_path / 'changed.json'            # the file the plant section names was changed after the tuning
    changed.write_text(MODEL_A.read_text() + '\n')
    tree = yaml.safe_load(path.read_text())
    tree['plant']['ros__parameters']['fitted_model'] = str(changed)
    tree['controller']['ros__parameters']['ff_model_file'] = str(changed)
    moved = tmp_path / 'moved.yaml'
    moved.write_text(yaml.safe_dump(tree, sort_keys=False))
    bag = tmp_path / 'bag'
    assert 'tuned on the fitted model' in _refused(capsys, ['simulate', 'closing', '--params', str(moved), '--bag',
                                                            str(bag)], bag)


def test_tuned_file_run_on_another_actuator_or_machine(tmp_path, capsys, tuned_file):
    path, doc = tuned_file
    bag = tmp_path / 'bag'
    assert 'tuned for the hydraulic actuator' in _refused(
        capsys, ['simulate', 'closing', '--params', str(path), '--actuator', 'thesis', '--bag', str(bag)], bag)

    def other_machine(prov):
        prov['machine']['spec_sha256'] = '0' * 64
    assert 'tuned for another machine' in _refused(
        capsys, ['simulate', 'closing', '--params', str(_edited(tmp_path, doc, other_machine)), '--bag', str(bag)],
        bag)


def test_a_valid_tuned_file_is_accepted(tuned_file):
    """The refusals above are the checks, not a loader that refuses every tuned file."""
    from clamp_harness.scenarios import node_values
    path, _ = tuned_file
    values = node_values('closing', RunOptions(params_file=str(path)))
    assert values['reference']['q_dec1'] == pytest.approx(0.84) and values['plant']['actuator'] == 'hydraulic'
