"""Faults seen in a run, for the run summary: every /supervisor/events entry that is not a normal
process event (die-kiss contact, an operator reset), with its tick and source, and the I/O rack's
counters of its last /io/counters row (losses, rejections, watchdog trips).
"""
from __future__ import annotations

from collections import Counter

from clamp_controller.supervisor import STOP_KINDS
from clamp_io import topics

NORMAL_EVENTS = ('die_kiss', 'stop_reset')
# /supervisor/events that stop the machine: a watchdog latch (rack: commands / analog; controller: measurements)
# and the controller's halts (obstacle, sensor fault)
SAFETY_STOP_EVENTS = ('watchdog_trip', 'analog_watchdog_trip') + STOP_KINDS


def faults_seen(rows) -> dict:
    """``rows``: loop.Recording.rows (topic -> [(stamp_ns, payload)]). Returns ``faults`` (list of
    {tick, source, event}, in tick order), ``fault_counts`` ({source/event: n}) and ``rack_counters``
    (the last /io/counters row as a dict, {} when none was recorded)."""
    events = [p for _, p in rows.get(topics.SUPERVISOR_EVENTS.name, []) if isinstance(p, dict)]
    faults = sorted(({'tick': int(e.get('tick', -1)), 'source': e.get('source'), 'event': e.get('event')}
                     for e in events if e.get('event') not in NORMAL_EVENTS),
                    key=lambda f: (f['tick'], str(f['source']), str(f['event'])))
    counts = Counter(f'{f["source"]}/{f["event"]}' for f in faults)
    counters = rows.get(topics.IO_COUNTERS.name, [])
    last = dict(zip(topics.RACK_COUNTER_FIELDS, counters[-1][1])) if counters else {}
    return {'faults': faults, 'fault_counts': dict(sorted(counts.items())),
            'rack_counters': {k: int(v) for k, v in last.items()}}


def safety_stops(faults) -> list:
    """The entries of a run summary's ``faults`` at which the safety chain stopped the machine (in order)."""
    return [f for f in faults if f.get('event') in SAFETY_STOP_EVENTS]
