"""Fault matrix on the ROS 2 graph (`clamp launch`, one process per node): lockstep where the case is
deterministic, real time where it is about timing. Each test is one graph run (~5-20 s)."""
import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np

from clamp_harness import bags

from fault_helpers import CLAMP, clamp_cli

KILL_TICK = 1000     # --kill NODE:1.0: the harness sends the signal from a timer at t = 1.0 s after the epoch
# the timer thread sends it within this many ticks (seen 16-35 ms late on a loaded host); every bound below is
# counted from the tick it was sent in, which the harness logs
KILL_SLACK_TICKS = 100


def _ticks(data, topic, index=1):
    return [int(m.data[index]) for m in data[topic][1]]


def _events(data, bag=None):
    """/supervisor/events of the bag; in real time also the rack's log lines 'tick N: EVENT' (the
    recorder may drop messages on an overloaded machine, the node's log does not)."""
    out = [json.loads(m.data) for m in data.get('/supervisor/events', ([], []))[1]]
    if bag is not None:
        for line in (bag / 'launch' / 'io_rack.log').read_text(errors='replace').splitlines():
            m = re.search(r'tick (\d+): (\w+)$', line.strip())
            if m and not any(e['tick'] == int(m[1]) and e['event'] == m[2] for e in out):
                out.append({'tick': int(m[1]), 'source': 'io_rack', 'event': m[2]})
    return sorted(out, key=lambda e: e['tick'])


def _no_trip_before_the_kill(events, kill_tick):
    """The graph kept its deadlines up to the kill: no watchdog trip, sensor fault or obstacle stop before it. Not a
    skip: a real-time graph that trips on its own before the fault fails the case (the real-time design's job)."""
    early = [e for e in events if e['tick'] < kill_tick and (
        'watchdog_trip' in e['event'] or e['event'] in ('sensor_fault', 'obstacle'))]
    assert not early, f'the graph tripped before the kill at tick {kill_tick}: {early[:3]}'


def test_lockstep_losses_nan_command_and_bad_measurement_identical_to_in_process(tmp_path):
    params = tmp_path / 'faults.yaml'
    params.write_text('io_rack:\n  ros__parameters:\n    fault_command_loss_fraction: 0.05\n'
                      '    fault_measurement_loss_fraction: 0.05\n    fault_seed: 3\n'
                      '    fault_measurement_bad_tick: 900\n'
                      'controller:\n  ros__parameters:\n    fault_bad_command_tick: 700\n')
    code, out, err = clamp_cli('launch', 'closing', '--mode', 'lockstep', '--params', params,
                               '--bag', tmp_path / 'graph', '--json', timeout=150)
    assert code == 0, err
    graph = json.loads(out)
    assert graph['limit_violations'] == []
    counts = graph['fault_counts']
    assert counts['io_rack/command_rejected_nonfinite'] == 1
    assert counts['controller/measurement_rejected_nonfinite'] == 1
    assert counts['controller/measurement_lost'] > 50
    rack = graph['rack_counters']
    assert 0 <= rack['commands_dropped_injected'] - rack['commands_lost'] <= 1
    # the run summary lists every fault with its tick
    assert {'tick': 701, 'source': 'io_rack', 'event': 'command_rejected_nonfinite'} in graph['faults']
    assert {'tick': 901, 'source': 'controller', 'event': 'measurement_rejected_nonfinite'} in graph['faults']
    code, out, err = clamp_cli('simulate', 'closing', '--params', params, '--bag', tmp_path / 'sim', '--json')
    assert code == 0, err
    assert json.loads(out)['faults'] == graph['faults']
    code, out, err = clamp_cli('compare', tmp_path / 'sim', tmp_path / 'graph', '--json')
    assert json.loads(out)['identical'] is True, out[:2000]
    config = bags.read_bag(tmp_path / 'graph', ['/run/config'])['/run/config'][1][0]
    assert '"fault_command_loss_fraction": 0.05' in config.data          # recorded in the bag


def test_lockstep_plant_killed_exit_1_names_plant_bag_complete_to_the_kill(tmp_path):
    bag = tmp_path / 'bag'
    code, out, err = clamp_cli('launch', 'closing', '--mode', 'lockstep', '--kill', 'plant:1.0',
                               '--bag', bag, '--json', timeout=120)
    assert code == 1
    assert 'node plant killed by SIGKILL' in err and out == ''
    data = bags.read_bag(bag)                                   # finalized, readable
    analog = _ticks(data, '/plant/analog', 0)
    assert analog == list(range(len(analog))) and analog[-1] >= 1000   # every y(t_k) up to the kill
    valve = _ticks(data, '/io/valve')
    assert valve == list(range(len(valve))) and valve[-1] >= 999


