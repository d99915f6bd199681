"""Issue 2, bad input: a machine spec with a missing or non-physical value is rejected naming the key."""
import copy

import pytest
import yaml

from clamp_plant.errors import SpecError
from clamp_plant.spec import MachineSpec, default_spec_path


@pytest.fixture(scope='module')
def tree():
    return yaml.safe_load(default_spec_path().read_text())


def _write(tmp_path, tree):
    p = tmp_path / 'spec.yaml'
    p.write_text(yaml.safe_dump(tree))
    return p


def test_shipped_spec_loads():
    spec = MachineSpec.load()
    assert spec.cylinder.area_a_m2 == pytest.approx(0.022698, rel=1e-4)
    assert spec.compliance.toggle_stiffness_n_per_m == pytest.approx(6.0e9)


def test_missing_key_named(tmp_path, tree):
    t = copy.deepcopy(tree)
    del t['bodies']['L4']['inertia']
    with pytest.raises(SpecError, match=r"bodies\.L4\.inertia"):
        MachineSpec.load(_write(tmp_path, t))


def test_negative_mass_named(tmp_path, tree):
    t = copy.deepcopy(tree)
    t['bodies']['crosshead']['mass'] = -3500.0
    with pytest.raises(SpecError, match=r"bodies\.crosshead\.mass.*> 0"):
        MachineSpec.load(_write(tmp_path, t))


def test_geometry_that_cannot_assemble_named(tmp_path, tree):
    t = copy.deepcopy(tree)
    t['geometry']['L2_crosshead_link'] = 0.1
    with pytest.raises(SpecError, match='geometry.*cannot assemble'):
        MachineSpec.load(_write(tmp_path, t))


def test_malformed_yaml(tmp_path):
    p = tmp_path / 'bad.yaml'
    p.write_text('geometry: [unclosed\n')
    with pytest.raises(SpecError, match='malformed YAML'):
        MachineSpec.load(p)


def test_non_number_named(tmp_path, tree):
    t = copy.deepcopy(tree)
    t['cylinder']['stroke'] = 'long'
    with pytest.raises(SpecError, match=r"cylinder\.stroke.*number"):
        MachineSpec.load(_write(tmp_path, t))
