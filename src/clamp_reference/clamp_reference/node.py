"""Thin rclpy node `reference` (ros2/demos talker style): /clock + /io/measurement (+ the hold request on
/controller/command) -> /reference/setpoint.

Lockstep (DESIGN tick schedule, step 3): at clock tick k it publishes R_k = ref(M_{k-1}, t_k) as
soon as the measurement telegram of tick k-1 is in (see clamp_reference.setpoint). All logic is
in the pure cores; this file only declares parameters, wires topics and logs.
"""
from __future__ import annotations

import sys

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from clamp_io import endpoints, ticktrace, topics
from clamp_io.paramtable import declare_on_node
from clamp_io.runtime import Diagnostics, DoneWatch
from clamp_io.schedule import MeasurementTicks, clock_tick
from clamp_plant.spec import spec_digest

from .errors import ReferenceError
from .params import PARAM_TABLE, ParamTableError
from .setpoint import build_stepper

_SEQ = topics.MEASUREMENT_FIELDS.index('seq')
_TICK = topics.REFERENCE_FIELDS.index('tick')
_DONE = topics.REFERENCE_FIELDS.index('done')


class ReferenceNode(Node):

    def __init__(self):
        super().__init__('reference')
        values = declare_on_node(self, PARAM_TABLE, error=ParamTableError)
        self._stepper = build_stepper(values)
        params = self._stepper.generator.params
        scenario = values['scenario']
        self._last_phase = None
        self._log = endpoints.LoopLogger(self)
        self._pub = endpoints.row_publisher(self, topics.REFERENCE_SETPOINT)
        endpoints.row_subscription(self, topics.IO_MEASUREMENT, self._on_measurement)
        # the controller's hold request (its own hold trigger, the stock replica): followed at the next setpoint
        endpoints.row_subscription(self, topics.CONTROLLER_COMMAND, self._stepper.on_command)
        self._lockstep = bool(self.get_parameter('use_sim_time').value)
        self._period_ns = round(self._stepper.period_s * 1e9)
        self._due = MeasurementTicks()                  # real time: the tick a measurement makes due
        self._trace = None if self._lockstep else ticktrace.from_environment('reference')   # CLAMP_TICK_TRACE
        self._gate = endpoints.start_gate(self, self._lockstep, self._on_clock, self._log,
                                          spec_digest(values['machine_spec']))
        self.done_watch = DoneWatch(self, self._log)     # after the scenario (clamp_io.lifecycle): it reports first
        self._last_tick = -1
        self.diagnostics = Diagnostics(self, self._gate, self.done_watch, last_tick=lambda: self._last_tick,
                                       extra=self._phase)     # not timed: event-driven, no StepTimer
        self.get_logger().info(f'reference: scenario {scenario}, decel points {params.decel_points_m}, '
                               f'{"lockstep" if self._lockstep else "real time (driven by /io/measurement)"}')

    def _on_clock(self, msg: Clock) -> None:
        self._publish(self._stepper.on_clock(clock_tick(msg.clock.sec, msg.clock.nanosec, self._period_ns)))

    def _on_measurement(self, data: list) -> None:
        if self._trace is not None and len(data) > 1:
            self._trace.mark('reference_meas_rx', int(data[1]))
        try:
            self._publish(self._stepper.on_measurement(data))
        except ReferenceError as exc:
            self._log.error(f'measurement rejected: {exc}', key='rejected', every_s=1.0)
            return
        if not self._lockstep and data:
            # real time: M_j arrived during period j, so R_{j+1} = ref(M_j) is due now (the I/O rack's
            # timer is the clock of the loop; DESIGN.md graph protocol); a tick skipped by a stall is not caught up
            k_due = self._due.on_measurement_seq(data[_SEQ])
            if k_due is not None:
                self._publish(self._stepper.on_clock(k_due))

    def _publish(self, setpoints) -> None:
        for data in setpoints:
            self._pub.publish(data)
            self._last_tick = data[_TICK]
            if self._trace is not None:
                self._trace.mark('reference_tx', int(data[1]))
            if data[_DONE] >= 0.5:
                self.done_watch.own_done(int(data[_TICK]))
        ref = self._stepper.last_reference
        if ref is not None and ref.phase != self._last_phase:
            self._last_phase = ref.phase
            self._log.info(f'phase {ref.phase}')


    def _phase(self) -> dict:
        ref = self._stepper.last_reference
        return {'phase': topics.PHASE_NAMES[0] if ref is None else ref.phase}

    def stop(self) -> None:
        """At the node's end (endpoints.run_node): the tick trace, when one was asked for."""
        if self._trace is not None:
            self._trace.dump()


def main(args=None):
    return endpoints.run_node(ReferenceNode, 'reference', args)


if __name__ == '__main__':
    sys.exit(main())
