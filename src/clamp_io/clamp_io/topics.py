"""THE topic table of the project: every topic, its message type, QoS profile, rate, fields and publisher.

Other packages look names, field indices and QoS up here and never hard-code them::

    from clamp_io import topics
    i = topics.MEASUREMENT_FIELDS.index('crosshead_position_m')      # or topics.field_index(...)
    pub = endpoints.row_publisher(node, topics.IO_MEASUREMENT)   # clamp_interfaces/msg/MeasurementTelegram

Tick convention of the loop messages (docs/DESIGN.md, tick schedule): the ``tick``
field is the tick k at which the message was produced: /plant/analog with tick k holds
Y_k = y(t_k); /io/measurement tick k is M_k = ADC(Y_k); /io/valve tick k is V_k =
DAC(U_{k-1}); /controller/command tick k is U_k; /reference/setpoint tick k is R_k.
"seq" is the sender's telegram sequence number (= tick for every publisher of this project).
The header stamp of a clamp_interfaces message is t_k = tick * 1 ms (simulated time; 0 when the tick is not a
finite number >= 0), frame_id empty.

QoS of the 1 kHz loop ("loop"): RELIABLE, KEEP_LAST depth 100, VOLATILE. Reliable because in
lockstep every tick's message must arrive exactly once -- best effort would silently drop
samples under load and the lockstep would stall or, worse, run on with stale data; depth 100
(0.1 s of a 1 kHz topic) absorbs a scheduling hiccup of the recorder in real time without losing a
sample and without unbounded queues;
volatile because a late joiner must not receive old ticks. "events": reliable, depth 100,
TRANSIENT_LOCAL so a recorder started late still sees supervisor events.
rclpy is imported only inside :func:`qos_profile`, so this module stays pure.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass

from clamp_io import diagnostics
from clamp_io.errors import TopicError

FLOAT64_MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'   # the loop topics' type before clamp_interfaces (old bags)
STRING = 'std_msgs/msg/String'
JOINT_STATE = 'sensor_msgs/msg/JointState'
CLOCK = 'rosgraph_msgs/msg/Clock'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'
# the project's own messages (src/clamp_interfaces, generated from this table by scripts/gen_interfaces.py):
# one per loop topic, a std_msgs/Header then the topic's fields, named as below, in this order
INTERFACES_PACKAGE = 'clamp_interfaces'


def interface(name: str) -> str:
    """The full type name of a clamp_interfaces message."""
    return f'{INTERFACES_PACKAGE}/msg/{name}'


PLANT_ANALOG_MSG = interface('PlantAnalog')
PLANT_FORCES_MSG = interface('PlantForces')
MEASUREMENT_MSG = interface('MeasurementTelegram')
VALVE_MSG = interface('ValveTelegram')
RACK_COUNTERS_MSG = interface('RackCounters')
COMMAND_MSG = interface('CommandTelegram')
SETPOINT_MSG = interface('Setpoint')
TIMING_MSG = interface('NodeTiming')
EVENT_MSG = interface('SupervisorEvent')

LOOP_RATE_HZ = 1000.0
# /diagnostics/timing: one row per node every TIMING_LOCKSTEP_EVERY ticks (window of that many ticks: worst
# step duration and lateness, steps over the 500 us budget, ticks the node missed; the real-time clock
# master appends every tick's lateness), so that the 1 kHz tick carries only loop traffic
TIMING_LOCKSTEP_EVERY = 50

# ---- field layouts: the fields of the clamp_interfaces messages in order (a node's row of floats is a message's
# fields in this order: clamp_io.cdr.RowCodec); never hard-code indices elsewhere. Every value of a row is float64 on
# the wire (seq and tick too, exact to 2**53) so that a corrupted or non-finite value reaches the receiver's checks
# as on the real link (the rack and plant count them rejected) ----
ANALOG_FIELDS = ('tick', 'crosshead_position_m', 'p_a_pa', 'p_b_pa', 'cylinder_force_n')
FORCES_FIELDS = ('tick', 'clamp_force_n', 'apl_force_n', 'cylinder_force_n')
MEASUREMENT_FIELDS = ('seq', 'tick', 'crosshead_position_m', 'p_a_pa', 'p_b_pa', 'cylinder_force_n')
VALVE_FIELDS = ('seq', 'tick', 'valve_v', 'differential_on')
COMMAND_FIELDS = ('seq', 'tick', 'valve_v', 'differential_on')   # required prefix; extra trailing values are ignored by the rack
# the controller's terms after that prefix (clamp_controller.telegrams.encode_command), named for bags, compare, export
# named like control_toolbox's PidState (setpoint, feedback, the terms of the output): the velocity set point and
# the velocity estimate [m/s], the PID and the feed-forward parts of the valve command [V], stopped 0/1, hold_request 0/1
COMMAND_DIAGNOSTIC_FIELDS = ('feedback_mps', 'pid_term_v', 'feedforward_term_v', 'setpoint_mps', 'stopped', 'hold_request')
REFERENCE_FIELDS = ('seq', 'tick', 'v_ref_mps', 'a_ref_mps2', 'phase_code', 'differential_on', 'done',
                    'target_position_m')   # target: NaN when the reference asks for no position loop
TIMING_FIELDS = ('node_code', 'tick', 'wall_stamp_s', 'step_duration_s', 'lateness_s', 'window_ticks',
                 'window_over_budget', 'window_missed',
                 'window_command_late', 'cpu_step_s')   # then, from the clock master, one lateness [s] per tick
# window_command_late (the real-time rack): ticks k >= 2 of the window that woke in time but ran without U_{k-1}
# (the command of the tick before had not arrived): late end to end (0 in lockstep and for the other nodes).
# cpu_step_s: the window's longest step in the thread's CPU time (step_duration_s is wall time, so it includes the
# time the thread was preempted or the host had the CPU; this is the node's own work)
RACK_COUNTER_FIELDS = ('tick', 'commands_received', 'commands_lost', 'commands_late', 'commands_duplicate',
                       'commands_superseded', 'commands_rejected_nonfinite', 'commands_rejected_range',
                       'commands_rejected_malformed', 'watchdog_trips', 'commands_dropped_injected',
                       'measurements_dropped_injected', 'measurements_sent', 'analog_missing', 'faulted')
JOINT_NAMES = ('crosshead', 'lsp')   # /plant/state JointState.name
EVENT_KEYS = ('tick', 'source', 'event', 'detail')   # /supervisor/events fields (detail: a JSON object as text)
EVENT_TYPES = ('int64', 'string', 'string', 'string')
# phase_code in /reference/setpoint = index in PHASE_NAMES (append only, never reorder)
PHASE_NAMES = ('idle', 'closing', 'clamping', 'hold', 'easing', 'opening', 'done')
_PHASE_BY_CODE = dict(enumerate(PHASE_NAMES))      # phase_name's table (1.0 finds 1: equal numbers hash alike)
# node_code in /diagnostics/timing = index in NODE_NAMES (append only)
NODE_NAMES = ('harness', 'plant', 'io_rack', 'reference', 'controller')


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as plain data (turned into rclpy's QoSProfile by :func:`qos_profile`)."""

    reliability: str   # 'reliable' | 'best_effort'
    durability: str    # 'volatile' | 'transient_local'
    depth: int         # KEEP_LAST depth


