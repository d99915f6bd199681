"""Run the node graph, one OS process per node, with the harness as clock master and recorder.

Graph protocol (DESIGN.md): in lockstep the harness publishes /clock = k ms, waits until every node
has published its tick-k answers (NodeSpec.answers; the `tick` field of the Float64MultiArray layout
in clamp_io.topics) and only then publishes k+1. A node that does not answer within
`tick_timeout_s` (1 s wall) or whose process exits is named, the others are stopped and the run
fails (RunFailed, exit 1); the bag is closed and readable in every case. SIGINT/SIGTERM to the
harness stop every child (process groups), finalize the bag and raise Interrupted (exit 1).

Fault injection (LaunchConfig.faults, NodeFault): a node is sent SIGKILL or SIGINT at a given simulated
(lockstep) or wall (real time, since the epoch) time. The run then fails naming that node, at once or --
with ``linger_s`` -- after recording the rest of the graph for that long (e.g. the I/O rack's watchdog
and the plant coasting after the controller died). The faults are recorded in /run/config.

Each run uses one ROS_DOMAIN_ID (1..100) derived from the harness PID and reserved with a lock file
so that parallel runs do not see each other; discovery is restricted to localhost.
"""
from __future__ import annotations

import ctypes
import fcntl
import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import yaml

from clamp_io.schedule import WAIT_FOR_PEERS_PARAM, GraphFormation
from clamp_io.topics import HARNESS_NODE, LOOP_NODES

from .bags import BagRecorder
from .container import DESIGNS, REALTIME_DESIGN
from .errors import ConfigError, Interrupted, RunFailed
from .fields import NS_PER_TICK, array_labels, parse_raw, tick_of
from .rt_cause import parse_steal
from .timing import TimingRow, lockstep_timing, realtime_timing
from .topic_table import CLOCK_TOPIC, FLOAT64_ARRAY, GRAPH_READY_TOPIC, TIMING_TOPIC, TopicSpec, project_topics

MODES = ('lockstep', 'realtime')
CONTAINER = 'loop'                   # the composed process's name in the run (logs, failures, CPU plan)
DOMAIN_LOCK_DIR = Path('/tmp')
_PR_SET_PDEATHSIG = 1


