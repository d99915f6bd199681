"""Thin rclpy node `controller` (ros2/demos talker style): /clock, /io/measurement, /reference/setpoint
-> /controller/command (+ /supervisor/events, /diagnostics/timing).

Parameters: THE table clamp_controller.params.PARAMS, declared up front with descriptors/ranges.
Lockstep (use_sim_time true): clock tick k -> U_k = ctrl(M_{k-1}, R_{k-1}) as soon as both
telegrams of tick k-1 are in (clamp_controller.lockstep). Real time: driven by /io/measurement (the I/O
rack's timer is the loop's clock): M_j makes tick j+1 due, computed at once with the newest telegrams;
ticks skipped by a stall are not caught up (the rack applies the newest command). Callbacks only hand
messages to the pure stepper and publish its results.
"""
from __future__ import annotations

import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from clamp_io import endpoints, ticktrace, topics
from clamp_io.paramtable import declare_on_node
from clamp_io.runtime import Diagnostics, DoneWatch
from clamp_io.schedule import MeasurementTicks, clock_tick
from clamp_io.timing import StepTimer
from clamp_plant.spec import spec_digest

from clamp_controller.errors import ControllerError, ControllerParamError
from clamp_controller.lockstep import build_stepper
from clamp_controller.params import PARAMS, ControllerParams

NODE_NAME = 'controller'
_NODE_CODE = float(topics.NODE_NAMES.index(NODE_NAME))
_SEQ = topics.MEASUREMENT_FIELDS.index('seq')


class ControllerNode(Node):

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        values = declare_on_node(self, PARAMS, error=ControllerParamError)
        params = ControllerParams(values)
        self._stepper = build_stepper(values)
        self._period_ns = round(params.sample_time_s * 1e9)
        self._lockstep = bool(self.get_parameter('use_sim_time').value)
        self._due = MeasurementTicks()                  # real time: the tick a measurement makes due
        self._trace = None if self._lockstep else ticktrace.from_environment(NODE_NAME)   # CLAMP_TICK_TRACE
        self._timer = StepTimer(NODE_NAME)
        self._log = endpoints.LoopLogger(self)

        self._pub_command = endpoints.row_publisher(self, topics.CONTROLLER_COMMAND)
        self._pub_events = endpoints.event_publisher(self)
        self._pub_timing = endpoints.row_publisher(self, topics.DIAGNOSTICS_TIMING)
        endpoints.row_subscription(self, topics.IO_MEASUREMENT, self._on_measurement)
        endpoints.row_subscription(self, topics.REFERENCE_SETPOINT, self._on_reference)
        self._gate = endpoints.start_gate(self, self._lockstep, self._on_clock, self._log,
                                          spec_digest(values['machine_spec']))
        self.done_watch = DoneWatch(self, self._log)     # after the scenario (clamp_io.lifecycle)
        stepper = self._stepper
        self.diagnostics = Diagnostics(
            self, self._gate, self.done_watch, self._timer,
            extra=lambda: {'rejected_nonfinite': stepper.rejected_nonfinite, 'stale_ticks': stepper.stale_ticks},
            fault=lambda: 'measurement watchdog tripped' if stepper.faulted else None)
        # real time: driven by /io/measurement (the I/O rack's timer is the loop's clock): M_j arriving
        # during period j makes tick j+1 due, computed as soon as R_j is in as well (DESIGN graph protocol)
        self.get_logger().info(f'controller: {"lockstep" if self._lockstep else "real-time"}, control law '
                               f'{params.control_law}, estimator '
                               f'{params.estimator}, use_ff {params.use_ff}')

    # ---- callbacks: hand over and publish ----
    def _on_measurement(self, data: list):
        if self._trace is not None and len(data) > 1:
            self._trace.mark('controller_meas_rx', int(data[1]))
        self._guarded(self._stepper.on_measurement, data)
        if not self._lockstep and data:
            k_due = self._due.on_measurement_seq(data[_SEQ])     # real time: only the tick due now
            if k_due is not None:
                self._guarded(self._stepper.on_clock, k_due, False)

    def _on_reference(self, data: list):
        if self._trace is not None and len(data) > 1:
            self._trace.mark('controller_ref_rx', int(data[1]))
        self._guarded(self._stepper.on_reference, data)

    def _on_clock(self, msg: Clock):
        self._guarded(self._stepper.on_clock, clock_tick(msg.clock.sec, msg.clock.nanosec, self._period_ns))

    def _guarded(self, fn, *args):
        started_s = time.monotonic()
        cpu0 = time.thread_time()
        try:
            results = fn(*args)
        except ControllerError as exc:
            self._log.error(str(exc), key='controller_error', every_s=1.0)
            return
        for k, data, cmd in results:
            self._pub_command.publish(data)
            if self._trace is not None:
                self._trace.mark('controller_tx', k)
            for e in cmd.events:
                self._pub_events.publish(endpoints.event_message(
                    e.tick, NODE_NAME, e.kind, {'t_s': e.t_s, 'position_m': e.position_m, 'value': e.value}))
                # logged at most once a second per kind: a burst of telegram losses must not stall the loop
                self._log.warn(f'tick {e.tick}: {e.kind} at q = {e.position_m:.4f} m ({e.value:.4g})',
                               key=e.kind, every_s=1.0)
            lateness_s = 0.0          # event-driven: the I/O rack's timer carries the loop's lateness
            row = self._timer.record(k, time.time(), time.monotonic() - started_s, lateness_s,
                                     cpu_s=time.thread_time() - cpu0)
            if row is not None:
                self._pub_timing.publish(row)


    def stop(self):
        """At the node's end (endpoints.run_node): the tick trace, when one was asked for."""
        if self._trace is not None:
            self._trace.dump()


def main(args=None):
    return endpoints.run_node(ControllerNode, 'controller', args)


if __name__ == '__main__':
    raise SystemExit(main())