def _realtime_kill(tmp_path, node: str, linger_s: float):
    """A real-time closing with `node` SIGKILLed at 1.0 s: (bag data, supervisor events); the harness must exit 1
    naming the node; the graph must not have tripped on its own before the kill."""
    bag = tmp_path / 'bag'
    code, out, err = clamp_cli('launch', 'closing', '--mode', 'realtime', '--kill', f'{node}:1.0',
                               '--kill-linger', str(linger_s), '--bag', bag, '--json', timeout=120)
    assert code == 1 and f'node {node} killed by SIGKILL' in err
    data = bags.read_bag(bag)
    sent = re.search(rf'fault injected: SIGKILL to {node} at tick (\d+)', err)
    assert sent, err[-2000:]
    events, kill_tick = _events(data, bag), int(sent.group(1))
    _no_trip_before_the_kill(events, kill_tick)
    return data, events, kill_tick


def test_realtime_plant_killed_rack_detects_within_10_ms_valve_zero(tmp_path):
    data, events, kill_tick = _realtime_kill(tmp_path, 'plant', 0.1)
    trips = [e for e in events if e['event'] == 'analog_watchdog_trip']
    assert len(trips) == 1 and trips[0]['source'] == 'io_rack'
    # the rack trips when the newest analog sample is 5 periods old: within 10 ms of the kill (the tick the
    # harness sent SIGKILL in; its timer thread may send it a few ticks after the 1.0 s asked for)
    assert KILL_TICK <= kill_tick <= KILL_TICK + KILL_SLACK_TICKS
    assert 0 < trips[0]['tick'] - kill_tick <= 10
    valve = [(int(m.data[1]), m.data[2]) for m in data['/io/valve'][1]]
    after = [v for k, v in valve if k >= trips[0]['tick']]
    assert after and all(v == 0.0 for v in after)
    # the controller sees the measurements stop (the rack sends lost markers once its newest analog sample is
    # analog_max_age_periods old) and its own watchdog commands 0 V, also within 10 ms of the kill
    mine = [e for e in events if e['source'] == 'controller' and e['event'] == 'watchdog_trip']
    assert len(mine) == 1 and 0 < mine[0]['tick'] - kill_tick <= 10
    commands = [(int(m.data[1]), m.data[2]) for m in data['/controller/command'][1]]
    assert all(v == 0.0 for k, v in commands if k >= mine[0]['tick'])


def test_realtime_controller_killed_rack_holds_zero_within_5_periods_plant_coasts_to_rest(tmp_path):
    data, events, kill_tick = _realtime_kill(tmp_path, 'controller', 2.0)
    trips = [e for e in events if 'watchdog_trip' in e['event'] and e['source'] == 'io_rack']
    # one latch: the command watchdog, or the analog one (seen twice before launcher.leave_loop_cpu: the dying
    # controller's kernel teardown at FIFO on the loop CPU held the plant off too); either holds the valve at 0 V
    assert len(trips) == 1 and trips[0]['event'] in ('watchdog_trip', 'analog_watchdog_trip')
    # the trip event names the tick the rack applied its last valid command at (the bag may miss the
    # controller's last telegrams: it was killed while sending them); 5 rack periods without a new one ->
    # trip (exactly 5 rack periods: tested in process; skipped rack ticks do not count, hence the slack); the
    # kill lands within a few ticks of 1.0 s (the harness's timer thread)
    valve = [(int(m.data[1]), m.data[2]) for m in data['/io/valve'][1]]
    trip = trips[0]['tick']
    last_applied = trips[0].get('detail', {}).get('last_command_tick')   # None: only in the node's log
    assert last_applied is not None
    assert KILL_TICK <= kill_tick <= KILL_TICK + KILL_SLACK_TICKS and kill_tick - 2 <= last_applied <= kill_tick + 10
    # the rack's executed ticks in between (it publishes /io/valve every one): a stall of the rack itself shows here
    # (CI, 2026-12-13, SHM transport: none from 1004 to 2028, the trip at 2033; fixed by the graph's DDS profile)
    executed = [k for k, _ in valve if last_applied < k <= trip]
    why = f'trip {trips[0]} last command {last_applied}, rack ticks executed in between {executed[:20]}'
    if trips[0]['event'] == 'watchdog_trip':
        assert 5 <= trip - last_applied <= 5 + 2, why
    else:   # the analog latch (above) counts the plant's silence: at most as late as the command one
        assert 0 < trip - last_applied <= 5 + 2, why
    assert all(v == 0.0 for k, v in valve if k >= trips[0]['tick'])
    stamps, states = data['/plant/state']
    q = np.array([m.position[0] for m in states])
    t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in states])
    late = t > t[-1] - 0.3
    assert t[-1] > 2.5 and late.sum() >= 3 and np.ptp(q[late]) < 2e-3   # at rest (coasted, no force)


