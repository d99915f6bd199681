#!/usr/bin/env python3
"""Benchmark (issue 18, must-show 3): the four nodes started as separate processes the way `ros2 run` starts them,
on wall clock, complete a closing -- N tries, one line per try and the count.

    nice .venv/bin/python benchmarks/ros2_run_realtime.py [--tries 5] [--route install|venv] [--out FILE]

Each try: the executables of a colcon install (install/<pkg>/lib/<pkg>/<exe>, the sourced environment of
tests/packaging/test_ros2_run.py; --route venv: the venv's console scripts), one after the other in a rotating
start order, each with `--ros-args --params-file config/closing.yaml -p on_done:=exit`: wall clock (no use_sim_time),
no start time (the rack starts the epoch once the graph has formed), no launcher (no priorities or CPUs given from
outside: each node takes what the host allows itself and logs it). A monitor node in this process (normal priority)
listens to the low-rate topics only -- /supervisor/events, /diagnostics/timing, /graph/done -- and to /plant/state
(raw bytes, decoded after the try) for the closing's speed limits. A try is clean when all four nodes exit 0 by
themselves after the scenario (on_done exit), the reference reported done, no watchdog tripped (events and the
nodes' logs), no traceback, and the closing kept the mold-protection and die-kiss speed limits.

Printed per try: clean, exit codes, trips, late ticks (the rack's timing rows: woke > 0.5 ms after t_k, skipped, or
U_{k-1} not in), the rack's tick rate (ticks / wall time between its first and last row), each node's real-time
set-up (its own log line), the speeds. The file (--out) gets the same lines, the load average before and after and
the host probe (benchmarks/realtime_runs.host_stalls), `# complete` at the end.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests' / 'packaging'))
sys.path.insert(0, str(ROOT / 'benchmarks'))

from realtime_runs import host_stalls  # noqa: E402
from clamp_io.ticktrace import TRACE_ENV, load  # noqa: E402
from test_ros2_run import NODES, sourced_environment  # noqa: E402

from clamp_harness.launcher import graph_environment, reserved_domain_id  # noqa: E402

PARAMS = ROOT / 'config' / 'closing.yaml'
TRY_TIMEOUT_S = 60.0
LATE_S = 0.5e-3
MONITOR_PRIORITY = 10


def _limits():
    """The closing's speed limits: the defaults of clamp_harness.summary.run_summary (one place)."""
    import inspect

    from clamp_harness.summary import run_summary
    p = inspect.signature(run_summary).parameters
    return {k: p[k].default for k in ('x_mp_m', 'v_mp_limit_mps', 'x_dk_m', 'v_dk_limit_mps')}


class Monitor:
    """An rclpy node in its own context and thread: events, timing rows, done reports, raw /plant/state."""

    def __init__(self, domain_id: int, env: dict):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock  # noqa: F401  (rclpy message support loaded before the thread)
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from clamp_harness.fields import event_payload
        from clamp_io import cdr, topics
        from clamp_io.endpoints import message_class
        for key in ('RMW_IMPLEMENTATION', 'FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_AUTOMATIC_DISCOVERY_RANGE'):
            if key in env:
                os.environ[key] = env[key]
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('rt_monitor', context=self.context)
        self.events, self.timing, self.done, self.states = [], [], [], []
        q = topics.qos_profile
        done_qos = q(topics.GRAPH_DONE.qos)
        done_qos.depth = len(topics.LOOP_NODES)
        events, timing = topics.SUPERVISOR_EVENTS, topics.DIAGNOSTICS_TIMING
        self.node.create_subscription(message_class(events.msg_type), events.name,
                                      lambda m: self.events.append(event_payload(m)), q('events'))
        timing_row = cdr.row_codec(timing).decode     # the row as the nodes send it
        self.node.create_subscription(message_class(timing.msg_type), timing.name,
                                      lambda b: self.timing.append(timing_row(b)), q('loop'), raw=True)
        self.node.create_subscription(String, topics.GRAPH_DONE.name,
                                      lambda m: self.done.append(json.loads(m.data)), done_qos)
        self.node.create_subscription(JointState, topics.PLANT_STATE.name, self.states.append, q('loop'),
                                      raw=True)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()
        # the monitor below the nodes (SCHED_FIFO MONITOR_PRIORITY) on the reference's CPU, so that it keeps up with
        # /plant/state on a loaded host without taking the loop CPU; restored in close()
        self._saved = os.sched_getaffinity(0)
        for tid in _threads():
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(MONITOR_PRIORITY))
                os.sched_setaffinity(tid, {(os.cpu_count() or 1) - 1})
            except OSError:
                pass

    def _spin(self):
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        self._stop.set()
        self.thread.join(2.0)
        self.node.destroy_node()
        self.context.try_shutdown()
        for tid in _threads():
            try:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                os.sched_setaffinity(tid, self._saved)
            except OSError:
                pass


