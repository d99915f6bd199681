#!/usr/bin/env python3
"""Benchmark (issue 3, must-show 2): real-time factor of the full closed loop in one process (plant, I/O rack,
reference, controller on the tick schedule, recording every topic), and per-core cost per tick.

    .venv/bin/python benchmarks/inprocess_rtf.py [--scenario cycle]
"""
import argparse
import time

from clamp_harness.loop import InProcessGraph, Recording, run_in_process
from clamp_harness.scenarios import RunOptions, node_values
from clamp_plant.build import die_kiss_position


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--scenario', default='cycle')
    a = ap.parse_args()
    t0 = time.perf_counter()
    res = run_in_process(a.scenario, RunOptions())
    wall = time.perf_counter() - t0
    sim = res.ticks * 1e-3
    print(f'{a.scenario}: {res.ticks} ticks = {sim:.3f} s simulated in {wall:.3f} s wall (set-up included): '
          f'real-time factor {sim / wall:.1f}x')
    values = node_values(a.scenario, RunOptions(), die_kiss_position(node_values(a.scenario, RunOptions())['plant']))
    graph = InProcessGraph(values)
    parts = {}
    for obj, name, label in ((graph.rack, 'step', 'io rack'), (graph.plant, 'step', 'plant'),
                             (graph.reference, 'on_clock', 'reference'), (graph.controller, 'on_clock', 'controller')):
        f = getattr(obj, name)

        def timed(*args, _f=f, _label=label, **kw):
            s = time.perf_counter()
            out = _f(*args, **kw)
            parts[_label] = parts.get(_label, 0.0) + time.perf_counter() - s
            return out
        setattr(obj, name, timed)
    rec = Recording()
    n = 2000
    s = time.perf_counter()
    for _ in range(n):
        graph.tick(rec)
    total = time.perf_counter() - s
    print(f'per tick (first {n} ticks, recording on): {total / n * 1e6:.1f} us '
          + ', '.join(f'{k} {v / n * 1e6:.1f} us' for k, v in parts.items())
          + f', the rest (transport, recording) {(total - sum(parts.values())) / n * 1e6:.1f} us')


if __name__ == '__main__':
    main()
