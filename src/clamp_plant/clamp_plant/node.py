"""Thin rclpy node `plant`: maps the plant parameter table and the topic table onto the Plant core.

The plant is the analog world (docs/DESIGN.md, tick schedule and graph protocol): /plant/analog tick k
is y(t_k); on /io/valve tick k (held over [t_k, t_{k+1})) it integrates one period and publishes the
true state at t_{k+1} on /plant/state and /plant/forces, and /plant/analog tick k+1. The first sample,
tick 0, goes out on /clock 0 (lockstep) or on a 10 ms timer until the first valve telegram (real time).
"""
from __future__ import annotations

import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from clamp_io import endpoints, ticktrace, topics
from clamp_io.cdr import JointStateEncoder
from clamp_io.paramtable import declare_on_node
from clamp_io.runtime import Diagnostics, DoneWatch
from clamp_io.schedule import clock_tick
from clamp_io.timing import StepTimer

from .build import build_plant
from .errors import PlantError
from .params import PLANT_PARAMS
from .schedule import Rejected, ValveSchedule
from .spec import spec_digest
from .telemetry import analog_row, forces_row, joint_state

NODE_NAME = 'plant'
_NODE_CODE = float(topics.NODE_NAMES.index(NODE_NAME))


def stamp(tick: int, period_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of /plant/state after tick k: Y_k is the state at t_{k+1}."""
    ns = max(0, (tick + 1) * period_ns)
    return ns // 1_000_000_000, ns % 1_000_000_000


class PlantNode(Node):

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._values = declare_on_node(self, PLANT_PARAMS, error=PlantError)
        self._plant = build_plant(self._values)
        self._period_ns = round(self._values['sample_period_s'] * 1e9)
        self._lockstep = bool(self.get_parameter('use_sim_time').value)
        self._schedule = ValveSchedule(self._lockstep)      # which telegram drives which period
        self._failed = False
        self._timer = StepTimer(NODE_NAME)
        self._log = endpoints.LoopLogger(self)
        self._trace = None if self._lockstep else ticktrace.from_environment(NODE_NAME)   # CLAMP_TICK_TRACE

        self._pub_analog = endpoints.row_publisher(self, topics.PLANT_ANALOG)
        self._pub_state = endpoints.publisher(self, JointState, topics.PLANT_STATE)   # serialized (clamp_io.cdr)
        self._joint_state = JointStateEncoder(topics.JOINT_NAMES)
        self._pub_forces = endpoints.row_publisher(self, topics.PLANT_FORCES)
        self._pub_timing = endpoints.row_publisher(self, topics.DIAGNOSTICS_TIMING)
        self._pub_events = endpoints.event_publisher(self)
        endpoints.row_subscription(self, topics.IO_VALVE, self._on_valve)
        self._gate = endpoints.start_gate(self, self._lockstep, self._on_clock, self._log,
                                          spec_digest(self._values['machine_spec']))
        self.done_watch = DoneWatch(self, self._log)     # after the scenario (clamp_io.lifecycle)
        self.diagnostics = Diagnostics(self, self._gate, self.done_watch, self._timer,
                                       fault=lambda: 'plant error' if self._failed else None)
        if self._lockstep:
            self._first_timer = None
        else:
            self._first_timer = self.create_timer(0.01, self._publish_first_sample)
        self.get_logger().info(f'plant: {self._values["actuator"]} actuator, mold {self._values["mold_mass_kg"]:g} kg, '
                               f'clamp {self._values["clamp_percent"]:g} %, '
                               f'{"lockstep" if self._lockstep else "real time"}')

    # ---- callbacks: the schedule says which periods to integrate ----
    def _on_clock(self, msg: Clock):
        k = clock_tick(msg.clock.sec, msg.clock.nanosec, self._period_ns)
        if k == 0 and self._schedule.clock_tick < 0:
            self._publish_first_sample()
        self._integrate(self._schedule.on_clock(k))

    def _publish_first_sample(self):
        if self._schedule.last_period < 0:
            self._pub_analog.publish(analog_row(0, self._plant.output))

    def _on_valve(self, data: list):
        if self._trace is not None and len(data) > 1:
            self._trace.mark('plant_valve_rx', int(data[1]))
        due = self._schedule.on_valve(data)
        if isinstance(due, Rejected):                   # never into the plant state: the valve holds its value
            self._pub_events.publish(endpoints.event_message(
                due.tick, NODE_NAME, 'valve_rejected_nonfinite', {'count': due.count}))
            self._log.warn(f'tick {due.tick}: non-finite valve telegram rejected', key='nonfinite', every_s=1.0)
            return
        self._integrate(due)

    def _integrate(self, periods):
        for k, valve_v, differential_on in periods:
            self._tick(k, valve_v, differential_on)

    def stop(self):
        """At the node's end (endpoints.run_node): the tick trace, when one was asked for."""
        if self._trace is not None:
            self._trace.dump()

    # ---- the tick ----
    def _tick(self, k: int, valve_v: float, differential_on: bool):
        if self._failed:
            return
        started = time.monotonic()
        cpu0 = time.thread_time()
        try:
            o = self._plant.step(valve_v, differential_on)
        except PlantError as exc:
            self._failed = True
            self._pub_events.publish(endpoints.event_message(k, NODE_NAME, 'plant_error', {'message': str(exc)}))
            self._log.error(f'tick {k}: {exc}')
            raise
        if self._first_timer is not None:
            self._first_timer.cancel()
            self._first_timer = None
        self._pub_analog.publish(analog_row(k + 1, o))
        if self._trace is not None:
            self._trace.mark('plant_analog_tx', k + 1)
        self._pub_state.publish(self._joint_state.encode(*stamp(k, self._period_ns), *joint_state(o)))
        self._pub_forces.publish(forces_row(k, o))
        if self._values['fault_step_sleep_s'] > 0.0:       # injected: a plant slower than real time
            time.sleep(self._values['fault_step_sleep_s'])
        row = self._timer.record(k, time.time(), time.monotonic() - started, cpu_s=time.thread_time() - cpu0)
        if row is not None:
            self._pub_timing.publish(row)


def main(args=None):
    return endpoints.run_node(PlantNode, 'plant', args)


if __name__ == '__main__':
    raise SystemExit(main())
