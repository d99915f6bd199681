"""Timing figures of a graph run (pure: arrays in, numbers out).

Real time: from the nodes' /diagnostics/timing `lateness_s` (wake-up lateness after the tick start);
a tick is late end to end when the rack woke up later than LATE_THRESHOLD_S (0.5 ms, Table 2-3 budget), skipped
it, or ran it without U_{k-1} (`window_command_late`).
Lockstep: from the harness's own per-tick round trip (publish /clock k .. last tick-k answer);
a tick is late when its round trip exceeded the 1 ms period by more than LATE_THRESHOLD_S.
p99_jitter_ms: 99th percentile of |lateness - median lateness| (real time) or of
|round trip - median round trip| (lockstep).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from clamp_io.timing import BUDGET_S

LATE_THRESHOLD_S = BUDGET_S     # the 500 us of Table 2-3; the rack counts its command-late ticks with it too
# node codes as in clamp_io.topics.NODE_NAMES (the I/O rack is the real-time loop's clock)
NODE_NAMES = ('harness', 'plant', 'io_rack', 'reference', 'controller')
CLOCK_MASTER_CODE = NODE_NAMES.index('io_rack')
PERIOD_S = 1e-3


def _p99_ms(values: np.ndarray) -> float:
    return float(np.percentile(np.abs(values), 99) * 1e3) if values.size else 0.0


def lockstep_timing(round_trips_s: Sequence[float], wall_s: float) -> dict[str, float | int]:
    trips = np.asarray(round_trips_s, dtype=float)
    ticks = int(trips.size)
    return {
        'ticks': ticks,
        'late_ticks': int(np.count_nonzero(trips > PERIOD_S + LATE_THRESHOLD_S)),
        'p99_jitter_ms': _p99_ms(trips - np.median(trips)) if ticks else 0.0,
        'wall_s': float(wall_s),
        'realtime_factor': float(ticks * PERIOD_S / wall_s) if wall_s > 0 else 0.0,
        'ticks_per_s': float(ticks / wall_s) if wall_s > 0 else 0.0,
        'mean_round_trip_ms': float(trips.mean() * 1e3) if ticks else 0.0,
    }


@dataclass(frozen=True)
class TimingRow:
    """One /diagnostics/timing row (clamp_io.timing.StepTimer): a window of a node's steps."""

    node_code: int
    tick: int
    worst_step_s: float
    worst_lateness_s: float
    window_ticks: int
    over_budget: int
    missed: int
    lateness_s: tuple = ()
    command_late: int = 0
    worst_cpu_step_s: float | None = None     # None: a bag from before the field (then only wall time is known)

    @classmethod
    def from_data(cls, data, labels) -> 'TimingRow':
        i = labels.index
        last = next(f for f in ('cpu_step_s', 'window_command_late', 'window_missed') if f in labels)  # older bags
        n_fixed = labels.index(last) + 1
        late = int(data[i('window_command_late')]) if 'window_command_late' in labels else 0
        cpu = float(data[i('cpu_step_s')]) if 'cpu_step_s' in labels else None
        return cls(int(data[i('node_code')]), int(data[i('tick')]), float(data[i('step_duration_s')]),
                   float(data[i('lateness_s')]), int(data[i('window_ticks')]), int(data[i('window_over_budget')]),
                   int(data[i('window_missed')]), tuple(float(x) for x in data[n_fixed:]), late, cpu)


def realtime_timing(rows: Sequence[TimingRow], ticks: int, wall_s: float,
                    receive_offsets_s: Sequence[float] = ()) -> dict:
    """Real-time figures from the nodes' timing rows.

    The loop's clock is the I/O rack's timer, whose rows list every tick's lateness: a tick is late when
    the rack woke up more than LATE_THRESHOLD_S after t_k, or missed when the rack skipped it. Per node:
    the worst step duration and the steps over the 500 us budget of Table 2-3. Without rack rows the
    harness's receive offsets (receive time - t_k of the answers) are used.
    """
    rack = [r for r in rows if r.node_code == CLOCK_MASTER_CODE]
    samples = np.asarray([x for r in rack for x in r.lateness_s], dtype=float)
    out: dict = {}
    if samples.size:
        missed = sum(r.missed for r in rack)
        command_late = sum(r.command_late for r in rack)
        woke_late = int(np.count_nonzero(samples > LATE_THRESHOLD_S))
        late_ticks = woke_late + missed + command_late
        jitter = _p99_ms(samples - np.median(samples))
        source = 'io_rack'
        span = samples.size + missed
        out.update(missed_ticks=missed, woke_late_ticks=woke_late, command_late_ticks=command_late,
                   late_fraction=late_ticks / span, rack_ticks=span,
                   p99_lateness_ms=float(np.percentile(samples, 99) * 1e3))
    else:
        offsets = np.asarray(receive_offsets_s, dtype=float)
        deviation = offsets - np.median(offsets) if offsets.size else offsets
        late_ticks = int(np.count_nonzero(deviation > LATE_THRESHOLD_S))
        jitter = _p99_ms(deviation)
        source = 'harness_receive'
    compute = {}
    for code in sorted({r.node_code for r in rows}):
        mine = [r for r in rows if r.node_code == code]
        name = NODE_NAMES[code] if 0 <= code < len(NODE_NAMES) else str(code)
        compute[name] = {'steps': sum(r.window_ticks for r in mine),
                         'worst_step_ms': max(r.worst_step_s for r in mine) * 1e3,
                         'worst_cpu_step_ms': max((r.worst_cpu_step_s or 0.0) for r in mine) * 1e3,
                         'steps_over_500us': sum(r.over_budget for r in mine),
                         'missed': sum(r.missed for r in mine)}
    if compute:
        out['compute'] = compute
    return {
        'ticks': int(ticks),
        'late_ticks': late_ticks,
        'p99_jitter_ms': jitter,
        'wall_s': float(wall_s),
        'realtime_factor': float(ticks * PERIOD_S / wall_s) if wall_s > 0 else 0.0,
        'timing_source': source,
        **out,
    }
