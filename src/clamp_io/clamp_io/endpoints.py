"""Publishers and subscriptions of the project's nodes (rclpy; imported by the thin nodes only).

Same signatures as Node.create_publisher / create_subscription, but without rclpy's default QoS event
handlers: each of those is a waitable that the executor adds to its wait set on every spin iteration, and
at 1 kHz that bookkeeping dominated the nodes' CPU time (profiled: 16 handlers per io_rack iteration).
The default handlers only log incompatible-QoS warnings; every QoS here comes from the one topic table
(clamp_io.topics), so publishers and subscribers cannot be incompatible.
"""
from __future__ import annotations

import json

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks

from clamp_io import cdr
from clamp_io.errors import CdrError
from clamp_io.schedule import WAIT_FOR_PEERS_PARAM, links_waiting
from clamp_io.topics import CLOCK_TOPIC, GRAPH_READY, HARNESS_NODE, SUPERVISOR_EVENTS, loop_links


def node_topic_name(name: str) -> str:
    """The name a node creates its endpoint with: the table's names (absolute, '/io/valve') relative to the node's
    namespace ('io/valve'), so that `--ros-args -r __ns:=/m1` puts a machine's graph under /m1 and a remapping rule
    (`-r io/valve:=valve`) applies as ROS users expect; /clock stays global (as rclpy's own TimeSource has it)."""
    return name if name == CLOCK_TOPIC.name else name.lstrip('/')


def create_publisher(node, msg_type, name: str, qos):
    return node.create_publisher(msg_type, node_topic_name(name), qos,
                                 event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))


def create_subscription(node, msg_type, name: str, callback, qos, raw: bool = False):
    return node.create_subscription(msg_type, node_topic_name(name), callback, qos, raw=raw,
                                    event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))


def publisher(node, msg_type, topic):
    """A publisher for a row of the topic table (clamp_io.topics): its name and QoS profile."""
    from clamp_io.topics import qos_profile
    return create_publisher(node, msg_type, topic.name, qos_profile(topic.qos))


def subscription(node, msg_type, topic, callback):
    """A subscription for a row of the topic table (clamp_io.topics): its name and QoS profile."""
    from clamp_io.topics import qos_profile
    return create_subscription(node, msg_type, topic.name, callback, qos_profile(topic.qos))


def message_class(msg_type: str):
    """The rclpy message class of a type name 'pkg/msg/Name' (clamp_interfaces: built by scripts/setup.sh)."""
    import importlib
    pkg, _, name = msg_type.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def event_message(tick: int, source: str, event: str, detail: dict):
    """A /supervisor/events message (clamp_interfaces/msg/SupervisorEvent, the fields of topics.EVENT_KEYS; the
    detail as JSON text); header stamp t_k of the tick."""
    cls = message_class(SUPERVISOR_EVENTS.msg_type)
    msg = cls(tick=int(tick), source=source, event=event, detail=json.dumps(detail))
    if tick >= 0:
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(tick) * 1_000_000, 1_000_000_000)
    return msg


def event_publisher(node):
    """The /supervisor/events publisher of a node (publish `event_message(...)`)."""
    return publisher(node, message_class(SUPERVISOR_EVENTS.msg_type), SUPERVISOR_EVENTS)


class RowPublisher:
    """A publisher of a row topic of the topic table (a clamp_interfaces message, `Topic.is_row`) that takes the
    row (a sequence of floats in the table's field order) and sends it serialized (clamp_io.cdr.RowCodec): no
    Python message object per tick."""

    def __init__(self, pub, codec: cdr.RowCodec):
        self._pub = pub
        self._encode = codec.encode

    def publish(self, values) -> None:
        self._pub.publish(self._encode(values))


def row_publisher(node, topic) -> RowPublisher:
    """A RowPublisher for a row topic of the topic table."""
    return RowPublisher(publisher(node, message_class(topic.msg_type), topic), cdr.row_codec(topic))


def row_subscription(node, topic, callback):
    """A raw subscription to a row topic of the topic table: `callback(values)` gets the row (the message's fields
    in table order, then its tail) as a list of floats, an empty list when the bytes were not that message (the
    receiving node counts that as malformed, as it does a row of the wrong length)."""
    from clamp_io.topics import qos_profile
    decode = cdr.row_codec(topic).decode

    def on_bytes(buf: bytes) -> None:
        try:
            values = decode(buf)
        except CdrError:
            values = []
        callback(values)
    return create_subscription(node, message_class(topic.msg_type), topic.name, on_bytes, qos_profile(topic.qos),
                               raw=True)


