"""The four nodes started one by one from a colcon install, as `ros2 run` starts them (install/<pkg>/lib/<pkg>/<exe>
with the sourced environment, `use_sim_time:=true`, one params file, no start time), and the clock-master
executable `clamp_harness clock`: every start order forms the graph and runs, a full closing recorded this way
is the bag `clamp simulate` records, sample for sample, and SIGINT ends every node cleanly."""
from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from clamp_harness.launcher import graph_environment, reserved_domain_id

ROOT = Path(__file__).resolve().parents[2]
NODES = (('clamp_io', 'io_rack'), ('clamp_plant', 'plant'), ('clamp_reference', 'reference'),
         ('clamp_controller', 'controller'))
ORDERS = list(itertools.permutations(range(len(NODES))))
# the CI test starts the rotations (each node once first and once last); benchmarks/ros2_run_orders.py runs all 24
ROTATIONS = [tuple((i + r) % len(NODES) for i in range(len(NODES))) for r in range(len(NODES))]
PARAMS = ROOT / 'config' / 'closing.yaml'


def sourced_environment(install: Path, domain_id: int) -> dict:
    """What `source install/setup.bash` (and the run's own domain) give a shell."""
    env = graph_environment(domain_id)
    prefixes = [install / pkg for pkg, _ in NODES] + [install / 'clamp_analysis', install / 'clamp_harness',
                                                     install / 'clamp_interfaces']
    sites = [str(p) for prefix in prefixes for p in prefix.glob('lib/python*/site-packages')]
    env['PYTHONPATH'] = os.pathsep.join(sites + [env.get('PYTHONPATH', '')])
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(str(p) for p in prefixes)
    # the message package's typesupport libraries (colcon's setup puts install/clamp_interfaces/lib there)
    env['LD_LIBRARY_PATH'] = os.pathsep.join([str(install / 'clamp_interfaces' / 'lib'), env.get('LD_LIBRARY_PATH', '')])
    env['PATH'] = f'{Path(sys.executable).parent}{os.pathsep}{env.get("PATH", "")}'
    env.pop('CLAMP_PURE_PYTHON', None)
    return env


def start_node(install: Path, pkg: str, exe: str, env: dict, log: Path, extra=()) -> subprocess.Popen:
    path = install / pkg / 'lib' / pkg / exe
    assert path.exists(), f'{pkg}/{exe} is not where ros2 run finds it'
    return subprocess.Popen([str(path), '--ros-args', '-p', 'use_sim_time:=true', '--params-file', str(PARAMS),
                             *extra], env=env, stdout=log.open('w'), stderr=subprocess.STDOUT, cwd=ROOT)


def run_attached(install: Path, order, bag: Path, tmp: Path, max_ticks: int, extra=(), linger_s: float = 0.0) -> dict:
    """The clock master first, then the nodes in `order` (``extra``: more --ros-args); its JSON result, which nodes
    were still running ``linger_s`` after it ended (`alive`), and the nodes' exit codes (SIGINT to those running)."""
    with reserved_domain_id() as domain_id:
        env = sourced_environment(install, domain_id)
        clock = subprocess.Popen([str(install / 'clamp_harness' / 'lib' / 'clamp_harness' / 'clock'), '--bag',
                                  str(bag), '--max-ticks', str(max_ticks), '--wait', '90', '--json'],
                                 env=env, stdout=subprocess.PIPE, stderr=(tmp / 'clock.err').open('w'), cwd=ROOT,
                                 text=True)
        nodes = []
        try:
            for i in order:
                pkg, exe = NODES[i]
                nodes.append((exe, start_node(install, pkg, exe, env, tmp / f'{exe}.log', extra)))
                time.sleep(0.2)
            out, _ = clock.communicate(timeout=300)
            deadline = time.monotonic() + linger_s
            while time.monotonic() < deadline and any(proc.poll() is None for _, proc in nodes):
                time.sleep(0.1)
        finally:
            alive = {exe: proc.poll() is None for exe, proc in nodes}
            for _, proc in nodes:
                proc.send_signal(signal.SIGINT)
            codes = {}
            for exe, proc in nodes:
                try:
                    codes[exe] = proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    codes[exe] = 'hung'
            if clock.poll() is None:
                clock.kill()
    logs = {exe: (tmp / f'{exe}.log').read_text() for _, exe in NODES}
    assert clock.returncode == 0, (clock.returncode, order, (tmp / 'clock.err').read_text()[-1500:],
                                   {exe: text[-800:] for exe, text in logs.items()})
    return {'result': json.loads(out), 'codes': codes, 'logs': logs, 'alive': alive}


