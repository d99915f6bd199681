"""The harness's view of the project's topic table.

THE topic table of the project is `clamp_io.topics` (DESIGN.md). Until that module exists (or when it
does not export what the harness needs) the fallback table below is used.
# TODO(clamp_io.topics): remove FALLBACK_TOPICS once clamp_io.topics exports the table; the adapter
# `project_topics()` accepts entries with attributes or keys `name`, `msg_type`/`msgtype`/`type`,
# optional `fields` (labels of the Float64MultiArray data) and `latched`/`transient_local`.

Float64MultiArray layout convention (the harness decodes all of these, first match wins):
1. `fields` of the topic-table entry, if given (data[i] is fields[i]; with an empty layout and more
   data than fields, the fields are a prefix and the rest is called data_<i>);
2. one dimension whose label lists the fields comma-separated ("tick,position_m,...", size = len(data));
3. one dimension per field (label = field name, size 1);
4. otherwise the columns are called data_0, data_1, ...
One field must be `tick` (the tick number k as a float) for the lockstep protocol.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Sequence

from .errors import TopicError

FLOAT64_ARRAY = 'std_msgs/msg/Float64MultiArray'
JOINT_STATE = 'sensor_msgs/msg/JointState'
CLOCK = 'rosgraph_msgs/msg/Clock'
STRING = 'std_msgs/msg/String'

RUN_CONFIG_TOPIC = '/run/config'
CLOCK_TOPIC = '/clock'
TIMING_TOPIC = '/diagnostics/timing'
TICK_FIELD = 'tick'


@dataclass(frozen=True)
class TopicSpec:
    """One recorded topic: name, ROS message type, data-array field labels, latched (transient local)."""

    name: str
    msg_type: str
    fields: tuple[str, ...] | None = None
    latched: bool = False
    depth: int = 100

    def __post_init__(self) -> None:
        if not self.name.startswith('/'):
            raise TopicError(f'topic name {self.name!r} must be absolute (start with /)')
        if self.msg_type.count('/') != 2:
            raise TopicError(f'topic {self.name}: message type {self.msg_type!r} is not pkg/msg/Name')


# TODO(clamp_io.topics): local stand-in of the project's topic table (names from DESIGN.md).
FALLBACK_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec(CLOCK_TOPIC, CLOCK),
    TopicSpec('/io/measurement', FLOAT64_ARRAY),
    TopicSpec('/io/valve', FLOAT64_ARRAY),
    TopicSpec('/plant/analog', FLOAT64_ARRAY),
    TopicSpec('/plant/joint_states', JOINT_STATE),
    TopicSpec('/reference/setpoint', FLOAT64_ARRAY),
    TopicSpec('/controller/command', FLOAT64_ARRAY),
    TopicSpec(TIMING_TOPIC, FLOAT64_ARRAY),
)

RUN_CONFIG_SPEC = TopicSpec(RUN_CONFIG_TOPIC, STRING, latched=True, depth=1)


def _get(entry: Any, *keys: str, default: Any = None) -> Any:
    for key in keys:
        if isinstance(entry, dict) and key in entry:
            return entry[key]
        if hasattr(entry, key):
            return getattr(entry, key)
    return default


def _adapt(entry: Any, qos_profiles: dict[str, Any]) -> TopicSpec:
    if isinstance(entry, TopicSpec):
        return entry
    name = _get(entry, 'name', 'topic')
    msg_type = _get(entry, 'msg_type', 'msgtype', 'type', 'message_type')
    if not isinstance(msg_type, str) and msg_type is not None:
        # a message class: build pkg/msg/Name from its module path
        msg_type = f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'
    if not name or not msg_type:
        raise TopicError(f'topic-table entry {entry!r} lacks a name or message type')
    fields = _get(entry, 'fields', 'labels', 'layout')
    latched = bool(_get(entry, 'latched', 'transient_local', default=False))
    depth = 100
    qos = qos_profiles.get(_get(entry, 'qos', default='')) if isinstance(_get(entry, 'qos'), str) else None
    if qos is not None:
        latched = latched or _get(qos, 'durability', default='') == 'transient_local'
        depth = max(depth, int(_get(qos, 'depth', default=depth)))
    return TopicSpec(str(name), str(msg_type), tuple(fields) if fields else None, latched, depth)


def project_topics() -> tuple[TopicSpec, ...]:
    """The project's recorded topics: clamp_io.topics if importable, else FALLBACK_TOPICS."""
    try:
        from clamp_io import topics as io_topics  # noqa: PLC0415 (optional, written concurrently)
    except ImportError:
        return FALLBACK_TOPICS
    table = None
    for attr in ('TOPICS', 'TOPIC_TABLE', 'topics'):
        candidate = getattr(io_topics, attr, None)
        if candidate is not None and not callable(candidate):
            table = candidate
            break
        if callable(candidate):
            table = candidate()
            break
    if table is None:
        return FALLBACK_TOPICS
    entries: Iterable[Any] = table.values() if isinstance(table, dict) else table
    qos_profiles = getattr(io_topics, 'QOS_PROFILES', {})
    specs = tuple(_adapt(e, qos_profiles) for e in entries)
    if not any(s.name == CLOCK_TOPIC for s in specs):
        specs = (TopicSpec(CLOCK_TOPIC, CLOCK),) + specs
    return specs


def with_run_config(topics: Sequence[TopicSpec]) -> tuple[TopicSpec, ...]:
    """`topics` plus the latched /run/config topic (exactly once)."""
    rest = tuple(t for t in topics if t.name != RUN_CONFIG_TOPIC)
    return (RUN_CONFIG_SPEC,) + rest


def by_name(topics: Sequence[TopicSpec], name: str) -> TopicSpec:
    for spec in topics:
        if spec.name == name:
            return spec
    known = ', '.join(t.name for t in topics)
    raise TopicError(f'unknown topic {name!r} (known: {known})')
