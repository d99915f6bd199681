"""Every input is checked against what it declares: units, sensor ranges, machine identity, excitation, and one
machine spec per run (issue 16). Each case: exit 2, ONE line on stderr naming what was wrong, nothing written."""
import json

import numpy as np
import pytest
import yaml

from clamp_analysis.errors import MeasurementError
from clamp_analysis.measurement import excitation, load_measurement
from clamp_harness.scenarios import RunOptions, ScenarioError, node_values
from clamp_plant.spec import default_spec_path
from robust_helpers import SRC, clamp, copy_measurement, error_line, set_unit


# ----------------------------------------------------------------------------------------------- units
@pytest.mark.parametrize('column,unit', [('p_a_bar', 'psi'), ('p_b_bar', 'Pa'), ('crosshead_position_m', 'mm'),
                                         ('t_s', 'ms'), ('valve_command_v', 'mV')])
def test_a_declared_unit_other_than_the_columns_is_refused_naming_both(tmp_path, column, unit):
    csv = copy_measurement(tmp_path, sidecar_edit=set_unit(column, unit))
    code, out, err = clamp('import', csv, '--out', tmp_path / 'bag', '--json')
    assert code == 2 and out == ''
    line = error_line(err)
    assert column in line and repr(unit) in line, line
    assert not (tmp_path / 'bag').exists()


def test_pressures_in_pa_with_a_widened_range_are_refused_not_imported_as_1e12_pa(tmp_path):
    def widen(side):
        set_unit('p_a_bar', 'bar')(side)
        side['sensors']['pressure_A']['range_bar'] = [0.0, 3.0e7]
        side['sensors']['pressure_B']['range_bar'] = [0.0, 3.0e7]
    csv = copy_measurement(tmp_path, sidecar_edit=widen,
                           column_edit=lambda name, c: repr(float(c) * 1e5) if name in ('p_a_bar', 'p_b_bar') else c)
    code, out, err = clamp('import', csv, '--out', tmp_path / 'bag', '--json')
    assert code == 2, err
    line = error_line(err)
    assert 'sensors.pressure_A.range_bar' in line and "machine's I/O range [0, 250] bar" in line, line
    assert not (tmp_path / 'bag').exists()


def test_the_shared_recordings_pass_the_unit_and_range_checks_and_import_in_si():
    m = load_measurement(SRC / 'M01.csv')
    assert 0.0 <= float(np.max(m.p_a_pa)) <= 250e5          # Pa, within the machine's pressure range
    raw = np.loadtxt(SRC / 'M01.csv', delimiter=',', skiprows=1, usecols=2)
    assert np.array_equal(m.p_a_pa, raw * 1e5)


# -------------------------------------------------------------------------------------------- identity
def test_validate_refuses_recordings_of_two_machines(tmp_path):
    other = copy_measurement(tmp_path, 'M03', sidecar_edit=lambda s: s.update(machine_id='B'))
    code, out, err = clamp('validate', SRC / 'M01.csv', other, '--json')
    assert code == 2 and out == ''
    line = error_line(err)
    assert 'different machines' in line and 'M01: A' in line and 'M03: B' in line, line


def test_validate_refuses_a_holdout_of_another_machine(tmp_path):
    other = copy_measurement(tmp_path, 'M02', sidecar_edit=lambda s: s.pop('machine_id'))
    code, _, err = clamp('validate', SRC / 'M01.csv', '--holdout', other, '--json')
    assert code == 2 and 'M02: none' in error_line(err)


# ------------------------------------------------------------------------------------------ excitation
def test_a_silent_valve_under_a_travelling_crosshead_cannot_identify_the_valve(tmp_path):
    csv = copy_measurement(tmp_path, 'M03', column_edit=lambda name, c: '0.000000' if name == 'valve_command_v' else c)
    m = load_measurement(csv)
    ex = excitation(m)
    assert ex['travel_m'] > 1.5 and ex['valve_identifiable'] is False
    for argv in (('import', csv, '--out', tmp_path / 'bag'), ('validate', csv)):
        code, _, err = clamp(*argv, '--json')
        assert code == 2, err
        line = error_line(err)
        assert 'valve_command_v' in line and 'cannot identify the valve' in line, line
    assert not (tmp_path / 'bag').exists()


def test_the_shared_recordings_are_excited():
    for rec in ('M01', 'M02', 'M03', 'M04', 'M05'):
        assert excitation(load_measurement(SRC / f'{rec}.csv'))['valve_identifiable'], rec


# ---------------------------------------------------------------------------------- spec propagation
def _params(tmp_path, sections):
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump({n: {'ros__parameters': v} for n, v in sections.items()}))
    return str(path)


def test_a_spec_given_to_the_plant_is_given_to_reference_and_controller(tmp_path):
    spec = tmp_path / 'light.yaml'
    tree = yaml.safe_load(default_spec_path().read_text())
    tree['bodies']['lsp']['mass'] = 1e-6
    spec.write_text(yaml.safe_dump(tree))
    values = node_values('closing', RunOptions(params_file=_params(tmp_path, {'plant': {'machine_spec': str(spec)}})))
    assert {values[n]['machine_spec'] for n in ('plant', 'reference', 'controller')} == {str(spec)}


def test_two_different_specs_in_one_run_are_refused(tmp_path):
    a, b = tmp_path / 'a.yaml', tmp_path / 'b.yaml'
    a.write_text(default_spec_path().read_text())
    b.write_text(default_spec_path().read_text())
    params = _params(tmp_path, {'plant': {'machine_spec': str(a)}, 'controller': {'machine_spec': str(b)}})
    with pytest.raises(ScenarioError, match='machine_spec differs between nodes'):
        node_values('closing', RunOptions(params_file=params))
    code, _, err = clamp('simulate', 'closing', '--params', params, '--bag', tmp_path / 'run', '--json')
    assert code == 2 and 'one machine spec per run' in error_line(err)
    assert not (tmp_path / 'run').exists()
