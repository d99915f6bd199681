"""A graph run's bag as the lead's RunResult (clamp_harness.loop), so one run summary serves both."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from clamp_io import topics

from .bags import read_bag
from .fields import NS_PER_TICK, event_payload, row_values
from .topic_table import FLOAT64_ARRAY, JOINT_STATE, STRING


# the per-tick topics the run summary reads row by row (summary.run_trace: row i is tick i), with how a row names
# its tick: the 'tick' field of the topic table's layout, or (JointState) the header stamp t_{k+1}
_TICK_ALIGNED = {topics.PLANT_STATE.name: None, topics.PLANT_FORCES.name: topics.FORCES_FIELDS.index('tick'),
                 topics.REFERENCE_SETPOINT.name: topics.REFERENCE_FIELDS.index('tick'),
                 topics.CONTROLLER_COMMAND.name: topics.COMMAND_FIELDS.index('tick')}


def tick_aligned(rows: list, tick_of) -> tuple[list, int]:
    """`rows` (stamp, payload) as one row per tick 0..last: each at its tick (`tick_of(stamp, payload)`), a tick
    without a row holding the previous tick's row (a real-time bag may miss messages: the recorder lost them, or
    the node skipped the tick), a later duplicate of a tick replacing the earlier. Returns (rows, ticks filled)."""
    by_tick: dict[int, tuple] = {}
    for row in rows:
        k = tick_of(*row)
        if k >= 0:
            by_tick[k] = row
    if not by_tick:
        return [], 0
    out, filled, last = [], 0, None
    for k in range(max(by_tick) + 1):
        row = by_tick.get(k)
        if row is None:
            filled += 1
            row = last if last is not None else by_tick[min(by_tick)]
        out.append(row)
        last = row
    return out, filled


def recording_from_bag(bag: str | Path):
    """loop.Recording with the payload shapes of the in-process loop (lists, JointState triples, dicts); the
    per-tick topics the summary reads (`_TICK_ALIGNED`) one row per tick (`tick_aligned`), as in process: a real-time
    bag that lost 39 /plant/forces messages at tick 985 put the die-kiss contact 39 ms late when the rows were
    taken in order, and the crosshead's clamping speed after contact counted as a die-kiss violation."""
    from .bags import bag_types  # noqa: PLC0415
    from .loop import Recording  # noqa: PLC0415
    types = bag_types(bag)
    rec = Recording()
    for topic, (stamps, msgs) in read_bag(bag).items():
        kind = types[topic]
        row_topic = topics.interface_topic(kind)
        rows = []
        for stamp, msg in zip(stamps.tolist(), msgs):
            if row_topic is not None and row_topic.is_row:
                payload: Any = [float(v) for v in row_values(row_topic, msg)]
            elif row_topic is not None:
                payload = event_payload(msg)
            elif kind == FLOAT64_ARRAY:
                payload = [float(v) for v in msg.data]
            elif kind == JOINT_STATE:
                payload = ([float(v) for v in msg.position], [float(v) for v in msg.velocity],
                           [float(v) for v in msg.effort])
                if topic in _TICK_ALIGNED:      # the row stamp: the state's own time t_{k+1}, not its arrival
                    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            elif kind == STRING:
                try:
                    payload = json.loads(msg.data)
                except json.JSONDecodeError:
                    payload = msg.data
            else:
                continue
            rows.append((int(stamp), payload))
        if topic in _TICK_ALIGNED:
            index = _TICK_ALIGNED[topic]
            if index is None:
                rows, _ = tick_aligned(rows, lambda stamp, _: int(round(stamp / NS_PER_TICK)) - 1)
            else:
                rows, _ = tick_aligned(rows, lambda _, p: int(p[index]) if len(p) > index else -1)
        for stamp, payload in rows:
            rec.add(topic, stamp, payload)
    return rec


def summary_from_bag(bag: str | Path, scenario: str, values: dict) -> dict:
    """The contract's run summary of a recorded graph run."""
    from .loop import RunResult  # noqa: PLC0415
    from .summary import run_summary  # noqa: PLC0415
    rec = recording_from_bag(bag)
    ticks = len(rec.rows.get('/clock', []))
    return run_summary(RunResult(scenario, values, rec, ticks))


