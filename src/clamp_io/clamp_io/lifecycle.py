"""A node's life around the loop (pure, no rclpy): its real-time set-up when started on its own, and what it does
after the scenario. Every node of the project declares LIFECYCLE_PARAMS (endpoints.run_node and the composed
container); the decisions are here, the nodes only apply them.

After the scenario (docs/ros2_run.md; issue 15): the reference's R_k says done -> the reference reports done on
/graph/done; the I/O rack, on that report, holds the valve at 0 V from the tick after it (IoRack.hold: its
watchdogs stop counting, nothing more is expected) and reports; the plant and the controller report once the rack
has. ``on_done`` 'hold': every node stays up, safe (the valve at 0 V), until SIGINT; 'exit': a node leaves its spin
loop DONE_LINGER_S after it has reported and the rack holds (so the valve is safe whichever node leaves first, and
its report is delivered before its writer goes), exit code 0.

Real-time set-up (started on its own, wall clock): the node asks the host for SCHED_FIFO at ``realtime_priority``
for every thread of its process and pins them to its CPU of planned_cpu -- the layout `clamp launch --mode realtime
--design processes` gives the processes (clamp_harness.rt_process uses this plan): the rack, the plant and the
controller on LOOP_CPU, the reference on the other. Where the host refuses (no CAP_SYS_NICE, one CPU) the node
says so in its log line ``real-time set-up: ...`` and runs on at normal priority.
"""
from __future__ import annotations

import json

from clamp_io.paramtable import Param

ON_DONE = ('hold', 'exit')
DONE_LINGER_S = 0.5          # on_done exit: the node leaves this long after it could (its report delivered)
LOOP_CPU = 0                 # real time: the CPU of the loop's watchdog pairs (rack + plant + controller)
CONTAINER_NODE = 'loop'      # the four nodes composed in one process (clamp_harness.container)

LIFECYCLE_PARAMS = (
    Param('on_done', str, 'hold', '-', 'after the scenario (the reference reports done on /graph/done): hold = '
          'stay up with the valve at 0 V until SIGINT; exit = leave with exit code 0 once the rack holds 0 V',
          choices=ON_DONE),
    Param('realtime_priority', int, 50, '-', 'real time, the node started on its own: SCHED_FIFO priority it asks '
          'for every thread of its process (0 = normal priority); refused by the host: logged, runs on', 0, 99),
    Param('realtime_pinning', bool, True, '-', 'real time, the node started on its own: pin its process to its CPU '
          '(realtime_cpu, or the plan: rack, plant and controller on CPU 0, reference on CPU 1)'),
    Param('realtime_cpu', int, -1, '-', 'real time, the node started on its own: the CPU to pin it to (-1 = the '
          'plan\'s)', -1, 1023),
)


def planned_cpu(node: str, n_cpus: int) -> int | None:
    """The node's CPU in a real-time run of separate processes (None: no plan for it, or one CPU only: nothing to
    choose): the rack and both partners its watchdogs watch (plant: analog, controller: commands) on LOOP_CPU, so that
    a CPU the host withdraws freezes a watched pair together; the reference (and the harness's recorder) on the next.
    Measured against it (hand-started, interleaved, 2026-12-22, reports/realtime/hand_started_cpu_plan-2026-12-22.txt):
    LOOP_CPU then runs 86-95 % of its time at SCHED_FIFO (rack 31 %, plant 26 %, controller 29 %) and the kernel's
    RT throttling (95 % of a second) was seen to stop its FIFO threads; the controller moved to the other CPU
    (`realtime_cpu:=1`) cut the late ticks from 39-100 % to 2.7-8 % but every such try tripped the rack's command
    watchdog (the split pair), as under the launcher with the recorder there: not adopted, 0 of 4 clean either way.
    The composed process (CONTAINER_NODE) runs on LOOP_CPU."""
    if n_cpus < 2:
        return None
    plan = {'io_rack': LOOP_CPU, 'plant': LOOP_CPU, 'controller': LOOP_CPU, 'reference': LOOP_CPU + 1,
            'harness': n_cpus - 1, CONTAINER_NODE: LOOP_CPU}
    return plan[node] % n_cpus if node in plan else None