@dataclass(frozen=True)
class NodeSpec:
    """One node process: ROS node name, argv before --ros-args, per-tick answers, subscriptions.

    On /clock k the harness waits for a message with tick >= k + answer_offsets.get(topic, 0) on every
    topic of `answers` (the plant answers /clock k with /plant/analog tick k+1 = y(t_{k+1})).
    """

    name: str
    command: tuple[str, ...]
    answers: tuple[str, ...]
    listens: tuple[str, ...] = (CLOCK_TOPIC,)
    parameters: Mapping[str, Any] = field(default_factory=dict)
    answer_offsets: Mapping[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ConfigError(f'node name {self.name!r} is not a valid ROS node name')
        if not self.command:
            raise ConfigError(f'node {self.name}: empty command')


def module_node(name: str, module: str, answers: Sequence[str], listens: Sequence[str] = (CLOCK_TOPIC,),
                parameters: Mapping[str, Any] | None = None,
                answer_offsets: Mapping[str, int] | None = None) -> NodeSpec:
    """A node started as `python -m <module>` with the harness's interpreter."""
    return NodeSpec(name, (sys.executable, '-m', module), tuple(answers), tuple(listens),
                    dict(parameters or {}), dict(answer_offsets or {}))


def with_parameters(spec: NodeSpec, parameters: Mapping[str, Any]) -> NodeSpec:
    """The same node with (more) parameters."""
    return replace(spec, parameters={**dict(spec.parameters), **dict(parameters)})


# The real nodes of the project (package node modules expose main() and run it under __main__).
# io_rack: /io/measurement is recorded but not awaited (fault injection may drop a telegram).
# plant: /plant/analog tick k is y(t_k): the sample y(t_0) goes out on /clock 0, the answer to
# /clock k (after integrating V_k) is tick k+1.
NODE_TABLE: tuple[NodeSpec, ...] = (
    module_node('io_rack', 'clamp_io.node', ('/io/valve',),
                (CLOCK_TOPIC, '/plant/analog', '/controller/command')),
    module_node('plant', 'clamp_plant.node', ('/plant/analog',), (CLOCK_TOPIC, '/io/valve'),
                answer_offsets={'/plant/analog': 1}),
    module_node('reference', 'clamp_reference.node', ('/reference/setpoint',),
                (CLOCK_TOPIC, '/io/measurement')),
    module_node('controller', 'clamp_controller.node', ('/controller/command',),
                (CLOCK_TOPIC, '/io/measurement', '/reference/setpoint')),
)


KILL_SIGNALS = ('SIGKILL', 'SIGINT', 'SIGTERM')


@dataclass(frozen=True)
class NodeFault:
    """Send ``signal`` to node ``node`` at ``at_s`` (lockstep: simulated time, tick round(at_s / 1 ms);
    real time: wall time since the epoch); keep the run going for ``linger_s`` after it."""

    node: str
    at_s: float
    signal: str = 'SIGKILL'
    linger_s: float = 0.0

    def __post_init__(self) -> None:
        if self.signal not in KILL_SIGNALS:
            raise ConfigError(f'fault signal must be one of {", ".join(KILL_SIGNALS)}, not {self.signal!r}')
        if not (self.at_s >= 0.0 and self.linger_s >= 0.0):
            raise ConfigError(f'fault times must be >= 0: at_s={self.at_s}, linger_s={self.linger_s}')

    @classmethod
    def parse(cls, text: str, linger_s: float = 0.0) -> 'NodeFault':
        """'NODE:T' or 'NODE:T:SIGNAL' (the --kill option)."""
        parts = text.split(':')
        if len(parts) not in (2, 3):
            raise ConfigError(f'--kill {text!r}: expected NODE:T or NODE:T:SIGNAL')
        try:
            at_s = float(parts[1])
        except ValueError:
            raise ConfigError(f'--kill {text!r}: time {parts[1]!r} is not a number') from None
        return cls(parts[0], at_s, parts[2] if len(parts) == 3 else 'SIGKILL', linger_s)


@dataclass
class LaunchConfig:
    """Everything one graph run needs."""

    bag: Path
    mode: str = 'lockstep'
    nodes: Sequence[NodeSpec] = NODE_TABLE
    topics: Sequence[TopicSpec] | None = None          # recorded topics (default: project table)
    max_ticks: int = 10_000
    stop_topic: str | None = '/reference/setpoint'     # the run ends after the tick where
    stop_field: str | None = 'done'                    # stop_topic's stop_field >= 0.5
    run_config: Mapping[str, Any] = field(default_factory=dict)
    machine: Mapping[str, Any] = field(default_factory=dict)
    tick_timeout_s: float = 1.0
    discovery_timeout_s: float = 30.0
    settle_s: float = 0.3
    startup_s: float = 5.0                             # real time: epoch = launch + startup_s
    clock_driver: Callable[[int], Sequence[tuple[str, Any]]] | None = None  # play: extra msgs per tick
    publish_topics: Sequence[str] = ()                 # topics the clock_driver publishes
    domain_id: int | None = None                       # None: reserve a free one (1..100) for the run
    pace_s: float = 0.0                                # lockstep: at least this wall time per tick
    rt_priority: int = 50                              # real time: SCHED_FIFO priority of the nodes (0: off)
    cpu_latency: bool = True                           # real time: the loop's CPU polls when idle (cpu_latency_request)
    log: Callable[[str], None] = lambda text: print(text, file=sys.stderr, flush=True)
    faults: Sequence[NodeFault] = ()                   # nodes killed/stopped mid-run
    attach: bool = False                               # clock and record a graph the user started (`clock`):
    #                                                    no node processes, the environment's domain and DDS set-up
    design: str | None = None                          # DESIGNS; None: REALTIME_DESIGN in real time without faults

    def __post_init__(self) -> None:
        self.bag = Path(self.bag)
        if self.mode not in MODES:
            raise ConfigError(f'--mode must be one of {", ".join(MODES)}, not {self.mode!r}')
        if self.max_ticks <= 0:
            raise ConfigError(f'max_ticks must be positive, got {self.max_ticks}')
        names = [n.name for n in self.nodes]
        if len(set(names)) != len(names):
            raise ConfigError(f'node names must be unique: {names}')
        for fault in self.faults:
            if fault.node not in names:
                raise ConfigError(f'fault for unknown node {fault.node!r}; nodes are {", ".join(names)}')
        if self.attach and (self.mode != 'lockstep' or self.faults):
            raise ConfigError('an attached graph (nodes started by the user) is clocked in lockstep, without '
                              'injected faults')
        if self.design is not None and self.design not in DESIGNS:
            raise ConfigError(f'--design must be one of {", ".join(DESIGNS)}, not {self.design!r}')
        if self.design == 'composed':
            if self.mode != 'realtime':
                raise ConfigError('--design composed is a real-time design (lockstep runs one process per node)')
            if self.faults:
                raise ConfigError('--design composed runs the nodes in one process, so an injected fault cannot '
                                  'kill one node: use --design processes with --kill')
            if sorted(names) != sorted(LOOP_NODES):
                raise ConfigError(f'--design composed runs the loop\'s nodes {", ".join(LOOP_NODES)}, not {names}')

    @property
    def resolved_design(self) -> str:
        """The design this run uses."""
        if self.design is not None:
            return self.design
        if self.mode != 'realtime' or self.faults or self.attach or sorted(n.name for n in self.nodes) != sorted(LOOP_NODES):
            return 'processes'
        return REALTIME_DESIGN


@dataclass
class LaunchResult:
    bag: str
    mode: str
    ticks: int
    timing: dict[str, Any]
    messages: dict[str, int]
    domain_id: int
    stopped_by: str
    timing_rows: list = field(default_factory=list)        # real time: the nodes' /diagnostics/timing rows
    steal_samples: list = field(default_factory=list)      # real time: (ns since the epoch, loop CPU steal ns)


# ------------------------------------------------------------------------------------ domain ids
@contextmanager
def reserved_domain_id(preferred: int | None = None) -> Iterator[int]:
    """A ROS_DOMAIN_ID in 1..100 (from the PID) held by an flock for the duration of the run.

    `preferred` (e.g. the domain of a graph that runs already) is used as is, without a lock.
    """
    if preferred is not None:
        yield int(preferred)
        return
    start = os.getpid() % 100 + 1
    for offset in range(100):
        candidate = (start - 1 + offset) % 100 + 1
        path = DOMAIN_LOCK_DIR / f'clamp_ros_domain_{candidate}.lock'
        handle = path.open('a')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        try:
            yield candidate
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
        return
    raise RunFailed('no free ROS_DOMAIN_ID in 1..100 (100 clamp runs in parallel?)')


# Fast DDS profile of the graph's participants (nodes and harness): UDPv4 on loopback, discovery by unicast to
# 127.0.0.1, no shared-memory transport (the file says why: a SIGKILLed peer stalled a survivor's writer 1 s on CI).
# rmw_fastrtps adds SHM itself under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, so the range is SYSTEM_DEFAULT
# (rmw leaves the profile alone) and the profile confines discovery and traffic to the host.
GRAPH_DDS_PROFILE = Path(__file__).with_name('data') / 'fastdds_graph.xml'


def graph_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    env = dict(os.environ if base is None else base)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='SYSTEM_DEFAULT',
               FASTRTPS_DEFAULT_PROFILES_FILE=str(GRAPH_DDS_PROFILE), PYTHONUNBUFFERED='1')
    # ROS_LOCALHOST_ONLY is deprecated in Jazzy (a warning per process) and would make rmw add SHM again;
    # static peers are the profile's.
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.pop('ROS_STATIC_PEERS', None)
    return env


