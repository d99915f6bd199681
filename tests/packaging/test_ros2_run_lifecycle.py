"""The four nodes started one by one from a colcon install as `ros2 run` starts them, on wall clock, without a start
time (issue 15): under a namespace with a remapped topic the graph forms there and only there and runs, and SIGINT
ends every node cleanly (exit 0, no traceback)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time

from clamp_harness.launcher import reserved_domain_id
from clamp_io import cdr, topics

from test_ros2_run import NODES, PARAMS, ROOT, assert_same_as_simulated_closing, sourced_environment

NAMESPACE = '/m1'
NAMESPACED_TOPICS = (topics.IO_VALVE, topics.IO_MEASUREMENT, topics.PLANT_ANALOG, topics.REFERENCE_SETPOINT,
                     topics.GRAPH_READY, topics.GRAPH_DONE)
REMAP = ('controller/command', 'cmd')      # the controller's command topic, renamed on both ends
VALVE = topics.VALVE_FIELDS.index('valve_v')
TICK = topics.VALVE_FIELDS.index('tick')


class Probe:
    """A plain rclpy node in the root namespace of the run's domain: /m1/graph/done reports and /m1/io/valve rows."""

    def __init__(self, domain_id: int, env: dict):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String

        from clamp_io.endpoints import message_class
        for key in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION'):
            if key in env:
                os.environ[key] = env[key]
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('probe', context=self.context)
        self.done, self.valve, self.diagnostics = [], [], []
        done_qos = topics.qos_profile(topics.GRAPH_DONE.qos)
        done_qos.depth = len(topics.LOOP_NODES)
        self.node.create_subscription(String, NAMESPACE + topics.GRAPH_DONE.name,
                                      lambda m: self.done.append(json.loads(m.data)), done_qos)
        decode = cdr.row_codec(topics.IO_VALVE).decode       # the rows as the nodes send them (clamp_interfaces)
        self.node.create_subscription(message_class(topics.IO_VALVE.msg_type), NAMESPACE + topics.IO_VALVE.name,
                                      lambda b: self.valve.append(decode(b)),
                                      topics.qos_profile(topics.IO_VALVE.qos), raw=True)
        from diagnostic_msgs.msg import DiagnosticArray
        self.node.create_subscription(DiagnosticArray, NAMESPACE + topics.DIAGNOSTICS.name,
                                      lambda m: self.diagnostics.extend(
                                          (s.name, s.level, {kv.key: kv.value for kv in s.values}) for s in m.status),
                                      topics.qos_profile(topics.DIAGNOSTICS.qos))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def topic_names(self) -> set:
        return {name for name, _ in self.node.get_topic_names_and_types()}

    def close(self):
        self._stop.set()
        self.thread.join(2.0)
        self.node.destroy_node()
        self.context.try_shutdown()


def namespaced_params(tmp) -> 'Path':
    """config/closing.yaml with its sections keyed `/**/<node>` (any namespace), as a ROS user writes a params file
    for namespaced nodes: a section keyed `controller` is the node /controller only."""
    import yaml
    doc = yaml.safe_load(PARAMS.read_text())
    path = tmp / 'closing-any-namespace.yaml'
    path.write_text(yaml.safe_dump({f'/**/{node.lstrip("/")}': section for node, section in doc.items()}))
    return path


def _start(install, env, tmp, extra, remap=True):
    """The four nodes under NAMESPACE (``remap``: with the REMAP rule on both ends of the command link)."""
    params = namespaced_params(tmp)
    procs = []
    for pkg, exe in NODES:
        log = (tmp / f'{exe}.log').open('w')
        procs.append((exe, subprocess.Popen(
            [str(install / pkg / 'lib' / pkg / exe), '--ros-args', '--params-file', str(params),
             '-r', f'__ns:={NAMESPACE}', *(('-r', f'{REMAP[0]}:={REMAP[1]}') if remap else ()), *extra],
            env=env, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)))
        time.sleep(0.2)
    return procs


