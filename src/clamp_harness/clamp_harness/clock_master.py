"""The harness node of a graph run: the /clock publisher (lockstep), the recorder's subscriptions and the per-tick
answer bookkeeping. Moved out of launcher.py."""
from __future__ import annotations

import time
from typing import Any, Sequence

from clamp_io.schedule import GraphFormation
from clamp_io.topics import HARNESS_NODE, LOOP_NODES, interface_topic

from .bags import BagRecorder
from .fields import NS_PER_TICK, array_labels, parse_raw, row_labels, row_values, tick_of
from .launch_config import NodeSpec, graph_clock_topic
from .timing import TimingRow
from .topic_table import CLOCK_TOPIC, FLOAT64_ARRAY, GRAPH_READY_TOPIC, TIMING_TOPIC, TopicSpec, project_topics

# ------------------------------------------------------------------------------------ the master
def _msg_class(msg_type: str):
    from clamp_io.endpoints import message_class  # noqa: PLC0415  (rclpy-dependent)
    return message_class(msg_type)


def _named_row(msg_type: str, msg, fields):
    """(labels, values) of a row message (clamp_interfaces row or Float64MultiArray), or None for any other."""
    topic = interface_topic(msg_type)
    if topic is not None and topic.is_row:
        row = row_values(topic, msg)
        return row_labels(topic, len(row)), row
    if msg_type == FLOAT64_ARRAY:
        return array_labels(msg, fields), list(msg.data)
    return None


def _rclpy_qos(spec: TopicSpec):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: PLC0415
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(spec.depth, 100),
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.latched
                      else DurabilityPolicy.VOLATILE)


def make_executor(context):
    """rclpy's C++ EventsExecutor when available (several times less overhead per callback)."""
    try:
        from rclpy.experimental import EventsExecutor  # noqa: PLC0415
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor  # noqa: PLC0415
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


