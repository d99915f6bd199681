"""A run's result is never lost or silently overwritten; truncated bags point to `clamp reindex`; every command
ends with one outcome line; interrupts mean the same for every command; the plot writes what it drew as JSON
(issue 16)."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from scipy.io import loadmat

from clamp_harness import bags, outcome, outputs
from clamp_harness.topic_table import TopicSpec
from clamp_plant.spec import MachineSpec
from robust_helpers import clamp, error_line, last_line

TOPICS = [TopicSpec('/plant/analog', 'std_msgs/msg/Float64MultiArray',
                    ('tick', 'crosshead_position_m', 'p_a_pa', 'p_b_pa', 'cylinder_force_n'))]


def _small_bag(path, ticks=200):
    with bags.BagRecorder(path, topics=TOPICS) as rec:
        for k in range(ticks):
            q = 1.62 - 0.5 * k / ticks
            rec.write_array('/plant/analog', k * 1_000_000, [k, q, 50e5, 20e5, 50e5 * 0.0227 - 20e5 * 0.0113],
                            list(TOPICS[0].fields))


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory):
    """One in-process closing run through the command, with its plot (the run the plot tests read)."""
    d = tmp_path_factory.mktemp('run')
    code, out, err = clamp('simulate', 'closing', '--bag', d / 'closing', '--plot', d / 'closing.png', cwd=d)
    assert code == 0, err
    return d, out


# ------------------------------------------------------------------------------------------ no overwrite
def test_export_into_an_existing_folder_is_refused_and_the_folder_untouched(tmp_path):
    _small_bag(tmp_path / 'b')
    (tmp_path / 'out').mkdir()
    (tmp_path / 'out' / 'keep.txt').write_text('earlier output')
    code, out, err = clamp('export', tmp_path / 'b', '--csv', tmp_path / 'out', '--json')
    assert code == 2 and out == '' and 'exists already' in error_line(err) and '--force' in error_line(err)
    assert sorted(os.listdir(tmp_path / 'out')) == ['keep.txt']
    code, out, err = clamp('export', tmp_path / 'b', '--csv', tmp_path / 'out', '--force', '--json')
    assert code == 0, err
    assert sorted(os.listdir(tmp_path / 'out')) == ['plant__analog.csv', 'run__config.csv']
    assert [p for p in os.listdir(tmp_path) if p.startswith('.')] == []          # no temporary left


@pytest.mark.parametrize('argv', [('import', '/work/shared/measurements/M01.csv', '--out', '{t}'),
                                  ('plot', '{b}', '--out', '{t}.png'),
                                  ('simulate', 'closing', '--bag', '{t}')])
def test_an_existing_output_is_never_overwritten_without_force(tmp_path, argv):
    _small_bag(tmp_path / 'b')
    target = tmp_path / 'taken'
    argv = [a.format(t=target, b=tmp_path / 'b') for a in argv]
    existing = tmp_path / os.path.basename(argv[-1])
    existing.mkdir() if not argv[-1].endswith('.png') else existing.write_text('old figure')
    before = sorted(os.listdir(tmp_path))
    code, _, err = clamp(*argv, '--json')
    assert code == 2 and 'exists already' in error_line(err)
    assert sorted(os.listdir(tmp_path)) == before


# ------------------------------------------------------------------------------------------ no lost run
def test_a_read_only_bag_folder_is_refused_before_the_work(tmp_path):
    ro = tmp_path / 'ro'
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if os.access(ro, os.W_OK):      # root writes anyway: take a read-only file system's folder instead
            ro = '/sys'
        start = time.monotonic()
        code, out, err = clamp('simulate', 'closing', '--bag', f'{ro}/run', '--json')
        assert code == 2 and out == '' and 'is not writable' in error_line(err), err
        assert time.monotonic() - start < 20.0          # refused up front: a closing run takes longer here
    finally:
        (tmp_path / 'ro').chmod(0o755)


def test_default_names_of_runs_started_in_the_same_second_differ(tmp_path):
    first = outputs.unique_default(tmp_path, 'closing', stamp='20261222-050000')
    second = outputs.unique_default(tmp_path, 'closing', stamp='20261222-050000')    # reserved at once
    assert first.name == 'closing-20261222-050000' and second.name == 'closing-20261222-050000-2'
    assert outputs.is_reservation(first) and outputs.check_target(first) == first    # ours to write
    outputs.release(first)
    assert not first.exists()


def test_an_output_that_appears_during_the_work_keeps_the_result_under_a_named_temporary(tmp_path):
    target = tmp_path / 'result.txt'
    with pytest.raises(outputs.OutputKeptError) as info:      # a failed write (exit 1), not bad input
        with outputs.staged(target) as tmp:
            tmp.write_text('computed result')
            target.write_text('another run')           # appeared meanwhile
    kept = str(info.value).split('kept in ')[1]
    assert open(kept).read() == 'computed result' and target.read_text() == 'another run'


def test_staged_output_is_complete_or_absent(tmp_path):
    target = tmp_path / 'r.json'
    with pytest.raises(KeyboardInterrupt):
        with outputs.staged(target) as tmp:
            tmp.write_text('{"half":')
            raise KeyboardInterrupt
    assert os.listdir(tmp_path) == []
    outputs.write_json(target, {'a': 1}, complete=False)
    assert json.loads(target.read_text()) == {'a': 1, 'complete': False}


# ----------------------------------------------------------------------------------------- truncated bag
def test_a_truncated_bag_names_clamp_reindex_in_compare_export_and_plot(tmp_path):
    _small_bag(tmp_path / 'b', 3000)
    mcap = next((tmp_path / 'b').glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) * 2 // 3])
    shutil.copytree(tmp_path / 'b', tmp_path / 'c')
    for argv in (('compare', tmp_path / 'b', tmp_path / 'c'), ('export', tmp_path / 'b', '--csv', tmp_path / 'x'),
                 ('plot', tmp_path / 'b', '--out', tmp_path / 'p.png')):
        code, _, err = clamp(*argv, '--json')
        assert code == 2, (argv, err)
        assert f'clamp reindex {tmp_path / "b"}' in error_line(err), err
    assert not (tmp_path / 'x').exists() and not (tmp_path / 'p.png').exists()
    code, out, err = clamp('reindex', tmp_path / 'b', '--json')
    assert code == 0, err
    assert bags.bag_complete(tmp_path / 'b') is False          # recovered, and flagged as not a complete run
    assert 0 < len(bags.read_bag(tmp_path / 'b')['/plant/analog'][0]) < 3000


# ------------------------------------------------------------------------------------ one-line outcome
def test_a_run_ends_with_one_ok_line_and_its_bag_is_complete(run_bag):
    d, out = run_bag
    line = last_line(out)
    assert line.startswith('ok duration_s ') and f'bag {d / "closing"}' in line and 'plot ' in line, line
    assert bags.bag_complete(d / 'closing') is True


def test_compare_of_identical_bags_is_short(run_bag, tmp_path):
    d, _ = run_bag
    shutil.copytree(d / 'closing', tmp_path / 'copy')
    code, out, err = clamp('compare', d / 'closing', tmp_path / 'copy')
    assert code == 0, err
    assert len(out.splitlines()) <= 20, out
    assert last_line(out).startswith('ok identical True, signals ') and 'differing 0' in last_line(out)
    code, out, _ = clamp('compare', d / 'closing', tmp_path / 'copy', '--json')
    assert len(json.loads(out)['signals']) > 50          # the full structure stays in --json


def test_a_failed_run_with_thousands_of_events_prints_a_summary_and_one_failed_line():
    events = [{'tick': k, 'source': 'io_rack', 'event': 'measurement_lost'} for k in range(2363)]
    result = {'failure': None, 'failed': True, 'stopped_by': 'node plant silent', 'faults': events}
    code, line = outcome.outcome('launch', result)
    assert code == 1 and line.startswith('FAILED: node plant silent')
    view = outcome.terminal_view(result)
    assert view['faults']['count'] == 2363 and view['faults']['first'] == events[0]
    assert view['faults']['last'] == events[-1]


def test_a_safety_stop_is_a_stopped_line():
    stop = {'tick': 812, 'source': 'controller', 'event': 'mold_protection_stop'}
    code, line = outcome.outcome('simulate', {'safety_stops': [stop], 'failed': True, 'duration_s': 1.0})
    assert code == 1 and line.startswith('STOPPED: controller/mold_protection_stop tick 812')


# ---------------------------------------------------------------------------------------- interruption
def _interrupt(argv, cwd, after_s):
    proc = subprocess.Popen([sys.executable, '-m', 'clamp_harness.cli', *map(str, argv)], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:                # wait for the run's first progress line
        line = proc.stderr.readline()
        if after_s in line:
            break
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=300)
    return proc.returncode, out, err


def test_sigint_stops_simulate_with_exit_1_and_a_bag_flagged_incomplete(tmp_path):
    code, out, err = _interrupt(('simulate', 'cycle', '--bag', tmp_path / 'run'), tmp_path, 'tick 1000')
    assert code == 1, err
    assert last_line(out).startswith('FAILED: interrupted'), out
    assert bags.bag_complete(tmp_path / 'run') is False
    assert len(bags.read_bag(tmp_path / 'run', ['/plant/state'])['/plant/state'][0]) >= 1000


def test_sigint_stops_tune_with_the_same_exit_code(tmp_path):
    code, out, err = _interrupt(('tune', 'closing', '--cycles', '5', '--result', tmp_path / 'r.json'), tmp_path,
                                'cycle 1/5')
    assert code == 1, err
    assert last_line(out).startswith('FAILED: interrupted'), out
    assert json.loads((tmp_path / 'r.json').read_text())['complete'] is False


# ----------------------------------------------------------------------------------------------- plots
def test_the_plot_json_holds_what_was_drawn_from_the_bag(run_bag):
    d, _ = run_bag
    fig = json.loads((d / 'closing.json').read_text())
    assert (d / 'closing.png').stat().st_size > 10_000 and fig['complete'] is True
    vq = fig['panels'][0]
    assert vq['xlabel'] == 'crosshead position q [m]' and vq['ylabel'] == 'closing speed -dq/dt [m/s]'
    pl = MachineSpec.load().profile
    # the die-kiss limit ends at die-kiss contact (the first clamp force > 0: where the run summary stops applying
    # it), not at q = 0: from there the toggle stretches the clamp chain at clamping speed, under no zone limit
    raw = bags.topic_table(d / 'closing', ['/plant/state', '/plant/forces'])
    force = raw['/plant/forces']
    first = int(np.flatnonzero(force['columns']['clamp_force_n'] > 0.0)[0])
    contact_q = float(np.interp(force['stamps_ns'][first], raw['/plant/state']['stamps_ns'],
                                raw['/plant/state']['columns']['crosshead/position']))
    assert 0.05 < contact_q < pl.die_kiss_position_m
    assert vq['limits'][0]['x'] == pytest.approx([pl.mold_protection_start_m, pl.die_kiss_position_m, contact_q],
                                                 abs=1e-12)
    assert vq['limits'][0]['y'] == [pl.mold_protection_speed_mps, pl.die_kiss_speed_mps, pl.die_kiss_speed_mps]
    assert f'until die-kiss contact at {contact_q:.3f} m' in vq['limits'][0]['label']
    # the drawn speed series is the bag's true state on the closing stroke, at the stated stride
    state = bags.topic_table(d / 'closing', ['/plant/state'])['/plant/state']['columns']
    q, v = state['crosshead/position'], state['crosshead/velocity']
    end = int(np.argmin(q)) + 1
    keep = np.flatnonzero(v[:end] <= 0.0)
    speed = vq['series'][0]
    assert speed['label'].startswith('speed (true')
    assert np.array_equal(speed['x'], q[keep][::speed['stride']])
    assert np.array_equal(speed['y'], -v[keep][::speed['stride']])
    titles = [p['title'] for p in fig['panels']]
    for needed in ('crosshead position vs time', 'valve command at the valve vs time', 'forces vs time'):
        assert needed in titles, titles
    assert 'chamber pressures vs time' not in titles      # the thesis actuator has no chambers: not drawn
    assert any(t.startswith('clamp force vs position near the lock') for t in titles)


def test_two_bags_are_overlaid_with_their_difference(run_bag, tmp_path):
    d, _ = run_bag
    shutil.copytree(d / 'closing', tmp_path / 'twin')
    code, out, err = clamp('plot', d / 'closing', tmp_path / 'twin', '--out', tmp_path / 'both.png')
    assert code == 0, err
    fig = json.loads((tmp_path / 'both.json').read_text())
    assert len([s for s in fig['panels'][0]['series'] if s['label'].endswith('(true (/plant/state))')]) == 2
    diff = fig['panels'][-1]
    assert diff['title'].startswith('velocity difference') and diff['max_abs_difference'] == 0.0


# ---------------------------------------------------------------------------------------------- export
def test_export_has_t_s_named_columns_integers_and_a_matlab_form(run_bag, tmp_path):
    d, _ = run_bag
    code, _, err = clamp('export', d / 'closing', '--csv', tmp_path / 'csv')
    assert code == 0, err
    header = (tmp_path / 'csv' / 'plant__state.csv').read_text().splitlines()[:2]
    names = header[0].split(',')
    assert names[:3] == ['t_s', 'stamp_ns', 'header_stamp_ns'] and len(set(names)) == len(names)
    assert 'crosshead__position' in names
    row = header[1].split(',')
    assert row[1].isdigit() and float(row[0]) * 1e9 == pytest.approx(int(row[1]))
    valve = (tmp_path / 'csv' / 'io__valve.csv').read_text().splitlines()
    assert valve[0].split(',')[:4] == ['t_s', 'stamp_ns', 'seq', 'tick'] and valve[5].split(',')[3] == '4'
    code, _, err = clamp('export', d / 'closing', '--mat', tmp_path / 'run.mat')
    assert code == 0, err
    mat = loadmat(tmp_path / 'run.mat', simplify_cells=True)
    table = bags.topic_table(d / 'closing', ['/plant/state'])['/plant/state']
    assert np.array_equal(mat['plant__state']['crosshead__position'], table['columns']['crosshead/position'])
    assert np.array_equal(mat['plant__state']['t_s'], table['stamps_ns'] / 1e9)


def test_the_tuning_plot_json_holds_each_cycle(tmp_path):
    from clamp_harness.plots import plot_tuning
    summary = {'cycles': [{'duration_s': 2.6, 'margins_m': {'q_dec1': 0.05, 'q_dec2': 0.04}},
                          {'duration_s': 2.4, 'margins_m': {'q_dec1': 0.03, 'q_dec2': 0.021}}], 'interrupted': True}
    plot_tuning(summary, tmp_path / 't.png')
    fig = json.loads((tmp_path / 't.json').read_text())
    assert (tmp_path / 't.png').exists() and fig['complete'] is False       # an interrupted tuning says so
    assert fig['panels'][0]['series'][0]['y'] == [2.6, 2.4]
    margins = {s['label']: s['y'] for s in fig['panels'][1]['series']}
    assert margins == {'q_dec1': [50.0, 30.0], 'q_dec2': [40.0, 21.0]} and fig['panels'][1]['ylabel'] == 'margin [mm]'
