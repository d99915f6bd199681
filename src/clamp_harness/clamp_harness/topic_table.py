"""The harness's view of THE topic table of the project, `clamp_io.topics` (DESIGN.md): each row as a
`TopicSpec` (name, message type, data-array labels, latched, history depth) for the recorder, playback and the
bag reader, which also take specs of topics outside the table (bags of other graphs).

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
from typing import Sequence

from clamp_io import topics as io_topics

from .errors import TopicError

FLOAT64_ARRAY = io_topics.FLOAT64_MULTI_ARRAY
JOINT_STATE = io_topics.JOINT_STATE
CLOCK = io_topics.CLOCK
STRING = io_topics.STRING

RUN_CONFIG_TOPIC = io_topics.RUN_CONFIG.name
CLOCK_TOPIC = io_topics.CLOCK_TOPIC.name
TIMING_TOPIC = io_topics.DIAGNOSTICS_TIMING.name
GRAPH_READY_TOPIC = io_topics.GRAPH_READY.name
GRAPH_DONE_TOPIC = io_topics.GRAPH_DONE.name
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


RUN_CONFIG_SPEC = TopicSpec(RUN_CONFIG_TOPIC, STRING, latched=True, depth=1)


def _spec(topic) -> TopicSpec:
    """The TopicSpec of a row of clamp_io.topics (its QoS profile gives latched and depth)."""
    qos = io_topics.QOS_PROFILES[topic.qos]
    return TopicSpec(topic.name, topic.msg_type, tuple(topic.fields) if topic.fields else None,
                     qos.durability == 'transient_local', max(100, qos.depth))


def project_topics() -> tuple[TopicSpec, ...]:
    """The project's recorded topics: every row of clamp_io.topics that is recorded (not /diagnostics)."""
    return tuple(_spec(t) for t in io_topics.TOPICS if t.recorded)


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
