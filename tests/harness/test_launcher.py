"""Launcher with stand-in nodes: lockstep determinism, a dying node, SIGINT finalization, play."""
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from clamp_harness import bags
from clamp_harness.errors import RunFailed
from clamp_harness.launcher import LaunchConfig, run_graph
from clamp_harness.play import play

from conftest import STANDIN, standin_nodes

TICKS = 300


def _run(bag, log, **kwargs):
    nodes = kwargs.pop('nodes', None) or standin_nodes()
    return run_graph(LaunchConfig(bag=bag, nodes=nodes, log=log, **kwargs))


def test_lockstep_runs_are_identical_and_complete(tmp_path, quiet_log):
    first = _run(tmp_path / 'a', quiet_log, max_ticks=TICKS, stop_topic=None)
    second = _run(tmp_path / 'b', quiet_log, max_ticks=TICKS, stop_topic=None)
    assert first.ticks == second.ticks == TICKS
    assert first.domain_id != 0 and 1 <= first.domain_id <= 100
    assert first.messages['/plant/analog'] == TICKS + 1      # y(t_0) .. y(t_TICKS)
    for topic in ('/clock', '/io/measurement', '/io/valve', '/reference/setpoint',
                  '/controller/command'):
        assert first.messages[topic] == TICKS, topic
    result = bags.compare_bags(tmp_path / 'a', tmp_path / 'b')
    assert result['identical'] is True, result['missing_samples']
    # the stand-in physics really ran: the plant moved and the controller acted on lagged samples
    stamps, msgs = bags.read_bag(tmp_path / 'a', ['/plant/analog'])['/plant/analog']
    assert stamps.tolist() == [k * 1_000_000 for k in range(TICKS + 1)]   # y(t_k) stamped t_k
    x = [m.crosshead_position_m for m in msgs]
    assert max(x) - min(x) > 1e-3
    timing = first.timing
    assert timing['ticks'] == TICKS and timing['wall_s'] > 0 and timing['ticks_per_s'] > 20


def test_stop_field_ends_the_run(tmp_path, quiet_log):
    result = _run(tmp_path / 'done', quiet_log, max_ticks=5000,
                  nodes=standin_nodes(reference={'done_tick': 40}))
    assert result.ticks == 41
    assert result.stopped_by == '/reference/setpoint:done'


def test_killed_node_is_named_and_bag_readable(tmp_path, quiet_log):
    bag = tmp_path / 'killed'
    started = time.monotonic()
    with pytest.raises(RunFailed) as info:
        _run(bag, quiet_log, max_ticks=5000, stop_topic=None,
             nodes=standin_nodes(controller={'die_at_tick': 60}))
    assert info.value.node == 'controller'
    assert 'SIGKILL' in str(info.value)
    assert time.monotonic() - started < 20
    data = bags.read_bag(bag)
    assert len(data['/controller/command'][0]) == 60          # ticks 0..59 answered
    assert len(data['/plant/analog'][0]) >= 60


def _children_of(pid):
    out = subprocess.run(['ps', '-o', 'pid=', '--ppid', str(pid)], capture_output=True, text=True)
    return [int(p) for p in out.stdout.split()]


