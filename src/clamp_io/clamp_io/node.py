"""Thin rclpy node `io_rack`: maps the parameter table (clamp_io.params) and the topic table
(clamp_io.topics) onto the IoRack core. Callbacks hand messages to the schedule (clamp_io.schedule: which inputs
tick k runs with); `_tick(k)` calls the core with them.

Modes:
* real time (use_sim_time false): a clock thread sleeps until t_k + TIMER_PHASE_S on the grid of the shared
  epoch (start_time_ns) and runs tick k itself, under a lock shared with the subscription callbacks (which
  only store); a rclpy timer kept the arbitrary phase of its start, and near half a period jitter made the
  tick attribution skip or repeat ticks (measured: up to 9 % "missed" ticks). rclpy's EventsExecutor takes
  no guard conditions, so the thread cannot hand the tick to the executor.
* lockstep (use_sim_time true): /clock t_k = k T makes tick k pending; it runs (`_tick(k)`) as soon
  as /plant/analog tick k (Y_k = y(t_k)) and, for k >= 1, the command telegram of tick k-1 (U_{k-1})
  are in (docs/DESIGN.md, graph protocol), so the run does not depend on message arrival order. Every output carries the tick k (/io/valve and /io/measurement field `tick`,
  /diagnostics/timing `tick`) so the harness can count them. /io/valve is published every tick;
  /io/measurement every telegram delivered in the tick; a tick whose M_k was not delivered (lost or delayed
  by fault injection, or - real time - no fresh analog sample for analog_max_age_periods executed periods)
  ends with a lost marker [k, k, NaN...] (clamp_io.rack.measurement_rows), so the reference and the
  controller never wait for it and their watchdogs count such ticks. Real time: the tick of the newest analog
  sample feeds the rack's analog watchdog (a dead plant, or one slower than real time).
"""
from __future__ import annotations

import sys
import threading
import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from clamp_io import endpoints, ticktrace, topics
from clamp_io.errors import IoError
from clamp_io.paramtable import declare_on_node
from clamp_io.params import RACK_PARAMS
from clamp_io.runtime import Diagnostics, DoneWatch
from clamp_io.rack import IoRack, RackConfig, counter_row, counters_due, event_detail, measurement_rows
from clamp_io.schedule import GraphFormation, RackSchedule, WallClockTicks, clock_tick
from clamp_io.telegram import pack
from clamp_io.timing import StepTimer

NODE_NAME = 'io_rack'
TIMER_PHASE_S = 50e-6   # real time: the rack samples this long after t_k
GIL_SWITCH_S = 50e-6    # real time: how soon the executor thread hands the GIL to the waiting clock thread
EPOCH_LEAD_S = 0.1      # real time, started by hand: tick 0 this long after the last node reported ready (1 s tried
#                         as a warm-up: 0 of 5, every try tripped at tick 9-11, reports/realtime/hand_started_lead1s-*)
_NODE_CODE = float(topics.NODE_NAMES.index(NODE_NAME))