QOS_PROFILES = {
    'loop': QosSpec('reliable', 'volatile', 100),
    'clock': QosSpec('reliable', 'volatile', 10),   # harness clock master; rclpy's TimeSource (best effort) is compatible
    'events': QosSpec('reliable', 'transient_local', 100),
    'config': QosSpec('reliable', 'transient_local', 1),   # latched, one message per run
    'diagnostics': QosSpec('reliable', 'volatile', 10),   # 1 Hz status (diagnostic_updater's depth)
}


@dataclass(frozen=True)
class Topic:
    """One row of the topic table."""

    name: str
    msg_type: str
    qos: str
    rate_hz: float          # nominal publish rate (0 = on event)
    fields: tuple[str, ...]  # the message's fields (a row: clamp_interfaces), JointState names, or JSON keys
    description: str        # units / meaning of the fields
    publisher: str          # node (or harness) that publishes it
    subscribers: tuple[str, ...] = ()
    # a row message (clamp_interfaces, all fields float64): the name of a trailing float64[] field that takes the
    # values of a row past `fields` ('' = none: the row is exactly the fields)
    tail: str = ''
    # the ROS types of `fields` in a clamp_interfaces message that is not a row (empty: a row, every field float64)
    field_types: tuple[str, ...] = ()
    # in the bags of the harness (project_topics); False: a wall-clock summary of what the bag has already
    recorded: bool = True

    @property
    def is_row(self) -> bool:
        """True for a clamp_interfaces row message: std_msgs/Header + `fields` as float64 (+ `tail` float64[])."""
        return self.msg_type.startswith(INTERFACES_PACKAGE + '/') and not self.field_types

    @property
    def latched(self) -> bool:
        """True when the QoS profile is transient local (late joiners get the last message(s))."""
        return QOS_PROFILES[self.qos].durability == 'transient_local'


