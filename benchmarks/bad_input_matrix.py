"""The bad-input matrix of the `clamp` command (issue 16): every case with its expected outcome declared, run
through the command in a fresh folder, with its exit code, message, last stdout line and what it wrote.

    .venv/bin/python benchmarks/bad_input_matrix.py            # -> reports/bad_input/matrix.{md,json}

A case passes when it ends as declared: `error` = exit 2, ONE line on stderr containing the declared text and
nothing written; `failed` = exit 1 with the declared text in the outcome; `ok` = exit 0, an `ok ...` last line and
the declared check of what was written holds. Every case must pass (the script exits 1 otherwise).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import yaml

REPO = Path(__file__).resolve().parents[1]
MEAS = Path(os.environ.get('CLAMP_MEASUREMENTS', REPO.parent.parent / 'shared' / 'measurements'))
if not MEAS.is_dir():
    MEAS = Path('/work/shared/measurements')
SPEC = REPO / 'src' / 'clamp_plant' / 'clamp_plant' / 'data' / 's12000.yaml'
READ_ONLY = '/sys'          # a folder no process (root included) can write into


@dataclass
class Case:
    name: str
    argv: Callable[[Path], list]             # the command line, given the case folder
    expect: str                              # 'error' | 'failed' | 'ok'
    text: str = ''                           # must appear in the message (error) or the outcome line (failed/ok)
    setup: Callable[[Path], None] | None = None
    check: Callable[[Path, str], str | None] | None = None     # ok cases: None when right, else what is wrong
    signal_after: str | None = None          # send `send` (SIGINT) when stderr shows this text
    send: int = signal.SIGINT
    issue: str = ''                          # the failure of issue 16 it covers, if any
    concurrent: int = 1                      # run the command this many times at once
    result: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------------------- inputs
def measurement(d: Path, rec: str = 'M03', side=None, cell=None, lines=None) -> Path:
    """A copy of a shared recording in d; side(dict) edits the sidecar, cell(column, text) -> text every cell,
    lines(list) -> list the CSV lines."""
    sc = json.loads((MEAS / f'{rec}.json').read_text())
    if side:
        side(sc)
    (d / f'{rec}.json').write_text(json.dumps(sc))
    text = (MEAS / f'{rec}.csv').read_text().splitlines()
    if cell:
        hdr = text[0].split(',')
        text = [text[0]] + [','.join(cell(hdr[i], c) for i, c in enumerate(line.split(','))) for line in text[1:]]
    if lines:
        text = lines(text)
    (d / f'{rec}.csv').write_text('\n'.join(text) + ('\n' if text else ''))
    return d / f'{rec}.csv'


def cut(d: Path, rec: str, n: int) -> Path:
    """The first n rows of a shared recording with a consistent sidecar (a short validation)."""
    return measurement(d, rec, side=lambda sc: sc.update(n_samples=n), lines=lambda L: L[:n + 1])


def force_only(d: Path, rec: str, n: int) -> Path:
    """The first n rows of a recording with its chamber pressures replaced by the cylinder force
    F = p_A A_A - p_B A_B (eq. 2.5), as a thesis-actuator recording has it: no pressures to fit on."""
    sc = json.loads((MEAS / f'{rec}.json').read_text())
    area_a, area_b = sc['cylinder']['area_A_m2'], sc['cylinder']['area_B_m2']
    text = (MEAS / f'{rec}.csv').read_text().splitlines()[:n + 1]
    hdr = text[0].split(',')
    ia, ib = hdr.index('p_a_bar'), hdr.index('p_b_bar')
    keep = [i for i in range(len(hdr)) if i not in (ia, ib)]
    rows = [','.join([hdr[i] for i in keep] + ['cylinder_force_n'])]
    for line in text[1:]:
        c = line.split(',')
        rows.append(','.join([c[i] for i in keep] + [repr((float(c[ia]) * area_a - float(c[ib]) * area_b) * 1e5)]))
    sc.update(n_samples=n, columns=[c for c in sc['columns'] if c['name'] not in ('p_a_bar', 'p_b_bar')]
              + [{'name': 'cylinder_force_n', 'unit': 'N'}])
    (d / f'{rec}.json').write_text(json.dumps(sc))
    (d / f'{rec}.csv').write_text('\n'.join(rows) + '\n')
    return d / f'{rec}.csv'


def unit(col, u):
    def edit(sc):
        for c in sc['columns']:
            if c['name'] == col:
                c['unit'] = u
    return edit


def one_cell(row, col, value):
    """The edit of one CSV cell (the fault tests' helper: one definition)."""
    for folder in (REPO / 'tests', REPO / 'tests' / 'faults'):     # the test module imports tests/project_data
        if str(folder) not in sys.path:
            sys.path.insert(0, str(folder))
    from test_faults_bad_input import _cell  # noqa: PLC0415
    return _cell(row, col, value)


def params(d: Path, sections: dict) -> Path:
    path = d / 'p.yaml'
    path.write_text(yaml.safe_dump({n: {'ros__parameters': v} for n, v in sections.items()}))
    return path


def fitted_model_copy(dst: Path, src: str, edit) -> Path:
    doc = json.loads(Path(src).read_text())
    edit(doc)
    dst.write_text(json.dumps(doc))
    return dst


def heavier_crosshead(doc: dict) -> None:
    """A fitted model of another machine: the spec copy's crosshead 1.5 times as heavy."""
    doc['machine_spec']['copy']['bodies']['crosshead']['mass'] *= 1.5


def truncated(d: Path, src: Path, name: str = 'cut') -> Path:
    shutil.copytree(src, d / name)
    mcap = next((d / name).glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    return d / name


# ------------------------------------------------------------------------------------------ checks
def exists(*names) -> Callable[[Path, str], str | None]:
    def check(d: Path, _out: str):
        missing = [n for n in names if not (d / n).exists()]
        return f'missing {missing}' if missing else None
    return check


def csv_header(path: str, first: list) -> Callable[[Path, str], str | None]:
    def check(d: Path, _out: str):
        header = (d / path).read_text().splitlines()[0].split(',')
        if header[:len(first)] != first or len(set(header)) != len(header):
            return f'header {header[:6]}'
        return None
    return check


def bag_complete(name: str, value: bool) -> Callable[[Path, str], str | None]:
    def check(d: Path, _out: str):
        meta = yaml.safe_load((d / name / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        got = (meta.get('custom_data') or {}).get('clamp.complete')
        return None if got == ('true' if value else 'false') else f'clamp.complete = {got!r}'
    return check


def same_spec_everywhere(name: str) -> Callable[[Path, str], str | None]:
    def check(d: Path, _out: str):
        sys.path[:0] = [str(REPO / 'src' / p) for p in ('clamp_harness', 'clamp_io', 'clamp_plant')]
        from clamp_harness.bags import run_config  # noqa: PLC0415
        values = run_config(d / name)['run']['values']
        specs = {n: values[n]['machine_spec'] for n in ('plant', 'reference', 'controller')}
        return None if len(set(specs.values())) == 1 and all(specs.values()) else f'specs {specs}'
    return check


def lines_at_most(n: int, then=None) -> Callable[[Path, str], str | None]:
    def check(d: Path, out: str):
        count = len(out.splitlines())
        if count > n:
            return f'{count} lines on stdout'
        return then(d, out) if then else None
    return check


def validation_agrees(report: str, interrupted: bool) -> Callable[[Path, str], str | None]:
    """summary.json, fitted_model.json and the waterfall agree: the interruption, the parameters of every added
    effect, the actuator model of the headline figure."""
    def check(d: Path, _out: str):
        s = json.loads((d / report / 'summary.json').read_text())
        doc = json.loads((d / report / 'fitted_model.json').read_text())
        if doc['provenance']['interrupted'] is not interrupted or s['interrupted'] is not interrupted:
            return f'interrupted: summary {s["interrupted"]}, model file {doc["provenance"]["interrupted"]}'
        if s['complete'] is interrupted or doc['provenance']['complete'] is interrupted:
            return 'complete flag'
        in_file = {(e['name'], e.get('actuator', 'thesis')): e['fitted_parameters'] for e in doc['effects']}
        for e in s['effects_added']:
            if e['category'] == 'unexplained':
                continue
            got = in_file.get((e['name'], e.get('actuator_model') or 'thesis'))
            if got != e['parameters']:
                return f'{e["name"]}: summary {e["parameters"]} vs model file {got}'
        fig = json.loads((d / report / 'residual_waterfall.json').read_text())
        model = s['channels']['actuator'].get('model', 'thesis')
        if model != 'thesis' and model not in fig['panels'][1]['title']:
            return f'waterfall does not name the {model} model'
        return None
    return check


def two_bags(d: Path, _out: str):
    found = sorted(p.name for p in (d / 'bags').iterdir()) if (d / 'bags').is_dir() else []
    return None if len(found) == 2 else f'bags {found}'


def plot_json(png: str, overlay: bool = False, tuning: bool = False) -> Callable[[Path, str], str | None]:
    """The figure and its JSON beside it: `complete`, every panel with a title, axis labels and series of equal
    x/y length; a run's first panel speed vs position with the zone limits, an overlay's last the difference."""
    def check(d: Path, _out: str):
        fig_png, fig_json = d / png, (d / png).with_suffix('.json')
        if not fig_png.is_file() or not fig_json.is_file():
            return f'missing {[p.name for p in (fig_png, fig_json) if not p.exists()]}'
        doc = json.loads(fig_json.read_text())
        if doc.get('complete') is not True:
            return f'plot JSON complete = {doc.get("complete")!r}'
        for panel in doc['panels']:
            if not (panel.get('title') and panel.get('xlabel') and panel.get('ylabel') and panel['series']):
                return f'panel without title/labels/series: {panel.get("title")!r}'
            if any(len(x['x']) != len(x['y']) or not x['x'] for x in panel['series']):
                return f'{panel["title"]}: a series with unequal or no points'
        if tuning:
            return None if 'duration' in doc['panels'][0]['title'] else 'no duration panel'
        first = doc['panels'][0]
        if 'speed vs position' not in first['title'] or not first['limits']:
            return 'first panel is not speed vs position with the zone limits'
        if overlay and 'difference' not in doc['panels'][-1]['title']:
            return 'no difference panel'
        return None
    return check


def result_file(name: str, complete: bool) -> Callable[[Path, str], str | None]:
    def check(d: Path, _out: str):
        path = d / name
        if not path.is_file():
            return f'{name} not written'
        got = json.loads(path.read_text()).get('complete')
        return None if got is complete else f'{name} complete = {got!r}'
    return check


def no_failure_none(d: Path, out: str):
    """A failed command's summary does not say `failure: None`."""
    return 'stdout says failure: None' if 'failure: None' in out else None


def mat_integers(name: str) -> Callable[[Path, str], str | None]:
    def check(d: Path, _out: str):
        import scipy.io  # noqa: PLC0415
        valve = scipy.io.loadmat(d / name)['io__valve']
        kinds = {n: valve[n][0, 0].dtype.kind for n in ('t_s', 'stamp_ns', 'tick', 'valve_v')}
        want = {'t_s': 'f', 'stamp_ns': 'i', 'tick': 'i', 'valve_v': 'f'}
        return None if kinds == want else f'io__valve dtypes {kinds}'
    return check


def csv_integers(path: str, column: str) -> Callable[[Path, str], str | None]:
    def check(d: Path, _out: str):
        import csv  # noqa: PLC0415
        with open(d / path, newline='') as handle:
            rows = list(csv.DictReader(handle))
        bad = [r[column] for r in rows if not r[column].lstrip('-').isdigit()]
        return f'{column} not integers: {bad[:3]}' if bad else None
    return check


def all_of(*checks):
    def check(d, out):
        for c in checks:
            bad = c(d, out)
            if bad:
                return bad
        return None
    return check


# ------------------------------------------------------------------------------------------- cases
def cases(fx: dict) -> list[Case]:
    M01 = str(MEAS / 'M01.csv')
    run, mbag = fx['run'], fx['mbag']
    imp = lambda d: ['import', d / 'M03.csv', '--out', d / 'bag']   # noqa: E731
    C = []
    add = C.append
    # --- measurement import: units, ranges, identity, excitation, format
    add(Case('sidecar says psi for p_a_bar', imp, 'error', "unit 'psi'", lambda d: measurement(d, side=unit('p_a_bar', 'psi')),
             issue='units ignored (psi)'))
    add(Case('pressures in Pa, unit Pa', imp, 'error', "unit 'Pa'", lambda d: measurement(
        d, side=unit('p_a_bar', 'Pa'), cell=lambda n, c: repr(float(c) * 1e5) if n == 'p_a_bar' else c),
        issue='units ignored (Pa)'))
    add(Case('pressures in Pa with a widened range', imp, 'error', "machine's I/O range", lambda d: measurement(
        d, side=lambda s: [s['sensors'][k].update(range_bar=[0.0, 3e7]) for k in ('pressure_A', 'pressure_B')],
        cell=lambda n, c: repr(float(c) * 1e5) if n in ('p_a_bar', 'p_b_bar') else c),
        issue='p_A = 1.24e12 Pa imported'))
    add(Case('position declared in mm', imp, 'error', "unit 'mm'", lambda d: measurement(d, side=unit('crosshead_position_m', 'mm'))))
    add(Case('time declared in ms', imp, 'error', "unit 'ms'", lambda d: measurement(d, side=unit('t_s', 'ms'))))
    add(Case('valve declared in mV', imp, 'error', "unit 'mV'", lambda d: measurement(d, side=unit('valve_command_v', 'mV'))))
    add(Case('a column without a unit', imp, 'error', 'declares no unit', lambda d: measurement(
        d, side=lambda s: s['columns'][1].pop('unit'))))
    add(Case('position range widened beyond the ADC', imp, 'error', 'sensors.position.range_m', lambda d: measurement(
        d, side=lambda s: s['sensors']['position'].update(range_m=[0.0, 20.0]))))
    add(Case('valve range widened beyond the DAC', imp, 'error', 'sensors.valve_dac.range_v', lambda d: measurement(
        d, side=lambda s: s['sensors']['valve_dac'].update(range_v=[-100.0, 100.0]))))
    add(Case('an inverted sensor range', imp, 'error', 'is not a range', lambda d: measurement(
        d, side=lambda s: s['sensors']['pressure_A'].update(range_bar=[250.0, 0.0]))))
    add(Case('valve column all zeros, crosshead travels', imp, 'error', 'cannot identify the valve', lambda d: measurement(
        d, cell=lambda n, c: '0.000000' if n == 'valve_command_v' else c), issue='all-zero valve fitted'))
    add(Case('sample rate 500 Hz', imp, 'error', 'sample_rate_hz', lambda d: measurement(
        d, side=lambda s: s.update(sample_rate_hz=500.0))))
    add(Case('n_samples disagrees', imp, 'error', 'n_samples', lambda d: measurement(d, side=lambda s: s.update(n_samples=10))))
    add(Case('mold mass above the machine limit', imp, 'error', 'mold_mass_kg', lambda d: measurement(
        d, side=lambda s: s.update(mold_mass_kg=1e6))))
    add(Case('clamp percent 0', imp, 'error', 'clamp_percent', lambda d: measurement(d, side=lambda s: s.update(clamp_percent=0))))
    add(Case('cylinder area of another machine', imp, 'error', 'area_A_m2', lambda d: measurement(
        d, side=lambda s: s['cylinder'].update(area_A_m2=0.03))))
    add(Case('sidecar names another file', imp, 'error', 'does not match the CSV name', lambda d: measurement(
        d, side=lambda s: s.update(file='M09.csv'))))
    add(Case('sidecar missing', imp, 'error', 'sidecar', lambda d: (measurement(d), (d / 'M03.json').unlink())))
    add(Case('sidecar not JSON', imp, 'error', 'not valid JSON', lambda d: (measurement(d), (d / 'M03.json').write_text('{x'))))
    add(Case('sidecar top level a list', imp, 'error', 'top level must be an object',
             lambda d: (measurement(d), (d / 'M03.json').write_text('[]'))))
    add(Case('missing column phase', imp, 'error', 'missing column', lambda d: measurement(
        d, lines=lambda L: [','.join(x.split(',')[:-1]) for x in L])))
    add(Case('unknown column', imp, 'error', 'unknown column', lambda d: measurement(
        d, lines=lambda L: [L[0] + ',bogus'] + [x + ',1' for x in L[1:]])))
    add(Case('duplicate column', imp, 'error', 'duplicate column', lambda d: measurement(
        d, lines=lambda L: [L[0] + ',t_s'] + [x + ',0' for x in L[1:]])))
    add(Case('unparsable number', imp, 'error', 'not a number', lambda d: measurement(d, lines=one_cell(7, 'p_a_bar', 'abc'))))
    add(Case('nan in a position', imp, 'error', 'non-finite', lambda d: measurement(
        d, lines=one_cell(12, 'crosshead_position_m', 'nan'))))
    add(Case('inf in the valve', imp, 'error', 'non-finite', lambda d: measurement(d, lines=one_cell(3, 'valve_command_v', 'inf'))))
    add(Case('time not increasing', imp, 'error', 'not increasing', lambda d: measurement(d, lines=one_cell(6, 't_s', '0.004'))))
    add(Case('irregular time step', imp, 'error', 'irregular', lambda d: measurement(d, lines=one_cell(6, 't_s', '0.0065'))))
    add(Case('pressure above the sensor range', imp, 'error', 'sensor range', lambda d: measurement(
        d, lines=one_cell(20, 'p_b_bar', '260.0'))))
    add(Case('unknown phase label', imp, 'error', 'unknown phase', lambda d: measurement(d, lines=one_cell(30, 'phase', 'flying'))))
    add(Case('differential_on = 2', imp, 'error', 'differential_on', lambda d: measurement(
        d, lines=one_cell(30, 'differential_on', '2'))))
    add(Case('ragged row', imp, 'error', 'fields', lambda d: measurement(d, lines=lambda L: L[:5] + [L[5] + ',9'] + L[6:])))
    add(Case('empty CSV', imp, 'error', 'empty file', lambda d: measurement(d, lines=lambda L: [])))
    add(Case('header only', imp, 'error', 'no data rows', lambda d: measurement(d, lines=lambda L: L[:1])))
    add(Case('measurement file missing', lambda d: ['import', d / 'none.csv', '--out', d / 'bag'], 'error', 'does not exist'))
    add(Case('import into an existing bag folder', imp, 'error', 'exists already',
             lambda d: (measurement(d), (d / 'bag').mkdir())))
    add(Case('import into a read-only folder', lambda d: ['import', M01, '--out', f'{READ_ONLY}/bag'], 'error', 'not writable'))
    add(Case('import of M01', lambda d: ['import', M01, '--out', d / 'bag'], 'ok', 'samples 6539',
             check=all_of(exists('bag/metadata.yaml'), bag_complete('bag', True))))
    # --- validate
    add(Case('validate recordings of machines A and B', lambda d: ['validate', M01, d / 'M03.csv'], 'error',
             'different machines', lambda d: measurement(d, side=lambda s: s.update(machine_id='B')),
             issue='two machines fitted together'))
    add(Case('validate a holdout without machine_id', lambda d: ['validate', M01, '--holdout', d / 'M03.csv'], 'error',
             'M03: none', lambda d: measurement(d, side=lambda s: s.pop('machine_id'))))
    add(Case('validate a silent-valve recording', lambda d: ['validate', d / 'M03.csv'], 'error', 'cannot identify the valve',
             lambda d: measurement(d, cell=lambda n, c: '0.000000' if n == 'valve_command_v' else c),
             issue='all-zero valve fitted'))
    add(Case('validate a psi sidecar', lambda d: ['validate', d / 'M03.csv'], 'error', "unit 'psi'",
             lambda d: measurement(d, side=unit('p_a_bar', 'psi'))))
    add(Case('validate a missing recording', lambda d: ['validate', d / 'none.csv'], 'error', 'does not exist'))
    add(Case('validate --report into an existing folder', lambda d: ['validate', M01, '--report', d / 'rep'], 'error',
             'exists already', lambda d: (d / 'rep').mkdir()))
    add(Case('validate --report into a read-only folder', lambda d: ['validate', M01, '--report', f'{READ_ONLY}/rep'],
             'error', 'not writable'))
    add(Case('validate: effects_added, model file and report agree',
             lambda d: ['validate', d / 'M01.csv', '--holdout', d / 'M02.csv', '--report', d / 'rep'], 'ok', 'effects',
             lambda d: (cut(d, 'M01', 3000), cut(d, 'M02', 3000)), check=validation_agrees('rep', False),
             issue='effects_added parameters differ from fitted_model.json; actuator PNGs of another model'))
    add(Case('SIGINT in the hydraulic stage of validate', lambda d: ['validate', d / 'M01.csv', '--report', d / 'rep'],
             'failed', 'interrupted', lambda d: cut(d, 'M01', 3000), signal_after='hydraulic actuator channel',
             check=validation_agrees('rep', True), issue='interrupted: True but provenance.interrupted: false'))
    add(Case('validate a recording without chamber pressures', lambda d: ['validate', d / 'M01.csv', '--report', d / 'rep'],
             'ok', 'hydraulic channel not fitted', lambda d: force_only(d, 'M01', 3000),
             check=lambda d, _o: None if 'cannot be identified' in json.loads((d / 'rep' / 'summary.json').read_text())
             .get('hydraulic_channel_not_fitted', '') else 'summary does not say the hydraulic channel was not fitted',
             issue='a recording that cannot identify a parameter says so'))
    # --- bags: truncated, missing, overwrite, export forms
    add(Case('compare a truncated bag', lambda d: ['compare', d / 'cut', run], 'error', 'clamp reindex',
             lambda d: truncated(d, run), issue='"File end magic is invalid" without a hint'))
    add(Case('export a truncated bag', lambda d: ['export', d / 'cut', '--csv', d / 'out'], 'error', 'clamp reindex',
             lambda d: truncated(d, run), issue='"File end magic is invalid" without a hint'))
    add(Case('plot a truncated bag', lambda d: ['plot', d / 'cut', '--out', d / 'p.png'], 'error', 'clamp reindex',
             lambda d: truncated(d, run)))
    add(Case('play a truncated bag', lambda d: ['play', d / 'cut'], 'error', 'clamp reindex',
             lambda d: truncated(d, run), issue='"File end magic is invalid" without a hint'))
    add(Case('reindex a truncated bag', lambda d: ['reindex', d / 'cut'], 'ok', 'messages',
             lambda d: truncated(d, run), check=bag_complete('cut', False)))
    add(Case('reindex a file, not a bag', lambda d: ['reindex', d / 'f.txt'], 'error', 'not a directory',
             lambda d: (d / 'f.txt').write_text('x')))
    add(Case('compare a missing bag', lambda d: ['compare', d / 'none', run], 'error', 'does not exist'))
    add(Case('compare an empty folder', lambda d: ['compare', d / 'e', run], 'error', 'not a bag directory',
             lambda d: (d / 'e').mkdir()))
    add(Case('compare identical bags', lambda d: ['compare', run, d / 'twin'], 'ok', 'identical True',
             lambda d: shutil.copytree(run, d / 'twin'), check=lines_at_most(20), issue='244 lines for identical bags'))
    add(Case('export into an existing folder', lambda d: ['export', run, '--csv', d / 'out'], 'error', 'exists already',
             lambda d: ((d / 'out').mkdir(), (d / 'out' / 'keep.txt').write_text('earlier')), issue='export overwrote'))
    add(Case('export into an existing folder with --force', lambda d: ['export', run, '--csv', d / 'out', '--force'], 'ok',
             'files', lambda d: ((d / 'out').mkdir(), (d / 'out' / 'keep.txt').write_text('earlier')),
             check=lambda d, _o: None if not (d / 'out' / 'keep.txt').exists() and (d / 'out' / 'io__valve.csv').exists()
             else 'old folder content kept'))
    add(Case('export to CSV: t_s and one stamp column', lambda d: ['export', run, '--csv', d / 'out'], 'ok', 'files',
             check=csv_header('out/plant__state.csv', ['t_s', 'stamp_ns', 'header_stamp_ns']),
             issue='header stamp_ns,stamp_ns'))
    add(Case('export to MATLAB', lambda d: ['export', run, '--mat', d / 'run.mat'], 'ok', 'files 1', check=exists('run.mat')))
    add(Case('export --mat without .mat', lambda d: ['export', run, '--mat', d / 'run.txt'], 'error', 'FILE.mat'))
    add(Case('export with neither --csv nor --mat', lambda d: ['export', run], 'error', 'one of the arguments'))
    add(Case('export into a read-only folder', lambda d: ['export', run, '--csv', f'{READ_ONLY}/out'], 'error',
             'not writable'))
    # --- plot
    add(Case('plot a run', lambda d: ['plot', run, '--out', d / 'p.png'], 'ok', 'panels', check=exists('p.png', 'p.json'),
             issue='no plot of a run'))
    add(Case('plot two runs overlaid', lambda d: ['plot', run, d / 'twin', '--out', d / 'p.png'], 'ok', 'panels',
             lambda d: shutil.copytree(run, d / 'twin'), check=exists('p.png', 'p.json')))
    add(Case('plot a measurement bag', lambda d: ['plot', mbag, '--out', d / 'm.png'], 'ok', 'panels',
             check=exists('m.png', 'm.json')))
    add(Case('plot --out not .png', lambda d: ['plot', run, '--out', d / 'p.pdf'], 'error', 'FILE.png'))
    add(Case('plot three bags', lambda d: ['plot', run, run, run, '--out', d / 'p.png'], 'error', 'two to overlay'))
    add(Case('plot a missing bag', lambda d: ['plot', d / 'none', '--out', d / 'p.png'], 'error', 'does not exist'))
    add(Case('plot onto an existing figure', lambda d: ['plot', run, '--out', d / 'p.png'], 'error', 'exists already',
             lambda d: (d / 'p.png').write_text('old')))
    # --- run options, params, spec, outputs
    add(Case('unknown scenario', lambda d: ['simulate', 'sideways'], 'error', 'invalid choice'))
    add(Case('negative mold mass', lambda d: ['simulate', 'closing', '--mold-mass', '-1'], 'error', '--mold-mass'))
    add(Case('--clamp-percent 0', lambda d: ['simulate', 'closing', '--clamp-percent', '0'], 'error', '--clamp-percent'))
    add(Case('adc bits not a number', lambda d: ['simulate', 'closing', '--adc-bits', 'x'], 'error', '--adc-bits'))
    add(Case('svf corner 0 Hz', lambda d: ['simulate', 'closing', '--svf-hz', '0'], 'error', '--svf-hz'))
    add(Case('unknown estimator', lambda d: ['simulate', 'closing', '--velocity-estimator', 'kalman'], 'error',
             'invalid choice'))
    add(Case('params file missing', lambda d: ['simulate', 'closing', '--params', d / 'none.yaml'], 'error',
             'does not exist'))
    add(Case('params file with a typo', lambda d: ['simulate', 'closing', '--params', d / 'p.yaml'], 'error',
             'fault_command_los_fraction', lambda d: params(d, {'io_rack': {'fault_command_los_fraction': 0.05}})))
    add(Case('params value out of range', lambda d: ['simulate', 'closing', '--params', d / 'p.yaml'], 'error', 'adc_bits',
             lambda d: params(d, {'io_rack': {'adc_bits': 99}})))
    add(Case('params file for an unknown node', lambda d: ['simulate', 'closing', '--params', d / 'p.yaml'], 'error',
             'gripper', lambda d: params(d, {'gripper': {'kp': 1.0}})))
    add(Case('two machine specs in one run', lambda d: ['simulate', 'closing', '--params', d / 'p.yaml'], 'error',
             'one machine spec per run', lambda d: (shutil.copy(SPEC, d / 'a.yaml'), shutil.copy(SPEC, d / 'b.yaml'),
                                                    params(d, {'plant': {'machine_spec': str(d / 'a.yaml')},
                                                               'controller': {'machine_spec': str(d / 'b.yaml')}}))))
    add(Case('a spec given to the plant only reaches every node', lambda d: ['simulate', 'closing', '--params', d / 'p.yaml',
                                                                              '--bag', d / 'run'], 'ok', 'duration_s',
             lambda d: (shutil.copy(SPEC, d / 'a.yaml'), params(d, {'plant': {'machine_spec': str(d / 'a.yaml')}})),
             check=same_spec_everywhere('run'), issue='spec given to the plant only'))
    add(Case('simulate into an existing bag', lambda d: ['simulate', 'closing', '--bag', d / 'b'], 'error',
             'exists already', lambda d: (d / 'b').mkdir()))
    add(Case('simulate into a read-only folder', lambda d: ['simulate', 'closing', '--bag', f'{READ_ONLY}/b'], 'error',
             'not writable', issue='read-only --bag lost a computed run'))
    add(Case('simulate --plot not .png', lambda d: ['simulate', 'closing', '--plot', d / 'x.jpg'], 'error', 'FILE.png'))
    add(Case('--result onto an existing file', lambda d: ['kinematics', '--result', d / 'r.json'], 'error',
             'exists already', lambda d: (d / 'r.json').write_text('{}')))
    add(Case('simulate with --plot and --result', lambda d: ['simulate', 'closing', '--bag', d / 'run', '--plot',
                                                             d / 'run.png', '--result', d / 'r.json'], 'ok', 'duration_s',
             check=all_of(exists('run.png', 'run.json', 'r.json'), bag_complete('run', True), lines_at_most(60))))
    add(Case('two runs started in the same second', lambda d: ['simulate', 'closing'], 'ok', 'duration_s',
             concurrent=2, check=two_bags, issue='two runs in the same second lost one'))
    add(Case('SIGINT during simulate', lambda d: ['simulate', 'cycle', '--bag', d / 'run'], 'failed', 'interrupted',
             signal_after='tick 1000', check=bag_complete('run', False), issue='SIGINT exit codes differ'))
    add(Case('SIGINT during tune', lambda d: ['tune', 'closing', '--cycles', '5', '--result', d / 'r.json'], 'failed',
             'interrupted', signal_after='cycle 1/5',
             check=lambda d, _o: None if json.loads((d / 'r.json').read_text())['complete'] is False else 'complete',
             issue='SIGINT gave exit 0 for tune'))
    add(Case('a run with lost telegrams ends with one summary', lambda d: ['simulate', 'closing', '--params', d / 'p.yaml',
                                                                           '--bag', d / 'run'], 'failed', '',
             lambda d: params(d, {'io_rack': {'fault_measurement_loss_fraction': 0.6, 'fault_seed': 3}}),
             check=lines_at_most(80), issue='7205 lines of events'))
    add(Case('tune 0 cycles', lambda d: ['tune', 'closing', '--cycles', '0'], 'error', '--cycles'))
    add(Case('launch in an unknown mode', lambda d: ['launch', 'closing', '--mode', 'fast'], 'error', 'invalid choice'))
    add(Case('launch --kill without a time', lambda d: ['launch', 'closing', '--kill', 'plant', '--bag', d / 'b'], 'error',
             'expected NODE:T'))
    add(Case('launch into an existing bag', lambda d: ['launch', 'closing', '--bag', d / 'b'], 'error', 'exists already',
             lambda d: (d / 'b').mkdir()))
    add(Case('play an empty folder', lambda d: ['play', d / 'e'], 'error', 'not a bag directory', lambda d: (d / 'e').mkdir()))
    add(Case('kinematics at an impossible position', lambda d: ['kinematics', '--at', '5.0'], 'error', 'cannot assemble'))
    add(Case('kinematics position not a number', lambda d: ['kinematics', '--at', 'abc'], 'error', 'invalid float'))
    add(Case('kinematics table', lambda d: ['kinematics', '--at', '1.59', '0.89'], 'ok', 'rows 2'))
    # --- added with the audit (reports/bad_input/audit.md): the commands and options added since the first
    # matrix, plots on every command that makes or reads a run, interrupts of launch / play and SIGTERM
    run2 = fx['run2']
    model_a = str(REPO / 'reports' / 'validation' / 'split_A' / 'fitted_model.json')
    tune2 = ['tune', 'closing', '--cycles', '2']
    add(Case('tune --bag (the contract\'s run option: records the tuned settings\' run, not ignored)',
             lambda d: [*tune2, '--bag', d / 'b'], 'ok', '',
             check=all_of(exists('b/metadata.yaml'), bag_complete('b', True))))
    add(Case('tune --plot not .png', lambda d: [*tune2, '--plot', d / 't.jpg'], 'error', 'FILE.png'))
    add(Case('tune --margins unknown', lambda d: [*tune2, '--margins', 'bogus'], 'error', 'invalid choice'))
    add(Case('tune --fitted-model missing', lambda d: [*tune2, '--actuator', 'hydraulic', '--fitted-model',
                                                       d / 'none.json'], 'error', 'does not exist'))
    add(Case('tune --fitted-model not a model file', lambda d: [*tune2, '--actuator', 'hydraulic', '--fitted-model',
                                                                d / 'm.json'], 'error', 'model file: missing key',
             lambda d: (d / 'm.json').write_text('{"effects": 3}')))
    add(Case('tune --fitted-model of another machine', lambda d: [*tune2, '--actuator', 'hydraulic', '--fitted-model',
                                                                  d / 'm.json'], 'error', 'another machine',
             lambda d: fitted_model_copy(d / 'm.json', model_a, heavier_crosshead), issue='tune on another machine'))
    add(Case('tune --write-params not .yaml', lambda d: [*tune2, '--write-params', d / 't.txt'], 'error', 'FILE.yaml'))
    add(Case('tune --write-params onto an existing file', lambda d: [*tune2, '--write-params', d / 't.yaml'], 'error',
             'exists already', lambda d: (d / 't.yaml').write_text('old')))
    add(Case('tune --write-params into a read-only folder', lambda d: [*tune2, '--write-params', f'{READ_ONLY}/t.yaml'],
             'error', 'not writable'))
    add(Case('a tuned params file whose provenance lacks keys', lambda d: ['simulate', 'closing', '--params', d / 'p.yaml'],
             'error', 'provenance lacks', lambda d: params(d, {'tuning_provenance': {'format': 'clamp-tuned-params'}})))
    add(Case('tune with --plot and --result', lambda d: [*tune2, '--plot', d / 't.png', '--result', d / 'r.json'], 'ok',
             'cycles', check=all_of(plot_json('t.png', tuning=True), result_file('r.json', True), lines_at_most(60)),
             issue='no plot of a tuning'))
    add(Case('simulate --actuator unknown', lambda d: ['simulate', 'closing', '--actuator', 'bogus'], 'error',
             'invalid choice'))
    add(Case('simulate into a bag folder that is a file', lambda d: ['simulate', 'closing', '--bag', d / 'f' / 'b'], 'error',
             'is not a folder', lambda d: (d / 'f').write_text('x')))
    add(Case('SIGTERM during simulate', lambda d: ['simulate', 'cycle', '--bag', d / 'run'], 'failed', 'interrupted',
             signal_after='tick 1000', send=signal.SIGTERM, check=bag_complete('run', False),
             issue='SIGINT exit codes differ'))
    add(Case('--result into a read-only folder', lambda d: ['kinematics', '--result', f'{READ_ONLY}/r.json'], 'error',
             'not writable'))
    # launch
    add(Case('launch --namespace without a leading /', lambda d: ['launch', 'closing', '--namespace', 'm1'], 'error',
             '--namespace'))
    add(Case('launch --domain-id 233', lambda d: ['launch', 'closing', '--domain-id', '233'], 'error', '--domain-id'))
    add(Case('launch --domain-id not a number', lambda d: ['launch', 'closing', '--domain-id', 'x'], 'error',
             '--domain-id'))
    add(Case('launch --kill of an unknown node', lambda d: ['launch', 'closing', '--kill', 'gripper:1.0'], 'error',
             "unknown node 'gripper'"))
    add(Case('launch --kill time not a number', lambda d: ['launch', 'closing', '--kill', 'plant:x'], 'error',
             'is not a number'))
    add(Case('launch --kill with an unknown signal', lambda d: ['launch', 'closing', '--kill', 'plant:1.0:SIGHUP'],
             'error', 'fault signal must be one of'))
    add(Case('launch --kill-linger negative', lambda d: ['launch', 'closing', '--kill-linger', '-1'], 'error',
             '--kill-linger'))
    add(Case('launch --design composed in lockstep', lambda d: ['launch', 'closing', '--design', 'composed'], 'error',
             'real-time design'))
    add(Case('launch --plot not .png', lambda d: ['launch', 'closing', '--plot', d / 'x.jpg'], 'error', 'FILE.png'))
    add(Case('launch into a read-only folder', lambda d: ['launch', 'closing', '--bag', f'{READ_ONLY}/b'], 'error',
             'not writable', issue='read-only --bag lost a computed run'))
    add(Case('launch lockstep with --plot and --result', lambda d: ['launch', 'closing', '--bag', d / 'run', '--plot',
                                                                    d / 'run.png', '--result', d / 'r.json'], 'ok',
             'duration_s', check=all_of(plot_json('run.png'), bag_complete('run', True), result_file('r.json', True),
                                        lines_at_most(60)), issue='no plot of a launch'))
    add(Case('SIGINT during launch', lambda d: ['launch', 'closing', '--bag', d / 'run', '--result', d / 'r.json'],
             'failed', 'interrupted', signal_after='graph matched',
             check=all_of(bag_complete('run', False), result_file('r.json', False)),
             issue='SIGINT gave exit 1 for launch, 0 for tune'))
    add(Case('a failing real-time run ends with one summary', lambda d: ['launch', 'closing', '--mode', 'realtime',
                                                                         '--kill', 'plant:1.0', '--bag', d / 'run'],
             'failed', '', check=all_of(lines_at_most(80), no_failure_none, bag_complete('run', False)),
             issue='7205 lines, failure: None at exit 1'))
    # play
    add(Case('play a topic the bag lacks', lambda d: ['play', run, '--topics', '/nope', '--record', d / 'rec'], 'error',
             'not in bag'))
    add(Case('play --record onto an existing bag', lambda d: ['play', run, '--record', d / 'rec'], 'error',
             'exists already', lambda d: (d / 'rec').mkdir()))
    add(Case('play --fitted-model not a model file', lambda d: ['play', run, '--record', d / 'rec', '--fitted-model',
                                                                d / 'm.json'], 'error', '--fitted-model',
             lambda d: (d / 'm.json').write_text('{}')))
    add(Case('play --plot not .png', lambda d: ['play', run, '--record', d / 'rec', '--plot', d / 'x.jpg'], 'error',
             'FILE.png'))
    add(Case('play with --plot', lambda d: ['play', run, '--record', d / 'rec', '--plot', d / 'p.png'], 'ok', 'messages',
             check=all_of(plot_json('p.png', overlay=True), bag_complete('rec', True)), issue='no plot of a play'))
    add(Case('SIGINT during play', lambda d: ['play', run, '--record', d / 'rec'], 'failed', 'interrupted',
             signal_after='graph matched', check=bag_complete('rec', False)))
    # compare, export, plot: what they write
    add(Case('compare with --plot', lambda d: ['compare', run, run2, '--plot', d / 'c.png'], 'ok', 'identical False',
             check=all_of(plot_json('c.png', overlay=True), lines_at_most(40)), issue='no plot of a compare'))
    add(Case('compare --plot onto an existing figure', lambda d: ['compare', run, run2, '--plot', d / 'c.png'], 'error',
             'exists already', lambda d: (d / 'c.png').write_text('old')))
    add(Case('export to CSV: counters and ticks as integers', lambda d: ['export', run, '--csv', d / 'out'], 'ok',
             'files', check=all_of(csv_integers('out/io__valve.csv', 'tick'), csv_integers('out/io__valve.csv',
                                                                                            'stamp_ns'))))
    add(Case('export to MATLAB: t_s float, ticks integer', lambda d: ['export', run, '--mat', d / 'r.mat'], 'ok',
             'files 1', check=mat_integers('r.mat')))
    add(Case('plot: the series, axes and labels as JSON beside the PNG', lambda d: ['plot', run, '--out', d / 'p.png'],
             'ok', 'panels', check=plot_json('p.png')))
    add(Case('plot two runs: the difference panel in the JSON', lambda d: ['plot', run, run2, '--out', d / 'p.png'],
             'ok', 'panels', check=plot_json('p.png', overlay=True)))
    return C


# ------------------------------------------------------------------------------------------- runner
def _listing(d: Path) -> set:
    return {str(p.relative_to(d)) for p in d.rglob('*')}


def _clamp(argv, cwd: Path, signal_after: str | None, send: int = signal.SIGINT):
    cmd = [str(REPO / '.venv' / 'bin' / 'python'), '-m', 'clamp_harness.cli', *map(str, argv)]
    if signal_after is None:
        proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=900)
        return proc.returncode, proc.stdout, proc.stderr
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = []
    while True:
        line = proc.stderr.readline()
        if not line:
            break
        seen.append(line)
        if signal_after in line:
            proc.send_signal(send)
            break
    out, err = proc.communicate(timeout=900)
    return proc.returncode, out, ''.join(seen) + err


def run_case(case: Case, root: Path, index: int) -> dict:
    d = root / f'{index:03d}'
    d.mkdir()
    if case.setup:
        case.setup(d)
    before = _listing(d)
    start = time.monotonic()
    if case.concurrent > 1:
        procs = [subprocess.Popen([str(REPO / '.venv' / 'bin' / 'python'), '-m', 'clamp_harness.cli',
                                   *map(str, case.argv(d))], cwd=d, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True) for _ in range(case.concurrent)]
        outs = [p.communicate(timeout=900) for p in procs]
        code = max(p.returncode for p in procs)
        out, err = outs[0][0], outs[0][1]
    else:
        code, out, err = _clamp(case.argv(d), d, case.signal_after, case.send)
    wall = time.monotonic() - start
    written = sorted(p for p in _listing(d) - before if '/' not in p)
    errs = [line for line in err.splitlines() if line.strip() and ': error: ' in line]
    message = errs[0] if errs else ''
    last = [line for line in out.splitlines() if line.strip()]
    last = last[-1] if last else ''
    problems = []
    if case.expect == 'error':
        if code != 2:
            problems.append(f'exit {code}, expected 2')
        if len(errs) != 1:
            problems.append(f'{len(errs)} error lines on stderr')
        if case.text not in message:
            problems.append(f'message lacks {case.text!r}')
        if written:
            problems.append(f'wrote {written}')
        if 'Traceback' in err:
            problems.append('traceback')
    else:
        want = 0 if case.expect == 'ok' else 1
        if code != want:
            problems.append(f'exit {code}, expected {want}')
        prefix = ('ok ',) if case.expect == 'ok' else ('FAILED: ', 'STOPPED: ')
        if not last.startswith(prefix):
            problems.append(f'last line {last[:60]!r}')
        if case.text and case.text not in last:
            problems.append(f'outcome lacks {case.text!r}')
        if 'Traceback' in err:
            problems.append('traceback')
        if case.check:
            bad = case.check(d, out)
            if bad:
                problems.append(bad)
    return {'case': case.name, 'expected': case.expect + (f': {case.text}' if case.text else ''), 'exit': code,
            'message': message.split(': error: ', 1)[-1] if message else '', 'outcome': last,
            'written': written, 'issue16': case.issue, 'wall_s': round(wall, 2),
            'verdict': 'pass' if not problems else 'FAIL: ' + '; '.join(problems)}


def fixtures(root: Path) -> dict:
    """A recorded closing run and a measurement bag, made once through the command."""
    fx = root / '_fixtures'
    fx.mkdir()
    for argv in (['simulate', 'closing', '--bag', fx / 'run'], ['import', MEAS / 'M01.csv', '--out', fx / 'M01'],
                 ['simulate', 'closing', '--mold-mass', '5000', '--bag', fx / 'run2']):
        code, _, err = _clamp(argv, fx, None)
        if code != 0:
            raise SystemExit(f'fixture {argv} failed: {err}')
    return {'run': fx / 'run', 'mbag': fx / 'M01', 'run2': fx / 'run2'}


def _md(rows: list, cmd: str, host: str) -> str:
    def cell(x):
        return str(x).replace('|', '\\|').replace('\n', ' ')[:160]
    passed = sum(r['verdict'] == 'pass' for r in rows)
    out = [f'# Bad-input matrix of the `clamp` command ({len(rows)} cases, {passed} as declared)', '',
           f'Generated by `{cmd}` ({host}). Each case declares its expected outcome; `error` = exit 2 with ONE line on '
           'stderr containing the text and nothing written; `failed` = exit 1 and a `FAILED:`/`STOPPED:` last line; '
           '`ok` = exit 0, an `ok` last line and the declared check of what was written. `issue 16` names the '
           'failure of the issue the case covers.', '',
           '| # | case | expected | exit | message (stderr) | last stdout line | written | issue 16 | verdict |',
           '|---|---|---|---|---|---|---|---|---|']
    for i, r in enumerate(rows, 1):
        out.append(f'| {i} | {cell(r["case"])} | {cell(r["expected"])} | {r["exit"]} | {cell(r["message"])} | '
                   f'{cell(r["outcome"])} | {cell(", ".join(r["written"]) or "nothing")} | {cell(r["issue16"])} | '
                   f'{cell(r["verdict"])} |')
    return '\n'.join(out) + '\n'


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', type=Path, default=REPO / 'reports' / 'bad_input', help='report folder')
    ap.add_argument('--only', default=None, help='run the cases whose name contains this text')
    ap.add_argument('--start', type=int, default=1, help='run the cases from this number on (1 = all)')
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix='clamp-bad-input-'))
    try:
        fx = fixtures(root)
        rows = []
        for index, case in enumerate(cases(fx)):
            if (args.only and args.only not in case.name) or index + 1 < args.start:
                continue
            row = run_case(case, root, index)
            rows.append(row)
            print(f'{row["verdict"][:4]:4s} exit {row["exit"]} {row["wall_s"]:6.1f} s  {case.name}'
                  + ('' if row['verdict'] == 'pass' else f'\n     {row["verdict"]}; stderr {row["message"][:200]!r}; '
                                                         f'last line {row["outcome"][:200]!r}'), flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    args.out.mkdir(parents=True, exist_ok=True)
    cmd = '.venv/bin/python benchmarks/bad_input_matrix.py'
    host = f'{time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, {os.cpu_count()} CPUs shared with other jobs'
    if not args.only and args.start == 1:
        (args.out / 'matrix.json').write_text(json.dumps({'command': cmd, 'host': host, 'cases': rows}, indent=2) + '\n')
        (args.out / 'matrix.md').write_text(_md(rows, cmd, host))
    bad = [r for r in rows if r['verdict'] != 'pass']
    print(f'{len(rows)} cases, {len(rows) - len(bad)} as declared' + (f'; NOT: {[r["case"] for r in bad]}' if bad else ''))
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
