"""Linux process control of a graph run: the node processes (process groups, logs, parameters file), and in real
time their SCHED_FIFO priority, CPU placement and the loop CPU's idle polling. Moved out of launcher.py."""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import yaml

from clamp_io.lifecycle import LOOP_CPU, planned_cpu  # noqa: F401  (LOOP_CPU re-exported: the launcher's)
from .launch_config import CONTAINER, NodeSpec, graph_clock_topic
from .topic_table import CLOCK_TOPIC

_PR_SET_PDEATHSIG = 1


# ------------------------------------------------------------------------------------- processes
def _die_with_parent() -> None:
    """preexec: the child gets SIGTERM if the harness dies (no orphans even after SIGKILL)."""
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def realtime_cpus(node_name: str) -> set | None:
    """CPU of a node in a real-time run; None on a single-CPU machine. The plan is clamp_io.lifecycle.planned_cpu
    (a node started on its own pins itself by it): the rack and both partners its watchdogs watch (plant: analog,
    controller: commands) share LOOP_CPU, which polls when idle (cpu_latency_request); the reference and the
    recorder the last CPU. Measured here (2 cores): a CPU the hypervisor withdraws for 5 ms or more freezes a
    co-located pair together (the watchdogs count executed periods), while a pair split over two CPUs trips
    (closings completed: 5 of 10 co-located, 1 of 5 with the controller on the other CPU; see planned_cpu)."""
    cpu = planned_cpu(node_name, os.cpu_count() or 1)
    return None if cpu is None else {cpu}


@contextmanager
def cpu_latency_request(wanted: bool = True, cpus=(LOOP_CPU,)) -> Iterator[bool]:
    """Keep the loop's CPU out of its idle halt for a real-time run (per-CPU PM QoS resume latency 'n/a':
    the idle loop polls), restoring the old setting afterwards. Measured on this VM (haltpoll cpuidle), a bare
    1 kHz SCHED_FIFO loop on that CPU: wake-up 76 -> 20 us late (median), p99 0.9 -> 0.03 ms, none over
    0.5 ms in 15 s (benchmarks/vcpu_stalls.py). Only that CPU: with every CPU polling (/dev/cpu_dma_latency 0)
    the hypervisor takes a CPU away for up to 100 ms several times in 15 s. Yields False when not
    permitted or not wanted."""
    saved = {}
    if wanted:
        for cpu in cpus:
            path = Path(f'/sys/devices/system/cpu/cpu{cpu}/power/pm_qos_resume_latency_us')
            try:
                old = path.read_text().strip()
                path.write_text('n/a')
            except OSError:
                continue
            saved[path] = old
    try:
        yield bool(saved)
    finally:
        for path, old in saved.items():
            try:
                path.write_text(old)
            except OSError:
                pass


def set_realtime_priority(pid: int, priority: int) -> int:
    """SCHED_FIFO at `priority` for a real-time run (as ros2_control's RT loop; needs root or
    CAP_SYS_NICE); returns the priority set, 0 when not permitted or not asked (the run goes on).

    Every node, the rack's clock thread and every harness thread run at the one level `rt_priority`: equal
    FIFO priorities do not preempt each other, so on the shared loop CPU each thread runs its bounded work
    per period in turn and none is starved while the host slows the CPU; the watchdogs count executed rack
    periods, so a slowed loop is late (reported) rather than tripped. Measured on this VM
    (`benchmarks/realtime_runs.py --runs 10`, 2026-12-13): one level 9 of 10 closings clean, then 10 of 10;
    plant and rack clock 5 above the controller 6 of 8 (the lower one starved for 5 ms while the host
    slowed the CPU 2-10x); plant and controller above the rack 5 of 10 (its callbacks starved)."""
    if priority <= 0:
        return 0
    try:
        os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError):
        return 0
    return priority


def leave_loop_cpu(pid: int) -> None:
    """Before an injected SIGKILL/SIGINT in real time: every thread of `pid` to SCHED_OTHER, off LOOP_CPU. The
    fault is the node's loss to the graph; the kernel's teardown of a dying 70 MB Python process runs in its own
    context, and at SCHED_FIFO on the loop CPU it held the I/O rack's clock thread off for 3-4 ms (measured
    2026-12-13: rack ticks 1001-1003 not executed after the plant's kill at 1000, the analog trip at 1009
    instead of 1006)."""
    n = os.cpu_count() or 1
    others = {c for c in range(n) if c != LOOP_CPU} or {LOOP_CPU}
    for tid in process_threads(pid):
        try:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
        _set_affinity(tid, others)


