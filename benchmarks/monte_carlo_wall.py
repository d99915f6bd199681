#!/usr/bin/env python3
"""Benchmark (issue 17, must-show 6): wall time of an N-cycle Monte-Carlo run (clamp_harness.tune.monte_carlo,
the stock deceleration points, its default cycle variation) on a chosen actuator, this tree and optionally
another worktree, one after the other in fresh processes.

    .venv/bin/python benchmarks/monte_carlo_wall.py [--actuator hydraulic] [--cycles 50] [--scenario closing]
                                                    [--baseline /path/to/worktree] [--json out.json]

Prints per tree the wall time, the cycles' durations and violations (what the run gives: today's controller
may trip on the hydraulic plant).
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

PACKAGES = ('clamp_io', 'clamp_plant', 'clamp_reference', 'clamp_controller', 'clamp_analysis', 'clamp_harness')


def worker(scenario: str, actuator: str, cycles: int) -> dict:
    from clamp_harness.scenarios import RunOptions
    from clamp_harness.tune import monte_carlo
    t0 = time.perf_counter()
    res = monte_carlo(scenario, RunOptions(actuator=actuator), {}, cycles, seed=1)
    return {'wall_s': time.perf_counter() - t0, 'result': res}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--actuator', default='hydraulic', choices=('thesis', 'hydraulic'))
    ap.add_argument('--cycles', type=int, default=50)
    ap.add_argument('--scenario', default='closing', choices=('closing', 'opening', 'cycle'))
    ap.add_argument('--baseline', type=Path, default=None)
    ap.add_argument('--json', type=Path, default=None)
    ap.add_argument('--worker', action='store_true', help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.cycles < 1:
        print(f'monte_carlo_wall: --cycles must be >= 1, got {a.cycles}', file=sys.stderr)
        return 2
    if a.worker:
        print(json.dumps(worker(a.scenario, a.actuator, a.cycles), default=str))
        return 0
    trees = [('this', None)] + ([('baseline', a.baseline)] if a.baseline is not None else [])
    out = {'host': 'shared 2-core host (other sessions running)', 'load_average': os.getloadavg(), 'runs': {}}
    for label, tree in trees:
        env = dict(os.environ)
        if tree is not None:
            env['PYTHONPATH'] = os.pathsep.join(str(tree / 'src' / p) for p in PACKAGES)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, __file__, '--worker', '--actuator', a.actuator, '--cycles',
                              str(a.cycles), '--scenario', a.scenario], capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        if res.returncode != 0:
            print(f'{label}: failed: {res.stderr[-800:]}', file=sys.stderr)
            out['runs'][label] = {'wall_s': wall, 'error': res.stderr[-800:]}
            continue
        r = json.loads(res.stdout.strip().splitlines()[-1])
        out['runs'][label] = {'wall_s': wall, 'cpu_s': cpu, **r}
        mc = r['result']
        print(f'{label:9s} {a.scenario} x{a.cycles} ({a.actuator}): {wall:.1f} s wall for the process '
              f'({cpu:.1f} s CPU), {r["wall_s"]:.1f} s in monte_carlo; durations {mc["duration_mean_s"]:.3f} +- '
              f'{mc["duration_std_s"]:.3f} s ({mc["duration_min_s"]:.3f}..{mc["duration_max_s"]:.3f}), '
              f'violations {mc["violations"]}')
    if a.json is not None:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(out, indent=1, default=str) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
