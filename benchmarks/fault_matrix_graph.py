"""Fault-matrix rows that need the node graph or the `clamp` command (issue 6): killed nodes (lockstep and real
time), SIGINT to the harness, SIGKILL of the recorder and `clamp reindex`, malformed measurement CSVs and bad
parameter files. Each row is what one run measured; the cases are the ones tests/faults runs (the CSV and
parameter-file edits are imported from tests/faults/test_faults_bad_input.py, so report and tests agree).

    .venv/bin/python benchmarks/fault_matrix_graph.py      (or through benchmarks/fault_matrix.py)
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from clamp_harness import bags

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'tests' / 'faults'))
from test_faults_bad_input import CSV_CASES, PARAM_CASES, SRC  # noqa: E402

CLAMP = [sys.executable, '-m', 'clamp_harness.cli']


def clamp(*args, timeout=180):
    p = subprocess.run([*CLAMP, *map(str, args)], capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def _ticks(data, topic, index):
    return [int(m.data[index]) for m in data[topic][1]] if topic in data else []


def _events(data):
    return [json.loads(m.data) for m in data.get('/supervisor/events', ([], []))[1]]


def _kill_tick(err, node):
    import re
    m = re.search(rf'fault injected: SIGKILL to {node} at tick (\d+)', err)
    return int(m.group(1)) if m else None


def plant_killed_lockstep(tmp: Path) -> dict:
    bag = tmp / 'plant_lockstep'
    code, _, err = clamp('launch', 'closing', '--mode', 'lockstep', '--kill', 'plant:1.0', '--bag', bag, '--json')
    data = bags.read_bag(bag)
    analog = _ticks(data, '/plant/analog', 0)
    return {'exit': code, 'names_plant': 'node plant killed by SIGKILL' in err,
            'analog_ticks_contiguous_to': analog[-1] if analog == list(range(len(analog))) else None,
            'valve_last_tick': _ticks(data, '/io/valve', 1)[-1], 'bag_readable': True}


def realtime_kill(tmp: Path, node: str, linger_s: float) -> dict:
    bag = tmp / f'{node}_realtime'
    code, _, err = clamp('launch', 'closing', '--mode', 'realtime', '--kill', f'{node}:1.0',
                         '--kill-linger', linger_s, '--bag', bag, '--json')
    data = bags.read_bag(bag)
    kill = _kill_tick(err, node)
    trips = [e for e in _events(data) if 'watchdog_trip' in e['event']]
    valve = [(int(m.data[1]), m.data[2]) for m in data['/io/valve'][1]]
    row = {'exit': code, f'names_{node}': f'node {node} killed by SIGKILL' in err, 'kill_sent_tick': kill,
           'trips': [[e['source'], e['event'], e['tick'], None if kill is None else e['tick'] - kill] for e in trips]}
    rack = [e for e in trips if e['source'] == 'io_rack']
    if rack:
        row['valve_zero_from_trip'] = all(v == 0.0 for k, v in valve if k >= rack[0]['tick'])
        row['last_command_tick'] = rack[0].get('detail', {}).get('last_command_tick')
    early = [e for e in trips if kill is not None and e['tick'] < kill]
    row['tripped_before_the_kill'] = bool(early)          # the run itself was not real-time capable
    if node == 'controller':
        states = data['/plant/state'][1]
        t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in states])
        q = np.array([m.position[0] for m in states])
        late = t > t[-1] - 0.3
        row['q_range_last_0_3_s_mm'] = round(float(np.ptp(q[late])) * 1e3, 3)
    return row


def node_sigint_lockstep(tmp: Path) -> dict:
    bag = tmp / 'controller_sigint'
    code, _, err = clamp('launch', 'closing', '--mode', 'lockstep', '--kill', 'controller:1.0:SIGINT', '--bag', bag,
                         '--json')
    data = bags.read_bag(bag)
    clock = [int(s) // 1_000_000 for s in data['/clock'][0]]
    return {'exit': code, 'names_controller': 'node controller' in err, 'message': err.strip().splitlines()[-1][:120],
            'clock_ticks_recorded': len(clock), 'contiguous': clock == list(range(len(clock))),
            'last_command_tick': _ticks(data, '/controller/command', 1)[-1]}


def plant_slow_realtime(tmp: Path) -> dict:
    bag = tmp / 'plant_slow'
    params = tmp / 'slow.yaml'
    params.write_text('plant:\n  ros__parameters:\n    fault_step_sleep_s: 0.0015\n')
    code, out, err = clamp('launch', 'closing', '--mode', 'realtime', '--params', params, '--bag', bag, '--json')
    s = json.loads(out) if out else {}
    trips = [[f['source'], f['event'], f['tick']] for f in s.get('faults', []) if 'trip' in f['event']]
    data = bags.read_bag(bag)
    q = [m.position[0] for m in data['/plant/state'][1]]
    return {'plant_sleep_per_step_s': 0.0015, 'exit': code, 'trips': trips, 'plant_failure': s.get('failure'),
            'violations': [v['kind'] for v in s.get('limit_violations', [])],
            'q_start_end_m': [round(q[0], 4), round(q[-1], 4)] if q else None}


def _start_lockstep_cycle(bag: Path):
    proc = subprocess.Popen([*CLAMP, 'launch', 'cycle', '--mode', 'lockstep', '--bag', str(bag), '--json'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not ((bag / 'launch' / 'controller.log').exists()
                                               and (bag / 'launch' / 'controller.log').stat().st_size > 0):
        time.sleep(0.3)
    time.sleep(4.0)                               # ticks flowing for a few seconds
    out = subprocess.run(['ps', '-o', 'pid=', '--ppid', str(proc.pid)], capture_output=True, text=True)
    return proc, [int(p) for p in out.stdout.split()]


def _alive(pids):
    return [p for p in pids if os.path.exists(f'/proc/{p}')]


def sigint_harness(tmp: Path) -> dict:
    bag = tmp / 'sigint'
    proc, children = _start_lockstep_cycle(bag)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    time.sleep(1.0)
    data = bags.read_bag(bag)
    clock = [int(s) // 1_000_000 for s in data['/clock'][0]]
    return {'exit': proc.returncode, 'children': len(children), 'left_running': len(_alive(children)),
            'metadata_written': (bag / 'metadata.yaml').exists(),
            'clock_ticks_recorded': len(clock), 'contiguous': clock == list(range(len(clock)))}


def sigkill_recorder(tmp: Path) -> dict:
    bag = tmp / 'recorder_killed'
    proc, children = _start_lockstep_cycle(bag)
    proc.kill()
    proc.communicate(timeout=30)
    time.sleep(5.0)
    for pid in _alive(children):                  # PDEATHSIG sends SIGTERM; make sure
        os.kill(pid, signal.SIGKILL)
    had_metadata = (bag / 'metadata.yaml').exists()
    code, out, err = clamp('reindex', bag, '--json')
    data = bags.read_bag(bag)
    clock = [int(s) // 1_000_000 for s in data['/clock'][0]]
    horizon = clock[-1] - 100                     # chunks span 0.1 s
    complete = all([k for k in _ticks(data, t, i) if k <= horizon] == list(range(horizon + 1))
                   for t, i in (('/plant/analog', 0), ('/io/valve', 1), ('/controller/command', 1)))
    return {'metadata_before_reindex': had_metadata, 'reindex_exit': code,
            'messages_recovered': json.loads(out)['messages'] if code == 0 else None,
            'clock_ticks': len(clock), 'every_topic_complete_to_tick': horizon if complete else None}


def malformed_csv(tmp: Path) -> dict:
    rows = {}
    for kind, edit, text, row, column in CSV_CASES:
        d = tmp / f'csv_{kind.replace(" ", "_")}'
        d.mkdir()
        shutil.copy(SRC / 'M03.json', d / 'M03.json')
        (d / 'M03.csv').write_text('\n'.join(edit((SRC / 'M03.csv').read_text().splitlines())) + '\n')
        code, out, err = clamp('import', d / 'M03.csv', '--out', d / 'bag', '--json')
        lines = [x for x in err.splitlines() if x.strip()]
        rows[kind] = {'exit': code, 'messages': len(lines), 'message': lines[0][:110] if lines else '',
                      'names_row_column': (row is None or f'row {row}' in err) and (column is None or column in err),
                      'output_written': (d / 'bag').exists() or bool(out)}
    return rows


def bad_params(tmp: Path) -> dict:
    rows = {}
    for kind, node, line, key in PARAM_CASES:
        for command in (('simulate', 'closing'), ('launch', 'closing', '--mode', 'lockstep')):
            d = tmp / f'params_{kind.replace(" ", "_")}_{command[0]}'
            d.mkdir()
            (d / 'bad.yaml').write_text(f'{node}:\n  ros__parameters:\n    {line}\n')
            code, _, err = clamp(*command, '--params', d / 'bad.yaml', '--bag', d / 'bag', '--json', timeout=60)
            lines = [x for x in err.splitlines() if x.strip()]
            rows[f'{kind} ({command[0]})'] = {'exit': code, 'key_named': key in err, 'messages': len(lines),
                                              'written': (d / 'bag').exists()}
    return rows


def graph_rows() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        out = {}
        for name, fn in (('plant killed at 1.0 s, lockstep', lambda: plant_killed_lockstep(tmp)),
                         ('plant killed at 1.0 s, real time', lambda: realtime_kill(tmp, 'plant', 0.1)),
                         ('controller killed at 1.0 s, real time', lambda: realtime_kill(tmp, 'controller', 2.0)),
                         ('controller stopped by SIGINT at 1.0 s, lockstep', lambda: node_sigint_lockstep(tmp)),
                         ('plant slower than real time (sleeps 1.5 ms a step), real time',
                          lambda: plant_slow_realtime(tmp)),
                         ('SIGINT to the harness mid-run (lockstep cycle)', lambda: sigint_harness(tmp)),
                         ('SIGKILL of the recorder, then clamp reindex', lambda: sigkill_recorder(tmp)),
                         ('malformed measurement CSV (10 kinds, clamp import)', lambda: malformed_csv(tmp)),
                         ('params YAML with a typo or out-of-range value', lambda: bad_params(tmp))):
            print(f'fault matrix (graph): {name} ...', file=sys.stderr, flush=True)
            out[name] = fn()
        return out


if __name__ == '__main__':
    for case, figures in graph_rows().items():
        print(f'| {case} | {json.dumps(figures)} |')
