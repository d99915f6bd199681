#!/usr/bin/env python3
"""Benchmark (issue 3, must-show 2): real-time factor of the full closed loop in one process (plant, I/O rack,
reference, controller on the tick schedule, recording every topic), and per-core cost per tick.

    .venv/bin/python benchmarks/inprocess_rtf.py [--scenario cycle] [--repeat 3] [--sweep-kb 1024 4096]
                                                 [--builds N] [--actuator hydraulic]
                                                 [--baseline /path/to/worktree --pairs 3]

Prints, from one run each (best of --repeat for the whole run):
  * which build runs: the compiled 1 kHz modules (scripts/build_ext.py) or plain Python;
  * the real-time factor of `run_in_process` with its set-up (spec, tables, cores) and of the loop alone;
  * each core's cost per tick inside the loop (timed around its calls; the tracing keeps every call's
    arguments), the same with the cyclic garbage collector paused (run_in_process pauses it; the traced loop
    did not), and when the same core replays the same calls alone (a fresh core fed the recorded inputs);
  * with --builds N: N alternating pairs of whole runs in fresh processes, compiled and CLAMP_PURE_PYTHON=1,
    each pair's speed-up and the median (the two builds under the same host load);
  * with --baseline: --pairs rounds of whole runs in fresh processes, this tree and the other worktree (its
    src/* on PYTHONPATH, its own compiled build), each compiled and CLAMP_PURE_PYTHON=1, for the thesis and the
    hydraulic actuator: the median real-time factors side by side (the same host load for all);
  * with --sweep-kb: the replay again with a sweep over that much memory between two ticks (each core's
    sensitivity to the cache being cleared by others).
"""
import argparse
import gc
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import clamp_controller
import clamp_harness
import clamp_io
import clamp_plant
import clamp_reference
from clamp_harness.loop import InProcessGraph, Recording, run_in_process
from clamp_harness.scenarios import RunOptions, node_values
from clamp_io.compiled import PURE_ENV, extension_path, read_manifest, stale_builds
from clamp_plant.build import die_kiss_position

N_TICKS = 4000
_CALLS = (('rack', 'rack', ('step',)), ('plant', 'plant', ('step',)),
          ('reference', 'reference', ('on_clock', 'on_measurement')),
          ('controller', 'controller', ('on_clock', 'on_measurement', 'on_reference')))


def whole_run(scenario: str, repeat: int, actuator: str | None = None):
    """(wall, set-up wall, ticks, failure, cpu) of the best of `repeat` runs of `run_in_process`; cpu = this
    process's CPU time of the run (time.process_time: what the run costs whatever else the host runs)."""
    best = None
    opts = RunOptions(actuator=actuator)
    for _ in range(repeat):
        t0 = time.perf_counter()
        values = node_values(scenario, opts, die_kiss_position(node_values(scenario, opts)['plant']))
        InProcessGraph(values)
        setup = time.perf_counter() - t0
        t0, c0 = time.perf_counter(), time.process_time()
        res = run_in_process(scenario, opts)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if best is None or wall < best[0]:
            best = (wall, setup, res.ticks, res.failure, cpu)
    return best


PACKAGES = ('clamp_io', 'clamp_plant', 'clamp_reference', 'clamp_controller', 'clamp_analysis', 'clamp_harness')


def against_baseline(scenario: str, baseline: Path, pairs: int, repeat: int):
    """{(tree, actuator, build): [rtf with set-up, ...]} of alternating fresh-process whole runs."""
    out = {}
    for _ in range(pairs):
        for actuator in ('thesis', 'hydraulic'):
            for tree in ('this', 'baseline'):
                for pure in (False, True):
                    env = {k: v for k, v in os.environ.items() if k != PURE_ENV}
                    if pure:
                        env[PURE_ENV] = '1'
                    if tree == 'baseline':
                        env['PYTHONPATH'] = os.pathsep.join(str(baseline / 'src' / p) for p in PACKAGES)
                    res = subprocess.run([sys.executable, __file__, '--scenario', scenario, '--repeat', str(repeat),
                                          '--actuator', actuator, '--whole-json'], capture_output=True, text=True,
                                         env=env, check=True)
                    r = json.loads(res.stdout.splitlines()[-1])
                    out.setdefault((tree, actuator, r['build']), []).append(r)
    return out


