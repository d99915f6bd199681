"""Fault-matrix report (issue 6): one row per case with the measured figures.

    .venv/bin/python benchmarks/fault_matrix.py [--quick] [--lockstep-cycles N] [--cycles N] [--json FILE]

Deterministic cases run in process (the lockstep graph reproduces them sample for sample; see
tests/faults/test_faults_graph.py); the endurance rows run 200 cycles in process with seeded sensor noise
and N cycles as a lockstep graph (`clamp launch cycle`, one process per node), reporting drift of clamp
force, lock position and cycle time and the RSS at start and end.
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from clamp_harness.loop import InProcessGraph, Recording, run_in_process
from clamp_harness.scenarios import RunOptions, node_values
from clamp_harness.summary import run_summary, run_trace
from clamp_io.rack import is_lost_marker
from clamp_io.topics import RACK_COUNTER_FIELDS
from clamp_plant.build import die_kiss_position


def rss_mb() -> float:
    with open('/proc/self/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run(scenario='closing', actuator='thesis', max_duration_s=15.0, **overrides):
    r = run_in_process(scenario, RunOptions(actuator=actuator, max_duration_s=max_duration_s, overrides=overrides))
    return r, run_summary(r), run_trace(r)


def events(r, event=None):
    return [p for _, p in r.recording.rows.get('/supervisor/events', []) if event is None or p['event'] == event]


def counters(r):
    return dict(zip(RACK_COUNTER_FIELDS, r.recording.rows['/io/counters'][-1][1]))


def case_loss(frac, seed):
    r, s, _ = run('cycle', max_duration_s=12.0, io_rack=dict(fault_command_loss_fraction=frac,
                                                             fault_measurement_loss_fraction=frac, fault_seed=seed))
    c = counters(r)
    markers = sum(1 for _, p in r.recording.rows['/io/measurement'] if is_lost_marker(p))
    trips = [(e['source'], e['tick']) for e in events(r, 'watchdog_trip')]
    return {'completed': r.failure is None, 'violations': len(s['limit_violations']), 'watchdog_trips': trips,
            'cmd_dropped': int(c['commands_dropped_injected']), 'cmd_lost_counted': int(c['commands_lost']),
            'meas_dropped': int(c['measurements_dropped_injected']), 'lost_markers': markers,
            'controller_lost_events': len(events(r, 'measurement_lost'))}


def case_bad_command(value):
    r, s, tr = run('closing', controller=dict(fault_bad_command_tick=700, fault_bad_command_value=value))
    valve = np.array([p[2] for _, p in r.recording.rows['/io/valve']])
    c = counters(r)
    return {'rejected_nonfinite': int(c['commands_rejected_nonfinite']), 'rejected_range': int(c['commands_rejected_range']),
            'valve_700_701_v': [float(valve[700]), float(valve[701])], 'plant_finite': bool(np.isfinite(tr.q_m).all()),
            'violations': len(s['limit_violations'])}


def case_frozen(ticks=50, actuator='thesis'):
    r, s, tr = run('closing', actuator=actuator, max_duration_s=3.0,
                   io_rack=dict(fault_position_freeze_start_tick=700, fault_position_freeze_ticks=ticks))
    e = events(r, 'sensor_fault')
    k = int(e[0]['tick']) if e else -1
    return {'freeze_ticks': f'700..{699 + ticks}', 'detected_tick': k, 'latency_ms': k - 700,
            'true_q_at_detection_m': round(float(tr.q_m[k]), 4), 'speed_at_detection_mps': round(float(tr.v_mps[k]), 3),
            'stop_q_m': round(float(tr.q_m[-1]), 4), 'min_q_m': round(float(tr.q_m.min()), 4),
            'mold_protection_starts_m': 0.41, 'q_range_last_0_3_s_mm': round(float(np.ptp(tr.q_m[-300:])) * 1e3, 2),
            'violations': len(s['limit_violations'])}


def case_obstacle():
    r, s, tr = run('closing', max_duration_s=3.0, plant=dict(obstacle_stiffness_n_per_m=50e6, obstacle_gap_m=0.02))
    zone = (tr.phase == 'closing') & (tr.q_m <= 0.41)
    return {'obstacle_events': [e['tick'] for e in events(r, 'obstacle')],
            'peak_cylinder_force_kn': round(float(tr.cylinder_force_n[zone].max()) / 1e3, 1), 'limit_kn': 88.0,
            'final_speed_mps': round(float(abs(tr.v_mps[-1])), 4)}


def case_valve_stuck(actuator, stuck_v=0.0):
    r, s, tr = run('closing', actuator=actuator, max_duration_s=4.0,
                   io_rack=dict(fault_valve_stuck_start_tick=700, fault_valve_stuck_v=stuck_v))
    valve = np.array([p[2] for _, p in r.recording.rows['/io/valve']])
    return {'stuck_from_tick': 700, 'stuck_v': stuck_v, 'rack_events': [e['event'] for e in events(r, 'valve_stuck')],
            'valve_after_700_v': sorted(set(float(v) for v in valve[700:])),
            'controller_events': sorted({e['event'] for e in events(r) if e['source'] == 'controller'}),
            'speed_at_700_mps': round(float(tr.v_mps[700]), 3), 'stop_q_m': round(float(tr.q_m[-1]), 4),
            'violations': [v['kind'] for v in s['limit_violations']], 'plant_failure': r.failure}


def dead_controller(kill_tick, actuator):
    opts = RunOptions(actuator=actuator)
    values = node_values('closing', opts, die_kiss_position(node_values('closing', opts)['plant']))
    g = InProcessGraph(values)
    rec = Recording()
    while g.k < kill_tick + 3000:
        if g.k >= kill_tick:
            g.commands.clear()
        g.tick(rec)
    trips = [p['tick'] for _, p in rec.rows['/supervisor/events'] if p['event'] == 'watchdog_trip']
    q = np.array([p[0][0] for _, p in rec.rows['/plant/state']])
    v = np.array([p[1][0] for _, p in rec.rows['/plant/state']])
    return {'actuator': actuator, 'kill_tick': kill_tick, 'trip_tick': trips[0] if trips else None,
            'speed_at_kill_mps': round(float(abs(v[kill_tick])), 3), 'q_at_kill_m': round(float(q[kill_tick]), 4),
            'stopping_distance_m': round(float(q[kill_tick] - q[-1]), 4)}


def endurance_in_process(cycles):
    """`cycles` consecutive cycles of one machine in process (plant, rack, controller carry their state from
    cycle to cycle; the reference starts the next cycle when one is done), seeded sensor noise 0.2 mm."""
    from clamp_harness.loop import InProcessGraph, Recording, RunResult
    from clamp_harness.scenarios import RunOptions, node_values
    from clamp_harness.summary import run_summary
    from clamp_plant.build import die_kiss_position
    opts = RunOptions(overrides={'io_rack': {'position_noise_m': 2e-4, 'fault_seed': 1}})
    values = node_values('cycle', opts, die_kiss_position(node_values('cycle', opts)['plant']))
    graph = InProcessGraph(values)
    from clamp_io import topics
    done_i = topics.REFERENCE_FIELDS.index('done')
    rows, rss0 = [], None
    for i in range(cycles):
        rec = Recording()
        start = graph.k
        while graph.k - start < 15000:
            _, setpoints, _ = graph.tick(rec)
            if any(sp[done_i] > 0.5 for sp in setpoints):
                break
        s = run_summary(RunResult('cycle', values, rec, graph.k - start))
        rows.append((s['duration_s'], s['lock_position_m'], s['clamp_force_settled_n'], len(s['limit_violations']),
                     s.get('failure')))
        graph.reference.generator.reset()
        if i == 0:
            rss0 = rss_mb()                       # after the first cycle: tables and caches are built
        if (i + 1) % 10 == 0:
            print(f'in-process cycle {i + 1}/{cycles}: {s["duration_s"]:.4f} s, lock {s["lock_position_m"] * 1e3:.3f} mm, '
                  f'RSS {rss_mb():.1f} MB', file=sys.stderr, flush=True)
    return _drift(rows, rss0, rss_mb())


def endurance_lockstep(cycles):
    rows = []
    rss0 = rss1 = None
    with tempfile.TemporaryDirectory() as tmp:
        params = Path(tmp) / 'noise.yaml'
        for i in range(cycles):
            params.write_text(f'io_rack:\n  ros__parameters:\n    position_noise_m: 0.0002\n    fault_seed: {i}\n')
            p = subprocess.run([sys.executable, '-m', 'clamp_harness.cli', 'launch', 'cycle', '--mode', 'lockstep',
                                '--params', str(params), '--bag', f'{tmp}/c{i}', '--json'], capture_output=True, text=True)
            s = json.loads(p.stdout) if p.stdout else {}
            rows.append((s.get('duration_s', float('nan')), s.get('lock_position_m', float('nan')),
                         s.get('clamp_force_settled_n', float('nan')), len(s.get('limit_violations', [])),
                         None if p.returncode == 0 else p.stderr.strip()[-200:]))
            rss = sum((s.get('timing', {}).get('rss_mb') or {}).values() or [float('nan')])   # all four nodes
            rss0 = rss if rss0 is None else rss0
            rss1 = rss
            print(f'lockstep cycle {i + 1}/{cycles}: {s.get("duration_s")} s, nodes {rss:.1f} MB', file=sys.stderr,
                  flush=True)
    return _drift(rows, rss0, rss1)


def _drift(rows, rss0, rss1):
    d = np.array([r[0] for r in rows]); q = np.array([r[1] for r in rows]); f = np.array([r[2] for r in rows])
    n = len(rows)
    half = max(1, n // 2)

    def trend(x):
        return float(np.polyfit(np.arange(n), x, 1)[0] * n) if n > 2 else 0.0   # total drift over the run
    return {'cycles': n, 'failures': sum(1 for r in rows if r[4]), 'violations': int(sum(r[3] for r in rows)),
            'cycle_time_s': [round(float(d.mean()), 4), round(float(d.std()), 5)],
            'cycle_time_drift_s': round(trend(d), 5),
            'lock_position_mm': [round(float(q.mean()) * 1e3, 4), round(float(q.std()) * 1e3, 4)],
            'lock_position_drift_mm': round(trend(q) * 1e3, 4),
            'clamp_force_kn': [round(float(f.mean()) / 1e3, 1), round(float(f.std()) / 1e3, 2)],
            'clamp_force_drift_kn': round(trend(f) / 1e3, 2),
            'first_vs_second_half_cycle_time_s': round(float(d[half:].mean() - d[:half].mean()), 5),
            'rss_start_mb': None if rss0 is None else round(rss0, 1), 'rss_end_mb': None if rss1 is None else round(rss1, 1)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='10 in-process cycles, 2 lockstep cycles')
    ap.add_argument('--cycles', type=int, default=200)
    ap.add_argument('--lockstep-cycles', type=int, default=20)
    ap.add_argument('--json', type=Path)
    ap.add_argument('--md', type=Path, help='write the report as a Markdown table')
    ap.add_argument('--no-graph', action='store_true', help='skip the rows that start the node graph / clamp CLI')
    a = ap.parse_args(argv)
    if a.quick:
        a.cycles, a.lockstep_cycles = 10, 2
    t0 = time.time()
    report = {
        '5 % telegram loss both ways (seed 1)': case_loss(0.05, 1),
        '5 % telegram loss both ways (seed 7)': case_loss(0.05, 7),
        '20 % telegram loss (seed 1)': case_loss(0.2, 1),
        '20 % telegram loss (seed 2)': case_loss(0.2, 2),
        'NaN in valve command': case_bad_command('not_a_number'),
        'inf in valve command': case_bad_command('infinity'),
        'out-of-range valve command': case_bad_command('out_of_range'),
        'position sensor frozen 50 ms at 1.25 m/s, thesis actuator': case_frozen(50, 'thesis'),
        'position sensor frozen 200 ms at 1.25 m/s, thesis actuator': case_frozen(200, 'thesis'),
        'position sensor frozen 50 ms at 1.25 m/s, hydraulic actuator': case_frozen(50, 'hydraulic'),
        'obstacle in the mold': case_obstacle(),
        'valve stuck at 0 V from 0.7 s, thesis actuator': case_valve_stuck('thesis'),
        'valve stuck at 0 V from 0.7 s, hydraulic actuator': case_valve_stuck('hydraulic'),
        'controller dead at 0.5 s, thesis actuator': dead_controller(500, 'thesis'),
        'controller dead at 0.5 s, hydraulic actuator': dead_controller(500, 'hydraulic'),
        'controller dead at 1.0 s, thesis actuator': dead_controller(1000, 'thesis'),
        'controller dead at 1.0 s, hydraulic actuator': dead_controller(1000, 'hydraulic'),
        f'{a.cycles} cycles in process, seeded sensor noise 0.2 mm': endurance_in_process(a.cycles),
    }
    if a.lockstep_cycles:
        report[f'{a.lockstep_cycles} cycles lockstep graph, seeded sensor noise'] = endurance_lockstep(a.lockstep_cycles)
    if not a.no_graph:
        from fault_matrix_graph import graph_rows
        report.update(graph_rows())
    report['wall_s'] = round(time.time() - t0, 1)
    lines = [f'| {case} | {json.dumps(figures)} |' for case, figures in report.items()]
    for line in lines:
        print(line)
    if a.md:
        a.md.write_text('# Fault matrix (issue 6)\n\nWritten by `.venv/bin/python benchmarks/fault_matrix.py --md '
                        f'{a.md}` on {time.strftime("%Y-%m-%d")}; one row per case, the figures as measured.\n\n'
                        '| case | figures |\n|---|---|\n' + '\n'.join(lines) + '\n')
    if a.json:
        a.json.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
