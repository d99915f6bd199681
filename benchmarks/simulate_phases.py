#!/usr/bin/env python3
"""Benchmark (issue 17, must-show 2): where the CPU time of `clamp simulate SCENARIO --bag` goes, phase by phase,
in one fresh process per run (the phases `clamp_harness.loop.simulate` runs, in its order).

    .venv/bin/python benchmarks/simulate_phases.py [--scenario cycle] [--runs 3] [--baseline /path/to/worktree]

Phases: interpreter start (CPU before the first import), the CLI's imports, the in-process loop's imports, the
run (`run_in_process`, set-up included), the recording's rows, the run summary, the bag writer's imports, the
bag write. CPU time (time.process_time), so the figures depend less on the other sessions on the host; each
phase's median over the runs. With --baseline the runs alternate with the other worktree (its src/* on
PYTHONPATH).
"""
import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PACKAGES = ('clamp_io', 'clamp_plant', 'clamp_reference', 'clamp_controller', 'clamp_analysis', 'clamp_harness')


def phases(scenario: str, bag: Path) -> dict:
    out = {'interpreter start': time.process_time()}
    last = [out['interpreter start']]

    def lap(name):
        now = time.process_time()
        out[name] = now - last[0]
        last[0] = now
    import clamp_harness.cli  # noqa: F401,PLC0415
    lap('import clamp_harness.cli')
    import clamp_harness.loop as loop  # noqa: PLC0415
    from clamp_harness.scenarios import RunOptions  # noqa: PLC0415
    lap('import clamp_harness.loop')
    res = loop.run_in_process(scenario, RunOptions())
    lap('run_in_process')
    with loop.cyclic_gc_paused() if hasattr(loop, 'cyclic_gc_paused') else _nothing():
        res.recording.rows
        lap('recording rows')
        from clamp_harness.faults import faults_seen  # noqa: PLC0415
        from clamp_harness.summary import run_summary  # noqa: PLC0415
        run_summary(res)
        faults_seen(res.recording.rows)
        lap('run summary')
        from clamp_harness.graph_result import bag_from_recording  # noqa: PLC0415
        lap('import graph_result (rosbags)')
        bag_from_recording(res.recording, bag, {'scenario': scenario, 'values': res.values, 'mode': 'in-process'})
        lap('bag write')
    out['total'] = time.process_time()
    out['ticks'] = res.ticks
    return out


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scenario', default='cycle', choices=('closing', 'opening', 'cycle'))
    ap.add_argument('--runs', type=int, default=3)
    ap.add_argument('--baseline', type=Path, default=None)
    ap.add_argument('--one', type=Path, default=None, help=argparse.SUPPRESS)   # one run, bag path, JSON out
    a = ap.parse_args(argv)
    if a.one is not None:
        print(json.dumps(phases(a.scenario, a.one)))
        return 0
    if a.runs < 1:
        print(f'simulate_phases: --runs must be >= 1, got {a.runs}', file=sys.stderr)
        return 2
    if a.baseline is not None and not (a.baseline / 'src' / 'clamp_harness').is_dir():
        print(f'simulate_phases: --baseline {a.baseline} is not a worktree of this project', file=sys.stderr)
        return 2
    trees = [('this', None)] + ([('baseline', a.baseline)] if a.baseline is not None else [])
    runs = {label: [] for label, _ in trees}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(a.runs):
            for label, tree in trees:
                env = dict(os.environ)
                if tree is not None:
                    env['PYTHONPATH'] = os.pathsep.join(str(tree / 'src' / p) for p in PACKAGES)
                bag = Path(tmp) / f'{label}{i}'
                res = subprocess.run([sys.executable, __file__, '--scenario', a.scenario, '--one', str(bag)],
                                     capture_output=True, text=True, env=env, check=True)
                runs[label].append(json.loads(res.stdout.strip().splitlines()[-1]))
                shutil.rmtree(bag, ignore_errors=True)
    print(f'clamp simulate {a.scenario} --bag, CPU time per phase [ms], median of {a.runs} fresh processes '
          f'(load average {" ".join(f"{v:.1f}" for v in os.getloadavg())}):')
    names = [k for k in runs['this'][0] if k != 'ticks']
    print(f'  {"phase":32s}' + ''.join(f'{label:>12s}' for label, _ in trees))
    for name in names:
        print(f'  {name:32s}' + ''.join(f'{1e3 * statistics.median(r[name] for r in runs[label]):12.0f}'
                                        for label, _ in trees))
    return 0


if __name__ == '__main__':
    sys.exit(main())
