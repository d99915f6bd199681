"""What one graph run is: its nodes (NodeSpec, the project's NODE_TABLE), injected faults (NodeFault), the run's
configuration (LaunchConfig, with the real-time design) and its result (LaunchResult). Moved out of launcher.py."""
from __future__ import annotations

import re
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from clamp_io.lifecycle import CONTAINER_NODE
from clamp_io.topics import LOOP_NODES

from .container import DESIGNS, REALTIME_DESIGN
from .errors import ConfigError
from .topic_table import CLOCK_TOPIC, TopicSpec

MODES = ('lockstep', 'realtime')
_NAME_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def namespace_error(namespace: str) -> str | None:
    """Why `namespace` is not a ROS namespace for a graph ('' = the root one; else '/m1', '/plant_a/line2'), or None."""
    if namespace == '':
        return None
    if not namespace.startswith('/') or namespace.endswith('/'):
        return f'namespace {namespace!r} must start with / and not end with one (e.g. /m1)'
    for token in namespace[1:].split('/'):
        if not _NAME_TOKEN.fullmatch(token):
            return (f'namespace {namespace!r}: {token!r} is not a name (letters, digits, _; not starting with a '
                    'digit)')
    return None


def graph_clock_topic(namespace: str) -> str:
    """The /clock of a graph under `namespace`: the global /clock in the root namespace; <namespace>/clock under one
    (a lockstep graph beside another in one domain needs a clock of its own: the launcher remaps the nodes' /clock
    there, `-r /clock:=<namespace>/clock`)."""
    return f'{namespace}{CLOCK_TOPIC}' if namespace else CLOCK_TOPIC
CONTAINER = CONTAINER_NODE           # the composed process's name in the run (logs, failures, CPU plan)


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
    startup_s: float = 10.0                            # real time: epoch = launch + startup_s (5 s: discovery
    #                                                    missed it on this 2-core host under load 16, 2026-12-22)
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
    namespace: str = ''                                # the graph's ROS namespace ('' = root; '/m1': every topic
    #                                                    under /m1, lockstep's clock too: graph_clock_topic)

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
        error = namespace_error(self.namespace)
        if error is not None:
            raise ConfigError(f'--namespace: {error}')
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
    def clock_topic(self) -> str:
        return graph_clock_topic(self.namespace)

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
