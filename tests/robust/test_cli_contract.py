"""The `clamp` command's contract items of issue 16 that the audit (reports/bad_input/audit.md) found open or
untested: the help of every option (unit, default, an example per subcommand), SIGTERM ends every command as
SIGINT does, a command that fails after its checks still writes its --result (complete: false), a refused
command leaves nothing behind (no `bags/` folder), tune --bag records the tuned settings' run, long counter tables and
NaN differences in the terminal view, and the bad-input matrix itself (its cases, its report)."""
import argparse
import json
import os
import signal
import time
from pathlib import Path

import pytest

from clamp_harness import cli, outcome
from clamp_harness.errors import RunFailed
from project_data import ROOT

UNIT_METAVARS = ('KG', 'P', 'F', 'S', 'X')       # options taking a physical quantity (N is a count, a bit count
#                                                 says [bit] from its parameter table)


def _subparsers():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def test_every_option_says_its_default_or_that_it_is_required_and_its_unit_and_every_subcommand_has_an_example():
    missing_default, missing_unit, missing_example = [], [], []
    for name, sub in _subparsers().items():
        if f'example:\n  clamp {name}' not in (sub.epilog or ''):
            missing_example.append(name)
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction) or not action.option_strings:
                continue
            text = action.help or ''
            if 'default' not in text and 'required' not in text:
                missing_default.append(f'{name} {action.option_strings[0]}')
            if action.metavar in UNIT_METAVARS and '[' not in text:
                missing_unit.append(f'{name} {action.option_strings[0]}')
    assert not missing_default, missing_default
    assert not missing_unit, missing_unit
    assert not missing_example, missing_example


def test_the_help_shows_the_unit_and_default_read_from_the_parameter_tables(capsys):
    with pytest.raises(SystemExit):
        cli.main(['simulate', '--help'])
    text = ' '.join(capsys.readouterr().out.split())
    for needed in ('--adc-bits N resolution of the I/O rack ADC channels [bit], 1 .. 24 (default 12',
                   '[Hz], 0.01 .. 400 (default 50.0', '[kg], 0 .. 15000 (default 0.0', 'example: clamp simulate'):
        assert needed in text, needed


def test_sigterm_ends_a_command_without_a_run_loop_as_sigint_does(monkeypatch, capsys, tmp_path):
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL

    def slow(_args):                       # a command busy writing, then SIGTERM (the shell's `kill`)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5.0)
        raise AssertionError('SIGTERM did not interrupt the command')
    monkeypatch.setitem(cli.COMMANDS, 'kinematics', slow)
    code = cli.main(['kinematics', '--result', str(tmp_path / 'r.json')])
    out = capsys.readouterr().out.splitlines()
    assert code == outcome.EXIT_FAILED
    assert out[-1].startswith('FAILED: interrupted (SIGTERM)')
    written = json.loads((tmp_path / 'r.json').read_text())
    assert written['complete'] is False and written['interrupted'] is True
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL      # given back


def test_a_command_that_fails_after_its_checks_still_writes_its_result_flagged_incomplete(monkeypatch, capsys,
                                                                                       tmp_path):
    def dies(_args):
        raise RunFailed('node plant died (exit -9)')
    monkeypatch.setitem(cli.COMMANDS, 'kinematics', dies)
    assert cli.main(['kinematics', '--result', str(tmp_path / 'r.json')]) == outcome.EXIT_FAILED
    assert capsys.readouterr().out.splitlines()[-1] == 'FAILED: node plant died (exit -9)'
    written = json.loads((tmp_path / 'r.json').read_text())
    assert written == {'command': 'clamp kinematics', 'outcome': 'FAILED: node plant died (exit -9)',
                       'failure': 'node plant died (exit -9)', 'interrupted': False, 'complete': False}


def test_bad_input_writes_no_result_file(capsys, tmp_path):
    assert cli.main(['kinematics', '--at', '5.0', '--result', str(tmp_path / 'r.json')]) == outcome.EXIT_BAD_INPUT
    assert not (tmp_path / 'r.json').exists()