def _event_message(store, msg_type: str, event: dict):
    """The rosbags SupervisorEvent of an event dict {tick, source, event, detail} (header stamp t_k of the tick)."""
    tick = int(event.get('tick', -1))
    sec, nanosec = divmod(tick * NS_PER_TICK, 1_000_000_000) if tick >= 0 else (0, 0)
    header = store.types['std_msgs/msg/Header'](stamp=store.types['builtin_interfaces/msg/Time'](sec=sec,
                                                                                                  nanosec=nanosec),
                                                 frame_id='')
    return store.types[msg_type](header=header, tick=tick, source=str(event.get('source', '')),
                                 event=str(event.get('event', '')), detail=json.dumps(event.get('detail', {})))


def bag_from_recording(recording, bag: str | Path, run_config: dict | None = None,
                       machine: dict | None = None, complete: bool = True) -> dict:
    """Write an in-process loop.Recording as a bag with the graph's topics and message layouts.

    A row topic's payload is its clamp_interfaces message (clamp_io.cdr.RowCodec, as the nodes publish it),
    /plant/state a JointState (names from the topic table, header stamp = the row stamp), /clock a Clock, the
    events their SupervisorEvent, String topics the JSON of the payload. The 1 kHz messages are serialized directly
    (clamp_io.cdr: the bytes rosbags' serializer gives, without building its message objects). Returns
    {bag, messages}.
    """
    from .loop import cyclic_gc_paused  # noqa: PLC0415
    with cyclic_gc_paused():     # the messages are acyclic bytes and tuples: no collector passes over the recording
        return _write_recording(recording, bag, run_config, machine, complete)


def _write_recording(recording, bag, run_config, machine, complete) -> dict:
    from clamp_io import cdr  # noqa: PLC0415
    from .bags import BagRecorder  # noqa: PLC0415
    from .topic_table import CLOCK, project_topics  # noqa: PLC0415
    specs = {t.name: t for t in project_topics()}
    row_encoders = {t.name: cdr.row_codec(t).encode for t in topics.INTERFACE_TOPICS if t.is_row}
    store = None            # rosbags' type store, loaded only for a recording with events (the rare message)
    messages = []       # (stamp, topic, data) of every topic in the recording's order, then sorted by stamp
    for topic, items in recording.rows.items():
        spec = specs.get(topic)
        if spec is None:
            continue
        kind = spec.msg_type
        encode = row_encoders.get(topic)
        if encode is not None:
            messages += [(stamp, topic, encode(payload)) for stamp, payload in items]
        elif kind == topics.SUPERVISOR_EVENTS.msg_type:
            if items and store is None:
                from .bags import typestore  # noqa: PLC0415
                store = typestore()
            messages += [(stamp, topic, store.serialize_cdr(_event_message(store, kind, payload), kind))
                         for stamp, payload in items]
        elif kind == JOINT_STATE:
            encode = cdr.JointStateEncoder(list(spec.fields or ())).encode
            messages += [(stamp, topic, encode(stamp // 10**9, stamp % 10**9, *payload)) for stamp, payload in items]
        elif kind == CLOCK:
            clock = cdr.clock
            messages += [(stamp, topic, clock(stamp // 10**9, stamp % 10**9)) for stamp, _ in items]
        elif kind == STRING:
            string, dumps = cdr.string, json.dumps
            messages += [(stamp, topic, string(payload if isinstance(payload, str) else dumps(payload)))
                         for stamp, payload in items]
    messages.sort(key=_stamp_of)          # stable: equal stamps keep the order above
    with BagRecorder(bag, topics=list(specs.values()), run_config=run_config, machine=machine) as rec:
        if not complete:
            rec.mark_incomplete()
        rec.write_raw_many(messages)
    return {'bag': str(bag), 'messages': len(messages)}


def _stamp_of(message: tuple) -> int:
    return message[0]
