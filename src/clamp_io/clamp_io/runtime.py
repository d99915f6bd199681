"""The rclpy side of a node's life (imported by the thin nodes, endpoints.run_node and the composed container): the
done watch after the scenario, the real-time set-up of a process started on its own, and the one spin loop that
runs the I/O rack's ticks between the executor's callbacks. The decisions are clamp_io.lifecycle's (pure).
"""
from __future__ import annotations

import os
import time

from clamp_io import diagnostics, lifecycle, topics
from clamp_io.paramtable import declare_on_node

POLL_S = 0.1          # the executor's wait when no tick is due (before the epoch is known, or no rack here)


class DoneWatch:
    """A node's end of the scenario (lifecycle.DoneRule): declares LIFECYCLE_PARAMS, listens to /graph/done (a
    message kept per loop node: reports that come together must not overwrite each other) and sends the node's own
    report when it is due. ``on_hold(tick)`` (the rack): called once with the first held tick, before the rack's
    report goes out. ``finished``: an on_done 'exit' node may leave now. Checked on every report and every 50 ms
    (steady clock)."""

    def __init__(self, node, log=None, on_hold=None):
        from rclpy.clock import Clock, ClockType
        from std_msgs.msg import String

        from clamp_io.endpoints import create_publisher, create_subscription
        self.values = declare_on_node(node, lifecycle.LIFECYCLE_PARAMS)
        self._name = node.get_name()
        self._rule = lifecycle.DoneRule(self._name, self.values['on_done'])
        self._log = log
        self._on_hold = on_hold
        self._held = False
        self._String = String
        qos = topics.qos_profile(topics.GRAPH_DONE.qos)
        qos.depth = max(qos.depth, len(topics.LOOP_NODES))
        self._pub = create_publisher(node, String, topics.GRAPH_DONE.name, qos)
        create_subscription(node, String, topics.GRAPH_DONE.name, self._on_report, qos)
        self._timer = node.create_timer(0.05, self._check, clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def on_done(self) -> str:
        return self._rule.on_done

    def own_done(self, tick: int) -> None:
        """The node itself is done at `tick` (the reference: its R_tick says done)."""
        if self._rule.done_tick is None:
            self._rule.on_own_done(tick)
            self._check()

    def _on_report(self, msg) -> None:
        self._rule.on_report(msg.data)
        self._check()

    def _check(self) -> None:
        rule = self._rule
        if self._on_hold is not None and not self._held and rule.hold_from is not None:
            self._held = True
            self._on_hold(rule.hold_from)
        report = rule.report(time.monotonic())
        if report is not None:
            self._pub.publish(self._String(data=report))
            if self._log is not None:
                what = ('stays up, the valve held at 0 V, until SIGINT' if rule.on_done == 'hold'
                        else f'exits in {lifecycle.DONE_LINGER_S:g} s once the rack holds the valve at 0 V')
                self._log.info(f'{self._name}: done (scenario done at tick {rule.done_tick}); on_done '
                               f'{rule.on_done}: {what}')

    @property
    def finished(self) -> bool:
        return self._rule.exit_due(time.monotonic())

    @property
    def reported(self) -> bool:
        """The node has reported done (the scenario is over for it)."""
        return self._rule.reported


class Diagnostics:
    """A node's /diagnostics publisher (topics.DIAGNOSTICS): once per diagnostics.PERIOD_S (steady clock) the
    status of clamp_io.diagnostics.Aggregate as a diagnostic_msgs/DiagnosticArray. ``gate``: the node's StartGate
    (forming until it opens), ``done_watch``: its DoneWatch (done once it reported), ``timer``: its StepTimer (None:
    not timed); ``last_tick``, ``extra``, ``fault``: callables giving the node's newest tick, its counters (name ->
    count) and other values, and why it is faulted (None when it is not). Cost (measured 2026-12-22 on this 2-core
    host at load 9, the rack's status with its 13 counters, built and serialized): 86 us median, 246 us p95, once a
    second, between two of the rack's ticks (their late threshold is 500 us)."""

    def __init__(self, node, gate, done_watch, timer=None, last_tick=None, extra=None, fault=None):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from rclpy.clock import Clock, ClockType

        from clamp_io.endpoints import publisher
        self._node = node
        self._gate, self._watch, self._timer = gate, done_watch, timer
        self._last_tick, self._extra, self._fault = last_tick, extra, fault
        self._aggregate = diagnostics.Aggregate(node.get_fully_qualified_name())
        self._msg_types = DiagnosticArray, DiagnosticStatus, KeyValue
        self._pub = publisher(node, DiagnosticArray, topics.DIAGNOSTICS)
        self.last_status: diagnostics.Status | None = None
        self._timer_handle = node.create_timer(diagnostics.PERIOD_S, self.publish,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish(self) -> None:
        fault = self._fault() if self._fault is not None else None
        state = diagnostics.life_state(self._gate.is_open, self._watch.reported, fault)
        status = self._aggregate.status(
            time.monotonic(), state, self._timer, self._last_tick() if self._last_tick is not None else None,
            self._extra() if self._extra is not None else None, fault)
        self.last_status = status
        array_cls, status_cls, kv_cls = self._msg_types
        msg = array_cls()
        msg.header.stamp = self._node.get_clock().now().to_msg()     # the node's time (sim time in lockstep)
        msg.status = [status_cls(level=bytes([status.level]), name=status.name, message=status.message,
                                 hardware_id=status.hardware_id,
                                 values=[kv_cls(key=k, value=v) for k, v in status.values])]
        self._pub.publish(msg)


def realtime_setup(name: str, values: dict, lockstep: bool, log) -> str | None:
    """A process started on its own, in real time: SCHED_FIFO at ``realtime_priority`` for every thread of it and its
    CPU of lifecycle.planned_cpu, where the host allows; logs and returns the line (None in lockstep: nothing
    done)."""
    if lockstep:
        return None
    asked = int(values['realtime_priority'])
    n_cpus = os.cpu_count() or 1
    cpu = None
    if values['realtime_pinning']:
        cpu = int(values['realtime_cpu']) % n_cpus if values['realtime_cpu'] >= 0 else lifecycle.planned_cpu(name, n_cpus)
    priority_set, cpu_set = (asked if asked > 0 else 0), cpu is not None
    for tid in _threads():
        if asked > 0 and priority_set:
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(asked))
            except OSError:
                priority_set = 0
        if cpu is not None:
            try:
                os.sched_setaffinity(tid, {cpu})
            except OSError:
                cpu_set = False
    line = f'{name}: real-time set-up: ' + lifecycle.describe_setup(asked, priority_set, cpu, cpu_set)
    log.info(line)
    return line


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        return [0]


def chain_links(nodes, chain) -> list[tuple]:
    """The subscriptions of ``chain`` (schedule.TICK_CHAIN: (node name, topic) in causal order) among ``nodes`` (the
    nodes of this process), as (take, message type, raw, callback) in that order; a link whose node or subscription
    is not in this process is left out (its messages come through the executor)."""
    from clamp_io.endpoints import node_topic_name
    by_name = {n.get_name(): n for n in nodes}
    links = []
    for node_name, topic_name in chain:
        node = by_name.get(node_name)
        if node is None:
            continue
        resolved = node.resolve_topic_name(node_topic_name(topic_name))
        for sub in node.subscriptions:
            if sub.topic_name == resolved:
                links.append((sub.handle.take_message, sub.msg_type, sub.raw, sub.callback))
                break
    return links


def take_chain(links) -> int:
    """Every message waiting on the chain's subscriptions, link by link in the chain's order, each handed to its
    subscription's callback (what the executor would do later: its own event for a message taken here finds the
    subscription empty and does nothing). A message a callback publishes on a later link of this process is waiting
    there by then (intra-process delivery within publish()), so one pass runs the tick's chain to its end. Returns
    how many messages were taken."""
    taken = 0
    for take, msg_type, raw, callback in links:
        while (info := take(msg_type, raw)) is not None:
            callback(info[0])
            taken += 1
    return taken


def spin(executor, keep_going, ticker=None, chain=()) -> None:
    """THE spin loop of a node process: the rack's tick when it is due (``ticker``: an IoRackNode whose ticks this
    thread runs -- schedule.WallClockTicks through run_due_tick), else the executor's next callback, waiting at most
    until the tick. Without a ticker (or before its epoch), spin_once with POLL_S. ``chain`` (chain_links: the
    composed loop, all four nodes in this process): right after each tick, take_chain runs the tick's chain -- plant,
    reference, controller, the rack's inputs -- so tick k's answers are in before tick k+1 whatever the executor's
    queue holds; a chain that runs past the next tick's time makes that tick late, and how far the chains are behind
    real time (``ticker.after_chain``: schedule.WallClockTicks.after_chain) goes to the rack's analog watchdog, so
    a peer slower than real time trips it instead of slowing the loop down unseen."""
    while keep_going():
        next_ns = None if ticker is None else ticker.next_tick_ns
        if next_ns is None:
            executor.spin_once(timeout_sec=POLL_S)
            continue
        wait_ns = next_ns - time.time_ns()
        if wait_ns <= 0:
            if not ticker.run_due_tick(time.time_ns()):
                return
            if chain:
                take_chain(chain)
                ticker.after_chain(time.time_ns())
            continue
        executor.spin_once(timeout_sec=min(POLL_S, wait_ns * 1e-9))