@pytest.mark.parametrize('argv', [['launch', 'closing', '--kill', 'plant:x'], ['launch', 'closing', '--kill', 'gripper:1'],
                                  ['launch', 'closing', '--design', 'composed']])
def test_a_refused_launch_leaves_no_bags_folder(monkeypatch, capsys, tmp_path, argv):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == outcome.EXIT_BAD_INPUT
    assert list(tmp_path.iterdir()) == []


def test_tune_bag_records_one_run_at_the_tuned_points(capsys, tmp_path):
    # the CLI contract's run option --bag is shared by simulate, launch and tune: tune records one nominal run of
    # the tuned settings (not the tuning cycles); a load of the tuned file gives the same run
    import json
    bag, tuned = tmp_path / 'b', tmp_path / 'tuned.yaml'
    assert cli.main(['tune', 'closing', '--cycles', '2', '--bag', str(bag), '--write-params', str(tuned),
                     '--json']) in (outcome.EXIT_OK, outcome.EXIT_FAILED)
    res = json.loads(capsys.readouterr().out)
    assert (bag / 'metadata.yaml').is_file() and res['bag'] == str(bag)
    assert res['bag_points_m'] and set(res['bag_points_m']) <= {'q_dec1', 'q_dec2', 'q_open_dec'}
    if tuned.exists():      # a deployable cycle: the bag's run is the file's
        assert res['bag_points_m'] == res['provenance']['decel_points_m']
        sim = tmp_path / 's'
        assert cli.main(['simulate', 'closing', '--params', str(tuned), '--bag', str(sim), '--json']) == outcome.EXIT_OK
        assert json.loads(capsys.readouterr().out)['duration_s'] == res['bag_duration_s']
    else:
        assert res['bag_points_from'].startswith('the last cycle')


def test_long_counter_tables_show_their_nonzero_entries_and_nan_differences_are_named():
    counters = {f'c{i}': 0 for i in range(15)} | {'c3': 7}
    assert outcome.terminal_view({'rack_counters': counters})['rack_counters'] == {
        'c3': 7, 'zero': 'the other 14', 'note': '15 entries; all with --json or --result FILE.json'}
    messages = {f'/t{i}': 100 + i for i in range(12)}
    assert outcome.terminal_view({'messages': messages})['messages'] == {
        'entries': 12, 'nonzero': 12, 'total': sum(messages.values()),
        'note': '12 entries; all with --json or --result FILE.json'}
    view = outcome.terminal_view({'signals': {'/a/x': {'rms': 0.0, 'max_abs': float('inf')},
                                              '/a/y': {'rms': 0.5, 'max_abs': 2.0},
                                              '/a/z': {'rms': 0.0, 'max_abs': 0.0}}})['signals']
    assert view['largest_differences'] == {'/a/x': 'rms 0, max_abs NaN in one bag only',
                                           '/a/y': 'rms 0.5, max_abs 2'}
    assert view['equal'] == 1


def test_late_ticks_are_a_key_figure_of_a_real_time_run_only():
    run = {'duration_s': 2.5, 'timing': {'late_ticks': 2900, 'ticks': 2917}}
    assert 'late_ticks' not in outcome.key_figures('launch', {**run, 'mode': 'lockstep'})
    assert 'late_ticks 2900/2917' in outcome.key_figures('launch', {**run, 'mode': 'realtime'})


# ------------------------------------------------------------------------------------ the bad-input matrix
# the failures issue 16 names ("Why"), each to be covered by at least one case of the matrix
ISSUE_FAILURES = ('units ignored (psi)', 'p_A = 1.24e12 Pa imported', 'two machines fitted together',
                  'all-zero valve fitted', 'interrupted: True but provenance.interrupted: false',
                  'effects_added parameters differ from fitted_model.json', 'spec given to the plant only',
                  'export overwrote', 'read-only --bag lost a computed run', 'two runs in the same second lost one',
                  '"File end magic is invalid" without a hint', '7205 lines', '244 lines for identical bags',
                  'no plot of a run', 'SIGINT gave exit 0 for tune')


