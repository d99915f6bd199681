"""Bad input through the `clamp` command: malformed measurement CSVs (`clamp import`) and parameter
files with a typo'd key or an out-of-range value (`clamp simulate` / `clamp launch`): exit 2, ONE
message on stderr naming what was wrong, nothing written."""
import shutil

import pytest

from fault_helpers import clamp_cli
from project_data import MEASUREMENTS as SRC


def _cell(row, col, value):
    def edit(lines):
        hdr = lines[0].split(',')
        f = lines[row + 1].split(',')
        f[hdr.index(col)] = value
        lines[row + 1] = ','.join(f)
        return lines
    return edit


# (kind, edit of the CSV lines, text expected in the message, row, column)
CSV_CASES = [
    ('missing column', lambda L: [','.join(x.split(',')[:-1]) for x in L], 'missing column', None, 'phase'),
    ('unknown column', lambda L: [L[0] + ',bogus'] + [x + ',1' for x in L[1:]], 'unknown column', None, 'bogus'),
    ('unparsable number', _cell(7, 'p_a_bar', 'abc'), 'not a number', 7, 'p_a_bar'),
    ('nan', _cell(12, 'crosshead_position_m', 'nan'), 'non-finite', 12, 'crosshead_position_m'),
    ('inf', _cell(3, 'valve_command_v', 'inf'), 'non-finite', 3, 'valve_command_v'),
    ('time not increasing', _cell(6, 't_s', '0.004'), 'not increasing', 6, 't_s'),
    ('irregular time', _cell(6, 't_s', '0.0065'), 'irregular', 6, 't_s'),
    ('pressure out of sensor range', _cell(20, 'p_b_bar', '260.0'), 'sensor range', 20, 'p_b_bar'),
    ('unknown phase', _cell(30, 'phase', 'flying'), 'unknown phase', 30, 'phase'),
    ('ragged row', lambda L: L[:5] + [L[5] + ',9'] + L[6:], 'fields', 4, None),
]


@pytest.mark.parametrize('kind,edit,text,row,column', CSV_CASES, ids=[c[0] for c in CSV_CASES])
def test_malformed_measurement_csv_exit_2_one_message_no_output(tmp_path, kind, edit, text, row, column):
    csv = tmp_path / 'M03.csv'
    shutil.copy(SRC / 'M03.json', tmp_path / 'M03.json')
    lines = (SRC / 'M03.csv').read_text().splitlines()
    csv.write_text('\n'.join(edit(lines)) + '\n')
    out = tmp_path / 'bag'
    code, stdout, stderr = clamp_cli('import', csv, '--out', out, '--json')
    assert code == 2, (kind, stderr)
    assert stdout == ''
    message = [line for line in stderr.splitlines() if line.strip()]
    assert len(message) == 1, message
    assert text in message[0], message[0]
    if row is not None:
        assert f'row {row}' in message[0], message[0]
    if column is not None:
        assert column in message[0], message[0]
    assert not out.exists()


PARAM_CASES = [
    ('typo in a rack key', 'io_rack', 'fault_command_los_fraction: 0.05', 'fault_command_los_fraction'),
    ('typo in a controller key', 'controller', 'watchdog_period: 5', 'watchdog_period'),
    ('out of range', 'io_rack', 'fault_measurement_loss_fraction: 1.5', 'fault_measurement_loss_fraction'),
    ('out of range plant', 'plant', 'fault_step_sleep_s: -1.0', 'fault_step_sleep_s'),
    ('wrong choice', 'controller', 'fault_bad_command_value: maybe', 'fault_bad_command_value'),
]


@pytest.mark.parametrize('kind,node,line,key', PARAM_CASES, ids=[c[0] for c in PARAM_CASES])
@pytest.mark.parametrize('command', [('simulate', 'closing'), ('launch', 'closing', '--mode', 'lockstep')])
def test_bad_params_yaml_refused_at_start_key_named(tmp_path, kind, node, line, key, command):
    params = tmp_path / 'bad.yaml'
    params.write_text(f'{node}:\n  ros__parameters:\n    {line}\n')
    bag = tmp_path / 'bag'
    code, stdout, stderr = clamp_cli(*command, '--params', params, '--bag', bag, '--json', timeout=60)
    assert code == 2, stderr
    message = [line for line in stderr.splitlines() if line.strip()]
    assert len(message) == 1, message
    assert key in message[0]
    assert not bag.exists()                   # refused before any node started or anything was recorded