def _wait_for(cond, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not cond():
        time.sleep(0.1)
    return cond()


def _sigint_all(procs) -> dict:
    for _, p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    codes = {}
    for exe, p in procs:
        try:
            codes[exe] = p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            codes[exe] = 'hung'
    return codes


def _logs(tmp) -> dict:
    return {exe: (tmp / f'{exe}.log').read_text(errors='replace') for _, exe in NODES}


def test_namespaced_remapped_graph_forms_there_only_runs_and_sigint_ends_every_node_cleanly(colcon_install, tmp_path):
    """Wall clock, no start time: the rack starts the epoch once the four nodes under /m1 have matched each other
    (the remapped command topic on both ends); the loop runs there (valve telegrams on /m1/io/valve); SIGINT ends
    each node with exit 0, no traceback. (That the closing completes on wall clock is the real-time benchmark's:
    benchmarks/ros2_run_realtime.py; after-the-scenario behaviour: test_ros2_run.py in lockstep.)"""
    with reserved_domain_id() as domain_id:
        env = sourced_environment(colcon_install, domain_id)
        probe = Probe(domain_id, env)
        procs = []
        try:
            procs = _start(colcon_install, env, tmp_path, ())
            formed = _wait_for(lambda: 'every node ready; tick 0 in' in (tmp_path / 'io_rack.log').read_text(), 60)
            ticking = _wait_for(lambda: len(probe.valve) > 200, 20)
            # discovery is asynchronous: the probe's graph may learn of a publisher after the first messages of
            # another (seen in CI: /m1/reference/setpoint not yet known while /m1/io/valve flowed); wait for the names
            expected = {NAMESPACE + t.name for t in NAMESPACED_TOPICS} | {f'{NAMESPACE}/{REMAP[1]}'}
            _wait_for(lambda: expected <= probe.topic_names(), 10)
            full_names = {f'{NAMESPACE}/{exe}' for _, exe in NODES}
            _wait_for(lambda: full_names <= {n for n, _, v in probe.diagnostics if v['state'] == 'running'}
                      and any(n == f'{NAMESPACE}/io_rack' and int(v['last_tick']) > 0 for n, _, v in probe.diagnostics),
                      10)
            names = probe.topic_names()
            alive = {exe: p.poll() is None for exe, p in procs}
        finally:
            codes = _sigint_all(procs)
            probe.close()
    logs = _logs(tmp_path)
    tail = {exe: text[-1200:] for exe, text in logs.items()}
    assert formed and ticking, (len(probe.valve), tail)
    # the graph is under the namespace, the command topic under its new name, nothing in the root namespace
    for t in NAMESPACED_TOPICS:
        assert NAMESPACE + t.name in names and t.name not in names, (t.name, sorted(names))
    assert f'{NAMESPACE}/{REMAP[1]}' in names and NAMESPACE + topics.CONTROLLER_COMMAND.name not in names
    assert 'scenario closing' in logs['reference']                     # the params file's section applied
    # /m1/diagnostics: once a second a status of every node, named by its full name, running; the rack's ticks go on
    running = {}
    for name, _, values in probe.diagnostics:
        if values['state'] == 'running':
            running.setdefault(name, []).append(values)
    assert set(running) == full_names, sorted({n for n, _, _ in probe.diagnostics})
    rack = running[f'{NAMESPACE}/io_rack']
    assert max(int(v['last_tick']) for v in rack) > 0 and 'commands_received' in rack[-1], rack[-1]
    ticks = [int(row[TICK]) for row in probe.valve]
    assert ticks[-1] - ticks[0] > 150                                  # the loop ran
    assert alive == {exe: True for _, exe in NODES}, (alive, tail)
    assert codes == {exe: 0 for _, exe in NODES}, (codes, tail)
    for exe, text in logs.items():
        assert 'Traceback' not in text and 'FATAL' not in text, (exe, text[-1500:])


def test_namespaced_lockstep_graph_clocked_by_the_clock_master_there_is_the_simulated_closing(colcon_install, tmp_path):
    """Lockstep under /m1: the nodes started with `-r __ns:=/m1 -r /clock:=/m1/clock -p use_sim_time:=true` and
    `ros2 run clamp_harness clock --namespace /m1`: the clock master finds them there, clocks them on /m1/clock and
    records a full closing that `clamp compare` finds identical to `clamp simulate closing` (the bag keeps the
    table's names); nothing of the graph is in the root namespace."""
    with reserved_domain_id() as domain_id:
        env = sourced_environment(colcon_install, domain_id)
        probe = Probe(domain_id, env)
        clock = subprocess.Popen([str(colcon_install / 'clamp_harness' / 'lib' / 'clamp_harness' / 'clock'),
                                  '--namespace', NAMESPACE, '--bag', str(tmp_path / 'attached'), '--wait', '90',
                                  '--json'], env=env, stdout=subprocess.PIPE, stderr=(tmp_path / 'clock.err').open('w'),
                                 cwd=ROOT, text=True)
        procs = []
        try:
            # no remapped link: the clock master waits for the table's names (under the namespace)
            procs = _start(colcon_install, env, tmp_path, ('-p', 'use_sim_time:=true',
                                                           '-r', f'/clock:={NAMESPACE}/clock'), remap=False)
            out, _ = clock.communicate(timeout=300)
            names = probe.topic_names()
        finally:
            if clock.poll() is None:
                clock.kill()
            codes = _sigint_all(procs)
            probe.close()
    logs = _logs(tmp_path)
    assert clock.returncode == 0, ((tmp_path / 'clock.err').read_text()[-1500:],
                                   {exe: text[-600:] for exe, text in logs.items()})
    result = json.loads(out)
    assert result['stopped_by'] == '/reference/setpoint:done' and result['ticks'] > 2000, result
    assert f'{NAMESPACE}/clock' in names and topics.IO_VALVE.name not in names, sorted(names)
    assert codes == {exe: 0 for _, exe in NODES}, codes
    assert_same_as_simulated_closing(tmp_path / 'attached', tmp_path / 'sim', result['ticks'])
