#!/usr/bin/env python3
"""Benchmark (issue 3, must-show 2): N real-time runs of a scenario on this machine, one line per run and a
summary: late ticks (> 0.5 ms after t_k or skipped, from the rack's timing rows), p99 lateness and jitter,
whether the run completed cleanly (the reference finished, no watchdog trip, no limit violation).

    .venv/bin/python benchmarks/realtime_runs.py [--runs 5] [--scenario closing] [--no-cpu-latency] [--params F]
        [--design processes,composed]

Each run is `clamp launch SCENARIO --mode realtime --json` in a fresh temporary bag, killed after 90 s wall.
--design with several designs (comma-separated) alternates them run by run (--runs of each: p c p c ...), so
the host's load falls on every design alike; the summary is per design. Each run's line has its trip cause
(clamp_harness.rt_cause: host_stall / node_overrun / cpu_contention / lost_message) and the loop CPU's steal during
the run. --cpu-hog runs a CPU-bound process (a busy loop at normal priority) on the other CPU for the whole
benchmark (the issue's second set of 20).

The issue's must-show 1, on a quiet machine (the lead runs it):
    nice .venv/bin/python benchmarks/realtime_runs.py --runs 20 --scenario cycle
    nice .venv/bin/python benchmarks/realtime_runs.py --runs 20 --scenario cycle --cpu-hog
Progress on stderr; Ctrl-C keeps the runs finished so far and prints their summary.

Before and after the runs, a host probe (--probe-s seconds, 0: none): a thread at normal priority spins on the
loop CPU reading the clock and counts the gaps between two reads, i.e. the times the CPU was taken from it (by
the host, which schedules this virtual machine's CPUs, or by the kernel). A gap of 5 ms or more stalls every
node on that CPU past the 5-period watchdogs: the runs can only be as clean as the host lets them.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CLAMP = [sys.executable, '-m', 'clamp_harness.cli']
PROBE_GAPS_MS = (0.5, 1.0, 2.0, 5.0)


def host_stalls(seconds: float, cpu: int) -> dict:
    """Gaps between two clock reads of a spinning thread on `cpu` over `seconds`: counts per threshold, max."""
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {cpu})
    try:
        clock = time.perf_counter_ns
        gaps = []
        last = clock()
        end = last + int(seconds * 1e9)
        while last < end:
            now = clock()
            if now - last > 200_000:
                gaps.append(now - last)
            last = now
    finally:
        os.sched_setaffinity(0, before)
    out = {f'gaps_ge_{t:g}ms': sum(g >= t * 1e6 for g in gaps) for t in PROBE_GAPS_MS}
    out.update(seconds=seconds, cpu=cpu, max_gap_ms=max(gaps, default=0) / 1e6)
    return out


def one_run(scenario: str, extra: list, bag: Path, design: str | None = None) -> dict:
    extra = [*extra, '--design', design] if design else extra
    proc = subprocess.run([*CLAMP, 'launch', scenario, '--mode', 'realtime', '--bag', str(bag), '--json', *extra],
                          capture_output=True, text=True, timeout=90)
    try:
        out = json.loads(proc.stdout)
    except json.JSONDecodeError:         # the run failed before it had a result (e.g. discovery too slow)
        return {'exit': proc.returncode, 'late_fraction': None, 'clean': False, 'design': design,
                'error': (proc.stderr.strip().splitlines() or ['no output'])[-1][:300]}
    t = out['timing']
    trips = [f for f in out.get('faults', []) if 'watchdog_trip' in f['event']]
    clean = (out.get('stopped_by', '').endswith(':done') and not trips and not out.get('limit_violations')
             and proc.returncode == 0)
    return {'exit': proc.returncode, 'late_fraction': t.get('late_fraction'), 'late_ticks': t.get('late_ticks'),
            'p99_lateness_ms': t.get('p99_lateness_ms'), 'p99_jitter_ms': t.get('p99_jitter_ms'),
            'closing_duration_s': out.get('closing_duration_s'), 'clean': clean,
            'trips': [f"{f['source']}/{f['event']}@{f['tick']}" for f in trips],
            'violations': [v['kind'] for v in out.get('limit_violations', [])],
            'design': out.get('design', design), 'trip_cause': (out.get('trip_cause') or {}).get('cause'),
            'trip_detail': (out.get('trip_cause') or {}).get('detail'),
            'steal_ms': t.get('loop_cpu_steal_ms'), 'outcome': out.get('outcome')}


def summarize(rows: list, label: str = '') -> None:
    late = np.array([r['late_fraction'] for r in rows if r.get('late_fraction') is not None]) * 100
    clean = sum(bool(r['clean']) for r in rows)
    causes = {}
    for r in rows:
        if r.get('trip_cause'):
            causes[r['trip_cause']] = causes.get(r['trip_cause'], 0) + 1
    if late.size:
        print(f'{label}{len(rows)} runs: late ticks {late.min():.2f}-{late.max():.2f} % (median {np.median(late):.2f} %, '
              f'under 2 % in {int(np.sum(late < 2))}), clean completions {clean} of {len(rows)}'
              + (f', trips by cause {json.dumps(causes)}' if causes else ''), flush=True)
    else:
        print(f'{label}{len(rows)} runs: no timing (clean completions {clean})', flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--runs', type=int, default=5)
    ap.add_argument('--scenario', default='closing')
    ap.add_argument('--no-cpu-latency', action='store_true')
    ap.add_argument('--params', help='a ROS params YAML for every run (clamp launch --params)')
    ap.add_argument('--probe-s', type=float, default=10.0, help='host probe before and after the runs [s]')
    ap.add_argument('--cpu-hog', action='store_true', help='a busy loop on the other CPU during the runs')
    ap.add_argument('--design', default='', help='real-time design(s), comma-separated, alternated run by run '
                                                 '(default: the launcher default)')
    a = ap.parse_args()
    from clamp_harness.launcher import LOOP_CPU
    if a.probe_s > 0:
        print('host probe before: ' + json.dumps(host_stalls(a.probe_s, LOOP_CPU)), flush=True)
    extra = ['--no-cpu-latency'] if a.no_cpu_latency else []
    if a.params:
        extra += ['--params', a.params]
    designs = [d for d in a.design.split(',') if d] or [None]
    hog = None
    if a.cpu_hog:
        other = sorted(set(os.sched_getaffinity(0)) - {LOOP_CPU})[:1] or [LOOP_CPU]
        hog = subprocess.Popen([sys.executable, '-c', 'import os\nos.sched_setaffinity(0, {%d})\nwhile True: pass' % other[0]])
        print(f'cpu hog: a busy loop on CPU {other[0]} (pid {hog.pid})', flush=True)
    rows = []
    total = a.runs * len(designs)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for i in range(total):
                design = designs[i % len(designs)]
                try:
                    r = one_run(a.scenario, extra, Path(tmp) / f'run{i}', design)
                except (subprocess.TimeoutExpired, json.JSONDecodeError, KeyError) as exc:
                    r = {'exit': None, 'late_fraction': None, 'clean': False, 'error': type(exc).__name__,
                         'design': design}
                rows.append(r)
                print(f'run {i + 1}' + (f' ({design})' if design else '') + ': ' + json.dumps(r), flush=True)
                print(f'realtime_runs: {i + 1}/{total} done', file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        print('realtime_runs: interrupted, summary of the runs finished', file=sys.stderr)
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
    for design in designs:
        mine = [r for r in rows if r.get('design') == design or design is None]
        summarize(mine, f'{design}: ' if design else '')
    if a.probe_s > 0:
        print('host probe after: ' + json.dumps(host_stalls(a.probe_s, LOOP_CPU)), flush=True)


if __name__ == '__main__':
    main()