def _children(pid):
    out = subprocess.run(['ps', '-o', 'pid=', '--ppid', str(pid)], capture_output=True, text=True)
    return [int(p) for p in out.stdout.split()]


def _bag_bytes(bag) -> int:
    return sum(f.stat().st_size for f in Path(bag).glob('*.mcap'))


def _start_launch(bag):
    proc = subprocess.Popen([*CLAMP, 'launch', 'cycle', '--mode', 'lockstep', '--bag', str(bag), '--json'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        time.sleep(0.3)
        if (bag / 'launch' / 'controller.log').exists() and len(_children(proc.pid)) == 4 \
                and (bag / 'launch' / 'controller.log').stat().st_size > 0:
            flowing = time.monotonic() + 30                    # ticks flowing: >= 0.6 MB recorded (~600 ticks;
            while time.monotonic() < flowing and _bag_bytes(bag) < 600_000:   # a fixed wait was too short under
                time.sleep(0.2)                                                 # load: 80 ticks in 4 s once)
            break
    children = _children(proc.pid)
    assert len(children) == 4
    return proc, children


def _gone(pids, wait_s=10.0):
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and any(os.path.exists(f'/proc/{p}') for p in pids):
        time.sleep(0.1)
    return not any(os.path.exists(f'/proc/{p}') for p in pids)


def test_sigint_to_harness_mid_run_stops_every_process_bag_finalized(tmp_path):
    bag = tmp_path / 'bag'
    proc, children = _start_launch(bag)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 1 and 'SIGINT' in err
    assert _gone(children)
    assert (bag / 'metadata.yaml').exists()
    data = bags.read_bag(bag)
    clock = [int(s) // 1_000_000 for s in data['/clock'][0]]
    assert len(clock) > 100 and clock == list(range(len(clock)))
    assert _ticks(data, '/plant/analog', 0)[-1] >= clock[-1]


def test_sigkill_of_recorder_reindex_recovers_to_last_complete_chunk(tmp_path):
    bag = tmp_path / 'bag'
    proc, children = _start_launch(bag)
    proc.kill()                                               # the harness = clock master + recorder
    proc.communicate(timeout=30)
    if not _gone(children, wait_s=5.0):       # PDEATHSIG sends SIGTERM; stop what is left of this run's nodes
        for pid in children:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        assert _gone(children)
    assert not (bag / 'metadata.yaml').exists()
    code, out, err = clamp_cli('reindex', bag, '--json')
    assert code == 0, err
    assert json.loads(out)['messages'] > 200
    data = bags.read_bag(bag)
    clock = [int(s) // 1_000_000 for s in data['/clock'][0]]
    assert len(clock) > 100 and clock == list(range(len(clock)))
    # every topic complete up to the chunk before the last recovered one (chunks span 0.1 s)
    horizon = clock[-1] - 100
    for topic, index in (('/plant/analog', 0), ('/io/valve', 1), ('/controller/command', 1),
                         ('/reference/setpoint', 1)):
        ticks = [k for k in _ticks(data, topic, index) if k <= horizon]
        assert ticks == list(range(horizon + 1)), topic


def test_lockstep_controller_stopped_by_sigint_exit_1_names_it_bag_complete(tmp_path):
    bag = tmp_path / 'bag'
    code, out, err = clamp_cli('launch', 'closing', '--mode', 'lockstep', '--kill', 'controller:1.0:SIGINT',
                               '--bag', bag, '--json', timeout=120)
    assert code == 1 and 'node controller' in err and out == ''
    data = bags.read_bag(bag)
    clock = [int(s) // 1_000_000 for s in data['/clock'][0]]
    assert clock == list(range(len(clock))) and clock[-1] >= 1000
    assert _ticks(data, '/controller/command')[-1] >= 999


def test_realtime_plant_slower_than_real_time_trips_a_watchdog_never_a_violation(tmp_path):
    params = tmp_path / 'slow.yaml'
    params.write_text('plant:\n  ros__parameters:\n    fault_step_sleep_s: 0.0015\n')
    code, out, err = clamp_cli('launch', 'closing', '--mode', 'realtime', '--params', params,
                               '--bag', tmp_path / 'bag', '--json', '--max-duration', '3', timeout=120)
    s = json.loads(out)
    trips = [f for f in s['faults'] if 'watchdog_trip' in f['event']]
    # its samples fall behind the rack's ticks: the measurements stop, a watchdog latches 0 V
    assert trips and trips[0]['tick'] < 200
    assert s['limit_violations'] == []
    assert code == 1 and s['outcome'].startswith('STOPPED: ') and 'watchdog_trip' in s['failure']   # says why
