"""`clamp launch --namespace NS --domain-id N` (issue 15: namespaces and remapping through the harness): two lockstep
graphs side by side in ONE DDS domain, each under its own namespace with its own clock, do not hear each other
(every loop topic of each bag has exactly one message per tick) and each gives the bag `clamp simulate` gives,
sample for sample. The namespace arguments themselves are checked without ROS."""
import json
import subprocess
import sys

import pytest
import yaml

from clamp_harness.launch_config import LaunchConfig, graph_clock_topic, namespace_error
from clamp_harness.launcher import NODE_TABLE, reserved_domain_id
from clamp_harness.errors import ConfigError
from clamp_harness.rt_process import node_argv, write_params_file

LOOP_TOPICS = ('/clock', '/io/valve', '/io/measurement', '/reference/setpoint', '/controller/command',
               '/plant/state', '/plant/forces')


def _clamp(*args, timeout=600):
    return subprocess.Popen([sys.executable, '-m', 'clamp_harness.cli', *args, '--json'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _result(proc, timeout=600):
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err[-3000:]
    return json.loads(out)


def test_namespace_rules_and_the_arguments_a_node_gets(tmp_path):
    assert namespace_error('') is None and namespace_error('/m1') is None and namespace_error('/line_2/m1') is None
    for bad in ('m1', '/m1/', '/1m', '/m-1', '//m1'):
        assert namespace_error(bad), bad
    with pytest.raises(ConfigError, match='--namespace'):
        LaunchConfig(bag=tmp_path / 'b', namespace='m1')
    assert graph_clock_topic('') == '/clock' and graph_clock_topic('/m1') == '/m1/clock'
    spec = NODE_TABLE[0]
    argv = node_argv(spec, tmp_path / 'p.yaml', True, '/m1')
    assert argv[argv.index('__ns:=/m1') - 1] == '-r' and '/clock:=/m1/clock' in argv
    assert '/clock:=/m1/clock' not in node_argv(spec, tmp_path / 'p.yaml', False, '/m1')   # real time: no clock
    assert not any(a.startswith('__ns') for a in node_argv(spec, tmp_path / 'p.yaml', True))
    write_params_file(tmp_path / 'p.yaml', NODE_TABLE, {'x': 1}, '/m1')
    assert set(yaml.safe_load((tmp_path / 'p.yaml').read_text())) == {f'/m1/{n.name}' for n in NODE_TABLE}


def test_bad_namespace_or_domain_is_refused_with_exit_2(tmp_path):
    for args in (('--namespace', 'm1'), ('--domain-id', '233'), ('--domain-id', 'x')):
        proc = subprocess.run([sys.executable, '-m', 'clamp_harness.cli', 'launch', 'closing', *args,
                               '--bag', str(tmp_path / 'never')], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2, (args, proc.stderr)
        assert args[0] in proc.stderr and not (tmp_path / 'never').exists()


def test_two_namespaced_graphs_side_by_side_in_one_domain_each_give_the_simulated_closing(tmp_path):
    sim = _clamp('simulate', 'closing', '--bag', str(tmp_path / 'sim'))
    with reserved_domain_id() as domain_id:          # held: no other run of this host takes the domain meanwhile
        runs = {ns: _clamp('launch', 'closing', '--mode', 'lockstep', '--namespace', ns, '--domain-id',
                           str(domain_id), '--bag', str(tmp_path / ns.strip('/')))
                for ns in ('/m1', '/m2')}
        results = {ns: _result(p) for ns, p in runs.items()}
    _result(sim)
    for ns, out in results.items():
        ticks = out['timing']['ticks']
        assert ticks > 2000 and out['limit_violations'] == [], (ns, out['timing'])
        for topic in LOOP_TOPICS:                    # the other graph's messages would double these
            assert out['messages'][topic] == ticks, (ns, topic, out['messages'][topic], ticks)
        cmp = subprocess.run([sys.executable, '-m', 'clamp_harness.cli', 'compare', str(tmp_path / 'sim'),
                              str(tmp_path / ns.strip('/')), '--json'], capture_output=True, text=True, timeout=300)
        assert cmp.returncode == 0, cmp.stderr[-2000:]
        assert json.loads(cmp.stdout)['identical'] is True, ns
