"""Stand-in nodes obeying the lockstep Graph protocol (DESIGN.md), for testing the harness.

Run: python standin_node.py ROLE --ros-args ...   with ROLE in io_rack, plant, reference, controller.
Each stand-in follows the tick schedule with trivial deterministic "physics" so that two lockstep
runs must produce identical bags:
  io_rack:    on /clock k and /plant/analog tick k (y(t_k)) and /controller/command tick k-1:
              /io/valve (V_k = U_{k-1}) and /io/measurement (M_k = ADC(y(t_k)))
  plant:      /plant/analog tick 0 = y(t_0) on /clock 0; on /clock k AND /io/valve tick k:
              x_{k+1} = x_k + 1e-3 * V_k -> /plant/analog tick k+1
  reference:  on /clock k: R_k = speed profile of k (+ M_{k-1} echo), done when k >= done_tick
  controller: on /clock k: U_k = gain * (R_{k-1} - M_{k-1})
Parameter die_at_tick (int, -1 = never): the process SIGKILLs itself on that /clock tick.
Each reports on /graph/ready once its loop links are matched (clamp_io.endpoints.StartGate, without holding
/clock: the harness sends tick 0 only after every reporting node has reported), as docs/plant_interface.md asks of
a node that joins the loop.
"""
import math
import os
import signal
import sys

import rclpy
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from clamp_io import topics as T
from clamp_io.endpoints import StartGate, message_class

ROLES = ('io_rack', 'plant', 'reference', 'controller')
# tick of each input a node needs for its step at /clock k: k + offset (default k - 1)
INPUT_OFFSETS = {T.PLANT_ANALOG.name: 0, T.IO_VALVE.name: 0}


def make(topic, **values):
    """The topic's clamp_interfaces message (the topic table's fields by name); fields not given are 0."""
    return message_class(topic.msg_type)(**{name: float(values.get(name, 0.0)) for name in topic.fields})


def field(msg, name):
    return getattr(msg, name)


class StandIn(Node):
    def __init__(self, role: str) -> None:
        super().__init__(role)
        self.role = role
        self.die_at_tick = self.declare_parameter('die_at_tick', -1).value
        self.done_tick = self.declare_parameter('done_tick', 1_000_000).value
        self.gain = self.declare_parameter('gain', 0.8).value
        qos = T.qos_profile('loop')
        self.pubs = {}
        self.latest = {}
        self.clock_tick = None
        self.done_step = None
        self.sent_first = False
        self.received = {}
        self.x = 1.0
        for topic in {'io_rack': (T.IO_MEASUREMENT, T.IO_VALVE), 'plant': (T.PLANT_ANALOG,),
                      'reference': (T.REFERENCE_SETPOINT,), 'controller': (T.CONTROLLER_COMMAND,)}[role]:
            self.pubs[topic.name] = self.create_publisher(message_class(topic.msg_type), topic.name, qos)
        listens = {'io_rack': (T.PLANT_ANALOG, T.CONTROLLER_COMMAND), 'plant': (T.IO_VALVE,),
                   'reference': (T.IO_MEASUREMENT, T.CONTROLLER_COMMAND),   # the command: a hold request
                   'controller': (T.IO_MEASUREMENT, T.REFERENCE_SETPOINT)}[role]
        self.inputs = [t.name for t in listens]
        for topic in listens:
            self.create_subscription(message_class(topic.msg_type), topic.name, self._store(topic), qos)
        self.create_subscription(Clock, '/clock', self.on_clock, T.qos_profile('clock'))
        self.gate = StartGate(self)

    def _store(self, topic):
        def cb(msg):
            tick = int(field(msg, 'tick'))
            history = self.received.setdefault(topic.name, {})
            history[tick] = msg
            for old in [t for t in history if t < tick - 5]:
                del history[old]
            self.try_step()
        return cb

    def on_clock(self, msg):
        k = int(round((msg.clock.sec * 1_000_000_000 + msg.clock.nanosec) / 1_000_000))
        if k == self.die_at_tick:
            os.kill(os.getpid(), signal.SIGKILL)
        self.clock_tick = k
        self.try_step()

    def try_step(self):
        """Step tick k once /clock k and every input of its tick (k-1; the plant: /io/valve k) are in."""
        k = self.clock_tick
        if k is None or k == self.done_step:
            return
        if self.role == 'plant' and k == 0 and not self.sent_first:
            self.sent_first = True      # y(t_0) goes out on /clock 0 as /plant/analog tick 0
            self.pubs[T.PLANT_ANALOG.name].publish(make(T.PLANT_ANALOG, tick=0, crosshead_position_m=self.x))
        need = {t: k + INPUT_OFFSETS.get(t, -1) for t in self.inputs}
        if any(n >= 0 and n not in self.received.get(t, {}) for t, n in need.items()):
            return
        self.latest = {t: self.received[t][n] for t, n in need.items() if n >= 0}
        self.done_step = k
        getattr(self, f'{self.role}_step')()

    def io_rack_step(self):
        k = self.clock_tick
        cmd = self.latest.get(T.CONTROLLER_COMMAND.name)
        valve = field(cmd, 'valve_v') if cmd is not None else 0.0
        analog = self.latest.get(T.PLANT_ANALOG.name)
        q = field(analog, 'crosshead_position_m') if analog is not None else 1.0
        self.pubs[T.IO_VALVE.name].publish(make(T.IO_VALVE, seq=k, tick=k, valve_v=round(valve, 3)))
        self.pubs[T.IO_MEASUREMENT.name].publish(
            make(T.IO_MEASUREMENT, seq=k, tick=k, crosshead_position_m=round(q, 6),
                 p_a_pa=math.nan, p_b_pa=math.nan))

    def plant_step(self):
        k = self.clock_tick
        valve = field(self.latest[T.IO_VALVE.name], 'valve_v')
        self.x += 1e-3 * valve
        self.pubs[T.PLANT_ANALOG.name].publish(make(
            T.PLANT_ANALOG, tick=k + 1, crosshead_position_m=self.x, p_a_pa=math.nan, p_b_pa=math.nan,
            cylinder_force_n=100 * valve))

    def reference_step(self):
        k = self.clock_tick
        v_ref = 0.5 * math.sin(k / 40.0)
        self.pubs[T.REFERENCE_SETPOINT.name].publish(
            make(T.REFERENCE_SETPOINT, seq=k, tick=k, v_ref_mps=v_ref, phase_code=1,
                 done=1 if k >= self.done_tick else 0))

    def controller_step(self):
        k = self.clock_tick
        ref = self.latest.get(T.REFERENCE_SETPOINT.name)
        meas = self.latest.get(T.IO_MEASUREMENT.name)
        v_ref = field(ref, 'v_ref_mps') if ref is not None else 0.0
        q = field(meas, 'crosshead_position_m') if meas is not None else 1.0
        u = max(-10.0, min(10.0, self.gain * (v_ref - (q - 1.0))))
        self.pubs[T.CONTROLLER_COMMAND.name].publish(make(T.CONTROLLER_COMMAND, seq=k, tick=k, valve_v=u))


def main(argv=None):
    argv = sys.argv if argv is None else argv
    role = argv[1]
    if role not in ROLES:
        raise SystemExit(f'role must be one of {ROLES}')
    rclpy.init(args=argv)
    node = StandIn(role)
    if os.environ.get('STANDIN_EXECUTOR', 'single') == 'events':
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor()
    else:
        executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():  # EventsExecutor.spin() of this rclpy build hangs; spin_once works (but
            # it lost messages now and then in our runs: SingleThreadedExecutor is the default)
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
