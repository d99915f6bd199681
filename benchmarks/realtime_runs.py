#!/usr/bin/env python3
"""Benchmark (issue 3, must-show 2): N real-time runs of a scenario on this machine, one line per run and a
summary: late ticks (> 0.5 ms after t_k or skipped, from the rack's timing rows), p99 lateness and jitter,
whether the run completed cleanly (the reference finished, no watchdog trip, no limit violation).

    .venv/bin/python benchmarks/realtime_runs.py [--runs 5] [--scenario closing] [--no-cpu-latency] [--params F]

Each run is `clamp launch SCENARIO --mode realtime --json` in a fresh temporary bag, killed after 90 s wall.
Progress on stderr; Ctrl-C keeps the runs finished so far and prints their summary.
"""
import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

CLAMP = [sys.executable, '-m', 'clamp_harness.cli']


def one_run(scenario: str, extra: list, bag: Path) -> dict:
    proc = subprocess.run([*CLAMP, 'launch', scenario, '--mode', 'realtime', '--bag', str(bag), '--json', *extra],
                          capture_output=True, text=True, timeout=90)
    out = json.loads(proc.stdout)
    t = out['timing']
    trips = [f for f in out.get('faults', []) if 'watchdog_trip' in f['event']]
    clean = (out.get('stopped_by', '').endswith(':done') and not trips and not out.get('limit_violations')
             and proc.returncode == 0)
    return {'exit': proc.returncode, 'late_fraction': t.get('late_fraction'), 'late_ticks': t.get('late_ticks'),
            'p99_lateness_ms': t.get('p99_lateness_ms'), 'p99_jitter_ms': t.get('p99_jitter_ms'),
            'closing_duration_s': out.get('closing_duration_s'), 'clean': clean,
            'trips': [f"{f['source']}/{f['event']}@{f['tick']}" for f in trips],
            'violations': [v['kind'] for v in out.get('limit_violations', [])]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--runs', type=int, default=5)
    ap.add_argument('--scenario', default='closing')
    ap.add_argument('--no-cpu-latency', action='store_true')
    ap.add_argument('--params', help='a ROS params YAML for every run (clamp launch --params)')
    a = ap.parse_args()
    extra = ['--no-cpu-latency'] if a.no_cpu_latency else []
    if a.params:
        extra += ['--params', a.params]
    rows = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for i in range(a.runs):
                try:
                    r = one_run(a.scenario, extra, Path(tmp) / f'run{i}')
                except (subprocess.TimeoutExpired, json.JSONDecodeError, KeyError) as exc:
                    r = {'exit': None, 'late_fraction': None, 'clean': False, 'error': type(exc).__name__}
                rows.append(r)
                print(f'run {i + 1}: ' + json.dumps(r), flush=True)
                print(f'realtime_runs: {i + 1}/{a.runs} done', file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        print('realtime_runs: interrupted, summary of the runs finished', file=sys.stderr)
    late = np.array([r['late_fraction'] for r in rows if r.get('late_fraction') is not None]) * 100
    clean = sum(bool(r['clean']) for r in rows)
    if late.size:
        print(f'{len(rows)} runs: late ticks {late.min():.2f}-{late.max():.2f} % (median {np.median(late):.2f} %, '
              f'under 2 % in {int(np.sum(late < 2))}), clean completions {clean} of {len(rows)}')


if __name__ == '__main__':
    main()