def check_start_order(install: Path, order, tmp: Path) -> None:
    """One start order: the graph forms and runs 20 ticks, SIGINT ends every node with exit 0 and no traceback."""
    run = run_attached(install, order, tmp / 'bag', tmp, max_ticks=20)
    assert run['result']['ticks'] == 20, (order, run['result'])
    assert run['result']['stopped_by'] == 'max_ticks'
    assert run['result']['messages']['/io/valve'] == 20, run['result']['messages']
    assert run['codes'] == {exe: 0 for _, exe in NODES}, (order, run['codes'])
    for exe, text in run['logs'].items():
        assert 'Traceback' not in text and 'FATAL' not in text, (order, exe, text[-1500:])


def test_each_node_started_first_and_last_forms_the_graph_and_sigint_ends_every_node_cleanly(colcon_install,
                                                                                             tmp_path):
    for n, order in enumerate(ROTATIONS):
        tmp = tmp_path / f'order{n}'
        tmp.mkdir()
        check_start_order(colcon_install, order, tmp)


@pytest.mark.parametrize('order,on_done', [(ORDERS[0], 'hold'), (ORDERS[11], 'exit'), (ORDERS[23], 'hold')])
def test_a_closing_of_user_started_nodes_is_the_simulated_closing_sample_for_sample(colcon_install, tmp_path,
                                                                                     order, on_done):
    extra = () if on_done == 'hold' else ('-p', 'on_done:=exit')       # hold: the default
    run = run_attached(colcon_install, order, tmp_path / 'attached', tmp_path, max_ticks=15_000, extra=extra,
                       linger_s=5.0)
    assert run['result']['stopped_by'] == '/reference/setpoint:done'
    # after the scenario every node reported done; on_done hold: all still up 5 s later (SIGINT ended them, exit 0);
    # exit: all ended by themselves within those 5 s, exit 0
    for exe, text in run['logs'].items():
        assert f'on_done {on_done}' in text and 'Traceback' not in text, (exe, text[-1200:])
    assert run['alive'] == {exe: on_done == 'hold' for _, exe in NODES}, run['alive']
    assert run['codes'] == {exe: 0 for _, exe in NODES}, run['codes']
    assert_same_as_simulated_closing(tmp_path / 'attached', tmp_path / 'sim', run['result']['ticks'])


def assert_same_as_simulated_closing(attached_bag: Path, sim_bag: Path, ticks: int) -> None:
    """`clamp simulate closing` with the same params file, then `clamp compare` against the attached graph's bag:
    identical in every signal, one valve sample per tick of the attached run."""
    clamp = [sys.executable, '-m', 'clamp_harness.cli']
    sim = subprocess.run(clamp + ['simulate', 'closing', '--params', str(PARAMS), '--bag', str(sim_bag), '--json'],
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert sim.returncode == 0, sim.stderr[-1500:]
    cmp = subprocess.run(clamp + ['compare', str(sim_bag), str(attached_bag), '--json'],
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert cmp.returncode == 0, cmp.stderr[-1500:]
    result = json.loads(cmp.stdout)
    assert result['identical'], {k: v for k, v in result['signals'].items() if v.get('max_abs')}
    assert result['signals']['/io/valve/valve_v']['samples'] == ticks
