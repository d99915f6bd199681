"""Fault matrix on the ROS 2 graph (`clamp launch`, one process per node): lockstep where the case is
deterministic, real time where it is about timing. Each test is one graph run (~5-20 s)."""
import json
import os
import signal
import subprocess
import time
from pathlib import Path

from clamp_harness import bags
from clamp_harness.fields import row_values
from clamp_io import topics

from fault_helpers import CLAMP, clamp_cli


def _rows(data, topic):
    """The rows (fields in table order) of a row topic's messages in a bag read by bags.read_bag."""
    return [row_values(topics.topic(topic), m) for m in data[topic][1]]


def _ticks(data, topic, index=1):
    return [int(row[index]) for row in _rows(data, topic)]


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


# The real-time kill cases (plant killed: the rack detects within 10 ms; controller killed: 0 V within 5 periods) are
# timing targets of a wall-clock graph on a shared host: they are measured by the fault matrix
# (benchmarks/fault_matrix_graph.py, rows "plant killed at 1.0 s, real time" and "controller killed at 1.0 s, real
# time"), not asserted here, where a run that trips on its own before the kill could only fail or skip. The
# watchdogs' arithmetic is tested in process (tests/io, tests/faults/test_faults_in_process.py); the lockstep kill
# above runs the same detection through the graph.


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