def test_sigint_stops_children_and_finalizes_bag(tmp_path):
    bag = tmp_path / 'interrupted'
    script = textwrap.dedent(f'''
        import sys
        sys.path.insert(0, {str(STANDIN.parent)!r})
        from conftest import standin_nodes
        from clamp_harness.errors import Interrupted
        from clamp_harness.launcher import LaunchConfig, run_graph
        try:
            run_graph(LaunchConfig(bag={str(bag)!r}, nodes=standin_nodes(), max_ticks=10**6, stop_topic=None))
        except Interrupted as exc:
            print('interrupted:', exc, file=sys.stderr)
            sys.exit(1)
    ''')
    proc = subprocess.Popen([sys.executable, '-c', script], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:      # wait until ticks are flowing
        time.sleep(0.5)
        if (bag / 'launch' / 'controller.log').exists() and len(_children_of(proc.pid)) == 4:
            flowing = time.monotonic() + 30      # ticks flowing (a fixed 2.5 s was too short under load: the
            while time.monotonic() < flowing and sum(f.stat().st_size for f in bag.glob('*.mcap')) < 100_000:
                time.sleep(0.2)                  # SIGINT came during discovery, 0 ticks recorded)
            break
    children = _children_of(proc.pid)
    assert len(children) == 4
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, err
    assert 'interrupted' in err
    for pid in children:
        assert not os.path.exists(f'/proc/{pid}'), f'orphan {pid}'
    assert (bag / 'metadata.yaml').exists()
    data = bags.read_bag(bag)
    assert len(data['/clock'][0]) > 10
    assert len(data['/plant/analog'][0]) >= len(data['/clock'][0]) - 1


def test_play_valve_into_plant_alone_reproduces_plant(tmp_path, quiet_log):
    source = tmp_path / 'source'
    _run(source, quiet_log, max_ticks=150, stop_topic=None)
    plant = next(n for n in standin_nodes() if n.name == 'plant')
    out = play(source, ['/io/valve'], tmp_path / 'replayed', 'plant', plant_node=plant, log=quiet_log)
    assert out['ticks'] == 150
    assert out['counts']['/plant/analog'] == 151 and out['counts']['/io/valve'] == 150
    ignore = [t for t in bags.bag_types(source) if t not in ('/io/valve', '/plant/analog')]
    result = bags.compare_bags(source, tmp_path / 'replayed', ignore_topics=ignore)
    assert result['identical'] is True, result


def test_graph_environment_own_domain_and_loopback_udp_profile_without_shared_memory():
    from clamp_harness.launcher import GRAPH_DDS_PROFILE, graph_environment
    env = graph_environment(17, {'PATH': '/bin', 'ROS_LOCALHOST_ONLY': '1', 'ROS_STATIC_PEERS': 'x'})
    assert env['ROS_DOMAIN_ID'] == '17' and env['PATH'] == '/bin'
    assert 'ROS_LOCALHOST_ONLY' not in env and 'ROS_STATIC_PEERS' not in env
    # rmw_fastrtps adds SHM under LOCALHOST; SYSTEM_DEFAULT leaves the transports to the profile
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(GRAPH_DDS_PROFILE)
    import xml.etree.ElementTree as ET
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.parse(GRAPH_DDS_PROFILE).getroot()
    transports = root.findall('p:transport_descriptors/p:transport_descriptor', ns)
    assert [t.find('p:type', ns).text for t in transports] == ['UDPv4']
    assert [a.text for a in transports[0].findall('p:interfaceWhiteList/p:address', ns)] == ['127.0.0.1']
    participant = root.find('p:participant', ns)
    assert participant.get('is_default_profile') == 'true'
    assert participant.find('p:rtps/p:useBuiltinTransports', ns).text == 'false'
    peers = participant.findall('p:rtps/p:builtin/p:initialPeersList/p:locator/p:udpv4/p:address', ns)
    assert [a.text for a in peers] == ['127.0.0.1']


def test_launched_nodes_map_no_shared_memory_segment(tmp_path, quiet_log):
    """The profile is in force: a node process of a running graph has no Fast DDS SHM segment mapped (with
    rmw's LOCALHOST transports each maps a dozen, /dev/shm/fastrtps_<hex>)."""
    import re
    from clamp_harness import launcher
    seen = {}
    original = launcher.GraphRun._wait_discovery

    def probe(self, master, guard):
        original(self, master, guard)
        for proc in self.processes:
            maps = open(f"/proc/{proc.popen.pid}/maps").read()
            seen[proc.name] = len(re.findall(r'/dev/shm/fastrtps_[0-9a-f]{16}', maps))
    launcher.GraphRun._wait_discovery = probe
    try:
        _run(tmp_path / "bag", quiet_log, max_ticks=50, stop_topic=None)
    finally:
        launcher.GraphRun._wait_discovery = original
    assert len(seen) == 4 and all(n == 0 for n in seen.values()), seen


def test_leave_loop_cpu_moves_every_thread_of_a_victim_off_the_loop_cpu_and_out_of_fifo():
    """Before an injected kill in real time the victim leaves the loop CPU, so the kernel's teardown of the
    dying process does not hold the rack's clock thread off (it cost 3-4 rack ticks)."""
    from clamp_harness.launcher import LOOP_CPU, leave_loop_cpu, set_realtime_priority
    if (os.cpu_count() or 1) < 2:
        pytest.skip('one CPU: nowhere to move to')
    child = subprocess.Popen([sys.executable, '-c', textwrap.dedent('''
        import os, sys, threading, time
        os.sched_setaffinity(0, {%d})
        threading.Thread(target=time.sleep, args=(30,), daemon=True).start()
        print('ready', flush=True)
        time.sleep(30)''' % LOOP_CPU)], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == 'ready'
        fifo = set_realtime_priority(child.pid, 10) > 0
        tids = [int(t) for t in os.listdir(f'/proc/{child.pid}/task')]
        assert len(tids) >= 2 and all(os.sched_getaffinity(t) == {LOOP_CPU} for t in tids)
        if fifo:
            assert os.sched_getscheduler(child.pid) == os.SCHED_FIFO
        leave_loop_cpu(child.pid)
        for tid in tids:
            assert LOOP_CPU not in os.sched_getaffinity(tid)
            assert os.sched_getscheduler(tid) == os.SCHED_OTHER
    finally:
        child.kill()
        child.wait()