def _cpu_s(pid: int) -> float | None:
    """User + system CPU time of a process [s] (/proc; None once it is gone)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _threads() -> list[int]:
    return [int(t) for t in os.listdir('/proc/self/task')]


def _closing_speeds(states: list) -> dict:
    """Max closing speed in the mold-protection and die-kiss zones before die-kiss contact (run_summary's rule)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    lim = _limits()
    rows = []
    for raw in states:
        m = deserialize_message(raw, JointState)
        rows.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.position[0], m.velocity[0],
                     m.effort[1]))
    if not rows:
        return {'samples': 0}
    a = np.array(sorted(rows))
    t, q, v, f_clamp = a.T
    contact = np.nonzero(f_clamp > 0.0)[0]
    end = int(contact[0]) if contact.size else len(t)
    stroke = np.zeros(len(t), bool)
    stroke[:end] = True
    stroke &= v < 0.0
    in_mp = stroke & (q <= lim['x_mp_m']) & (q >= lim['x_dk_m'])
    in_dk = stroke & (q < lim['x_dk_m'])
    v_mp = float(np.abs(v[in_mp]).max()) if in_mp.any() else float('nan')
    v_dk = float(np.abs(v[in_dk]).max()) if in_dk.any() else float('nan')
    return {'samples': len(t), 'contact': bool(contact.size), 'speed_at_mold_protection_mps': round(v_mp, 4),
            'speed_at_die_kiss_mps': round(v_dk, 4),
            'violations': [k for k, vv, lim_v in (('mold_protection', v_mp, lim['v_mp_limit_mps']),
                                                  ('die_kiss', v_dk, lim['v_dk_limit_mps'])) if vv > lim_v]}


def _rack_timing(rows: list) -> dict:
    from clamp_io import topics
    i = topics.TIMING_FIELDS.index
    n_fixed = len(topics.TIMING_FIELDS)
    rack = [r for r in rows if int(r[i('node_code')]) == topics.NODE_NAMES.index('io_rack')]
    if not rack:
        return {'rack_rows': 0}
    lateness = np.array([x for r in rack for x in r[n_fixed:]])
    done = int(sum(r[i('window_ticks')] for r in rack))
    missed = int(sum(r[i('window_missed')] for r in rack))
    cmd_late = int(sum(r[i('window_command_late')] for r in rack))
    late = int(np.sum(lateness > LATE_S)) + missed + cmd_late
    stamps = [r[i('wall_stamp_s')] for r in rack]
    ticks = [r[i('tick')] for r in rack]
    rate = (ticks[-1] - ticks[0]) / (stamps[-1] - stamps[0]) if len(rack) > 1 and stamps[-1] > stamps[0] else None
    return {'ticks': done + missed, 'late_ticks': late, 'late_pct': round(100.0 * late / max(1, done + missed), 3),
            'missed': missed, 'command_late': cmd_late,
            'p99_lateness_ms': round(float(np.percentile(lateness, 99)) * 1e3, 3) if lateness.size else None,
            'rack_rate_hz': round(rate, 1) if rate else None}


