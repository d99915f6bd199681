"""Shared helpers of the fault-matrix tests (in-process runs and the graph through the `clamp` CLI)."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from clamp_harness.loop import InProcessGraph, Recording, run_in_process
from clamp_harness.scenarios import RunOptions, node_values
from clamp_harness.summary import run_summary, run_trace
from clamp_plant.build import die_kiss_position

REPO = Path(__file__).resolve().parents[2]
CLAMP = [sys.executable, '-m', 'clamp_harness.cli']


def run(scenario='closing', actuator='thesis', max_duration_s=15.0, **overrides):
    """In-process run with node parameter overrides; (RunResult, summary, RunTrace)."""
    r = run_in_process(scenario, RunOptions(actuator=actuator, max_duration_s=max_duration_s, overrides=overrides))
    return r, run_summary(r), run_trace(r)


def events(result, source=None, event=None):
    out = [p for _, p in result.recording.rows.get('/supervisor/events', [])]
    return [e for e in out if (source is None or e['source'] == source) and (event is None or e['event'] == event)]


def dead_controller_run(kill_tick: int, actuator: str = 'thesis', after_ticks: int = 3000):
    """Closing in process; from tick `kill_tick` on no command telegram reaches the rack (the controller
    died). Returns (graph, recording) after `after_ticks` more ticks."""
    opts = RunOptions(actuator=actuator)
    values = node_values('closing', opts, die_kiss_position(node_values('closing', opts)['plant']))
    graph = InProcessGraph(values)
    rec = Recording()
    while graph.k < kill_tick + after_ticks:
        if graph.k >= kill_tick:
            graph.commands.clear()               # nothing from the controller any more
        graph.tick(rec)
    return graph, rec


def column(rec, topic, index):
    return np.array([p[index] for _, p in rec.rows[topic]])


def clamp_cli(*args, timeout=120, cwd=None):
    """Run the `clamp` command in a subprocess; (returncode, stdout, stderr)."""
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    p = subprocess.run([*CLAMP, *map(str, args)], capture_output=True, text=True, timeout=timeout, cwd=cwd, env=env)
    return p.returncode, p.stdout, p.stderr


def finite(x) -> bool:
    return bool(np.all(np.isfinite(np.asarray(x, dtype=float))))


def json_out(stdout: str) -> dict:
    return json.loads(stdout)


__all__ = ['run', 'events', 'dead_controller_run', 'column', 'clamp_cli', 'finite', 'json_out', 'math', 'REPO']
