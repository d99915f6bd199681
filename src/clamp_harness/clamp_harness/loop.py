"""The in-process run: the four cores composed in one process on the tick schedule of docs/DESIGN.md.

The cores are fed exactly the telegrams (lists of floats in the clamp_io.topics layouts) that the ROS
nodes exchange, through the same steppers the nodes use (ReferenceStepper, ControllerStepper) and the
same payload functions (clamp_plant.telemetry, clamp_io.telegram.pack), so a lockstep ROS run
reproduces this run sample for sample. At tick k:

    Y_k = y(t_k)  ->  rack: M_k = ADC(Y_k), V_k = DAC(U_{k-1})  ->  plant integrates [t_k, t_{k+1}] with V_k
    R_k = ref(M_{k-1})        U_k = ctrl(M_{k-1}, R_{k-1})        (M_k, R_k, U_k delivered for tick k+1)
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

from clamp_controller.lockstep import build_stepper as build_controller
from clamp_io import topics
from clamp_io.rack import (IoRack, RackConfig, counter_row, counters_interval, event_detail, measurement_rows,
                           split_due)
from clamp_io.telegram import Telegram, pack
from clamp_plant.build import build_plant, die_kiss_position
from clamp_plant.telemetry import analog_row, forces_row, joint_state
from clamp_reference.setpoint import build_stepper as build_reference

from .scenarios import RunOptions, node_values

PERIOD_NS = 1_000_000
_DONE = topics.REFERENCE_FIELDS.index('done')
SETTLE_TICKS_AFTER_DONE = 0     # stop at the tick the reference reports done (as the launcher)
# the recorded topics (names looked up once, not per tick)
_CLOCK, _ANALOG, _COUNTERS, _MEASUREMENT, _VALVE, _STATE, _FORCES, _SETPOINT, _COMMAND, _EVENTS = (
    t.name for t in (topics.CLOCK_TOPIC, topics.PLANT_ANALOG, topics.IO_COUNTERS, topics.IO_MEASUREMENT,
                     topics.IO_VALVE, topics.PLANT_STATE, topics.PLANT_FORCES, topics.REFERENCE_SETPOINT,
                     topics.CONTROLLER_COMMAND, topics.SUPERVISOR_EVENTS))


@dataclass
class Recording:
    """Messages of a run per topic: (stamp_ns, payload). Payload: list of floats (Float64MultiArray data),
    (position, velocity, effort) for /plant/state, a JSON-able dict for /supervisor/events."""

    rows: dict = field(default_factory=lambda: defaultdict(list))

    def add(self, topic: str, stamp_ns: int, payload) -> None:
        self.rows[topic].append((stamp_ns, payload))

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


class InProcessGraph:
    """The four cores and the telegrams in flight between ticks."""

    def __init__(self, values: dict, plant=None):
        self.values = values
        self.plant = plant if plant is not None else build_plant(values['plant'])
        self.rack = IoRack(RackConfig.from_params(values['io_rack']))
        self.reference = build_reference(values['reference'])
        self.controller = build_controller(values['controller'])
        self.period_s = self.plant.dt_s
        self.commands = []          # command telegrams on their way to the rack
        self.k = 0
        self._counters_interval = counters_interval(self.rack.config.sample_rate_hz)   # rack.counters_due
        self._y_row = self._y_of = None      # /plant/analog row of y(t_k) made at tick k-1, and of which output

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
        v_row = pack(out.valve_telegram)
        o = plant.step(out.valve_v, out.differential_on)
        setpoints = reference.on_clock(k * self.period_s)
        commands = controller.on_clock(k)
        # deliveries for tick k+1 (the ROS nodes' subscriptions)
        for m_row in m_rows:
            setpoints += reference.on_measurement(m_row)
            commands += controller.on_measurement(m_row)
        for sp in setpoints:
            commands += controller.on_reference(sp)
        in_flight = self.commands
        for _, data, _ in commands:       # this process's own controller encoded them (lossless): what
            in_flight.append(Telegram.trusted(int(data[0]), int(data[1]), tuple(data[2:])))   # unpack would give
        self._y_row, self._y_of = analog_row(k + 1, o), o
        if rec is not None:                              # Recording.add, on the topic lists directly
            rows = rec.rows
            rows[_CLOCK].append((stamp, [float(k)]))
            analog = rows[_ANALOG]
            if k == 0:                                   # the plant node publishes y(t_0) on /clock 0 ...
                analog.append((stamp, y_row))
            analog.append((stamp + PERIOD_NS, self._y_row))           # ... and y(t_{k+1}) after each step
            if k % self._counters_interval == 0:         # rack.counters_due
                rows[_COUNTERS].append((stamp, counter_row(self.rack, k)))
            measurements = rows[_MEASUREMENT]
            for m_row in m_rows:
                measurements.append((stamp, m_row))
            rows[_VALVE].append((stamp, v_row))
            rows[_STATE].append((stamp + PERIOD_NS, joint_state(o)))
            rows[_FORCES].append((stamp, forces_row(k, o)))
            if setpoints:
                recorded = rows[_SETPOINT]
                for sp in setpoints:
                    recorded.append((int(sp[1]) * PERIOD_NS, sp))
            recorded = rows[_COMMAND] if commands else None
            for kk, data, cmd in commands:
                recorded.append((kk * PERIOD_NS, data))
                for e in cmd.events:
                    rows[_EVENTS].append((kk * PERIOD_NS,
                                          {'tick': e.tick, 'source': 'controller', 'event': e.kind,
                                           'detail': {'t_s': e.t_s, 'position_m': e.position_m, 'value': e.value}}))
            for ev in out.events:
                rows[_EVENTS].append((stamp, {'tick': k, 'source': 'io_rack', 'event': ev,
                                              'detail': event_detail(self.rack, out)}))
        self.k += 1
        return m_rows, setpoints, commands


def run_in_process(scenario: str, opts: RunOptions | None = None, values: dict | None = None,
                   log=None, stop_flag=None) -> RunResult:
    """Run a scenario with all cores in this process; ends `SETTLE_TICKS_AFTER_DONE` ticks after the
    reference reports done, at `max_duration_s`, or when the plant fails (failure names it)."""
    opts = opts or RunOptions()
    if values is None:
        values = node_values(scenario, opts, die_kiss_position(node_values(scenario, opts)['plant']))
    graph = InProcessGraph(values)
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
        if done_at is None and any(sp[_DONE] > 0.5 for sp in setpoints):
            done_at = graph.k
        if done_at is not None and graph.k >= done_at + SETTLE_TICKS_AFTER_DONE:
            break
        if log is not None and graph.k % 1000 == 0:
            log(f'tick {graph.k}: q = {graph.plant.output.crosshead_position_m:.4f} m')
    if failure is None and done_at is None:
        failure = f'scenario did not finish within {opts.max_duration_s:g} s'
    return RunResult(scenario, values, rec, graph.k, failure)


def simulate(scenario: str, opts: RunOptions | None = None, bag=None, log=None, values: dict | None = None) -> dict:
    """`clamp simulate`: the in-process run, recorded as a bag with the graph's layout, and its summary."""
    from .graph_result import bag_from_recording
    from .summary import run_summary
    opts = opts or RunOptions()
    from .faults import faults_seen
    result = run_in_process(scenario, opts, values=values, log=log)
    summary = run_summary(result)
    summary.update(faults_seen(result.recording.rows))
    if bag is not None:
        run_config = {'scenario': scenario, 'values': result.values, 'mode': 'in-process'}
        bag_from_recording(result.recording, bag, run_config)
        summary['bag'] = str(bag)
    if result.failure:
        summary['failure'] = result.failure
    return summary