@contextmanager
def _environment_domain() -> Iterator[int]:
    """The ROS_DOMAIN_ID of this process's environment (0 when unset): the domain of a graph the user started."""
    text = os.environ.get('ROS_DOMAIN_ID', '0') or '0'
    if not text.isdigit() or not 0 <= int(text) <= 232:
        raise ConfigError(f'ROS_DOMAIN_ID must be a whole number in 0..232, got {text!r}')
    yield int(text)


@contextmanager
def _harness_environment(env: Mapping[str, str]) -> Iterator[None]:
    keys = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOCALHOST_ONLY', 'ROS_STATIC_PEERS',
            'FASTRTPS_DEFAULT_PROFILES_FILE')
    saved = {k: os.environ.get(k) for k in keys}
    try:
        for key in keys:
            if key in env:
                os.environ[key] = env[key]
            else:
                os.environ.pop(key, None)
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


# ------------------------------------------------------------------------------------- processes
def _die_with_parent() -> None:
    """preexec: the child gets SIGTERM if the harness dies (no orphans even after SIGKILL)."""
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def realtime_cpus(node_name: str) -> set | None:
    """CPU of a node in a real-time run; None on a single-CPU machine. The rack and both partners its
    watchdogs watch (plant: analog, controller: commands) share LOOP_CPU, which polls when idle
    (cpu_latency_request); the reference and the recorder the last CPU. Measured here (2 cores): a CPU the
    hypervisor withdraws for 5 ms or more freezes a co-located pair together (the watchdogs count executed
    periods), while a pair split over two CPUs trips (closings completed: 5 of 10 co-located, 1 of 5 with the
    controller on the other CPU)."""
    n = os.cpu_count() or 1
    if n < 2:
        return None
    plan = {'io_rack': LOOP_CPU, 'plant': LOOP_CPU, 'controller': LOOP_CPU, 'reference': 1, 'harness': n - 1,
            CONTAINER: LOOP_CPU}
    return {plan[node_name] % n} if node_name in plan else None


LOOP_CPU = 0   # real time: the CPU of the loop's watchdog pairs (rack + plant + controller), kept polling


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


def node_argv(spec: NodeSpec, params_file: Path, sim_time: bool) -> list[str]:
    return [*spec.command, '--ros-args', '-p', f'use_sim_time:={"true" if sim_time else "false"}',
            '--params-file', str(params_file), '-r', f'__node:={spec.name}']


def write_params_file(path: Path, nodes: Sequence[NodeSpec], common: Mapping[str, Any]) -> None:
    """One ROS 2 parameter file with a section per node (node parameters; the run's common ones, such as
    the real-time epoch, override a node's default)."""
    doc = {f'/{n.name}': {'ros__parameters': {**dict(n.parameters), **common}} for n in nodes}
    path.write_text(yaml.safe_dump(doc, sort_keys=True))