def build_in_use() -> str:
    """'compiled (n modules)' when this process imported compiled modules, else 'plain Python'."""
    n = 0
    for pkg in (clamp_io, clamp_plant, clamp_reference, clamp_controller, clamp_harness):
        d = Path(pkg.__file__).parent
        stale = stale_builds(d, pure=os.environ.get(PURE_ENV, '') not in ('', '0'))
        n += sum(1 for m in read_manifest(d) if m not in stale and extension_path(d, m) is not None)
    return f'compiled ({n} modules)' if n else 'plain Python'


def alternating_builds(scenario: str, pairs: int, repeat: int):
    """(compiled, pure) real-time factors with set-up of `pairs` alternating fresh-process whole runs."""
    out = []
    for i in range(pairs):
        pair = []
        for pure in (False, True):
            env = {k: v for k, v in os.environ.items() if k != PURE_ENV}
            if pure:
                env[PURE_ENV] = '1'
            res = subprocess.run([sys.executable, __file__, '--scenario', scenario, '--repeat', str(repeat),
                                  '--whole-json'], capture_output=True, text=True, env=env, check=True)
            pair.append(json.loads(res.stdout.splitlines()[-1]))
        out.append(pair)
        print(f'  pair {i + 1}/{pairs}: {pair[0]["build"]} {pair[0]["rtf"]:.1f}x, {pair[1]["build"]} '
              f'{pair[1]["rtf"]:.1f}x: {pair[0]["rtf"] / pair[1]["rtf"]:.2f}x faster', file=sys.stderr)
    return out


class _Traced:
    """A core whose named methods are timed and their arguments kept; everything else goes to the core (a
    stand-in rather than patched methods: a compiled core's methods cannot be replaced)."""

    def __init__(self, core, label, names, graph, cost, calls, clock):
        self._core = core
        for name in names:
            f = getattr(core, name)

            def timed(*args, _f=f, _name=name):
                calls[label].append((graph.k, _name, args))
                s = clock()
                out = _f(*args)
                cost[label] += clock() - s
                return out
            setattr(self, name, timed)

    def __getattr__(self, name):
        return getattr(self._core, name)


def traced_loop(values):
    """Run N_TICKS ticks with every core call timed and its arguments kept (for the replay)."""
    graph, rec = InProcessGraph(values), Recording()
    cost = {label: 0 for label, _, _ in _CALLS}
    calls = {label: [] for label, _, _ in _CALLS}
    clock = time.perf_counter_ns
    for label, attr, names in _CALLS:
        setattr(graph, attr, _Traced(getattr(graph, attr), label, names, graph, cost, calls, clock))
    s = clock()
    for _ in range(N_TICKS):
        graph.tick(rec)
    return clock() - s, cost, calls


