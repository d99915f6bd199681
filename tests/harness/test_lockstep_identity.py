"""Issue 3, must-show 1 and 4: `clamp launch closing --mode lockstep` reproduces `clamp simulate closing`
sample for sample (`clamp compare` identical), and the bag opens with rosbags' AnyReader in a fresh
process listing every topic with the expected message counts (1 kHz x duration)."""
import json
import subprocess
import sys
import textwrap

import pytest

import rclpy  # noqa: E402,F401  (a dependency: a broken rclpy fails here, never skips)


def _clamp(*args, timeout=300):
    proc = subprocess.run([sys.executable, '-m', 'clamp_harness.cli', *args, '--json'], capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    base = tmp_path_factory.mktemp('identity')
    sim = _clamp('simulate', 'closing', '--bag', str(base / 'sim'))
    launch = _clamp('launch', 'closing', '--mode', 'lockstep', '--bag', str(base / 'lockstep'))
    return base, sim, launch


def test_lockstep_launch_is_identical_to_in_process(bags):
    base, sim, launch = bags
    assert sim['limit_violations'] == [] and launch['limit_violations'] == []
    out = _clamp('compare', str(base / 'sim'), str(base / 'lockstep'))
    assert out['identical'] is True
    assert all(v['max_abs'] == 0.0 for v in out['signals'].values() if v['samples'])
    assert sim['duration_s'] == launch['duration_s']


def test_bag_opens_in_a_fresh_process_with_expected_counts(bags):
    base, _, launch = bags
    code = textwrap.dedent(f'''
        import json
        from pathlib import Path
        from rosbags.highlevel import AnyReader
        with AnyReader([Path({str(base / 'lockstep')!r})]) as reader:
            counts = {{}}
            for c in reader.connections:
                counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        print(json.dumps(counts))
    ''')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    counts = json.loads(proc.stdout)
    ticks = launch['timing']['ticks']
    assert ticks > 2000
    for topic in ('/clock', '/io/valve', '/io/measurement', '/reference/setpoint', '/controller/command',
                  '/plant/state', '/plant/forces'):
        assert counts[topic] == ticks, (topic, counts[topic], ticks)
    assert counts['/plant/analog'] == ticks + 1          # y(t_0) .. y(t_ticks)
    assert counts['/run/config'] == 1


def test_replayed_valve_command_drives_the_real_plant_node_to_the_recorded_motion(bags):
    """Issue 3: `clamp play BAG --topics /io/valve` drives the plant node alone with a recorded run's valve
    command and gets the recorded motion back, sample for sample."""
    base, _, _ = bags
    out = _clamp('play', str(base / 'sim'), '--topics', '/io/valve', '--record', str(base / 'replayed'))
    assert out['counts']['/plant/state'] == out['ticks'] > 2000
    cmp = _clamp('compare', str(base / 'sim'), str(base / 'replayed'))
    plant = {k: v for k, v in cmp['signals'].items() if k.startswith('/plant/') and v['samples']}
    assert plant and all(v['max_abs'] == 0.0 for v in plant.values())
