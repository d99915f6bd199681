"""The composed real-time design (clamp_harness.container): the four loop nodes in one process with one executor;
which design a run gets; a short composed run records every loop topic from the one process."""
import json
import subprocess
import sys

import pytest

from clamp_harness import bags
from clamp_harness.errors import ConfigError
from clamp_harness.launcher import NODE_TABLE, REALTIME_DESIGN, LaunchConfig, NodeFault


def test_which_design_a_run_gets():
    assert LaunchConfig(bag='x', mode='lockstep').resolved_design == 'processes'
    assert LaunchConfig(bag='x', mode='realtime').resolved_design == REALTIME_DESIGN
    # an injected fault kills one node's own process: such runs keep one process per node
    assert LaunchConfig(bag='x', mode='realtime', faults=[NodeFault('plant', 1.0)]).resolved_design == 'processes'
    assert LaunchConfig(bag='x', mode='realtime', design='processes').resolved_design == 'processes'
    # a graph that is not the whole loop (play) is not composed
    assert LaunchConfig(bag='x', mode='realtime', nodes=NODE_TABLE[1:2]).resolved_design == 'processes'


@pytest.mark.parametrize('kwargs, words', [
    ({'mode': 'lockstep', 'design': 'composed'}, 'real-time design'),
    ({'mode': 'realtime', 'design': 'composed', 'faults': [NodeFault('plant', 1.0)]}, '--design processes'),
    ({'mode': 'realtime', 'design': 'composed', 'nodes': NODE_TABLE[:2]}, "loop's nodes"),
    ({'mode': 'realtime', 'design': 'threads'}, 'must be one of processes, composed'),
])
def test_a_design_that_cannot_be_run_is_refused_with_one_line(kwargs, words):
    with pytest.raises(ConfigError, match=words):
        LaunchConfig(bag='x', **kwargs)


def test_a_short_composed_run_records_the_loop_from_one_process(tmp_path):
    bag = tmp_path / 'bag'
    proc = subprocess.run([sys.executable, '-m', 'clamp_harness.cli', 'launch', 'closing', '--mode', 'realtime',
                           '--design', 'composed', '--max-duration', '0.5', '--bag', str(bag), '--json'],
                          capture_output=True, text=True, timeout=120)
    out = json.loads(proc.stdout)
    assert out['design'] == 'composed', proc.stderr[-2000:]
    assert sorted(p.name for p in (bag / 'launch').glob('*.log')) == ['loop.log']     # one process
    counts = out['messages']
    for topic in ('/io/measurement', '/io/valve', '/plant/analog', '/reference/setpoint', '/controller/command'):
        assert counts.get(topic, 0) >= 250, (topic, counts)      # 500 ticks; deadlines are a benchmark's matter
    config = bags.read_bag(bag, ['/run/config'])['/run/config'][1][0]
    assert json.loads(config.data)['run']['design'] == 'composed'