class ClockMaster:
    """The harness node: /clock publisher, recorder subscriptions, per-tick answer bookkeeping."""

    def __init__(self, context, topics: Sequence[TopicSpec], recorder: BagRecorder, nodes: Sequence[NodeSpec],
                 mode: str, stop_topic: str | None, stop_field: str | None,
                 publish_topics: Sequence[str] = (), namespace: str = '') -> None:
        """``namespace``: the graph's ROS namespace ('' = root): the harness node is created there, so its endpoints
        (relative names, clamp_io.endpoints.node_topic_name) are the graph's, and its clock is graph_clock_topic's;
        the bag keeps the table's names."""
        import rclpy  # noqa: PLC0415
        from clamp_io import endpoints  # noqa: PLC0415  (rclpy-dependent)
        from rclpy.serialization import deserialize_message, serialize_message  # noqa: PLC0415
        from rosgraph_msgs.msg import Clock  # noqa: PLC0415
        self._endpoints = endpoints
        self._serialize = serialize_message
        self._deserialize = deserialize_message
        self._clock_cls = Clock
        self.node = rclpy.create_node(HARNESS_NODE, context=context, namespace=namespace or None,
                                      start_parameter_services=False, enable_rosout=False)
        self.clock_topic = graph_clock_topic(namespace)
        self.executor = make_executor(context)
        self.executor.add_node(self.node)
        self.recorder = recorder
        self.mode = mode
        self.current_tick = -1
        self.epoch_ns = 0
        self.stop_topic, self.stop_field = stop_topic, stop_field
        self.stop_requested_tick: int | None = None
        self._owner = {t: n.name for n in nodes for t in n.answers}
        self._offset = {t: int(n.answer_offsets.get(t, 0)) for n in nodes for t in n.answers}
        self.seen: dict[str, int] = {}
        self.pending: set[str] = set()
        self.answered_at: dict[int, float] = {}
        self.timing_rows: list[TimingRow] = []
        self.receive_offsets_s: list[float] = []
        self.specs = {t.name: t for t in topics}
        # the loop nodes' /graph/ready reports: a node reports once its own ends of its loop links are matched, so
        # when every node has reported, both ends of every link are (the harness sees only its own ends)
        self.formation = GraphFormation(tuple(n.name for n in nodes if n.name in LOOP_NODES))
        self.publishers: dict[str, Any] = {}
        clock_spec = self.specs.get(CLOCK_TOPIC, TopicSpec(CLOCK_TOPIC, 'rosgraph_msgs/msg/Clock'))
        # namespaced: the relative name 'clock' is <namespace>/clock (the table's /clock would stay global)
        self.clock_pub = endpoints.create_publisher(self.node, Clock, CLOCK_TOPIC.lstrip('/') if namespace
                                                    else CLOCK_TOPIC, _rclpy_qos(clock_spec))
        for name in publish_topics:
            self.publisher(self.specs[name])
        self.subscriptions = {}
        for spec in topics:
            if spec.name in (CLOCK_TOPIC, '/run/config'):
                continue
            self.subscriptions[spec.name] = endpoints.create_subscription(
                self.node, _msg_class(spec.msg_type), spec.name, self._callback(spec), _rclpy_qos(spec), raw=True)
        if GRAPH_READY_TOPIC not in self.subscriptions:      # not recorded in this run, still read
            from std_msgs.msg import String  # noqa: PLC0415
            ready = next(t for t in project_topics() if t.name == GRAPH_READY_TOPIC)
            self._ready_sub = endpoints.create_subscription(
                self.node, String, GRAPH_READY_TOPIC, lambda m: self.formation.on_ready(m.data), _rclpy_qos(ready))

    def _callback(self, spec: TopicSpec):
        cls = _msg_class(spec.msg_type)

        def on_message(raw: bytes) -> None:
            # raw CDR: recorded as received (no deserialize/serialize round trip); the few fields the
            # clock master needs are read from it directly (fields.parse_raw) for the 1 kHz topics
            now_ns = time.time_ns()
            msg = parse_raw(spec.msg_type, raw)
            if msg is None:
                msg = self._deserialize(raw, cls)
            tick = tick_of(spec.msg_type, msg, spec.fields)
            if spec.name == GRAPH_READY_TOPIC:
                self.formation.on_ready(msg.data)
            if self.mode == 'lockstep':
                stamp = (tick if tick is not None else max(self.current_tick, 0)) * NS_PER_TICK
            else:
                stamp = now_ns - self.epoch_ns
            if self.recorder.is_open:
                self.recorder.write_raw(spec.name, stamp, raw)
            named = _named_row(spec.msg_type, msg, spec.fields) if spec.name in (TIMING_TOPIC, self.stop_topic) else None
            if spec.name == TIMING_TOPIC and named is not None:
                labels, values = named
                if 'window_ticks' in labels and tick is not None:
                    self.timing_rows.append(TimingRow.from_data(values, labels))
            if spec.name in self._owner and tick is not None:
                self.seen[spec.name] = max(tick, self.seen.get(spec.name, tick))
                if self.mode == 'lockstep' and tick >= self.current_tick + self._offset[spec.name]:
                    self.pending.discard(spec.name)
                elif self.mode == 'realtime':
                    self.receive_offsets_s.append((now_ns - self.epoch_ns) / 1e9 - tick * 1e-3)
            if spec.name == self.stop_topic and self.stop_field and named is not None:
                labels, values = named
                if self.stop_field in labels and values[labels.index(self.stop_field)] >= 0.5:
                    if self.stop_requested_tick is None:
                        self.stop_requested_tick = tick
        return on_message

    def publisher(self, spec: TopicSpec):
        if spec.name not in self.publishers:
            self.publishers[spec.name] = self._endpoints.create_publisher(
                self.node, _msg_class(spec.msg_type), spec.name, _rclpy_qos(spec))
        return self.publishers[spec.name]

    def publish_clock(self, tick: int) -> None:
        from builtin_interfaces.msg import Time  # noqa: PLC0415
        ns = tick * NS_PER_TICK
        msg = self._clock_cls(clock=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000))
        self.current_tick = tick
        self.pending = {t for t in self._owner if self.seen.get(t, -1) < tick + self._offset[t]}
        if self.recorder.is_open:
            self.recorder.write_raw(CLOCK_TOPIC, ns, self._serialize(msg))
        self.clock_pub.publish(msg)

    def spin_once(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def missing_nodes(self) -> dict[str, list[str]]:
        out: dict[str, list[str]] = {}
        for topic in sorted(self.pending):
            out.setdefault(self._owner[topic], []).append(topic)
        return out

    def graph_name(self, topic: str) -> str:
        """The name in the graph of a table topic (the graph's namespace applied; /clock: the graph's clock)."""
        if topic == CLOCK_TOPIC:
            return self.clock_topic
        return self.node.resolve_topic_name(self._endpoints.node_topic_name(topic))

    def graph_missing(self, nodes: Sequence[NodeSpec]) -> list[str]:
        """Nodes whose publishers/subscriptions are not yet in the harness's view of the graph."""
        missing = []
        pubs_of, subs_of = self.node.get_publishers_info_by_topic, self.node.get_subscriptions_info_by_topic
        for spec in nodes:
            ok = all(any(i.node_name == spec.name for i in pubs_of(self.graph_name(t))) for t in spec.answers)
            ok = ok and all(any(i.node_name == spec.name for i in subs_of(self.graph_name(t))) for t in spec.listens)
            if not ok:
                missing.append(spec.name)
        if not missing:
            # every endpoint in the graph is matched with the harness's own endpoints
            for topic in {t for n in nodes for t in n.answers}:
                in_graph = len(pubs_of(self.graph_name(topic)))
                if self.subscriptions[topic].get_publisher_count() < in_graph:
                    missing.append(self._owner[topic])
            pubs = {CLOCK_TOPIC: self.clock_pub, **self.publishers}
            for topic, pub in pubs.items():
                if pub.get_subscription_count() < len(subs_of(self.graph_name(topic))):
                    missing.append(f'subscribers of {topic}')
        return missing

    def not_ready(self) -> list[str]:
        """The loop nodes that have a /graph/ready publisher in the graph but have not reported on it."""
        reporting = {i.node_name for i in self.node.get_publishers_info_by_topic(self.graph_name(GRAPH_READY_TOPIC))}
        return [n for n in self.formation.waiting() if n in reporting]

    def destroy(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.shutdown(timeout_sec=0.5)
        self.node.destroy_node()
