"""The in-process run: the four cores composed in one process on the tick schedule of docs/DESIGN.md.

The cores are fed exactly the telegrams (lists of floats in the clamp_io.topics layouts) that the ROS
nodes exchange, through the same steppers the nodes use (ReferenceStepper, ControllerStepper) and the
same payload functions (clamp_plant.telemetry, clamp_io.telegram.pack), so a lockstep ROS run
reproduces this run sample for sample. At tick k:

    Y_k = y(t_k)  ->  rack: M_k = ADC(Y_k), V_k = DAC(U_{k-1})  ->  plant integrates [t_k, t_{k+1}] with V_k
    R_k = ref(M_{k-1})        U_k = ctrl(M_{k-1}, R_{k-1})        (M_k, R_k, U_k delivered for tick k+1;
                                                                     U_k to the reference too: a hold request)
"""
from __future__ import annotations

import gc
from collections import defaultdict
from contextlib import contextmanager
from dataclasses import dataclass, field

from clamp_controller.lockstep import build_stepper as build_controller
from clamp_controller.telegrams import COMMAND_DIAGNOSTIC_FIELDS
from clamp_io import topics
from clamp_io.rack import (IoRack, RackConfig, counter_row, counters_interval, event_detail, measurement_rows,
                           split_due)
from clamp_io.telegram import Telegram
from clamp_plant.build import build_plant, die_kiss_position
from clamp_plant.interface import check_plant
from clamp_plant.spec import MachineSpec
from clamp_plant.telemetry import analog_row, forces_row, joint_state_from_values, joint_state_values
from clamp_reference.setpoint import SETPOINT_FIELDS, build_stepper as build_reference

from .scenarios import RunOptions, node_values

PERIOD_NS = 1_000_000
_DONE = topics.REFERENCE_FIELDS.index('done')
SETTLE_TICKS_AFTER_DONE = 0     # stop at the tick the reference reports done (as the launcher)
# the recorded topics (names looked up once, not per tick)
_CLOCK, _ANALOG, _COUNTERS, _MEASUREMENT, _VALVE, _STATE, _FORCES, _SETPOINT, _COMMAND, _EVENTS = (
    t.name for t in (topics.CLOCK_TOPIC, topics.PLANT_ANALOG, topics.IO_COUNTERS, topics.IO_MEASUREMENT,
                     topics.IO_VALVE, topics.PLANT_STATE, topics.PLANT_FORCES, topics.REFERENCE_SETPOINT,
                     topics.CONTROLLER_COMMAND, topics.SUPERVISOR_EVENTS))
# the fixed-width float topics, recorded flat (Recording.column): topic, values a message, /plant/state triple
_COLUMNS = ((_CLOCK, 1, False), (_ANALOG, len(topics.ANALOG_FIELDS), False),
            (_MEASUREMENT, len(topics.MEASUREMENT_FIELDS), False), (_VALVE, len(topics.VALVE_FIELDS), False),
            (_STATE, 3 * len(topics.JOINT_NAMES), True), (_FORCES, len(topics.FORCES_FIELDS), False),
            (_SETPOINT, len(SETPOINT_FIELDS), False),
            (_COMMAND, len(topics.COMMAND_FIELDS) + len(COMMAND_DIAGNOSTIC_FIELDS), False))