CLOCK_TOPIC = Topic('/clock', CLOCK, 'clock', LOOP_RATE_HZ, ('clock',),
                    'simulated time t_k = k * 1 ms; one message per tick in lockstep', 'harness',
                    ('plant', 'io_rack', 'reference', 'controller'))
PLANT_ANALOG = Topic('/plant/analog', PLANT_ANALOG_MSG, 'loop', LOOP_RATE_HZ, ANALOG_FIELDS,
                     'Y_k = y(t_k) as analog signals: q [m], chamber gauge pressures [Pa] (NaN when the '
                     'actuator model has none), cylinder force F_cyl = p_A A_A - p_B A_B [N]', 'plant', ('io_rack',))
PLANT_STATE = Topic('/plant/state', JOINT_STATE, 'loop', LOOP_RATE_HZ, JOINT_NAMES,
                    'true state at t_{k+1} (header.stamp): crosshead q [m], dq/dt [m/s], effort = F_cyl [N]; '
                    'lsp x_lsp [m], dx_lsp/dt [m/s], effort = F_clamp [N]', 'plant', ('harness',))
PLANT_FORCES = Topic('/plant/forces', PLANT_FORCES_MSG, 'loop', LOOP_RATE_HZ, FORCES_FIELDS,
                     'tick k: true forces at t_{k+1} [N] (after integrating V_k): clamp (>= 0, pushes LSP open), APL (eq. 2.7), cylinder',
                     'plant', ('harness',))
IO_MEASUREMENT = Topic('/io/measurement', MEASUREMENT_MSG, 'loop', LOOP_RATE_HZ, MEASUREMENT_FIELDS,
                       'M_k = ADC(Y_k) telegram: q [m] (0..2 m ADC), p_A, p_B [Pa] (0..250 bar ADC) or NaN, '
                       'F_cyl [N] (+-2 MN ADC) only when the pressures are NaN, else NaN', 'io_rack',
                       ('reference', 'controller'))
IO_VALVE = Topic('/io/valve', VALVE_MSG, 'loop', LOOP_RATE_HZ, VALVE_FIELDS,
                 'V_k = DAC(U_{k-1}) [V] (+-10 V, zero-order hold over [t_k, t_{k+1})), differential 0/1',
                 'io_rack', ('plant',))
IO_COUNTERS = Topic('/io/counters', RACK_COUNTERS_MSG, 'loop', 10.0, RACK_COUNTER_FIELDS,
                    'I/O rack counters (cumulative counts; faulted 0/1), every 100 ticks', 'io_rack', ('harness',))
