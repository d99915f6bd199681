"""The clamp command: exit codes, one stderr message on bad input, one JSON object with --json."""
import json
import subprocess
import sys

import numpy as np

from clamp_harness import bags
from clamp_harness.topic_table import TopicSpec


def clamp(*args):
    return subprocess.run([sys.executable, '-m', 'clamp_harness.cli', *map(str, args)],
                          capture_output=True, text=True, timeout=60)


def _bag(path, ticks=50, offset=0.0):
    topics = [TopicSpec('/plant/analog', 'std_msgs/msg/Float64MultiArray')]
    with bags.BagRecorder(path, topics=topics) as rec:
        for k in range(ticks):
            rec.write_array('/plant/analog', k * 1_000_000, [k, np.cos(k) + offset], ['tick', 'x_m'])


def _one_error_line(proc):
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    return lines[0]


def test_unknown_scenario_exits_2_with_one_message(tmp_path):
    proc = clamp('launch', 'sideways', '--bag', tmp_path / 'x')
    assert proc.returncode == 2
    assert 'sideways' in _one_error_line(proc)
    assert proc.stdout.splitlines() == [f'FAILED: {_one_error_line(proc).split("error: ", 1)[1]}']   # the outcome
    assert not (tmp_path / 'x').exists()


def test_existing_bag_dir_exits_2_and_is_untouched(tmp_path):
    (tmp_path / 'taken').mkdir()
    proc = clamp('launch', 'closing', '--bag', tmp_path / 'taken', '--json')
    assert proc.returncode == 2
    assert 'exists already' in _one_error_line(proc)
    assert proc.stdout == ''
    assert list((tmp_path / 'taken').iterdir()) == []


def test_unknown_params_key_exits_2_naming_it(tmp_path):
    params = tmp_path / 'bad.yaml'
    params.write_text('controller:\n  ros__parameters:\n    no_such_gain_xyz: 1.0\n')
    proc = clamp('launch', 'closing', '--params', params, '--bag', tmp_path / 'run')
    assert proc.returncode == 2, proc.stderr
    assert 'no_such_gain_xyz' in _one_error_line(proc)
    assert not (tmp_path / 'run').exists()
    params.write_text('gripper:\n  ros__parameters:\n    kp: 1.0\n')
    proc = clamp('launch', 'closing', '--params', params, '--bag', tmp_path / 'run')
    assert proc.returncode == 2
    assert 'gripper' in _one_error_line(proc)


def test_compare_export_reindex_print_one_json_object(tmp_path):
    _bag(tmp_path / 'a')
    _bag(tmp_path / 'b')
    _bag(tmp_path / 'c', offset=0.25)
    proc = clamp('compare', tmp_path / 'a', tmp_path / 'b', '--json')
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)['identical'] is True
    proc = clamp('compare', tmp_path / 'a', tmp_path / 'c', '--json')
    result = json.loads(proc.stdout)
    assert result['identical'] is False
    assert abs(result['signals']['/plant/analog/x_m']['max_abs'] - 0.25) < 1e-12
    proc = clamp('export', tmp_path / 'a', '--csv', tmp_path / 'csv', '--json')
    files = json.loads(proc.stdout)['files']
    assert len(files) == 2 and all(f.endswith('.csv') for f in files)
    (tmp_path / 'a' / 'metadata.yaml').unlink()
    proc = clamp('reindex', tmp_path / 'a', '--json')
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out['messages'] == 51 and out['bag'] == str(tmp_path / 'a')
    proc = clamp('compare', tmp_path / 'a', tmp_path / 'missing')
    assert proc.returncode == 2
    assert 'missing' in _one_error_line(proc)


def test_params_file_values_stand_unless_an_option_is_given(tmp_path):
    """An option not given on the command line leaves the params file's value (it used to be overwritten by
    the option's default: adc_bits 16 in the file ran with 12); an option given beats the file."""
    from clamp_harness.scenarios import RunOptions, node_values, resolved_options
    params = tmp_path / 'p.yaml'
    params.write_text('io_rack:\n  ros__parameters:\n    adc_bits: 16\n'
                      'plant:\n  ros__parameters:\n    mold_mass_kg: 5000.0\n    actuator: hydraulic\n')
    v = node_values('closing', RunOptions(params_file=str(params)))
    assert v['io_rack']['adc_bits'] == 16 and v['plant']['mold_mass_kg'] == 5000.0
    assert v['plant']['actuator'] == 'hydraulic' and v['controller']['sensor_fault_brake_mps2'] == 0.0
    assert v['controller']['ff_mold_mass_kg'] == 5000.0          # the feed-forward knows the file's mold
    v = node_values('closing', RunOptions(params_file=str(params), adc_bits=12, mold_mass_kg=100.0))
    assert v['io_rack']['adc_bits'] == 12 and v['plant']['mold_mass_kg'] == 100.0
    assert v['controller']['ff_mold_mass_kg'] == 100.0
    stock = node_values('closing', RunOptions())                  # nothing given: the tables' defaults
    assert (stock['io_rack']['adc_bits'], stock['plant']['mold_mass_kg'], stock['plant']['actuator'],
            stock['controller']['use_ff'], stock['controller']['estimator']) == (12, 0.0, 'thesis', True, 'stork')
    assert resolved_options(RunOptions(params_file=str(params))).mold_mass_kg == 5000.0
    # and through the command: the run's recorded configuration holds the file's resolution
    proc = clamp('simulate', 'closing', '--params', params, '--bag', tmp_path / 'bag', '--json')
    assert proc.returncode in (0, 1), proc.stderr
    config = json.loads(bags.read_bag(tmp_path / 'bag', ['/run/config'])['/run/config'][1][0].data)
    values = config['run']['values']
    assert values['io_rack']['adc_bits'] == 16 and values['plant']['actuator'] == 'hydraulic'


def test_run_stopped_by_the_safety_chain_exits_1_and_lists_the_stops(tmp_path):
    params = tmp_path / 'loss.yaml'         # half the commands lost: the rack's watchdog latches 0 V
    params.write_text('io_rack:\n  ros__parameters:\n    fault_command_loss_fraction: 0.5\n    fault_seed: 2\n')
    proc = clamp('simulate', 'closing', '--params', params, '--bag', tmp_path / 'bag', '--json')
    assert proc.returncode == 1, proc.stderr
    out = json.loads(proc.stdout)                                   # the summary still comes, with the why
    assert out['failed'] is True and out['limit_violations'] == []
    from clamp_harness.faults import SAFETY_STOP_EVENTS
    assert out['safety_stops'][0]['source'] == 'io_rack' and out['safety_stops'][0]['event'] == 'watchdog_trip'
    assert out['safety_stops'] == [f for f in out['faults'] if f['event'] in SAFETY_STOP_EVENTS]
    assert bags.read_bag(tmp_path / 'bag', ['/io/valve'])['/io/valve'][1]            # recorded all the same


def test_play_refuses_a_fitted_model_file_that_does_not_load_before_anything_starts(tmp_path):
    bad = tmp_path / 'bad.json'
    bad.write_text('{"a": 1}')
    for model, message in ((tmp_path / 'missing.json', 'No such file'), (bad, "unknown key 'a'")):
        proc = clamp('play', tmp_path / 'any', '--fitted-model', model, '--record', tmp_path / 'out')
        line = _one_error_line(proc)
        assert proc.returncode == 2 and message in line and '--fitted-model' in line
        assert not (tmp_path / 'out').exists()