# ---------------------------------------------------------------------------------- signal guard
class _SignalGuard:
    """Turns SIGINT/SIGTERM into a flag checked by the loop (main thread only)."""

    def __init__(self) -> None:
        self.received: int | None = None
        self._saved: dict[int, Any] = {}

    def __enter__(self) -> '_SignalGuard':
        import threading  # noqa: PLC0415
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._saved[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, _frame: object) -> None:
        self.received = signum

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._saved.items():
            signal.signal(sig, handler)

    def check(self) -> None:
        if self.received is not None:
            raise Interrupted(f'harness received {signal.Signals(self.received).name}: run stopped')


SignalGuard = _SignalGuard      # the same SIGINT/SIGTERM semantics for every command (clamp_harness.cli)


# ------------------------------------------------------------------------------------ the master
def _msg_class(msg_type: str):
    import importlib  # noqa: PLC0415
    pkg, _, name = msg_type.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def _rclpy_qos(spec: TopicSpec):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: PLC0415
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(spec.depth, 100),
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.latched
                      else DurabilityPolicy.VOLATILE)


def make_executor(context):
    """rclpy's C++ EventsExecutor when available (several times less overhead per callback)."""
    try:
        from rclpy.experimental import EventsExecutor  # noqa: PLC0415
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor  # noqa: PLC0415
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


