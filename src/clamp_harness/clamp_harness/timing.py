"""Timing figures of a graph run (pure: arrays in, numbers out).

Real time: from the nodes' /diagnostics/timing `lateness_s` (wake-up lateness after the tick start);
a tick is late when any node woke up later than LATE_THRESHOLD_S (0.5 ms, Table 2-3 budget).
Lockstep: from the harness's own per-tick round trip (publish /clock k .. last tick-k answer);
a tick is late when its round trip exceeded the 1 ms period by more than LATE_THRESHOLD_S.
p99_jitter_ms: 99th percentile of |lateness - median lateness| (real time) or of
|round trip - median round trip| (lockstep).
"""
from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

LATE_THRESHOLD_S = 0.5e-3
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


def realtime_timing(node_ticks: Iterable[int], node_lateness_s: Iterable[float], ticks: int,
                    wall_s: float, receive_offsets_s: Sequence[float] = (), node_codes: Sequence[int] = (),
                    step_durations_s: Sequence[float] = ()) -> dict[str, float | int]:
    """node_ticks/node_lateness_s (/node_codes/step_durations_s): one entry per /diagnostics/timing row.

    The loop's clock is the I/O rack's timer (node code CLOCK_MASTER_CODE), which reports every tick: a
    tick is late when the rack woke up more than LATE_THRESHOLD_S after t_k, or missed when the rack has
    no row for it (its timer skipped it). Without rack rows, any node's rows or the harness's receive
    offsets are used. Per node: the worst step duration and how many rows exceeded the 500 us budget.
    """
    tick_arr = np.asarray(list(node_ticks), dtype=np.int64)
    late_arr = np.asarray(list(node_lateness_s), dtype=float)
    codes = np.asarray(list(node_codes), dtype=np.int64)
    steps = np.asarray(list(step_durations_s), dtype=float)
    out: dict = {}
    master = codes == CLOCK_MASTER_CODE if codes.size == tick_arr.size and codes.size else None
    if master is not None and np.any(master):
        mt, ml = tick_arr[master], late_arr[master]
        span = int(mt.max() - mt.min() + 1)
        missed = span - int(np.unique(mt).size)
        late_ticks = int(np.unique(mt[ml > LATE_THRESHOLD_S]).size) + missed
        jitter = _p99_ms(ml - np.median(ml))
        source = 'io_rack'
        out.update(missed_ticks=missed, late_fraction=late_ticks / span, rack_ticks=span,
                   p99_lateness_ms=float(np.percentile(ml, 99) * 1e3))
    elif late_arr.size:
        late_ticks = int(np.unique(tick_arr[late_arr > LATE_THRESHOLD_S]).size)
        jitter = _p99_ms(late_arr - np.median(late_arr))
        source = 'diagnostics'
    else:
        offsets = np.asarray(receive_offsets_s, dtype=float)
        deviation = offsets - np.median(offsets) if offsets.size else offsets
        late_ticks = int(np.count_nonzero(deviation > LATE_THRESHOLD_S))
        jitter = _p99_ms(deviation)
        source = 'harness_receive'
    if steps.size == codes.size and codes.size:
        out['compute'] = {NODE_NAMES[c]: {'worst_step_ms': float(steps[codes == c].max() * 1e3),
                                          'rows_over_budget': int(np.count_nonzero(steps[codes == c] > 500e-6))}
                          for c in np.unique(codes) if 0 <= c < len(NODE_NAMES)}
    return {
        'ticks': int(ticks),
        'late_ticks': late_ticks,
        'p99_jitter_ms': jitter,
        'wall_s': float(wall_s),
        'realtime_factor': float(ticks * PERIOD_S / wall_s) if wall_s > 0 else 0.0,
        'timing_source': source,
        **out,
    }
