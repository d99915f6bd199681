"""clamp tune --fitted-model --write-params: the tuned params file (every node, provenance) and its reproduction.

Tune -> write -> simulate with the written file: the run gives the duration the provenance recorded for the
written values (nominal_duration_s, the same deterministic run: 1 us), the tuned cycle's duration within 1 %
(the tuned cycle ran with the tuner's cycle-to-cycle variation: +-5 % friction, +-2 % supply, 0.1 mm sensor
noise), the deployed points, no limit violation."""
import json
from pathlib import Path

import pytest
import yaml

from clamp_harness.cli import main
from clamp_harness.scenarios import PROVENANCE_SECTION, file_sha256
from clamp_harness.tune import hydraulic_deceleration_time_s
from clamp_io.paramtable import load_yaml_params
from clamp_plant.spec import MachineSpec

ROOT = Path(__file__).resolve().parents[2]
MODEL_A = ROOT / 'reports' / 'validation' / 'split_A' / 'fitted_model.json'     # fitted on M01, M03, M05
NODES = ('io_rack', 'plant', 'reference', 'controller')
REPRODUCE_TOL = 0.01          # tuned cycle (with its variation) vs the nominal run of the written file


def _json(capsys):
    out = capsys.readouterr().out
    return json.loads(out)


@pytest.fixture(scope='module')
def tuned(tmp_path_factory):
    """Two C2C cycles of the closing on the split-A twin (thesis margins: the cycle alone, no band corners,
    to keep the test short), written as a params file."""
    folder = tmp_path_factory.mktemp('tuned')
    out = folder / 'tuned.yaml'
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(['tune', 'closing', '--actuator', 'hydraulic', '--fitted-model', str(MODEL_A), '--cycles', '2',
                     '--margins', 'thesis', '--write-params', str(out), '--json'])
    return code, json.loads(buf.getvalue()), out


def test_tune_writes_every_node_and_the_provenance(tuned):
    code, summary, out = tuned
    assert code == 0, summary.get('outcome')
    assert summary['violations'] == 0 and out.is_file()
    doc = yaml.safe_load(out.read_text())
    assert set(doc) == set(NODES) | {PROVENANCE_SECTION}
    for node in NODES:                       # what a ROS 2 params loader reads for each node
        assert load_yaml_params(out, node) == doc[node]['ros__parameters']
    prov = doc[PROVENANCE_SECTION]['ros__parameters']
    assert prov['fitted_model']['sha256'] == file_sha256(MODEL_A)
    assert prov['machine']['spec_sha256'] == MachineSpec.load().digest()
    assert prov['actuator'] == 'hydraulic' == doc['plant']['ros__parameters']['actuator'] \
        == doc['controller']['ros__parameters']['actuator']
    assert prov['margin_definition'] == 'thesis'
    assert prov['targets_m'] == {'mold_protection': 0.030, 'die_kiss': 0.020}
    last = summary['cycles'][prov['deployed_cycle'] - 1]
    assert prov['decel_points_m'] == pytest.approx(last['decel_points_m'])
    for name, q in last['decel_points_m'].items():           # the reference section carries the deployed points
        assert doc['reference']['ros__parameters'][name] == pytest.approx(q)
    assert prov['margins_reached_m'] == pytest.approx(last['robust_margins_m'])
    assert prov['complete'] is True and prov['date'] and prov['clamp_commit']
    for node, key in (('plant', 'fitted_model'), ('controller', 'ff_model_file')):   # relative to the file's folder
        named = doc[node]['ros__parameters'][key]
        assert not Path(named).is_absolute() and (out.parent / named).resolve() == MODEL_A.resolve()
    assert not Path(prov['fitted_model']['path']).is_absolute()
    assert 'initial_position_m' not in doc['plant']['ros__parameters']      # follows the scenario


def test_simulate_with_the_written_file_reproduces_the_tuned_cycle(tuned, tmp_path, capsys):
    code, summary, out = tuned
    assert code == 0
    prov = yaml.safe_load(out.read_text())[PROVENANCE_SECTION]['ros__parameters']
    capsys.readouterr()
    assert main(['simulate', 'closing', '--params', str(out), '--bag', str(tmp_path / 'bag'), '--json']) == 0
    run = _json(capsys)
    assert run['limit_violations'] == []
    assert run['duration_s'] == pytest.approx(prov['nominal_duration_s'], abs=1e-6)
    assert run['duration_s'] == pytest.approx(prov['tuned_cycle_duration_s'], rel=REPRODUCE_TOL)


def test_the_written_file_loads_from_another_clone(tuned, tmp_path, capsys):
    """A clean clone elsewhere: the file and the model it names copied together into another folder tree (none of
    the paths of the worktree it was written in exists there for the loader) reproduce the nominal duration."""
    import shutil
    code, summary, out = tuned
    assert code == 0
    doc = yaml.safe_load(out.read_text())
    named = doc['plant']['ros__parameters']['fitted_model']
    clone = tmp_path / 'clone' / 'a' / 'b'
    clone.mkdir(parents=True)
    copy = clone / 'tuned.yaml'
    shutil.copy(out, copy)
    model_copy = (clone / named).resolve()
    model_copy.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(MODEL_A, model_copy)
    assert model_copy != MODEL_A.resolve()
    prov = doc[PROVENANCE_SECTION]['ros__parameters']
    capsys.readouterr()
    assert main(['simulate', 'closing', '--params', str(copy), '--bag', str(tmp_path / 'bag'), '--json']) == 0
    run = _json(capsys)
    assert run['duration_s'] == pytest.approx(prov['nominal_duration_s'], abs=1e-6)


def test_tune_continues_online_from_the_deployed_points(tuned, capsys):
    """C2C keeps running on what the file is deployed on: `clamp tune --params OUT.yaml` starts at its points, with
    its profile (the hydraulic t_dec1 the file holds is not replaced by the tuner's)."""
    code, summary, out = tuned
    assert code == 0
    doc = yaml.safe_load(out.read_text())
    prov = doc[PROVENANCE_SECTION]['ros__parameters']
    capsys.readouterr()
    assert main(['tune', 'closing', '--params', str(out), '--cycles', '1', '--margins', 'thesis', '--json']) == 0
    online = _json(capsys)
    assert online['cycles'][0]['decel_points_m'] == pytest.approx(prov['decel_points_m'])
    assert online['violations'] == 0
    # the tuning profile's t_dec1 (tune.tuning_profile), kept: not the stock profile's (scenarios.HYDRAULIC_PROFILE)
    assert doc['reference']['ros__parameters']['t_dec1'] == hydraulic_deceleration_time_s(prov['mold_mass_kg'])