class IoRackNode(Node):

    def __init__(self, own_clock: bool = False, **kwargs):
        """Real time: the process's one spin loop runs the ticks (clamp_io.runtime.spin through run_due_tick, between
        the executor's callbacks: the tick never waits for the GIL behind a callback, and the callbacks need no lock
        against it), on its own (endpoints.run_node) as composed (clamp_harness.container). ``own_clock`` True: a
        clock thread of its own runs them instead (the earlier design, kept for comparison)."""
        super().__init__(NODE_NAME, **kwargs)
        self._own_clock = bool(own_clock)
        self._ticks = None
        values = declare_on_node(self, RACK_PARAMS)
        self._config = RackConfig.from_params(values)
        self._rack = IoRack(self._config)
        self._period_ns = round(self._config.period_s * 1e9)
        self._lockstep = bool(self.get_parameter('use_sim_time').value)
        self._schedule = RackSchedule(self._lockstep)      # which inputs tick k runs with
        self._timer = StepTimer(NODE_NAME, keep_lateness=not self._lockstep)
        self._log = endpoints.LoopLogger(self)
        self._lock = threading.Lock()      # real time: the clock thread's tick against the callbacks
        self._trace = None if self._lockstep else ticktrace.from_environment(NODE_NAME, gc_marks=True)

        def pub(t):
            return endpoints.row_publisher(self, t)
        self._pub_measurement = pub(topics.IO_MEASUREMENT)
        self._pub_valve = pub(topics.IO_VALVE)
        self._pub_counters = pub(topics.IO_COUNTERS)
        self._pub_timing = pub(topics.DIAGNOSTICS_TIMING)
        self._pub_events = endpoints.event_publisher(self)
        endpoints.row_subscription(self, topics.PLANT_ANALOG, self._on_analog)
        endpoints.row_subscription(self, topics.CONTROLLER_COMMAND, self._on_command)
        self._gate = endpoints.start_gate(self, self._lockstep, self._on_clock, self._log)
        self.done_watch = DoneWatch(self, self._log, on_hold=self._hold)     # after the scenario: 0 V (lifecycle)
        self.diagnostics = Diagnostics(self, self._gate, self.done_watch, self._timer, extra=self._counter_values,
                                       fault=lambda: 'watchdog latched' if self._rack.faulted else None)
        self._t0_ns = None
        self._clock_thread = None
        self._stopping = threading.Event()
        if not self._lockstep:   # real time: the clock thread is the loop's clock; ticks counted from the epoch
            # the clock thread must not wait the default 5 ms for the GIL while a callback runs
            if self._own_clock:
                sys.setswitchinterval(GIL_SWITCH_S)
            if self._config.start_time_ns:      # the epoch shared by a launcher
                self._start_clock(self._config.start_time_ns)
            else:                               # started by hand: tick 0 once the graph has formed
                self._formation = GraphFormation()     # who has reported ready
                # one message kept per loop node: reports that arrive together (the nodes composed in one process,
                # or started at once) must not overwrite each other in a depth-1 history before they are taken
                qos = topics.qos_profile(topics.GRAPH_READY.qos)
                qos.depth = max(qos.depth, len(topics.LOOP_NODES))
                endpoints.create_subscription(self, String, topics.GRAPH_READY.name, self._on_ready, qos)
        self.get_logger().info(f'io_rack: {"lockstep" if self._lockstep else "real-time"} at '
                               f'{self._config.sample_rate_hz:g} Hz, ADC {self._config.adc_bits} bit, '
                               f'DAC {self._config.dac_bits} bit')

    # ---- callbacks: store (the schedule), run the tick it says is due ----
    def _on_analog(self, data: list):
        if self._trace is not None and data:
            self._trace.mark('rack_analog_rx', int(data[0]))
        with self._lock:
            due, rejected = self._schedule.on_analog(data)
            if rejected is not None:                # NaN / inf: never measured, the last sample holds
                self._publish_event(self._schedule.last_tick, 'analog_rejected_nonfinite', {'count': rejected})
            self._run_due(due)

    def _on_command(self, data: list):
        if self._trace is not None and len(data) > 1:
            self._trace.mark('rack_command_rx', int(data[1]))
        with self._lock:
            self._run_due(self._schedule.on_command(data))

    def _on_clock(self, msg: Clock):
        with self._lock:
            self._run_due(self._schedule.on_clock(clock_tick(msg.clock.sec, msg.clock.nanosec, self._period_ns)))

    def _run_due(self, k: int | None):
        if k is not None:
            self._tick(k, time.monotonic())

    def _on_ready(self, msg: String):
        if self._t0_ns is not None:
            return
        self._formation.on_ready(msg.data)
        refusal = self._formation.mismatch()
        if refusal is not None:
            self._log.error(f'not starting: {refusal}', key='spec_mismatch', every_s=1.0)
        elif self._formation.complete:
            self._start_clock(time.time_ns() + round(EPOCH_LEAD_S * 1e9))
            self._log.info(f'io_rack: every node ready; tick 0 in {EPOCH_LEAD_S * 1e3:g} ms')

    def _hold(self, from_k: int):
        with self._lock:
            self._rack.hold(from_k)

    @property
    def ticks_in_spin(self) -> bool:
        """Whether the process's spin loop runs this node's real-time ticks (no clock thread of its own)."""
        return not self._lockstep and not self._own_clock

    def _start_clock(self, epoch_ns: int):
        self._t0_ns = epoch_ns
        self._ticks = WallClockTicks(epoch_ns, self._period_ns, round(TIMER_PHASE_S * 1e9))
        if self._trace is not None:
            self._trace.mark('epoch', 0, epoch_ns)
        if self._own_clock:      # composed (clamp_harness.container): the loop's one thread calls run_due_tick
            self._clock_thread = threading.Thread(target=self._run_clock, name='io_rack_clock', daemon=True)
            self._clock_thread.start()

    def stop(self):
        """End the clock thread before the node goes (endpoints.run_node, on SIGINT / SIGTERM)."""
        self._stopping.set()
        if self._clock_thread is not None:
            self._clock_thread.join(timeout=1.0)
        if self._trace is not None:
            self._trace.dump()

    def _run_clock(self):
        """Real time, own thread: wake at t_k + TIMER_PHASE_S for k = 0, 1, ... and run tick k (a wake-up after
        the next tick's time skips to the tick due then; the StepTimer counts the skipped ones)."""
        ticks = self._ticks
        while self.context.ok() and not self._stopping.is_set():
            delay = ticks.wake_ns() - time.time_ns()
            if delay > 0:
                time.sleep(delay * 1e-9)
            if not self.run_due_tick(time.time_ns()):
                return

    def after_chain(self, now_ns: int) -> None:
        """Composed (clamp_io.runtime.spin): the tick's chain ended at now_ns; how far the peers' work in this thread is
        behind real time (schedule.WallClockTicks.after_chain) goes to the rack's analog watchdog (IoRack.inputs_late)."""
        if self._ticks is not None:
            behind = self._ticks.after_chain(now_ns)
            with self._lock:
                self._rack.inputs_late(behind)

    @property
    def next_tick_ns(self) -> int | None:
        """Real time: the wall time [ns] the next tick is due (None: the epoch is not set yet)."""
        return None if self._ticks is None else self._ticks.wake_ns()

    def run_due_tick(self, now_ns: int) -> bool:
        """Real time: run the tick due at now_ns (schedule.WallClockTicks), if one is; the clock thread's body, and
        what the composed loop (clamp_harness.container) calls between callbacks. False: the node is going (the
        clock ends)."""
        ticks, trace = self._ticks, self._trace
        k = None if ticks is None else ticks.due(now_ns)
        if k is None:
            return True
        if trace is not None:
            trace.mark('rack_wake', k, now_ns)
        try:
            with self._lock:
                if trace is not None:
                    trace.mark('rack_locked', k)
                self._tick(k, time.monotonic(), ticks.lateness_s(k, now_ns))
                if trace is not None:
                    trace.mark('rack_published', k)
        except Exception as exc:    # noqa: BLE001 -- e.g. the node destroyed at shutdown: the clock ends
            if self.context.ok():
                self.get_logger().error(f'clock: {exc}')
            return False
        return True

    # ---- the tick ----
    def _tick(self, k: int, started_s: float, lateness_s: float = 0.0):
        cpu0 = time.thread_time()
        inputs = self._schedule.inputs(k)
        if inputs is None:
            return   # duplicate clock message
        analog, commands, analog_tick = inputs
        try:
            out = self._rack.step(k, analog, commands, analog_tick=analog_tick)
        except IoError as exc:
            self._publish_event(k, 'rack_error', {'message': str(exc)})
            self._log.error(f'tick {k}: {exc}', key='rack_error', every_s=1.0)
            return
        valve = pack(out.valve_telegram)
        if not self._lockstep:    # real time: V_k first, the plant's answer Y_{k+1} is due in one period (the
            self._pub_valve.publish(valve)    # controller's U_{k+1} in two); composed, the executor takes it first
        for row in measurement_rows(out):
            self._pub_measurement.publish(row)
        if self._lockstep:
            self._pub_valve.publish(valve)
        for event in out.events:
            self._publish_event(k, event, event_detail(self._rack, out))
        if counters_due(k, self._config.sample_rate_hz):
            self._pub_counters.publish(counter_row(self._rack, k, self._schedule.malformed))
        done_s = time.monotonic()
        command_late = not self._lockstep and k >= 2 and not any(c.tick == k - 1 for c in commands)
        row = self._timer.record(k, time.time(), done_s - started_s, lateness_s, command_late,
                                 time.thread_time() - cpu0)
        if row is not None:
            self._pub_timing.publish(row)

    def _counter_values(self) -> dict:
        """The /io/counters counts now (for /diagnostics)."""
        row = counter_row(self._rack, -1, self._schedule.malformed)
        return {n: v for n, v in zip(topics.RACK_COUNTER_FIELDS, row) if n not in ('tick', 'faulted')}

    def _publish_event(self, k: int, event: str, detail: dict):
        self._pub_events.publish(endpoints.event_message(k, NODE_NAME, event, detail))
        if event != 'rack_error':
            self._log.warn(f'tick {k}: {event}', key=event, every_s=1.0)

    @property
    def rack(self) -> IoRack:
        return self._rack


def main(args=None):
    return endpoints.run_node(IoRackNode, 'io_rack', args)


if __name__ == '__main__':
    raise SystemExit(main())
