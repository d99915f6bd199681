#!/usr/bin/env python3
"""Profile of the in-process closed loop (clamp_harness.loop.InProcessGraph.tick, recording on): the cost per
tick without the profiler, Python calls per tick, and the functions with the largest own time (tottime) per
tick -- where to look when benchmarks/inprocess_rtf.py reports a low real-time factor.

    .venv/bin/python benchmarks/inprocess_profile.py [SCENARIO [N_ROWS]]      (defaults: cycle 40)
"""
import cProfile
import pstats
import sys
import time

from clamp_harness.loop import InProcessGraph, Recording
from clamp_harness.scenarios import RunOptions, node_values
from clamp_plant.build import die_kiss_position

N_TICKS = 4000


def main():
    scenario = sys.argv[1] if len(sys.argv) > 1 else 'cycle'
    n_rows = int(sys.argv[2]) if len(sys.argv) > 2 else 40
    values = node_values(scenario, RunOptions(), die_kiss_position(node_values(scenario, RunOptions())['plant']))
    graph, rec = InProcessGraph(values), Recording()
    t = time.perf_counter()
    for _ in range(N_TICKS):
        graph.tick(rec)
    print(f'{(time.perf_counter() - t) / N_TICKS * 1e6:.1f} us/tick unprofiled')
    graph, rec = InProcessGraph(values), Recording()
    profiler = cProfile.Profile()
    profiler.enable()
    for _ in range(N_TICKS):
        graph.tick(rec)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    print(f'calls per tick {sum(v[0] for v in stats.values()) / N_TICKS:.1f}')
    rows = sorted(((v[2], v[0], k) for k, v in stats.items()), reverse=True)[:n_rows]
    for tottime, ncalls, (path, line, name) in rows:
        print(f'{tottime / N_TICKS * 1e6:6.2f} us {ncalls / N_TICKS:5.1f}/tick  {path.split("/")[-1]}:{line}({name})')


if __name__ == '__main__':
    main()