CONTROLLER_COMMAND = Topic('/controller/command', COMMAND_MSG, 'loop', LOOP_RATE_HZ,
                           COMMAND_FIELDS + COMMAND_DIAGNOSTIC_FIELDS,
                           'U_k telegram: valve command [V] in [-10, 10], differential 0/1 (the rack reads these); then '
                           'the controller\'s terms (named like control_toolbox\'s PidState): feedback = velocity estimate [m/s], '
                           'PID and feed-forward terms of the valve command [V], setpoint = velocity set point [m/s], '
                           'stopped 0/1, hold_request 0/1 (the controller has switched to hold by its own trigger and asks the '
                           'reference to follow; the sidecar stock replica) (a telegram may end after the prefix)',
                           'controller',
                           ('io_rack', 'reference'))
REFERENCE_SETPOINT = Topic('/reference/setpoint', SETPOINT_MSG, 'loop', LOOP_RATE_HZ, REFERENCE_FIELDS,
                           'R_k telegram: v_ref [m/s], a_ref [m/s^2], phase code (index in PHASE_NAMES), '
                           'differential 0/1, done 0/1, target position [m] of the final position loop (NaN: none)', 'reference', ('controller',))
DIAGNOSTICS_TIMING = Topic('/diagnostics/timing', TIMING_MSG, 'loop', LOOP_RATE_HZ, TIMING_FIELDS,
                           'per node every 50 ticks: node code (index in NODE_NAMES), last tick, wall clock [s], worst '
                           'step duration [s] and lateness after t_k [s] of the window, window ticks, steps over the '
                           '500 us budget, missed ticks, ticks run without the command of the tick before (real-time rack), '
                           'the worst step in CPU time [s]; the I/O rack in real time then lists each tick\'s lateness [s] '
                           '(tick_lateness_s)', 'every node', ('harness',), tail='tick_lateness_s')
SUPERVISOR_EVENTS = Topic('/supervisor/events', EVENT_MSG, 'events', 0.0, EVENT_KEYS,
                          'tick k, source (node name), event (snake_case name), detail (a JSON object as text)',
                          'controller, io_rack', ('harness',), field_types=EVENT_TYPES)
DIAGNOSTICS = Topic('/diagnostics', DIAGNOSTIC_ARRAY, 'diagnostics', 1.0 / diagnostics.PERIOD_S, diagnostics.KEYS,
                    'per node, once a wall-clock second (clamp_io.diagnostics): one DiagnosticStatus, name = the '
                    'node\'s full name (namespace included), level OK / WARN (since the last status: a step over the '
                    '500 us budget, a missed tick, lost / late / rejected telegrams) / ERROR (faulted), message; '
                    'values (text): state (forming, running, done, faulted), last tick, ticks per wall second, the '
                    'timing totals (steps, over budget, missed) and the last /diagnostics/timing window (ticks, worst '
                    'step [s], lateness [s], CPU step [s]), then the node\'s counters (the I/O rack: those of '
                    '/io/counters; the controller: rejected_nonfinite, stale_ticks; the reference: phase, no timing). '
                    'Not recorded (a summary of /diagnostics/timing and /io/counters)',
                    'every node', (), recorded=False)
RUN_CONFIG = Topic('/run/config', STRING, 'config', 0.0, ('run', 'machine'),
                   'JSON object of the run configuration, published once at t = 0', 'harness', ())

GRAPH_READY = Topic('/graph/ready', STRING, 'config', 0.0, ('node', 'spec_digest'),
                    'JSON object {node, spec_digest}: the node\'s loop links are in its view of the graph and matched '
                    '(once, latched); spec_digest: MachineSpec.digest of the machine it runs (empty for the I/O rack, '
                    'which runs none)', 'every node', ('io_rack', 'harness'))