def one_try(route: str, install: Path | None, order, tmp: Path, trace: bool = False, cpus=None) -> dict:
    with reserved_domain_id() as domain_id:
        if route == 'install':
            env = sourced_environment(install, domain_id)
        else:
            env = graph_environment(domain_id)
            env['PATH'] = f'{Path(sys.executable).parent}{os.pathsep}{env.get("PATH", "")}'
        if trace:                       # the nodes' tick trace (clamp_io.ticktrace), analysed after the try
            env[TRACE_ENV] = str(tmp / 'trace')
        monitor = Monitor(domain_id, env)
        procs = []
        t0 = time.monotonic()
        try:
            time.sleep(0.5)
            for idx in order:
                pkg, exe = NODES[idx]
                path = install / pkg / 'lib' / pkg / exe if route == 'install' else Path(sys.executable).parent / exe
                log = (tmp / f'{exe}.log').open('w')
                procs.append((exe, subprocess.Popen(
                    [str(path), '--ros-args', '--params-file', str(PARAMS), '-p', 'on_done:=exit',
                     *(['-p', f'realtime_cpu:={cpus[exe]}'] if exe in (cpus or {}) else [])],
                    env=env, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT, start_new_session=True)))
                time.sleep(0.2)
            deadline = time.monotonic() + TRY_TIMEOUT_S
            cpu = {}                       # node -> [(monotonic s, CPU s of the process)] while it runs
            tripped_at = None
            while time.monotonic() < deadline and any(p.poll() is None for _, p in procs):
                for exe, p in procs:
                    used = _cpu_s(p.pid)
                    if used is not None:
                        cpu.setdefault(exe, []).append((time.monotonic(), used))
                time.sleep(0.1)
                if tripped_at is None and any('watchdog_trip' in e['event'] for e in monitor.events):
                    tripped_at = time.monotonic()        # a trip: the closing cannot complete; 1 s more, then stop
                if tripped_at is not None and time.monotonic() - tripped_at > 1.0:
                    break
            wall_s = time.monotonic() - t0
        finally:
            codes = {}
            for exe, p in procs:
                if p.poll() is None:
                    os.killpg(p.pid, signal.SIGINT)
            for exe, p in procs:
                try:
                    codes[exe] = p.wait(10)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    codes[exe] = 'hung'
            time.sleep(0.2)
            monitor.close()
    logs = {exe: (tmp / f'{exe}.log').read_text(errors='replace') for _, exe in NODES}
    # each process's CPU use over its last 3 s (the run; its start-up before excluded) [% of one CPU]
    cpu_pct = {}
    for exe, samples in cpu.items():
        end_t, end_c = samples[-1]
        t0, c0 = next(((t, c) for t, c in samples if t >= end_t - 3.0), samples[0])
        cpu_pct[exe] = round(100.0 * (end_c - c0) / (end_t - t0), 1) if end_t > t0 else None
    exited_alone = all(c == 0 for c in codes.values()) and wall_s < TRY_TIMEOUT_S and tripped_at is None
    trips = sorted({f"{e['source']}/{e['event']}@{e['tick']}" for e in monitor.events
                    if 'watchdog_trip' in e['event'] or e['event'] in ('sensor_fault', 'obstacle')})
    for exe, text in logs.items():
        for m in re.finditer(r'tick (\d+): (\w*watchdog_trip|sensor_fault|obstacle)', text):
            trips.append(f'{exe}/{m[2]}@{m[1]}')
    trips = sorted(set(trips), key=lambda s: int(s.rsplit('@', 1)[1]))
    done_by = sorted({d['node'] for d in monitor.done})
    tracebacks = {exe: text[text.find('Traceback'):][-400:] if 'Traceback' in text else text[-400:]
                  for exe, text in logs.items() if 'Traceback' in text or 'FATAL' in text}
    rt_setup = {exe: (re.findall(r'real-time set-up: (.*)', text) or ['?'])[-1] for exe, text in logs.items()}
    speeds = _closing_speeds(monitor.states)
    timing = _rack_timing(monitor.timing)
    clean = (exited_alone and 'reference' in done_by and not trips and not tracebacks
             and speeds.get('contact', False) and not speeds.get('violations'))
    result = {'clean': bool(clean), 'order': [NODES[i][1] for i in order], 'exit_codes': codes,
            'wall_s': round(wall_s, 1), 'done_reported_by': done_by, 'trips': trips, 'tracebacks': tracebacks,
            **timing, **{k: v for k, v in speeds.items() if k != 'samples'}, 'state_samples': speeds.get('samples'),
            'rt_setup': rt_setup, 'cpu_pct_last_3s': cpu_pct}
    if trace:
        result['trace'] = _trace_causes(tmp / 'trace', trips)
    return result