def describe_setup(priority_asked: int, priority_set: int, cpu_asked: int | None, cpu_set: bool) -> str:
    """The node's log line after its real-time set-up: what it has, and what the host refused."""
    parts = []
    if priority_asked <= 0:
        parts.append('normal priority (realtime_priority 0)')
    elif priority_set:
        parts.append(f'SCHED_FIFO {priority_set}')
    else:
        parts.append(f'SCHED_FIFO {priority_asked} refused by the host (needs root or CAP_SYS_NICE): normal priority')
    if cpu_asked is None:
        parts.append('no CPU pinning (off, or one CPU)')
    elif cpu_set:
        parts.append(f'pinned to CPU {cpu_asked}')
    else:
        parts.append(f'pinning to CPU {cpu_asked} refused by the host')
    return ', '.join(parts)


# ---- after the scenario ----
RACK = 'io_rack'
REFERENCE = 'reference'


def done_report(node: str, tick: int) -> str:
    """The /graph/done message of `node` (topics.GRAPH_DONE: JSON {node, tick})."""
    return json.dumps({'node': node, 'tick': int(tick)})


class DoneRule:
    """One node's view of the end of the scenario. ``on_report(data)`` takes a /graph/done message, ``on_own_done``
    (the reference: its R_k says done) the node's own; ``report()`` is the report to send now (once), ``hold_from``
    the rack's first held tick, ``exit_due(now_s)`` whether an on_done 'exit' node leaves now."""

    def __init__(self, node: str, on_done: str = 'hold'):
        if on_done not in ON_DONE:
            raise ValueError(f'on_done must be one of {", ".join(ON_DONE)}, not {on_done!r}')
        self.node = node
        self.on_done = on_done
        self.done_tick: int | None = None        # the reference's done tick, once known
        self.rack_holds = False                  # the rack has reported: the valve is at 0 V
        self._reported_at_s: float | None = None
        self._pending: str | None = None

    def on_own_done(self, tick: int) -> None:
        """The reference: its setpoint of `tick` says done."""
        if self.done_tick is None:
            self.done_tick = int(tick)
            self._due()

    def on_report(self, data: str) -> None:
        """A /graph/done message (malformed ones are ignored)."""
        try:
            msg = json.loads(data)
            node, tick = str(msg['node']), int(msg['tick'])
        except (ValueError, KeyError, TypeError):
            return
        if node == REFERENCE and self.done_tick is None:
            self.done_tick = tick
        if node == RACK:
            self.rack_holds = True
            if self.done_tick is None:
                self.done_tick = tick
        self._due()

    @property
    def hold_from(self) -> int | None:
        """The rack: the first tick it holds the valve at 0 V (the tick after the reference's done tick)."""
        return None if self.done_tick is None else self.done_tick + 1

    def _due(self) -> None:
        if self._reported_at_s is not None or self._pending is not None or self.done_tick is None:
            return
        if self.node == RACK:
            self.rack_holds = True               # it holds once it reports (the node applies hold_from first)
        elif self.node != REFERENCE and not self.rack_holds:
            return                               # plant, controller: once the valve is safe
        self._pending = done_report(self.node, self.done_tick)

    def report(self, now_s: float) -> str | None:
        """The node's /graph/done message, when it is due (once)."""
        msg, self._pending = self._pending, None
        if msg is not None:
            self._reported_at_s = now_s
        return msg

    @property
    def reported(self) -> bool:
        return self._reported_at_s is not None

    def exit_due(self, now_s: float) -> bool:
        return (self.on_done == 'exit' and self._reported_at_s is not None and self.rack_holds
                and now_s - self._reported_at_s >= DONE_LINGER_S)