GRAPH_DONE = Topic('/graph/done', STRING, 'config', 0.0, ('node', 'tick'),
                   'JSON object {node, tick}: the scenario is over (clamp_io.lifecycle): the reference when its R_tick '
                   'says done, the I/O rack once it holds the valve at 0 V (from tick + 1), then the plant and the '
                   'controller (once, latched)', 'every node', ('io_rack', 'plant', 'reference', 'controller'))

TOPICS = (CLOCK_TOPIC, RUN_CONFIG, GRAPH_READY, GRAPH_DONE, PLANT_ANALOG, PLANT_STATE, PLANT_FORCES, IO_MEASUREMENT, IO_VALVE, IO_COUNTERS,
          CONTROLLER_COMMAND, REFERENCE_SETPOINT, DIAGNOSTICS_TIMING, DIAGNOSTICS, SUPERVISOR_EVENTS)
_BY_NAME = {t.name: t for t in TOPICS}
INTERFACE_TOPICS = tuple(t for t in TOPICS if t.msg_type.startswith(INTERFACES_PACKAGE + '/'))   # one message each
_BY_TYPE = {t.msg_type: t for t in INTERFACE_TOPICS}


def interface_topic(msg_type: str):
    """The table row whose message is the clamp_interfaces type `msg_type`, or None for any other type."""
    return _BY_TYPE.get(msg_type)


HARNESS_NODE = 'clamp_harness'     # the ROS node name of the harness (clock master, recorder)
LOOP_NODES = tuple(n for n in NODE_NAMES if n != 'harness')   # the four nodes of the loop


def loop_links(node: str) -> tuple[tuple[tuple[Topic, int], ...], tuple[tuple[Topic, int], ...]]:
    """The loop topics by which `node` talks to the other nodes of the graph, from this table:
    ``(outputs, inputs)``, each a tuple of (topic, how many other nodes are at the other end)."""
    outputs = tuple((t, sum(s in LOOP_NODES for s in t.subscribers)) for t in TOPICS
                    if t.qos == 'loop' and t.publisher == node and any(s in LOOP_NODES for s in t.subscribers))
    inputs = tuple((t, 1) for t in TOPICS if t.qos == 'loop' and node in t.subscribers and t.publisher in LOOP_NODES)
    return outputs, inputs


def _suggest(key: str, known) -> str:
    close = difflib.get_close_matches(key, list(known), n=1, cutoff=0.5)
    return f' (did you mean {close[0]!r}?)' if close else ''


def topic(name: str) -> Topic:
    """The table row of a topic name; TopicError with a suggestion for unknown names."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise TopicError(f'unknown topic {name!r}{_suggest(name, _BY_NAME)}') from None


def field_index(fields: tuple[str, ...], name: str) -> int:
    """Index of a field in a layout tuple; TopicError naming the field otherwise."""
    try:
        return fields.index(name)
    except ValueError:
        raise TopicError(f'unknown field {name!r} in {fields}{_suggest(name, fields)}') from None


def phase_code(name: str) -> int:
    return field_index(PHASE_NAMES, name)


def phase_name(code: float) -> str:
    """The phase of a phase_code (an integral number, as float on the wire; a dict lookup: the controller
    decodes one per tick)."""
    name = _PHASE_BY_CODE.get(code)
    if name is None:
        raise TopicError(f'unknown phase_code {code!r}; valid 0..{len(PHASE_NAMES) - 1}')
    return name


def qos_profile(name: str):
    """rclpy QoSProfile for a profile name of QOS_PROFILES (imports rclpy lazily)."""
    try:
        spec = QOS_PROFILES[name]
    except KeyError:
        raise TopicError(f'unknown QoS profile {name!r}{_suggest(name, QOS_PROFILES)}') from None
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
        reliability={'reliable': ReliabilityPolicy.RELIABLE, 'best_effort': ReliabilityPolicy.BEST_EFFORT}[spec.reliability],
        durability={'volatile': DurabilityPolicy.VOLATILE, 'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}[spec.durability])
