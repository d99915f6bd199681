"""Strict measurement loader: one good file loads in SI; each malformed kind fails naming row/column."""
import json
import shutil

import numpy as np
import pytest

from clamp_analysis.errors import MeasurementError
from clamp_analysis.measurement import load_measurement, measurement_topics
from project_data import MEASUREMENTS as SRC


@pytest.fixture
def good(tmp_path):
    shutil.copy(SRC / 'M03.csv', tmp_path / 'M03.csv')
    shutil.copy(SRC / 'M03.json', tmp_path / 'M03.json')
    return tmp_path / 'M03.csv'


def _edit_csv(path, fn):
    lines = path.read_text().splitlines()
    path.write_text('\n'.join(fn(lines)) + '\n')


def _edit_json(path, fn):
    p = path.with_suffix('.json')
    d = json.loads(p.read_text())
    fn(d)
    p.write_text(json.dumps(d))


def test_good_file_in_si(good):
    m = load_measurement(good)
    raw = np.genfromtxt(good, delimiter=',', names=True, dtype=None, encoding=None)
    assert m.n_samples == raw.size
    assert m.p_a_pa[10] == pytest.approx(raw['p_a_bar'][10] * 1e5)
    f = raw['p_a_bar'] * 1e5 * m.area_a_m2 - raw['p_b_bar'] * 1e5 * m.area_b_m2
    assert np.allclose(m.cylinder_force_n, f)
    topics = measurement_topics(m)
    valve = topics['/io/valve']['valve_v']
    assert valve[0] == 0.0 and np.array_equal(valve[1:], m.valve_command_v[:-1])   # U_{k-1} at the valve
    assert np.array_equal(topics['/io/measurement']['crosshead_position_m'], m.crosshead_position_m)


def _set(row, col):
    def fn(lines):
        hdr = lines[0].split(',')
        i = hdr.index(col)
        f = lines[row + 1].split(',')
        f[i] = VALUE[0]
        lines[row + 1] = ','.join(f)
        return lines
    return fn


VALUE = ['']
CASES = [
    # (kind, csv edit, sidecar edit, expected substring, row, column)
    ('missing column', lambda L: [','.join(x.split(',')[:-1]) for x in L], None, 'missing column', None, 'phase'),
    ('unknown column', lambda L: [L[0] + ',bogus'] + [x + ',1' for x in L[1:]], None, 'unknown column', None, 'bogus'),
    ('duplicate column', lambda L: [L[0] + ',t_s'] + [x + ',1' for x in L[1:]], None, 'duplicate', None, 't_s'),
    ('unparsable', ('abc', 7, 'p_a_bar'), None, 'not a number', 7, 'p_a_bar'),
    ('nan', ('nan', 12, 'crosshead_position_m'), None, 'non-finite', 12, 'crosshead_position_m'),
    ('inf', ('inf', 3, 'valve_command_v'), None, 'non-finite', 3, 'valve_command_v'),
    ('non-monotonic time', ('0.004', 6, 't_s'), None, 'not increasing', 6, 't_s'),
    ('irregular time', ('0.0065', 6, 't_s'), None, 'irregular', 6, 't_s'),
    ('out of range pressure', ('260.0', 20, 'p_b_bar'), None, 'sensor range', 20, 'p_b_bar'),
    ('out of range position', ('-0.01', 25, 'crosshead_position_m'), None, 'sensor range', 25,
     'crosshead_position_m'),
    ('unknown phase', ('flying', 30, 'phase'), None, 'unknown phase', 30, 'phase'),
    ('n_samples mismatch', None, lambda d: d.update(n_samples=5), 'n_samples', None, None),
    ('file name mismatch', None, lambda d: d.update(file='other.csv'), 'does not match', None, None),
    ('sample rate mismatch', None, lambda d: d.update(sample_rate_hz=500.0), 'sample_rate_hz', None, None),
    ('mold mass beyond spec', None, lambda d: d.update(mold_mass_kg=20000.0), 'mold_mass_kg', None, None),
    ('area mismatch', None, lambda d: d['cylinder'].update(area_A_m2=0.03), 'area_A_m2', None, None),
    ('empty file', lambda L: [], None, 'empty file', None, None),
    ('ragged row', lambda L: L[:5] + [L[5] + ',9'] + L[6:], None, 'fields', 4, None),
]


@pytest.mark.parametrize('kind,csv_edit,json_edit,text,row,column', CASES, ids=[c[0] for c in CASES])
def test_malformed(good, kind, csv_edit, json_edit, text, row, column):
    if isinstance(csv_edit, tuple):
        VALUE[0] = csv_edit[0]
        _edit_csv(good, _set(csv_edit[1], csv_edit[2]))
    elif csv_edit is not None:
        _edit_csv(good, csv_edit)
    if json_edit is not None:
        _edit_json(good, json_edit)
    with pytest.raises(MeasurementError) as err:
        load_measurement(good)
    msg = str(err.value)
    assert text in msg, msg
    assert err.value.row == row
    if column is not None:
        assert err.value.column == column and repr(column) in msg
    if row is not None:
        assert f'row {row}' in msg