def process_threads(pid: int | str = 'self') -> list[int]:
    """The thread ids of process `pid` (default this one; Linux /proc; elsewhere just the process itself,
    0 = the calling thread)."""
    try:
        return [int(t) for t in os.listdir(f'/proc/{pid}/task')]
    except OSError:
        return [0 if pid == 'self' else int(pid)]


def _set_affinity(tid: int, cpus) -> None:
    try:
        os.sched_setaffinity(tid, cpus)
    except OSError:          # a thread that ended meanwhile
        pass


class NodeProcess:
    """One child process in its own process group, output to a log file."""

    def __init__(self, spec: NodeSpec, argv: list[str], env: Mapping[str, str], log_path: Path,
                 rt_priority: int = 0, cpus: set | None = None) -> None:
        self.spec = spec
        self.log_path = log_path
        self._log = log_path.open('wb')

        def child_setup() -> None:
            _die_with_parent()
            if cpus:                     # before exec: every thread of the node (DDS ones too) inherits it
                try:
                    os.sched_setaffinity(0, cpus)
                except OSError:
                    pass
        self.popen = subprocess.Popen(argv, env=dict(env), stdout=self._log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, start_new_session=True,
                                      preexec_fn=child_setup)
        self.rt_priority = set_realtime_priority(self.popen.pid, rt_priority)

    @property
    def name(self) -> str:
        return self.spec.name

    def poll(self) -> int | None:
        return self.popen.poll()

    def rss_mb(self) -> float | None:
        """Resident memory of the running node [MB] (/proc; None once it has exited)."""
        try:
            for line in Path(f'/proc/{self.popen.pid}/status').read_text().splitlines():
                if line.startswith('VmRSS:'):
                    return round(int(line.split()[1]) / 1024.0, 1)
        except OSError:
            return None
        return None

    def describe_exit(self) -> str:
        code = self.popen.returncode
        if code is None:
            return 'running'
        if code < 0:
            return f'killed by {signal.Signals(-code).name}'
        return f'exited with code {code}'

    def tail(self, lines: int = 8) -> str:
        try:
            text = self.log_path.read_text(errors='replace').rstrip().splitlines()
        except OSError:
            return ''
        return '\n'.join(text[-lines:])

    def stop(self, grace_s: float = 3.0) -> None:
        """SIGINT to the process group, SIGKILL after grace_s; always reaps."""
        if self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
            try:
                self.popen.wait(grace_s)
            except subprocess.TimeoutExpired:
                pass
        try:  # also members of the group that outlived the leader
            os.killpg(self.popen.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            self.popen.wait(grace_s)
        except subprocess.TimeoutExpired:
            pass
        self._log.close()


def namespace_args(namespace: str, sim_time: bool) -> list[str]:
    """The remapping arguments that put a node under the graph's namespace ('' = none): `__ns`, and in lockstep its
    /clock to the graph's own (launch_config.graph_clock_topic)."""
    if not namespace:
        return []
    out = ['-r', f'__ns:={namespace}']
    if sim_time:
        out += ['-r', f'{CLOCK_TOPIC}:={graph_clock_topic(namespace)}']
    return out


def node_argv(spec: NodeSpec, params_file: Path, sim_time: bool, namespace: str = '') -> list[str]:
    return [*spec.command, '--ros-args', '-p', f'use_sim_time:={"true" if sim_time else "false"}',
            '--params-file', str(params_file), '-r', f'__node:={spec.name}', *namespace_args(namespace, sim_time)]


def write_params_file(path: Path, nodes: Sequence[NodeSpec], common: Mapping[str, Any], namespace: str = '') -> None:
    """One ROS 2 parameter file with a section per node, keyed by its full name (node parameters; the run's common
    ones, such as the real-time epoch, override a node's default)."""
    doc = {f'{namespace}/{n.name}': {'ros__parameters': {**dict(n.parameters), **common}} for n in nodes}
    path.write_text(yaml.safe_dump(doc, sort_keys=True))