def _trace_causes(trace_dir: Path, trips: list) -> dict:
    """Late ticks of the try by cause, from the nodes' tick traces (benchmarks/late_tick_trace.py's analysis), up to
    the first watchdog trip; the full report in trace_dir/report.md."""
    from late_tick_trace import analyse, causes, report
    traces = load(trace_dir)
    if 'io_rack' not in traces:
        return {'error': f'no rack trace (traced: {sorted(traces)})'}
    until = min((int(t.rsplit('@', 1)[1]) for t in trips), default=None)
    an = analyse(traces, until)
    c = causes(an)
    meta = {'design': 'four hand-started processes (ros2 run, on_done exit)',
            'when': time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()),
            'command': 'benchmarks/ros2_run_realtime.py ' + ' '.join(sys.argv[1:]), 'launch': '(none: ros2 run x4)',
            'outcome': f'trips {trips}', 'probe_before': '-', 'probe_after': '-', 'notes': []}
    (trace_dir / 'report.md').write_text(report(an, c, meta))
    return {'ticks': c['ticks'], 'late': len(c['late']), 'late_wake': len(c['late_wake']),
            'late_wake_mostly_runqueue': len(c['late_wake_runqueue']), 'command_late': len(c['command_late']),
            'analog_late': len(c['analog_late']), 'skipped': len(c['skipped']),
            'p99_hop_ms': {k: round(float(np.percentile(v, 99)), 3) for k, v in c['hops'].items() if len(v)}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--tries', type=int, default=5)
    ap.add_argument('--route', choices=('install', 'venv'), default='install')
    ap.add_argument('--probe-s', type=float, default=5.0, help='host probe before and after [s] (0: none)')
    ap.add_argument('--cpu', action='append', default=[], metavar='NODE=CPU',
                    help='pin NODE to CPU instead of the plan (-p realtime_cpu:=CPU); repeatable')
    ap.add_argument('--alternate', action='store_true', help='every other try with the plan (--cpu off): interleaved')
    ap.add_argument('--trace', action='store_true', help='the nodes\' tick trace: late ticks by cause per try')
    ap.add_argument('--keep', type=Path, help='keep the nodes\' logs of each try under this folder')
    ap.add_argument('--out', type=Path, help='write the lines here as well (a .partial file until complete)')
    a = ap.parse_args()
    lines = []
    out_partial = a.out.with_name(a.out.name + '.partial') if a.out else None

    def emit(text: str) -> None:
        print(text, flush=True)
        lines.append(text)
        if out_partial is not None:
            out_partial.write_text('\n'.join(lines) + '\n')

    from clamp_harness.launcher import LOOP_CPU
    commit = subprocess.run(['git', '-C', str(ROOT), 'rev-parse', '--short', 'HEAD'], capture_output=True,
                            text=True).stdout.strip()
    emit(f'# nice .venv/bin/python benchmarks/ros2_run_realtime.py --tries {a.tries} --route {a.route}, commit '
         f'{commit}, {time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())}; 2-core host shared with up to six '
         'helper sessions (load averages below)')
    emit(subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip())
    if a.probe_s > 0:
        emit('host probe before: ' + json.dumps(host_stalls(a.probe_s, LOOP_CPU)))
    clean = 0
    results = []
    with tempfile.TemporaryDirectory() as tmpdir:
        base = Path(tmpdir)
        install = None
        if a.route == 'install':
            colcon = Path(sys.executable).parent / 'colcon'
            t0 = time.monotonic()
            subprocess.run([str(colcon), 'build', '--base-paths', str(ROOT / 'src'), '--build-base',
                            str(base / 'build'), '--install-base', str(base / 'install')], cwd=base, check=True,
                           capture_output=True)
            install = base / 'install'
            emit(f'# colcon build: {time.monotonic() - t0:.1f} s')
        try:
            for n in range(a.tries):
                order = tuple((i + n) % len(NODES) for i in range(len(NODES)))
                tmp = (a.keep or base) / f'try{n}'
                tmp.mkdir(parents=True)
                cpus = dict(x.split('=', 1) for x in a.cpu)
                if a.alternate and n % 2:
                    cpus = {}
                r = one_try(a.route, install, order, tmp, a.trace, cpus)
                r['cpu_overrides'] = cpus
                clean += r['clean']
                results.append(r)
                emit(f'try {n + 1}: ' + json.dumps(r))
                print(f'ros2_run_realtime: {n + 1}/{a.tries} done', file=sys.stderr, flush=True)
        except KeyboardInterrupt:
            emit('# interrupted: the tries above are the finished ones')
    if a.alternate:
        for label, rows in (('with --cpu', results[0::2]), ('the plan', results[1::2])):
            emit(f'{label}: {sum(r["clean"] for r in rows)} of {len(rows)} clean, late ticks '
                 f'{sorted(r.get("late_pct") for r in rows if r.get("late_pct") is not None)} %')
    emit(f'{clean} of {len([x for x in lines if x.startswith("try ")])} tries completed the closing cleanly '
         '(all four nodes exited 0 by themselves after done, no watchdog trip, no traceback, speed limits kept)')
    if a.probe_s > 0:
        emit('host probe after: ' + json.dumps(host_stalls(a.probe_s, LOOP_CPU)))
    emit(subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip())
    emit('# complete')
    if a.out:
        out_partial.replace(a.out)
    return 0 if clean == a.tries else 1


if __name__ == '__main__':
    sys.exit(main())
