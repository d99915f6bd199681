#!/usr/bin/env python3
"""Benchmark (issue 18, the "lost message" trips of the composed real-time run): traced composed runs, and for each
the delivery of every loop link -- publish (the sender's mark) to take (the receiver's callback) -- and, for a run
that tripped a watchdog, the watched link's publish and take times around the trip.

    nice .venv/bin/python benchmarks/queue_lag_trace.py --runs 5 [--scenario cycle] [--keep DIR] [--out F.md]
    nice .venv/bin/python benchmarks/queue_lag_trace.py --analyze DIR [DIR ...] [--out F.md]   # traces kept before

Each run is `clamp launch SCENARIO --mode realtime --json` with the nodes' tick trace on (CLAMP_TICK_TRACE,
clamp_io.ticktrace). A message counts "queued" by how long after its publish it was taken; the lag of tick k's
input at the rack (Y_k, U_{k-1}) past the rack's tick k is what its watchdogs count. Progress on stderr; Ctrl-C
keeps the runs finished so far.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from realtime_runs import CLAMP  # noqa: E402

from clamp_io.ticktrace import CODE, TRACE_ENV, load  # noqa: E402

# (link, publisher node, its mark, receiver node, its mark); the marks' tick is the message's tick
LINKS = (('/io/valve V_k rack -> plant', 'io_rack', 'rack_published', 'plant', 'plant_valve_rx'),
         ('/io/measurement M_k rack -> controller', 'io_rack', 'rack_published', 'controller', 'controller_meas_rx'),
         ('/plant/analog Y_k plant -> rack', 'plant', 'plant_analog_tx', 'io_rack', 'rack_analog_rx'),
         ('/controller/command U_k controller -> rack', 'controller', 'controller_tx', 'io_rack', 'rack_command_rx'))
WATCHED = {'analog_watchdog_trip': LINKS[2], 'watchdog_trip@io_rack': LINKS[3], 'watchdog_trip@controller': LINKS[1]}


def _marks(traces: dict, node: str, event: str) -> dict[int, int]:
    rows = traces.get(node)
    if rows is None or not len(rows):
        return {}
    sel = rows[rows[:, 0] == CODE[event]]
    out: dict[int, int] = {}
    for _, tick, t_ns, _ in sel:
        out.setdefault(int(tick), int(t_ns))
    return out


def analyze(trace_dir: Path, outcome: dict | None) -> list[str]:
    traces = load(trace_dir)
    rack = traces.get('io_rack')
    if rack is None or not len(rack[rack[:, 0] == CODE['epoch']]):
        return [f'- {trace_dir}: no rack trace']
    epoch = int(rack[rack[:, 0] == CODE['epoch']][0, 2])
    lines = []
    if outcome is not None:
        lines.append(f'- outcome: `{outcome.get("outcome", "?")[:220]}`')
    for name, pn, pe, rn, re_ in LINKS:
        sent, taken = _marks(traces, pn, pe), _marks(traces, rn, re_)
        lag = np.array([(taken[k] - sent[k]) * 1e-6 for k in taken if k in sent and k > 0])
        if not lag.size:
            continue
        lines.append(f'- {name}: {lag.size} messages, publish -> take median {np.median(lag):.3f} ms, '
                     f'p99 {np.percentile(lag, 99):.3f} ms, max {lag.max():.2f} ms; over 1 ms {int((lag > 1).sum())}, '
                     f'over 5 ms {int((lag > 5).sum())}')
    trips = [] if outcome is None else [f for f in outcome.get('faults', []) if str(f['event']).endswith('watchdog_trip')]
    if trips:
        trip = min(trips, key=lambda f: f['tick'])
        key = trip['event'] if trip['event'] == 'analog_watchdog_trip' else f'{trip["event"]}@{trip["source"]}'
        name, pn, pe, rn, re_ = WATCHED.get(key, LINKS[2])
        sent, taken = _marks(traces, pn, pe), _marks(traces, rn, re_)
        wake = _marks(traces, 'io_rack', 'rack_wake')
        k0 = int(trip['tick'])
        lines.append(f'- first trip: {trip["source"]}/{trip["event"]} at tick {k0}; the watched link {name} '
                     f'[ms after t_k of the message tick k = the epoch + k ms]:')
        lines.append('')
        lines.append('  | tick k | published | taken | queued | rack ran tick k |')
        lines.append('  |---|---|---|---|---|')
        for k in range(max(1, k0 - 12), k0 + 1):
            t_k = epoch + k * 1_000_000

            def ms(d, t=t_k):
                return f'{(d - t) * 1e-6:.3f}' if d is not None else '-'
            s, t = sent.get(k), taken.get(k)
            lines.append(f'  | {k} | {ms(s)} | {ms(t)} | {(t - s) * 1e-6:.3f} |' if s and t else
                         f'  | {k} | {ms(s)} | {ms(t)} | - |')
            lines[-1] += f' {ms(wake.get(k))} |'
        lines.append('')
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--runs', type=int, default=5)
    ap.add_argument('--scenario', default='cycle')
    ap.add_argument('--keep', type=Path, help='keep each run\'s traces and result here (DIR/runN)')
    ap.add_argument('--analyze', type=Path, nargs='*', help='analyze kept runs (DIR/runN/{trace,out.json}) instead')
    ap.add_argument('--out', type=Path)
    a = ap.parse_args()
    head = [f'# Composed real-time runs: loop-link delivery (publish -> take) from the tick trace',
            f'# command: nice .venv/bin/python benchmarks/queue_lag_trace.py ' + ' '.join(sys.argv[1:]),
            f'# {time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())}; load average (1, 5, 15 min) at the start '
            + ' '.join(f'{x:.2f}' for x in os.getloadavg()), '']
    body: list[str] = []
    complete = False
    try:
        if a.analyze:
            for d in a.analyze:
                out_file = d / 'out.json'
                outcome = json.loads(out_file.read_text()) if out_file.exists() else None
                body += [f'## {d}', *analyze(d / 'trace', outcome), '']
        else:
            for i in range(a.runs):
                with tempfile.TemporaryDirectory() as tmp:
                    run_dir = Path(tmp)
                    cmd = [*CLAMP, 'launch', a.scenario, '--mode', 'realtime', '--bag', str(run_dir / 'bag'), '--json']
                    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120,
                                          env={**os.environ, TRACE_ENV: str(run_dir / 'trace')})
                    try:
                        outcome = json.loads(proc.stdout)
                    except json.JSONDecodeError:
                        outcome = {'outcome': f'exit {proc.returncode}, no JSON'}
                    time.sleep(0.5)
                    body += [f'## run {i + 1}', *analyze(run_dir / 'trace', outcome), '']
                    if a.keep:
                        dest = a.keep / f'run{i + 1}'
                        shutil.copytree(run_dir / 'trace', dest / 'trace', dirs_exist_ok=True)
                        (dest / 'out.json').write_text(proc.stdout)
                print(f'queue_lag_trace: {i + 1}/{a.runs} done', file=sys.stderr, flush=True)
        complete = True
    except KeyboardInterrupt:
        print('queue_lag_trace: interrupted, the runs so far', file=sys.stderr)
    tail = [f'load average (1, 5, 15 min) at the end ' + ' '.join(f'{x:.2f}' for x in os.getloadavg()),
            f'complete: {str(complete).lower()}']
    text = '\n'.join(head + body + tail) + '\n'
    print(text, end='')
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