@pytest.fixture(scope='module')
def matrix():
    """benchmarks/bad_input_matrix.py as a module (registered: its cases are dataclasses)."""
    import importlib.util
    import sys
    spec = importlib.util.spec_from_file_location('bad_input_matrix', ROOT / 'benchmarks' / 'bad_input_matrix.py')
    module = importlib.util.module_from_spec(spec)
    sys.modules['bad_input_matrix'] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop('bad_input_matrix', None)


def test_the_matrix_has_at_least_60_cases_covering_every_failure_the_issue_names(matrix):
    cases = matrix.cases({'run': Path('run'), 'mbag': Path('mbag'), 'run2': Path('run2')})
    names = [c.name for c in cases]
    assert len(cases) >= 60 and len(set(names)) == len(names)
    assert all(c.expect in ('error', 'failed', 'ok') for c in cases)
    assert all(c.text for c in cases if c.expect == 'error')        # an error case names what the message says
    issues = ' | '.join(c.issue for c in cases)
    assert [f for f in ISSUE_FAILURES if f not in issues] == []


def test_the_setup_of_every_input_case_runs_on_todays_code(matrix, tmp_path):
    """The cases' own inputs (edited measurements, params files) are made without error: the matrix broke once
    when a helper it imports moved (run without a bag fixture: the cases that copy a bag are left out)."""
    cases = matrix.cases({'run': Path('run'), 'mbag': Path('mbag'), 'run2': Path('run2')})
    made = 0
    for index, case in enumerate(cases):
        if case.setup is None or 'bag' in case.name or 'twin' in case.name or 'identical' in case.name:
            continue
        d = tmp_path / f'{index:03d}'
        d.mkdir()
        try:
            case.setup(d)
        except FileNotFoundError as exc:       # a case that copies the fixture run
            assert 'run' in str(exc), (case.name, exc)
            continue
        made += 1
    assert made >= 40


def test_the_committed_matrix_report_is_of_these_cases_and_every_case_is_as_declared(matrix):
    report = json.loads((ROOT / 'reports' / 'bad_input' / 'matrix.json').read_text())
    cases = matrix.cases({'run': Path('run'), 'mbag': Path('mbag'), 'run2': Path('run2')})
    assert [r['case'] for r in report['cases']] == [c.name for c in cases]
    assert [r['case'] for r in report['cases'] if r['verdict'] != 'pass'] == []
    assert report['command'] == '.venv/bin/python benchmarks/bad_input_matrix.py'


def test_the_residual_waterfall_ends_at_the_headline_figure_of_the_channel():
    from clamp_harness.plots import residual_waterfall
    summary = {'channels': {'mechanics': {'before': 100.0, 'after': 40.0},
                            'actuator': {'model': 'hydraulic', 'before': 500.0, 'untuned_hydraulic': 90.0,
                                         'after': 20.0}},
               'effects_added': [{'name': 'friction', 'channel': 'mechanics', 'rms_residual_n': 40.0},
                                 {'name': 'gain', 'channel': 'actuator', 'actuator_model': 'thesis',
                                  'rms_residual_n': 300.0},
                                 {'name': 'lag', 'channel': 'actuator', 'actuator_model': 'hydraulic',
                                  'rms_residual_n': 30.0}]}
    mech, act = residual_waterfall(summary)['panels']
    assert mech['series'][0]['x'] == ['baseline', 'friction'] and mech['series'][0]['y'] == [100.0, 40.0]
    assert 'hydraulic actuator: the headline figure' in act['title']
    assert act['series'][0]['x'] == ['untuned hydraulic', 'lag', 'joint refit (headline)']   # no thesis effect
    assert act['series'][0]['y'] == [90.0, 30.0, 20.0]