def replay(values, calls, sweep_kb: int = 0):
    """Each core alone: a fresh core (of a new InProcessGraph) makes the recorded calls (best of 3); with
    ``sweep_kb``, a sum over that much memory between two ticks (not timed)."""
    fresh = {label: (lambda attr=attr: getattr(InProcessGraph(values), attr)) for label, attr, _ in _CALLS}
    sweep = np.ones(sweep_kb * 128) if sweep_kb else None
    clock = time.perf_counter_ns
    out = {}
    for label, seq in calls.items():
        by_tick = [[] for _ in range(N_TICKS)]
        for k, name, args in seq:
            by_tick[k].append((name, args))
        best = None
        for _ in range(3):
            core = fresh[label]()
            t = 0
            for tick_calls in by_tick:
                if sweep is not None:
                    sweep.sum()
                s = clock()
                for name, args in tick_calls:
                    getattr(core, name)(*args)
                t += clock() - s
            best = t if best is None else min(best, t)
        out[label] = best
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--scenario', default='cycle')
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--sweep-kb', type=int, nargs='*', default=[], help='replay with these memory sweeps too')
    ap.add_argument('--builds', type=int, default=0, metavar='N',
                    help='N alternating pairs of whole runs, compiled and pure Python, in fresh processes')
    ap.add_argument('--actuator', default=None, choices=('thesis', 'hydraulic'))
    ap.add_argument('--baseline', type=Path, default=None, help='another worktree, measured interleaved')
    ap.add_argument('--pairs', type=int, default=3, help='rounds with --baseline')
    ap.add_argument('--json', type=Path, default=None, help='with --baseline: write the runs here')
    ap.add_argument('--whole-json', action='store_true', help=argparse.SUPPRESS)   # one whole run, as JSON
    a = ap.parse_args()
    if a.baseline is not None:
        if not (a.baseline / 'src' / 'clamp_plant').is_dir():
            print(f'inprocess_rtf: --baseline {a.baseline} is not a worktree of this project', file=sys.stderr)
            sys.exit(2)
        runs = against_baseline(a.scenario, a.baseline, max(1, a.pairs), a.repeat)
        print(f'{a.scenario}, in-process closed loop, real-time factor with set-up / loop alone (median of '
              f'{max(1, a.pairs)} fresh-process runs, best of {a.repeat} each; shared host):')
        for (tree, actuator, build), rs in sorted(runs.items()):
            print(f'  {tree:9s} {actuator:10s} {build:22s} {statistics.median(r["rtf"] for r in rs):6.1f}x / '
                  f'{statistics.median(r["loop_rtf"] for r in rs):6.1f}x   per CPU second '
                  f'{statistics.median(r["cpu_rtf"] for r in rs):6.1f}x   failure: {rs[0]["failure"]}')
        print('  (per CPU second: simulated time / the CPU time of run_in_process with its set-up, the real-time factor '
              'the run has when it gets a whole core)')
        if a.json is not None:
            a.json.parent.mkdir(parents=True, exist_ok=True)
            a.json.write_text(json.dumps([{'tree': t, 'actuator': ac, 'build': b, 'runs': rs}
                                          for (t, ac, b), rs in sorted(runs.items())], indent=1) + '\n')
        return
    wall, setup, ticks, failure, cpu = whole_run(a.scenario, a.repeat, a.actuator)
    sim = ticks * 1e-3
    if a.whole_json:
        print(json.dumps({'build': build_in_use(), 'rtf': sim / wall, 'loop_rtf': sim / (wall - setup),
                          'cpu_rtf': sim / cpu, 'failure': failure, 'ticks': ticks}))
        return
    print(f'build: {build_in_use()}')
    print(f'{a.scenario}: {ticks} ticks = {sim:.3f} s simulated in {wall:.3f} s wall (best of {a.repeat}): '
          f'real-time factor {sim / wall:.1f}x with set-up ({setup * 1e3:.0f} ms), '
          f'{sim / (wall - setup):.1f}x for the loop alone ({(wall - setup) / ticks * 1e6:.1f} us per tick); '
          f'{sim / cpu:.1f}x per CPU second ({cpu:.3f} s CPU)')
    values = node_values(a.scenario, RunOptions(), die_kiss_position(node_values(a.scenario, RunOptions())['plant']))
    total, cost, calls = traced_loop(values)
    gc.disable()                     # the traced loop again with the cyclic collector paused, as run_in_process
    total_off, cost_off, _ = traced_loop(values)
    alone = replay(values, calls)
    gc.enable()
    us = 1e-3 / N_TICKS
    print(f'per tick, first {N_TICKS} ticks, recording on: {total * us:.1f} us in the loop ({total_off * us:.1f} us '
          f'with the cyclic collector paused); each core in the loop / in the loop, collector paused / alone on '
          f'the same calls:')
    for label in cost:
        print(f'  {label:<10} {cost[label] * us:5.1f} / {cost_off[label] * us:5.1f} / {alone[label] * us:5.1f} us')
    print(f'  {"the rest":<10} {(total - sum(cost.values())) * us:5.1f} / {(total_off - sum(cost_off.values())) * us:5.1f}'
          f' us (telegram transport, recording, the timing wrappers); the cores alone sum to '
          f'{sum(alone.values()) * us:.1f} us')
    if a.builds:
        pairs = alternating_builds(a.scenario, a.builds, a.repeat)
        ratios = [c['rtf'] / p['rtf'] for c, p in pairs]
        print(f'{a.builds} alternating pairs, fresh processes, best of {a.repeat} each, real-time factor with '
              f'set-up: {pairs[0][0]["build"]} ' + ', '.join(f'{c["rtf"]:.1f}' for c, _ in pairs)
              + f'; {pairs[0][1]["build"]} ' + ', '.join(f'{p["rtf"]:.1f}' for _, p in pairs)
              + f'; compiled / pure median {statistics.median(ratios):.2f}x ({min(ratios):.2f}-{max(ratios):.2f})')
    for kb in a.sweep_kb:
        gc.disable()
        swept = replay(values, calls, kb)
        gc.enable()
        print(f'alone with a {kb} KB memory sweep between ticks: '
              + ', '.join(f'{label} {swept[label] * us:.1f} us' for label in swept))


if __name__ == '__main__':
    main()