class StartGate:
    """Opens once every loop link of the node (`topics.loop_links`: the topics it exchanges with the other nodes)
    is in its view of the graph and matched (`schedule.links_waiting`); then it reports the node ready on
    /graph/ready (with the digest of the machine spec the node runs). Nodes started one by
    one (`ros2 run`, any order) may see the clock master, or the rack start its epoch, before they have matched
    each other, and a loop message sent before its reader matched is lost (volatile QoS).
    Lockstep: the node's /clock ticks (`on_clock`) are held until the gate opens, then go to ``handler`` in order.
    Checked on every tick that comes and every 20 ms (steady clock: sim time stands still until tick 0 is
    answered)."""

    def __init__(self, node, handler=None, log=None, spec_digest: str = ''):
        from rclpy.clock import Clock, ClockType
        from std_msgs.msg import String
        # a graph that is not the whole loop (`clamp play` drives the plant alone, the harness in the rack's
        # place) has nothing to wait for: the harness that started it matched every endpoint itself
        self._wait = bool(node.declare_parameter(WAIT_FOR_PEERS_PARAM, True).value)
        self._node = node
        self._name = node.get_name()
        self._handler = handler
        self._log = log
        self._ready = String(data=json.dumps({'node': self._name, 'spec_digest': spec_digest}))
        self._pub_ready = publisher(node, String, GRAPH_READY)
        self._outputs, self._inputs = loop_links(self._name)
        self._held: list = []
        self._open = False
        self._timer = node.create_timer(0.02, self._check, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def waiting(self) -> list[str]:
        """The links not yet there (schedule.links_waiting), in this node's view of the graph."""
        if not self._wait:
            return []
        node, own = self._node, self._name
        pubs = {p.topic_name: p for p in node.publishers}
        subs = {s.topic_name: s for s in node.subscriptions}
        rows = {'out': [], 'in': []}
        for kind, links, mine, infos_of, matched_of in (
                ('out', self._outputs, pubs, node.get_subscriptions_info_by_topic, 'get_subscription_count'),
                ('in', self._inputs, subs, node.get_publishers_info_by_topic, 'get_publisher_count')):
            for topic, expected in links:
                name = node.resolve_topic_name(node_topic_name(topic.name))    # namespace and remapping applied
                endpoint = mine.get(name)
                if endpoint is None:              # not made: nothing to wait for on this name
                    continue
                infos = [i for i in infos_of(name) if i.node_name != own]
                others = {i.node_name for i in infos if i.node_name != HARNESS_NODE}
                rows[kind].append((topic.name, expected, len(others), getattr(endpoint, matched_of)(), len(infos)))
        return links_waiting(rows['out'], rows['in'])

    @property
    def is_open(self) -> bool:
        """Every loop link of the node is matched (it has reported ready)."""
        return self._open

    def on_clock(self, msg) -> None:
        if self._open:
            self._handler(msg)
            return
        self._held.append(msg)
        self._check()

    def _check(self) -> None:
        if self._open or self.waiting():
            return
        self._open = True
        self._timer.cancel()         # not destroyed here: destroying a timer inside its own callback can hang
        #                              rclpy's EventsExecutor
        if self._log is not None:
            self._log.info(f'{self._name}: every loop link matched'
                           + (f'; {len(self._held)} held tick(s) go on' if self._handler is not None else ''))
        self._pub_ready.publish(self._ready)
        held, self._held = self._held, []
        for msg in held:
            self._handler(msg)


def start_gate(node, lockstep: bool, clock_handler=None, log=None, spec_digest: str = '') -> StartGate:
    """The node's `StartGate`; in lockstep the node's /clock subscription goes through it to ``clock_handler``."""
    from rosgraph_msgs.msg import Clock as ClockMsg
    gate = StartGate(node, clock_handler if lockstep else None, log, spec_digest)
    if lockstep:
        subscription(node, ClockMsg, CLOCK_TOPIC, gate.on_clock)
    return gate


class LoopLogger:
    """Logging for the 1 kHz path of a node: the node's rcutils logger (console, log file and /rosout as
    with `node.get_logger()`), without rclpy's per-call caller lookup. Measured here: `get_logger().warn()`
    takes 18 ms the first time and 1.3-1.6 ms after (inspect.getframeinfo reads the source file); in the
    controller at die-kiss that first warning held the loop CPU for 6 ms and the rack's analog watchdog
    tripped. This call takes 4-10 us. `every_s` > 0 logs a key at most once per that many seconds."""

    def __init__(self, node, clock=None):
        import time

        from rclpy.logging import LoggingSeverity
        self._name = node.get_logger().name
        self._fallback = node.get_logger()
        self._severity = LoggingSeverity
        self._clock = clock or time.monotonic
        self._last: dict = {}
        try:
            from rclpy.impl.implementation_singleton import rclpy_implementation
            self._log = rclpy_implementation.rclpy_logging_rcutils_log
        except (ImportError, AttributeError):     # another rclpy: its own logger, slow but correct
            self._log = None

    def _emit(self, severity, message: str, key, every_s: float) -> None:
        if every_s > 0.0:
            now = self._clock()
            key = key if key is not None else message
            if now - self._last.get(key, -1e300) < every_s:
                return
            self._last[key] = now
        if self._log is None:
            self._fallback.log(message, severity)
        elif self._fallback.is_enabled_for(severity):
            self._log(severity, self._name, message, 'loop', __file__, 0)

    def info(self, message: str, key=None, every_s: float = 0.0) -> None:
        self._emit(self._severity.INFO, message, key, every_s)

    def warn(self, message: str, key=None, every_s: float = 0.0) -> None:
        self._emit(self._severity.WARN, message, key, every_s)

    def error(self, message: str, key=None, every_s: float = 0.0) -> None:
        self._emit(self._severity.ERROR, message, key, every_s)


def run_node(node_factory, name: str, args=None) -> int:
    """The `main()` of every node of the project (ros2/demos style): init, spin, destroy, try_shutdown.

    Bad input (a ValueError from a package's parameter table or core, or rclpy's ParameterException) is one
    clear line on stderr naming the offending parameter and exit code 2. SIGINT (Ctrl-C) and SIGTERM end the node
    normally (exit 0) in order: the spin loop ends, the node's own threads stop (its ``stop()``, if it has one),
    the node is destroyed, then the context shut down; rclpy's own handler is not installed, since it shuts the
    context down under running callbacks and threads, which then fail to publish ("publisher's context is
    invalid") with a traceback.

    Executor: rclpy's C++ EventsExecutor (measured here: lockstep 600-725 ticks/s against ~300 with the
    SingleThreadedExecutor, whose wait-set rebuild per callback dominated the nodes' CPU; real time: the
    rack's timer misses ~2 % of its ticks instead of 7-27 %). It is driven with spin_once, as its spin()
    did not return on shutdown in this rclpy build. CLAMP_EXECUTOR=single selects rclpy.spin.
    """
    import sys

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException

    import gc
    import os
    import signal
    import threading

    from clamp_io import runtime

    from rclpy.signals import SignalHandlerOptions
    stop = threading.Event()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    node = None
    try:
        node = node_factory()
        # everything built so far lives for the whole run: move it out of the cyclic collector's reach so
        # a full collection cannot pause the 1 kHz loop for milliseconds
        gc.collect()
        gc.freeze()
        if os.environ.get('CLAMP_EXECUTOR', 'events') == 'events':
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
        else:
            from rclpy.executors import SingleThreadedExecutor
            executor = SingleThreadedExecutor()
        executor.add_node(node)
        # the node's life (clamp_io.lifecycle): real time on its own -> its priority and CPU where the host allows;
        # after the scenario on_done 'exit' ends the loop; the rack's ticks run in this thread (runtime.spin)
        watch = getattr(node, 'done_watch', None)
        if watch is not None:
            runtime.realtime_setup(name, watch.values, bool(node.get_parameter('use_sim_time').value),
                                   node.get_logger())
        ticker = node if getattr(node, 'ticks_in_spin', False) else None
        runtime.spin(executor, lambda: rclpy.ok() and not stop.is_set() and not (watch is not None and watch.finished),
                     ticker)     # the signal handler runs when spin_once returns
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # SIGINT shuts the context down under a running spin_once; the executor can then fail on a callback's
        # half-torn-down argument (seen once on a loaded host: "Unable to convert call argument '0' to Python
        # object" from the controller stopped by SIGINT). After shutdown that is the end of the run, not an error.
        if rclpy.ok():
            raise
    except (ValueError, ParameterException) as exc:
        print(f'{name}: {exc}', file=sys.stderr, flush=True)
        return 2
    finally:
        if node is not None:
            if hasattr(node, 'stop'):
                node.stop()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
