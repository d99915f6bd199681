#!/usr/bin/env python3
"""Benchmark (issue 18, must-show 2): where the time of a late real-time tick goes, node by node.

One `clamp launch SCENARIO --mode realtime` run with the nodes' tick trace on (CLAMP_TICK_TRACE, clamp_io.ticktrace):
every node marks its part of each tick with the wall time and its thread's run-queue delay (Linux schedstat).
From the marks, per rack tick k (t_k = epoch + k T):

* the rack's wake-up lateness after t_k, split into run-queue delay (its CPU ran another thread / process, or the
  host had it) and blocked time (the GIL, the node's lock behind a callback; what the lateness has beyond the
  run-queue delay and the 50 us phase);
* the chain of the tick: rack publishes M_k, V_k -> plant gets V_k, answers Y_{k+1} -> rack gets Y_{k+1};
  rack -> reference gets M_k, answers R_{k+1}; rack -> controller gets M_k, answers U_{k+1} -> rack gets U_{k+1}
  (applied at tick k+2; U_{k-1} at tick k: the issue's end-to-end rule);
* each hop's delivery (publish to the receiver's callback), with the receiver's run-queue delay in it.

A tick is late when the rack woke more than 0.5 ms after t_k, skipped it, or U_{k-1} was not in when it ran tick k;
"plant behind" when Y_k was not in at tick k. Prints a Markdown report (and writes it with --out).

    .venv/bin/python benchmarks/late_tick_trace.py [--design processes|composed] [--scenario closing] [--out F.md]

The trace's own cost (a clock read and a /proc read per mark, ~3 us, ~12 marks a tick) is in the figures.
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
from realtime_runs import CLAMP, host_stalls  # noqa: E402

from clamp_io.ticktrace import CODE, TRACE_ENV, load  # noqa: E402

PERIOD_NS = 1_000_000
PHASE_NS = 50_000
LATE_NS = 500_000


def marks(traces: dict, node: str, event: str) -> dict[int, tuple[int, int]]:
    """tick -> (wall ns, run-queue delay ns) of the first mark of `event` by `node` for that tick."""
    rows = traces.get(node)
    if rows is None or not len(rows):
        return {}
    sel = rows[rows[:, 0] == CODE[event]]
    out: dict[int, tuple[int, int]] = {}
    for code, tick, t_ns, rq in sel:
        out.setdefault(int(tick), (int(t_ns), int(rq)))
    return out


def previous_rq(traces: dict, node: str, t_ns: int) -> int | None:
    """The node's main-thread run-queue delay at its last mark before t_ns (rack: its callbacks' thread)."""
    rows = traces.get(node)
    if rows is None or not len(rows):
        return None
    cb = [CODE[e] for e in ('plant_valve_rx', 'plant_analog_tx', 'reference_meas_rx', 'reference_tx',
                            'controller_meas_rx', 'controller_ref_rx', 'controller_tx', 'rack_analog_rx',
                            'rack_command_rx')]
    sel = rows[np.isin(rows[:, 0], cb) & (rows[:, 2] < t_ns)]
    return int(sel[-1, 3]) if len(sel) else None


def analyse(traces: dict, until_tick: int | None = None) -> dict:
    """Per-tick rows of the rack's ticks up to `until_tick` (the first watchdog trip: after it the loop is in its
    safe state and its timing says nothing about the deadlines)."""
    epoch = marks(traces, 'io_rack', 'epoch').get(0, (0, 0))[0]
    wake = marks(traces, 'io_rack', 'rack_wake')
    if until_tick is not None:
        wake = {k: v for k, v in wake.items() if k <= until_tick}
    locked = marks(traces, 'io_rack', 'rack_locked')
    pub = marks(traces, 'io_rack', 'rack_published')
    hops = {name: marks(traces, node, ev) for name, node, ev in (
        ('plant_valve_rx', 'plant', 'plant_valve_rx'), ('plant_analog_tx', 'plant', 'plant_analog_tx'),
        ('rack_analog_rx', 'io_rack', 'rack_analog_rx'), ('reference_meas_rx', 'reference', 'reference_meas_rx'),
        ('reference_tx', 'reference', 'reference_tx'), ('controller_meas_rx', 'controller', 'controller_meas_rx'),
        ('controller_ref_rx', 'controller', 'controller_ref_rx'), ('controller_tx', 'controller', 'controller_tx'),
        ('rack_command_rx', 'io_rack', 'rack_command_rx'))}
    ticks = sorted(wake)
    rows = []
    prev_pub_rq = None
    for k in ticks:
        t_k = epoch + k * PERIOD_NS
        w_ns, w_rq = wake[k]
        l_ns, l_rq = locked.get(k, (w_ns, w_rq))
        p_ns = pub.get(k, (l_ns, l_rq))[0]
        row = {'k': k, 'wake_late_ns': w_ns - t_k, 'lock_wait_ns': l_ns - w_ns,
               'wake_rq_ns': (w_rq - prev_pub_rq) if prev_pub_rq is not None else 0,
               'lock_rq_ns': l_rq - w_rq, 'publish_ns': p_ns - l_ns, 'locked_ns': l_ns, 'published_ns': p_ns}
        prev_pub_rq = pub.get(k, (0, l_rq))[1]
        cmd = hops['rack_command_rx'].get(k - 1)
        row['command_in'] = cmd is not None and cmd[0] <= l_ns
        ana = hops['rack_analog_rx'].get(k)
        row['analog_in'] = ana is not None and ana[0] <= l_ns
        rows.append(row)
    skipped = [k for a, b in zip(ticks, ticks[1:]) for k in range(a + 1, b)]
    return {'epoch': epoch, 'rows': rows, 'by_tick': {r['k']: r for r in rows}, 'hops': hops, 'skipped': skipped,
            'pub': pub, 'traces': traces}


def chain(a: dict, k: int) -> list[tuple[str, str, float | None, float | None]]:
    """The chain of tick k: (step, node, time after t_k [ms], run-queue delay since the node's last mark [ms])."""
    t_k = a['epoch'] + k * PERIOD_NS
    h, r = a['hops'], a['by_tick'].get(k)
    out = []

    def add(step, node, mark, tick):
        m = mark.get(tick)
        if m is None:
            out.append((step, node, None, None))
            return
        rq0 = previous_rq(a['traces'], node, m[0])
        out.append((step, node, (m[0] - t_k) / 1e6, (m[1] - rq0) / 1e6 if rq0 is not None else None))
    if r is not None:
        out.append(('rack wakes (tick k)', 'io_rack', r['wake_late_ns'] / 1e6, r['wake_rq_ns'] / 1e6))
        out.append(('rack has its lock', 'io_rack', (r['locked_ns'] - t_k) / 1e6, r['lock_rq_ns'] / 1e6))
        out.append(('rack published M_k, V_k', 'io_rack', (r['published_ns'] - t_k) / 1e6, None))
    add('plant got V_k', 'plant', h['plant_valve_rx'], k)
    add('plant published Y_k+1', 'plant', h['plant_analog_tx'], k + 1)
    add('rack got Y_k+1', 'io_rack', h['rack_analog_rx'], k + 1)
    add('reference got M_k', 'reference', h['reference_meas_rx'], k)
    add('reference published R_k+1', 'reference', h['reference_tx'], k + 1)
    add('controller got M_k', 'controller', h['controller_meas_rx'], k)
    add('controller got R_k (made from M_k-1; U_k+1 uses it)', 'controller', h['controller_ref_rx'], k)
    add('controller published U_k+1', 'controller', h['controller_tx'], k + 1)
    add('rack got U_k+1 (due at tick k+2)', 'io_rack', h['rack_command_rx'], k + 1)
    nxt = a['by_tick'].get(k + 2)
    if nxt is not None:
        out.append(('rack runs tick k+2', 'io_rack', (nxt['locked_ns'] - t_k) / 1e6, None))
    return out


def causes(a: dict) -> dict:
    """Late ticks by cause (a tick may have several)."""
    rows = a['rows']
    late_wake = [r for r in rows if r['wake_late_ns'] > LATE_NS]
    wake_rq = [r for r in late_wake if r['wake_rq_ns'] >= 0.5 * (r['wake_late_ns'] - PHASE_NS)]
    cmd_late = [r for r in rows if r['k'] >= 2 and not r['command_in']]
    ana_late = [r for r in rows if r['k'] >= 2 and not r['analog_in']]
    late = {r['k'] for r in late_wake} | {r['k'] for r in cmd_late} | set(a['skipped'])
    h = a['hops']

    def delays(src, dst, offset=0):
        d = [(h[dst][k + offset][0] - src[k][0]) / 1e6 for k in src if k + offset in h[dst]]
        return np.asarray(d)

    def receiver_rq(src, dst, node, offset=0):
        """The receiver's run-queue delay [ms] between the sender's publish and its callback (its CPU was busy)."""
        times, rqs = _callback_marks(a['traces'], node)
        out = []
        for k in src:
            if k + offset not in h[dst]:
                continue
            i = np.searchsorted(times, src[k][0]) - 1
            if i >= 0:
                out.append((h[dst][k + offset][1] - rqs[i]) / 1e6)
        return np.asarray(out)
    pub = a['pub']
    hop_stats = {
        'rack publish -> plant got V_k': delays(pub, 'plant_valve_rx'),
        'plant got V_k -> published Y_k+1': _pair(h['plant_valve_rx'], h['plant_analog_tx'], 1),
        'plant published Y_k+1 -> rack got it': _pair(h['plant_analog_tx'], h['rack_analog_rx'], 0),
        'rack publish -> reference got M_k': delays(pub, 'reference_meas_rx'),
        'rack publish -> controller got M_k': delays(pub, 'controller_meas_rx'),
        'controller got M_k -> published U_k+1': _pair(h['controller_meas_rx'], h['controller_tx'], 1),
        'controller published U -> rack got it': _pair(h['controller_tx'], h['rack_command_rx'], 0),
    }
    receiver = {
        'plant (V_k)': receiver_rq(pub, 'plant_valve_rx', 'plant'),
        'rack (Y_k+1)': receiver_rq(h['plant_analog_tx'], 'rack_analog_rx', 'io_rack'),
        'reference (M_k)': receiver_rq(pub, 'reference_meas_rx', 'reference'),
        'controller (M_k)': receiver_rq(pub, 'controller_meas_rx', 'controller'),
        'rack (U_k+1)': receiver_rq(h['controller_tx'], 'rack_command_rx', 'io_rack'),
    }
    return {'receiver_rq': receiver, 'ticks': len(rows) + len(a['skipped']), 'late': sorted(late), 'late_wake': late_wake,
            'late_wake_runqueue': wake_rq, 'command_late': cmd_late, 'analog_late': ana_late,
            'skipped': a['skipped'], 'hops': hop_stats}


_CALLBACK_EVENTS = ('plant_valve_rx', 'plant_analog_tx', 'reference_meas_rx', 'reference_tx', 'controller_meas_rx',
                    'controller_ref_rx', 'controller_tx', 'rack_analog_rx', 'rack_command_rx')


def _callback_marks(traces: dict, node: str) -> tuple[np.ndarray, np.ndarray]:
    """(times, run-queue delays) of a node's callback-thread marks, in time order."""
    rows = traces.get(node)
    if rows is None or not len(rows):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    sel = rows[np.isin(rows[:, 0], [CODE[e] for e in _CALLBACK_EVENTS])]
    sel = sel[np.argsort(sel[:, 2], kind='stable')]
    return sel[:, 2], sel[:, 3]


def _pair(src: dict, dst: dict, offset: int) -> np.ndarray:
    return np.asarray([(dst[k + offset][0] - src[k][0]) / 1e6 for k in src if k + offset in dst])


def _q(x: np.ndarray) -> str:
    if not x.size:
        return 'no samples'
    return (f'median {np.median(x):.3f}, p99 {np.percentile(x, 99):.3f}, max {x.max():.2f} ms '
            f'(> 0.5 ms: {np.mean(x > 0.5) * 100:.1f} %)')


def report(a: dict, c: dict, meta: dict) -> str:
    lines = [f'# Late-tick trace, {meta["design"]} design ({meta["when"]})', '',
             'Generated by `' + meta['command'] + '`; complete.', '',
             f'Run: `{meta["launch"]}`', f'Outcome line: `{meta["outcome"]}`', '',
             f'Host probe (spinning thread on the loop CPU, 5 s) before: {meta["probe_before"]}', '',
             f'Host probe after: {meta["probe_after"]}', '', '## Late ticks by cause', '']
    n = max(c['ticks'], 1)
    wl = c['late_wake']
    rq = c['late_wake_runqueue']
    lines += [f'- rack ticks traced: {c["ticks"]}; late (woke > 0.5 ms after t_k, skipped, or U_(k-1) not in at '
              f'tick k): {len(c["late"])} ({len(c["late"]) / n * 100:.1f} %)',
              f'- rack woke > 0.5 ms late: {len(wl)}; of them mostly run-queue delay (its CPU given to another thread '
              f'or process, or taken by the host): {len(rq)}; mostly blocked (GIL / lock behind a callback): '
              f'{len(wl) - len(rq)}',
              f'- ticks skipped by the rack: {len(c["skipped"])}',
              f'- U_(k-1) not in when the rack ran tick k: {len(c["command_late"])}',
              f'- Y_k not in when the rack ran tick k (plant behind; the rack measures the older sample, and after '
              f'analog_max_age_periods such periods sends a lost marker, which the controller watchdog counts): '
              f'{len(c["analog_late"])}', '']
    wake = np.asarray([r['wake_late_ns'] for r in a['rows']]) / 1e6
    lock = np.asarray([r['lock_wait_ns'] for r in a['rows']]) / 1e6
    wrq = np.asarray([r['wake_rq_ns'] for r in a['rows']]) / 1e6
    lines += ['## Where the time goes (all ticks)', '', '| step | ms |', '|---|---|',
              f'| rack wake-up after t_k (50 us phase included) | {_q(wake)} |',
              f'| of it: run-queue delay of the clock thread | {_q(wrq)} |',
              f'| rack waits for its lock (a callback holds it) | {_q(lock)} |']
    for name, x in c['hops'].items():
        lines.append(f'| {name} | {_q(x)} |')
    for name, x in c['receiver_rq'].items():
        lines.append(f'| of a delivery to the {name}: the receiver\'s run-queue delay (its CPU busy with another '
                     f'process / thread) | {_q(x)} |')
    lines.append('')
    pick = _pick(a, c)
    for title, k in pick:
        lines += [f'## One late tick: {title} (tick {k})', '',
                  '| step | node | after t_k [ms] | run-queue delay of the node since its last mark [ms] |',
                  '|---|---|---|---|']
        for step, node, t, rqd in chain(a, k):
            lines.append(f'| {step} | {node} | {"-" if t is None else f"{t:.3f}"} | '
                         f'{"-" if rqd is None else f"{rqd:.3f}"} |')
        lines.append('')
    lines += meta.get('notes', [])
    return '\n'.join(lines) + '\n'


def _pick(a: dict, c: dict) -> list[tuple[str, int]]:
    out = []
    steady = [r for r in c['command_late'] if r['k'] > 100] or c['command_late']
    if steady:
        r = steady[len(steady) // 2]
        out.append(('U_(k-1) not in at tick k (shown: the tick k-2 whose U_(k-1) it was)', r['k'] - 2))
    if c['late_wake']:
        r = max(c['late_wake'], key=lambda r: r['wake_late_ns'])
        out.append(('the latest rack wake-up', r['k']))
    steady = [r for r in c['analog_late'] if r['k'] > 100] or c['analog_late']
    if steady:
        r = steady[len(steady) // 2]
        out.append(('plant behind: Y_k not in at tick k (shown: tick k-1, whose V gave Y_k)', r['k'] - 1))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--design', choices=('processes', 'composed'), default='processes')
    ap.add_argument('--scenario', default='closing')
    ap.add_argument('--out', type=Path)
    ap.add_argument('--probe-s', type=float, default=5.0)
    ap.add_argument('--keep', type=Path, help='copy the nodes\' raw traces (.npy) into this folder')
    a = ap.parse_args()
    from clamp_harness.launcher import LOOP_CPU
    probe_before = host_stalls(a.probe_s, LOOP_CPU) if a.probe_s > 0 else {}
    with tempfile.TemporaryDirectory() as tmp:
        trace_dir = Path(tmp) / 'trace'
        launch = ['launch', a.scenario, '--mode', 'realtime', '--design', a.design, '--bag', str(Path(tmp) / 'bag'),
                  '--json']
        env = {**os.environ, TRACE_ENV: str(trace_dir)}
        print('late_tick_trace: running ' + ' '.join(['clamp', *launch]), file=sys.stderr, flush=True)
        proc = subprocess.run([*CLAMP, *launch], capture_output=True, text=True, timeout=120, env=env)
        until = None
        try:
            out = json.loads(proc.stdout)
            outcome = out.get('outcome', '?')
            trips = [f['tick'] for f in out.get('faults', []) if str(f.get('event', '')).endswith('watchdog_trip')]
            until = min(trips) if trips else None
        except json.JSONDecodeError:
            outcome = f'exit {proc.returncode}, no JSON: {proc.stderr.strip().splitlines()[-1:]}'
        time.sleep(0.5)
        traces = load(trace_dir)
        if a.keep:
            import shutil
            shutil.copytree(trace_dir, a.keep, dirs_exist_ok=True)
        tmp = str(Path(tmp) / 'bag')
    probe_after = host_stalls(a.probe_s, LOOP_CPU) if a.probe_s > 0 else {}
    if 'io_rack' not in traces:
        raise SystemExit(f'late_tick_trace: no rack trace (nodes traced: {sorted(traces)}); outcome: {outcome}')
    an = analyse(traces, until)
    c = causes(an)
    meta = {'design': a.design, 'when': time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()),
            'command': 'benchmarks/late_tick_trace.py ' + ' '.join(sys.argv[1:]),
            'launch': 'clamp ' + ' '.join(x for x in launch if not x.startswith(tmp)), 'outcome': outcome,
            'probe_before': json.dumps(probe_before), 'probe_after': json.dumps(probe_after),
            'notes': ([f'Ticks after the first watchdog trip (tick {until}) are left out: the loop is in its safe '
                       'state then.', ''] if until is not None else [])}
    text = report(an, c, meta)
    print(text)
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        tmp_out = a.out.with_name(a.out.name + '.part')
        tmp_out.write_text(text)
        tmp_out.replace(a.out)


if __name__ == '__main__':
    main()