@contextmanager
def cyclic_gc_paused():
    """The cyclic garbage collector off for a block that makes many acyclic objects (reference counting frees
    them; the collector would traverse the growing rows again and again), back as it was afterwards. A cycle
    made inside anyway (an exception's traceback) waits for the next collection after the block."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


class _Column:
    """One topic's fixed-width float payloads, stored flat (one list of every value instead of a list in a tuple
    per message), turned into rows when the recording is read. Lists, not ``array('d')``: an array converts each
    appended float through PyArg_Parse (~0.4 us a message); a list keeps the float objects the rows are made of
    anyway (32 instead of 8 bytes a value)."""

    __slots__ = ('topic', 'width', 'stamps', 'values', 'payload')

    def __init__(self, topic: str, width: int, payload):
        self.topic = topic
        self.width = width
        self.stamps = []
        self.values = []
        self.payload = payload                          # values of one message -> its payload

    def drain(self) -> list:
        w, values = self.width, self.values[:]
        if len(values) != w * len(self.stamps):
            raise ValueError(f'recording: {self.topic} holds {len(values)} values for {len(self.stamps)} messages '
                             f'of {w}: a message of another width was appended')
        chunks = [values[i:i + w] for i in range(0, len(values), w)]
        stamps = self.stamps[:]
        out = list(zip(stamps, chunks)) if self.payload is list else [
            (stamp, self.payload(c)) for stamp, c in zip(stamps, chunks)]
        del self.stamps[:]                              # emptied in place: bound appends stay valid
        del self.values[:]
        return out


class Recording:
    """Messages of a run per topic: ``rows`` = {topic: [(stamp_ns, payload)]}. Payload: list of floats
    (Float64MultiArray data), (position, velocity, effort) for /plant/state, a JSON-able dict for
    /supervisor/events.

    `add` appends a row. The in-process loop records its fixed-width float topics through `column`: flat lists,
    moved into ``rows`` (in order, after what is there) whenever ``rows`` is read."""

    def __init__(self):
        self._rows = defaultdict(list)
        self._columns: dict[str, _Column] = {}

    def add(self, topic: str, stamp_ns: int, payload) -> None:
        self._flush(topic)
        self._rows[topic].append((stamp_ns, payload))

    def column(self, topic: str, width: int, joint_state: bool = False) -> _Column:
        """The flat store of a topic whose payloads are `width` floats (six for a /plant/state triple):
        append with ``col.stamps.append(stamp_ns)`` and ``col.values.extend(values)``."""
        col = self._columns.get(topic)
        if col is None:
            col = self._columns[topic] = _Column(topic, width, joint_state_from_values if joint_state else list)
        elif col.width != width:
            raise ValueError(f'recording: {topic} is recorded with {col.width} values a message, not {width}')
        return col

    def _flush(self, topic: str) -> None:
        col = self._columns.get(topic)
        if col is not None and col.stamps:
            self._rows[topic].extend(col.drain())

    @property
    def rows(self):
        if any(col.stamps for col in self._columns.values()):
            with cyclic_gc_paused():                   # ~10^5 new rows without cycles: no collector passes
                for topic in self._columns:
                    self._flush(topic)
        return self._rows

    def counts(self) -> dict:
        return {t: len(v) for t, v in self.rows.items()}


@dataclass
class RunResult:
    scenario: str
    values: dict
    recording: Recording
    ticks: int
    failure: str | None = None
    events: list = field(default_factory=list)


def shared_spec(values: dict):
    """The machine spec, parsed once, when the plant, reference and controller values name the same spec file
    (each node parses it itself; in one process, once is enough); None when they differ."""
    paths = {values[n].get('machine_spec', '') for n in ('plant', 'reference', 'controller')}
    return MachineSpec.load(paths.pop() or None) if len(paths) == 1 else None


class InProcessGraph:
    """The four cores and the telegrams in flight between ticks."""

    def __init__(self, values: dict, plant=None, spec=None):
        """``spec``: the machine spec every core's values name, already loaded (default: `shared_spec`);
        ``plant``: any object of the plant interface (`clamp_plant.interface`) instead of the one the plant values
        build."""
        self.values = values
        if spec is None:
            spec = shared_spec(values)
        self.rack = IoRack(RackConfig.from_params(values['io_rack']))
        if plant is None:
            plant = build_plant(values['plant'], spec)
        else:
            check_plant(plant, self.rack.config.period_s)
        self.plant = plant
        self.reference = build_reference(values['reference'], spec)
        self.controller = build_controller(values['controller'], spec)
        self.period_s = self.plant.dt_s
        self.commands = []          # command telegrams on their way to the rack
        self.k = 0
        self._counters_interval = counters_interval(self.rack.config.sample_rate_hz)   # rack.counters_due
        self._y_row = self._y_of = None      # /plant/analog row of y(t_k) made at tick k-1, and of which output
        self._rec = self._sinks = None       # the recording ticks go to, and its columns' append methods

    def _bind(self, rec: Recording) -> None:
        """The (stamps.append, values.extend) pairs of the recorded float topics, looked up once per recording."""
        sinks = []
        for topic, width, joint in _COLUMNS:
            col = rec.column(topic, width, joint_state=joint)
            sinks += [col.stamps.append, col.values.extend]
        self._rec, self._sinks = rec, tuple(sinks)

    def tick(self, rec: Recording | None = None):
        """One tick k; returns (measurement rows, setpoint rows, command results). The measurement rows are
        what the io_rack node publishes in lockstep (clamp_io.rack.measurement_rows: delivered telegrams,
        then a lost marker when M_k was not delivered)."""
        k = self.k
        stamp = k * PERIOD_NS
        plant, reference, controller = self.plant, self.reference, self.controller
        o = plant.output
        y_row = self._y_row if self._y_of is o else analog_row(k, o)     # Y_k, made at tick k-1 for the recording
        cmds, self.commands = split_due(self.commands, k)   # U_{k-1}; a U_k already in waits for k+1
        out = self.rack.step(k, y_row[1:], cmds)
        m_rows = measurement_rows(out)
        v_row = out.valve_row()
        o = plant.step(out.valve_v, out.differential_on)
        setpoints = reference.on_clock(k)
        commands = controller.on_clock(k)
        # deliveries for tick k+1 (the ROS nodes' subscriptions)
        for m_row in m_rows:
            setpoints += reference.on_measurement(m_row)
            commands += controller.on_measurement(m_row)
        for sp in setpoints:
            commands += controller.on_reference(sp)
        in_flight = self.commands
        on_command = reference.on_command  # U_k to the reference too (a hold request; R_{k+1} follows it)
        for _, data, _ in commands:       # this process's own controller encoded them (lossless): what
            in_flight.append(Telegram.trusted(int(data[0]), int(data[1]), tuple(data[2:])))   # unpack would give
            on_command(data)
        self._y_row, self._y_of = analog_row(k + 1, o), o
        if rec is not None:
            if rec is not self._rec:
                self._bind(rec)
            (clock_t, clock_v, analog_t, analog_v, meas_t, meas_v, valve_t, valve_v, state_t, state_v, forces_t,
             forces_v, set_t, set_v, cmd_t, cmd_v) = self._sinks
            clock_t(stamp)
            clock_v((float(k),))
            if k == 0:                                   # the plant node publishes y(t_0) on /clock 0 ...
                analog_t(stamp)
                analog_v(y_row)
            analog_t(stamp + PERIOD_NS)                  # ... and y(t_{k+1}) after each step
            analog_v(self._y_row)
            if k % self._counters_interval == 0:         # rack.counters_due
                rec.add(_COUNTERS, stamp, counter_row(self.rack, k))
            for m_row in m_rows:
                meas_t(stamp)
                meas_v(m_row)
            valve_t(stamp)
            valve_v(v_row)
            state_t(stamp + PERIOD_NS)
            state_v(joint_state_values(o))
            forces_t(stamp)
            forces_v(forces_row(k, o))
            for sp in setpoints:
                set_t(int(sp[1]) * PERIOD_NS)
                set_v(sp)
            for kk, data, cmd in commands:
                cmd_t(kk * PERIOD_NS)
                cmd_v(data)
                for e in cmd.events:
                    rec.add(_EVENTS, kk * PERIOD_NS,
                            {'tick': e.tick, 'source': 'controller', 'event': e.kind,
                             'detail': {'t_s': e.t_s, 'position_m': e.position_m, 'value': e.value}})
            for ev in out.events:
                rec.add(_EVENTS, stamp, {'tick': k, 'source': 'io_rack', 'event': ev,
                                         'detail': event_detail(self.rack, out)})
        self.k += 1
        return m_rows, setpoints, commands


def run_in_process(scenario: str, opts: RunOptions | None = None, values: dict | None = None,
                   log=None, stop_flag=None, plant=None) -> RunResult:
    """Run a scenario with all cores in this process; ends `SETTLE_TICKS_AFTER_DONE` ticks after the
    reference reports done, at `max_duration_s`, or when the plant fails (failure names it). ``plant``: an
    object of the plant interface (`clamp_plant.interface`) in place of the plant the values describe."""
    opts = opts or RunOptions()
    with cyclic_gc_paused():         # set-up and ticks make (almost) no reference cycles: reference counting
        spec = None                   # frees what they make (a cycle run: 0 unreachable after it); no collector
        if values is None:
            first = node_values(scenario, opts)
            spec = shared_spec(first)
            values = node_values(scenario, opts, die_kiss_position(first['plant'], spec))
        graph = InProcessGraph(values, plant=plant, spec=spec)   # no spec: InProcessGraph takes shared_spec(values)
        rec = Recording()
        max_ticks = int(round(opts.max_duration_s / graph.period_s))
        done_at = None
        failure = None
        while graph.k < max_ticks:
            if stop_flag is not None and stop_flag():
                failure = 'interrupted'
                break
            try:
                _, setpoints, _ = graph.tick(rec)
            except ValueError as exc:     # PlantError / StateError: the plant failed
                failure = f'plant: {exc}'
                break
            if done_at is None:
                for sp in setpoints:          # a loop, not any(generator): no generator object per tick
                    if sp[_DONE] > 0.5:
                        done_at = graph.k
                        break
            if done_at is not None and graph.k >= done_at + SETTLE_TICKS_AFTER_DONE:
                break
            if log is not None and graph.k % 1000 == 0:
                log(f'tick {graph.k}: q = {graph.plant.output.crosshead_position_m:.4f} m')
    if failure is None and done_at is None:
        failure = f'scenario did not finish within {opts.max_duration_s:g} s'
    return RunResult(scenario, values, rec, graph.k, failure)


def simulate(scenario: str, opts: RunOptions | None = None, bag=None, log=None, values: dict | None = None,
             plant=None, stop_flag=None) -> dict:
    """`clamp simulate`: the in-process run, recorded as a bag with the graph's layout, and its summary
    (``plant``: an object of the plant interface in place of the plant the values describe). ``stop_flag``
    (SIGINT/SIGTERM seen): the run stops, what ran is recorded with ``complete: false``."""
    from .graph_result import bag_from_recording
    from .summary import run_summary
    opts = opts or RunOptions()
    from .faults import faults_seen
    result = run_in_process(scenario, opts, values=values, log=log, plant=plant, stop_flag=stop_flag)
    interrupted = result.failure == 'interrupted'
    with cyclic_gc_paused():          # ~10^5 acyclic rows, bytes and tuples: ~150 collector passes over them else
        summary = run_summary(result)
        summary.update(faults_seen(result.recording.rows))
        if bag is not None:
            run_config = {'scenario': scenario, 'values': result.values, 'mode': 'in-process'}
            bag_from_recording(result.recording, bag, run_config, complete=not interrupted)
            summary['bag'] = str(bag)
    if result.failure:
        summary['failure'] = result.failure
    summary.update(interrupted=interrupted, complete=not interrupted)
    return summary