class ClockMaster:
    """The harness node: /clock publisher, recorder subscriptions, per-tick answer bookkeeping."""

    def __init__(self, context, topics: Sequence[TopicSpec], recorder: BagRecorder, nodes: Sequence[NodeSpec],
                 mode: str, stop_topic: str | None, stop_field: str | None,
                 publish_topics: Sequence[str] = ()) -> None:
        import rclpy  # noqa: PLC0415
        from clamp_io import endpoints  # noqa: PLC0415  (rclpy-dependent)
        from rclpy.serialization import deserialize_message, serialize_message  # noqa: PLC0415
        from rosgraph_msgs.msg import Clock  # noqa: PLC0415
        self._endpoints = endpoints
        self._serialize = serialize_message
        self._deserialize = deserialize_message
        self._clock_cls = Clock
        self.node = rclpy.create_node(HARNESS_NODE, context=context,
                                      start_parameter_services=False, enable_rosout=False)
        self.executor = make_executor(context)
        self.executor.add_node(self.node)
        self.recorder = recorder
        self.mode = mode
        self.current_tick = -1
        self.epoch_ns = 0
        self.stop_topic, self.stop_field = stop_topic, stop_field
        self.stop_requested_tick: int | None = None
        self._owner = {t: n.name for n in nodes for t in n.answers}
        self._offset = {t: int(n.answer_offsets.get(t, 0)) for n in nodes for t in n.answers}
        self.seen: dict[str, int] = {}
        self.pending: set[str] = set()
        self.answered_at: dict[int, float] = {}
        self.timing_rows: list[TimingRow] = []
        self.receive_offsets_s: list[float] = []
        self.specs = {t.name: t for t in topics}
        # the loop nodes' /graph/ready reports: a node reports once its own ends of its loop links are matched, so
        # when every node has reported, both ends of every link are (the harness sees only its own ends)
        self.formation = GraphFormation(tuple(n.name for n in nodes if n.name in LOOP_NODES))
        self.publishers: dict[str, Any] = {}
        clock_spec = self.specs.get(CLOCK_TOPIC, TopicSpec(CLOCK_TOPIC, 'rosgraph_msgs/msg/Clock'))
        self.clock_pub = endpoints.create_publisher(self.node, Clock, CLOCK_TOPIC, _rclpy_qos(clock_spec))
        for name in publish_topics:
            self.publisher(self.specs[name])
        self.subscriptions = {}
        for spec in topics:
            if spec.name in (CLOCK_TOPIC, '/run/config'):
                continue
            self.subscriptions[spec.name] = endpoints.create_subscription(
                self.node, _msg_class(spec.msg_type), spec.name, self._callback(spec), _rclpy_qos(spec), raw=True)
        if GRAPH_READY_TOPIC not in self.subscriptions:      # not recorded in this run, still read
            from std_msgs.msg import String  # noqa: PLC0415
            ready = next(t for t in project_topics() if t.name == GRAPH_READY_TOPIC)
            self._ready_sub = endpoints.create_subscription(
                self.node, String, GRAPH_READY_TOPIC, lambda m: self.formation.on_ready(m.data), _rclpy_qos(ready))

    def _callback(self, spec: TopicSpec):
        cls = _msg_class(spec.msg_type)

        def on_message(raw: bytes) -> None:
            # raw CDR: recorded as received (no deserialize/serialize round trip); the few fields the
            # clock master needs are read from it directly (fields.parse_raw) for the 1 kHz topics
            now_ns = time.time_ns()
            msg = parse_raw(spec.msg_type, raw)
            if msg is None:
                msg = self._deserialize(raw, cls)
            tick = tick_of(spec.msg_type, msg, spec.fields)
            if spec.name == GRAPH_READY_TOPIC:
                self.formation.on_ready(msg.data)
            if self.mode == 'lockstep':
                stamp = (tick if tick is not None else max(self.current_tick, 0)) * NS_PER_TICK
            else:
                stamp = now_ns - self.epoch_ns
            if self.recorder.is_open:
                self.recorder.write_raw(spec.name, stamp, raw)
            if spec.name == TIMING_TOPIC and spec.msg_type == FLOAT64_ARRAY:
                labels = array_labels(msg, spec.fields)
                if 'window_ticks' in labels and tick is not None:
                    self.timing_rows.append(TimingRow.from_data(msg.data, labels))
            if spec.name in self._owner and tick is not None:
                self.seen[spec.name] = max(tick, self.seen.get(spec.name, tick))
                if self.mode == 'lockstep' and tick >= self.current_tick + self._offset[spec.name]:
                    self.pending.discard(spec.name)
                elif self.mode == 'realtime':
                    self.receive_offsets_s.append((now_ns - self.epoch_ns) / 1e9 - tick * 1e-3)
            if spec.name == self.stop_topic and self.stop_field and spec.msg_type == FLOAT64_ARRAY:
                labels = array_labels(msg, spec.fields)
                if self.stop_field in labels and msg.data[labels.index(self.stop_field)] >= 0.5:
                    if self.stop_requested_tick is None:
                        self.stop_requested_tick = tick
        return on_message

    def publisher(self, spec: TopicSpec):
        if spec.name not in self.publishers:
            self.publishers[spec.name] = self._endpoints.create_publisher(
                self.node, _msg_class(spec.msg_type), spec.name, _rclpy_qos(spec))
        return self.publishers[spec.name]

    def publish_clock(self, tick: int) -> None:
        from builtin_interfaces.msg import Time  # noqa: PLC0415
        ns = tick * NS_PER_TICK
        msg = self._clock_cls(clock=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000))
        self.current_tick = tick
        self.pending = {t for t in self._owner if self.seen.get(t, -1) < tick + self._offset[t]}
        if self.recorder.is_open:
            self.recorder.write_raw(CLOCK_TOPIC, ns, self._serialize(msg))
        self.clock_pub.publish(msg)

    def spin_once(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def missing_nodes(self) -> dict[str, list[str]]:
        out: dict[str, list[str]] = {}
        for topic in sorted(self.pending):
            out.setdefault(self._owner[topic], []).append(topic)
        return out

    def graph_missing(self, nodes: Sequence[NodeSpec]) -> list[str]:
        """Nodes whose publishers/subscriptions are not yet in the harness's view of the graph."""
        missing = []
        for spec in nodes:
            ok = all(any(i.node_name == spec.name for i in self.node.get_publishers_info_by_topic(t))
                     for t in spec.answers)
            ok = ok and all(any(i.node_name == spec.name
                                for i in self.node.get_subscriptions_info_by_topic(t))
                            for t in spec.listens)
            if not ok:
                missing.append(spec.name)
        if not missing:
            # every endpoint in the graph is matched with the harness's own endpoints
            for topic in {t for n in nodes for t in n.answers}:
                in_graph = len(self.node.get_publishers_info_by_topic(topic))
                if self.subscriptions[topic].get_publisher_count() < in_graph:
                    missing.append(self._owner[topic])
            pubs = {CLOCK_TOPIC: self.clock_pub, **self.publishers}
            for topic, pub in pubs.items():
                if pub.get_subscription_count() < len(self.node.get_subscriptions_info_by_topic(topic)):
                    missing.append(f'subscribers of {topic}')
        return missing

    def not_ready(self) -> list[str]:
        """The loop nodes that have a /graph/ready publisher in the graph but have not reported on it."""
        reporting = {i.node_name for i in self.node.get_publishers_info_by_topic(GRAPH_READY_TOPIC)}
        return [n for n in self.formation.waiting() if n in reporting]

    def destroy(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.shutdown(timeout_sec=0.5)
        self.node.destroy_node()


class GraphRun:
    """One graph run (use run_graph())."""

    def __init__(self, config: LaunchConfig) -> None:
        self.config = config
        self.processes: list[NodeProcess] = []
        self.log = config.log
        self.injected: dict[str, tuple[NodeFault, int, float]] = {}   # node -> (fault, tick, monotonic time)

    def _inject(self, tick: int, t_s: float, epoch_ns: int | None = None) -> None:
        """Send the faults that are due at time t_s (tick; real time: with `epoch_ns` the tick the signal went
        out in, read after sending it -- the timer thread may be late)."""
        for fault in self.config.faults:
            if fault.node in self.injected or t_s < fault.at_s - 1e-9 or not self.processes:
                continue
            proc = next(p for p in self.processes if p.name == fault.node)
            if proc.rt_priority:
                leave_loop_cpu(proc.popen.pid)
            try:
                os.killpg(proc.popen.pid, getattr(signal, fault.signal))
            except ProcessLookupError:
                pass
            if epoch_ns is not None:
                tick = int((time.time_ns() - epoch_ns) // NS_PER_TICK)
            self.injected[fault.node] = (fault, tick, time.monotonic())
            self.log(f'clamp launch: fault injected: {fault.signal} to {fault.node} at tick {tick}')

    def _check_processes(self, tick: int) -> None:
        for proc in self.processes:
            if proc.poll() is not None:
                injected = self.injected.get(proc.name)
                if injected is not None and time.monotonic() - injected[2] < injected[0].linger_s:
                    continue                                   # recording the aftermath of the fault
                tail = proc.tail()
                cause = f' (injected fault: {injected[0].signal} at tick {injected[1]})' if injected else ''
                raise RunFailed(f'node {proc.name} {proc.describe_exit()} at tick {tick}{cause}'
                                + (f'; last output:\n{tail}' if tail else ''), node=proc.name)

    def _wait_discovery(self, master: ClockMaster, guard: _SignalGuard) -> None:
        deadline = time.monotonic() + self.config.discovery_timeout_s
        nodes = self.config.nodes
        if self.config.mode == 'realtime':   # no /clock in real time
            nodes = [replace(n, listens=tuple(t for t in n.listens if t != CLOCK_TOPIC)) for n in nodes]
        missing = [n.name for n in nodes]
        while time.monotonic() < deadline:
            guard.check()
            self._check_processes(-1)
            master.spin_once(0.05)
            missing = self._graph_missing(master, nodes)
            if not missing and self._stays_complete(master, nodes, guard):
                return
        raise RunFailed(f'discovery timed out after {self.config.discovery_timeout_s:.0f} s; '
                        f'not matched: {", ".join(missing)}', node=missing[0] if missing else None)

    def _stays_complete(self, master: ClockMaster, nodes, guard: _SignalGuard) -> bool:
        """The graph stays complete for `settle_s`: the harness sees every endpoint matched with its own, and the
        nodes' matching among themselves (which it cannot see) gets that long to follow."""
        settle_end = time.monotonic() + self.config.settle_s
        while time.monotonic() < settle_end:
            guard.check()
            master.spin_once(0.02)
            if self._graph_missing(master, nodes):
                return False
        return True

    def _graph_missing(self, master: ClockMaster, nodes) -> list[str]:
        """What the graph still lacks before tick 0: endpoints not matched in the harness's view and, in
        lockstep, nodes that report on /graph/ready (the project's nodes) but have not yet: a node reports once its
        own ends of its loop links are matched, and a node that opened its start gate on its own view answers tick
        0 at once, so a peer whose reader has not yet matched that writer would never get the answer (volatile loop
        topics; seen with the controller started first). A node without a /graph/ready publisher (a foreign
        simulator, a test's stand-in) is taken as the harness sees it."""
        missing = master.graph_missing(nodes)
        if missing or self.config.mode != 'lockstep':
            return missing
        if master.formation.mismatch() is not None:
            raise RunFailed(master.formation.mismatch())
        return [f'{n} (not ready on {GRAPH_READY_TOPIC})' for n in master.not_ready()]

    def _lockstep(self, master: ClockMaster, guard: _SignalGuard) -> tuple[int, dict[str, Any], str]:
        cfg = self.config
        trips: list[float] = []
        wall_start = time.perf_counter()
        last_flush = wall_start
        ticks = 0
        stopped_by = 'max_ticks'
        for tick in range(cfg.max_ticks):
            guard.check()
            if cfg.clock_driver is not None:
                for topic, msg in cfg.clock_driver(tick):
                    master.publisher(master.specs[topic]).publish(msg)
            if cfg.pace_s > 0:
                while (wait := wall_start + tick * cfg.pace_s - time.perf_counter()) > 0:
                    master.spin_once(wait)
            if cfg.faults:
                self._inject(tick, tick * NS_PER_TICK * 1e-9)
            t0 = time.perf_counter()
            master.publish_clock(tick)
            # tick 0 waits for every node's StartGate (its links to the other nodes matched) as well
            deadline = t0 + (max(cfg.tick_timeout_s, cfg.discovery_timeout_s) if tick == 0 else cfg.tick_timeout_s)
            while master.pending:
                master.spin_once(0.005)
                now = time.perf_counter()
                if master.pending and now > deadline:
                    self._check_processes(tick)
                    missing = master.missing_nodes()
                    names = ', '.join(f'{n} ({", ".join(t)})' for n, t in missing.items())
                    raise RunFailed(f'tick {tick}: no answer within {cfg.tick_timeout_s:g} s from {names}',
                                    node=next(iter(missing)))
                if guard.received is not None:
                    guard.check()
                if master.pending and now - t0 > 0.05:
                    self._check_processes(tick)
            trips.append(time.perf_counter() - t0)
            ticks = tick + 1
            if t0 - last_flush > 0.5:
                master.recorder.flush()
                self._check_processes(tick)
                last_flush = t0
            if master.stop_requested_tick is not None:
                stopped_by = f'{cfg.stop_topic}:{cfg.stop_field}'
                break
        # collect stragglers (e.g. /plant/state of the last tick) for a moment
        end = time.perf_counter() + 0.05
        while time.perf_counter() < end:
            master.spin_once(0.01)
        return ticks, lockstep_timing(trips, time.perf_counter() - wall_start), stopped_by

    def _realtime(self, master: ClockMaster, guard: _SignalGuard, epoch_ns: int) -> tuple[int, dict, str]:
        cfg = self.config
        # the recorder runs at the nodes' priority: a recorder left at normal (or lower) priority is starved
        # by the loop and loses messages once the 0.1 s QoS history overflows; below them, a node that hogs
        # its CPU would also keep the harness from stopping the run (seen once: 15 min until killed)
        saved_policy = os.sched_getscheduler(0), os.sched_getparam(0)
        saved_cpus = os.sched_getaffinity(0)
        # every thread of the harness, the recorder's DDS threads included: they were started with the node,
        # before this, and a Linux thread keeps its own policy and CPU set (ftrace showed the recorder's
        # shared-memory listener at normal priority on the loop CPU, starved there for up to 0.3 s)
        for tid in process_threads():
            set_realtime_priority(tid, cfg.rt_priority)
            if realtime_cpus('harness'):
                _set_affinity(tid, realtime_cpus('harness'))
        import gc
        gc.collect()
        gc.freeze()
        try:
            with cpu_latency_request(cfg.cpu_latency) as held:
                ticks, timing, stopped_by = self._realtime_run(master, guard, epoch_ns)
            timing['loop_cpu_polling'] = held
            return ticks, timing, stopped_by
        finally:
            for tid in process_threads():
                try:
                    os.sched_setscheduler(tid, *saved_policy)
                except OSError:
                    pass
                _set_affinity(tid, saved_cpus)

    def _realtime_run(self, master: ClockMaster, guard: _SignalGuard, epoch_ns: int) -> tuple[int, dict, str]:
        cfg = self.config
        if time.time_ns() > epoch_ns:
            raise RunFailed(f'discovery took longer than startup_s = {cfg.startup_s} s; raise it')
        while time.time_ns() < epoch_ns:
            guard.check()
            master.spin_once(0.01)
        wall_start = time.perf_counter()
        end_ns = epoch_ns + cfg.max_ticks * NS_PER_TICK
        timers = [threading.Timer(max(0.0, (epoch_ns - time.time_ns()) * 1e-9 + f.at_s),
                                  lambda f=f: self._inject(int(round(f.at_s * 1e3)), f.at_s, epoch_ns))
                  for f in cfg.faults]
        for timer in timers:     # the signal goes out at its wall time, whatever the loop is doing
            timer.daemon = True
            timer.start()
        stopped_by = 'max_ticks'
        last_check = wall_start
        self.steal_samples = []
        while time.time_ns() < end_ns:
            guard.check()
            master.spin_once(0.01 if not cfg.faults else 0.002)
            self._sample_steal(epoch_ns)
            now = time.perf_counter()
            if cfg.faults:
                t_s = (time.time_ns() - epoch_ns) * 1e-9
                if self.injected and now - last_check > 0.02:
                    self._check_processes(int(t_s * 1e3))
            if now - last_check > 0.2:
                self._check_processes(int((time.time_ns() - epoch_ns) // NS_PER_TICK))
                master.recorder.flush()
                last_check = now
            if master.stop_requested_tick is not None:
                stopped_by = f'{cfg.stop_topic}:{cfg.stop_field}'
                break
        for timer in timers:
            timer.cancel()
        wall_s = time.perf_counter() - wall_start
        ticks = min(cfg.max_ticks, int(round(wall_s * 1e3)))
        timing = realtime_timing(master.timing_rows, ticks, wall_s, master.receive_offsets_s)
        if len(self.steal_samples) > 1:      # the host probe's total over the run
            timing['loop_cpu_steal_ms'] = (self.steal_samples[-1][1] - self.steal_samples[0][1]) * 1e-6
        return ticks, timing, stopped_by

    def _sample_steal(self, epoch_ns: int) -> None:
        """The independent host probe of a real-time run: the loop CPU's steal time (/proc/stat), read about every
        10 ms by the harness (on the other CPU); rt_cause tells a host stall by it."""
        try:
            steal = parse_steal(Path('/proc/stat').read_text(), LOOP_CPU)
        except OSError:
            return
        if steal is not None:
            self.steal_samples.append((time.time_ns() - epoch_ns, steal))

    def _start_nodes(self, launch_dir: Path, env: Mapping[str, str], epoch_ns: int) -> None:
        """One process per node, with the run's parameters file (and, in real time, the epoch)."""
        cfg = self.config
        sim_time = cfg.mode == 'lockstep'
        launch_dir.mkdir()
        params_file = launch_dir / 'params.yaml'
        common: dict[str, Any] = {}
        if cfg.mode == 'realtime':
            common['start_time_ns'] = epoch_ns
        if {n.name for n in cfg.nodes} != set(LOOP_NODES):   # not the whole loop (play): no peers to wait for
            common[WAIT_FOR_PEERS_PARAM] = False
        write_params_file(params_file, cfg.nodes, common)
        if cfg.resolved_design == 'composed':    # the four nodes in one process (clamp_harness.container)
            spec = NodeSpec(CONTAINER, (sys.executable, '-m', 'clamp_harness.container'), ())
            argv = [*spec.command, '--ros-args', '-p', 'use_sim_time:=false', '--params-file', str(params_file)]
            self.processes.append(NodeProcess(spec, argv, env, launch_dir / f'{CONTAINER}.log',
                                              rt_priority=cfg.rt_priority, cpus=realtime_cpus(CONTAINER)))
            return
        for spec in cfg.nodes:
            self.processes.append(NodeProcess(spec, node_argv(spec, params_file, sim_time), env,
                                              launch_dir / f'{spec.name}.log',
                                              rt_priority=0 if sim_time else cfg.rt_priority,
                                              cpus=None if sim_time else realtime_cpus(spec.name)))

    def run(self) -> LaunchResult:
        import rclpy  # noqa: PLC0415
        from rclpy.signals import SignalHandlerOptions  # noqa: PLC0415
        cfg = self.config
        BagRecorder.check_new(cfg.bag)
        topics = list(project_topics() if cfg.topics is None else cfg.topics)
        domain = _environment_domain() if cfg.attach else reserved_domain_id(cfg.domain_id)
        with _SignalGuard() as guard, domain as domain_id:
            env = dict(os.environ) if cfg.attach else graph_environment(domain_id)
            epoch_ns = time.time_ns() + int(cfg.startup_s * 1e9)
            run_config = {**dict(cfg.run_config), 'mode': cfg.mode, 'domain_id': domain_id,
                          'nodes': [n.name for n in cfg.nodes],
                          'faults': [vars(f) for f in cfg.faults], 'attached': cfg.attach,
                          'design': cfg.resolved_design,
                          'start_time_ns': epoch_ns if cfg.mode == 'realtime' else None}
            recorder = BagRecorder(cfg.bag, topics=topics, run_config=run_config, machine=cfg.machine)
            recorder.open()
            context = None
            master = None
            try:
                if not cfg.attach:
                    self._start_nodes(cfg.bag / 'launch', env, epoch_ns)
                with _harness_environment(env):
                    context = rclpy.Context()
                    rclpy.init(context=context, domain_id=domain_id,
                               signal_handler_options=SignalHandlerOptions.NO)
                    master = ClockMaster(context, topics, recorder, cfg.nodes, cfg.mode,
                                         cfg.stop_topic, cfg.stop_field, cfg.publish_topics)
                master.epoch_ns = epoch_ns if cfg.mode == 'realtime' else 0
                self.log(f'clamp launch: domain {domain_id}, waiting for {len(cfg.nodes)} nodes'
                         + (f' ({", ".join(n.name for n in cfg.nodes)}, started by the user)' if cfg.attach else ''))
                self._wait_discovery(master, guard)
                self.log(f'clamp launch: graph matched, running {cfg.mode}'
                         + (f' ({cfg.resolved_design})' if cfg.mode == 'realtime' else ''))
                if cfg.mode == 'lockstep':
                    ticks, timing, stopped_by = self._lockstep(master, guard)
                else:
                    ticks, timing, stopped_by = self._realtime(master, guard, epoch_ns)
                timing['rss_mb'] = {p.name: p.rss_mb() for p in self.processes}   # end of run, before stop
                return LaunchResult(str(cfg.bag), cfg.mode, ticks, timing, dict(recorder.counts),
                                    domain_id, stopped_by, list(master.timing_rows) if cfg.mode == 'realtime' else [],
                                    list(getattr(self, 'steal_samples', [])))
            except BaseException:
                recorder.mark_incomplete()      # interrupted or failed: the bag says complete: false
                raise
            finally:
                for proc in self.processes:
                    proc.stop()
                if master is not None:
                    master.destroy()
                if context is not None and context.ok():
                    context.try_shutdown()
                recorder.close()


def run_graph(config: LaunchConfig) -> LaunchResult:
    """Start the graph, run it in lockstep or real time, record everything into config.bag."""
    return GraphRun(config).run()
