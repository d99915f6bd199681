#!/usr/bin/env python3
"""Benchmark (issue 17, must-shows 2 and 6): wall time of whole `clamp` commands, this tree beside another
worktree, interleaved (A B A B ...) in fresh processes so both see the same host load.

    .venv/bin/python benchmarks/command_wall.py [--baseline /path/to/worktree] [--runs 3] [--json out.json]
        [--command "simulate cycle --bag {bag}"] [--command "tune closing --cycles 10"] ...

``{bag}`` in a command becomes a fresh bag path per run. Prints per command and tree the median wall time
and the median CPU time (user + system of the child: less sensitive to the other sessions on the host).
"""
import argparse
import json
import os
import resource
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PACKAGES = ('clamp_io', 'clamp_plant', 'clamp_reference', 'clamp_controller', 'clamp_analysis', 'clamp_harness')
DEFAULT_COMMANDS = ('simulate cycle --bag {bag}',)


def run_once(command: str, tree: Path | None, tmp: Path, k: int):
    env = dict(os.environ)
    if tree is not None:
        env['PYTHONPATH'] = os.pathsep.join(str(tree / 'src' / p) for p in PACKAGES)
    args = shlex.split(command.replace('{bag}', str(tmp / f'bag{k}')))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, '-m', 'clamp_harness.cli', *args], capture_output=True, text=True,
                         env=env, timeout=3600)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {'wall_s': wall, 'cpu_s': cpu, 'exit': out.returncode, 'tail': (out.stdout + out.stderr)[-600:]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--baseline', type=Path, default=None)
    ap.add_argument('--runs', type=int, default=3)
    ap.add_argument('--command', action='append', default=None, help='a clamp command line (repeatable)')
    ap.add_argument('--json', type=Path, default=None)
    a = ap.parse_args(argv)
    if a.baseline is not None and not (a.baseline / 'src' / 'clamp_plant').is_dir():
        print(f'command_wall: --baseline {a.baseline} is not a worktree of this project', file=sys.stderr)
        return 2
    if a.runs < 1:
        print(f'command_wall: --runs must be >= 1, got {a.runs}', file=sys.stderr)
        return 2
    trees = [('this', None)] + ([('baseline', a.baseline)] if a.baseline is not None else [])
    result = {'host': 'shared 2-core host (other sessions running)', 'commands': {}}
    k = 0
    with tempfile.TemporaryDirectory() as tmp:
        for command in a.command or DEFAULT_COMMANDS:
            runs = {label: [] for label, _ in trees}
            for _ in range(a.runs):
                for label, tree in trees:
                    runs[label].append(run_once(command, tree, Path(tmp), k))
                    k += 1
            result['commands'][command] = runs
            for label, _ in trees:
                rs = runs[label]
                print(f'{command:45s} {label:9s} wall {statistics.median(r["wall_s"] for r in rs):7.2f} s  '
                      f'cpu {statistics.median(r["cpu_s"] for r in rs):7.2f} s  exit codes '
                      f'{sorted({r["exit"] for r in rs})}  (median of {len(rs)})')
            if a.baseline is not None:
                med = {lb: statistics.median(r['wall_s'] for r in runs[lb]) for lb, _ in trees}
                cpu = {lb: statistics.median(r['cpu_s'] for r in runs[lb]) for lb, _ in trees}
                print(f'{"":45s} speed-up: wall {med["baseline"] / med["this"]:.2f}x, '
                      f'cpu {cpu["baseline"] / cpu["this"]:.2f}x')
    if a.json is not None:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(result, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
