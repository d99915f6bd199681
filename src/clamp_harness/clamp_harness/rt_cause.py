"""Why a real-time run tripped a watchdog (pure: the run's figures in, one cause out; no lockstep, no rclpy).

The watchdogs stay strict (5 periods, a machine's rule). When one trips, the run says which of three things
happened in the periods before the trip:

* ``host_stall``   -- no node ran: the host's steal counter of the loop CPU (/proc/stat, the independent probe the
  harness reads on the other CPU) grew around the trip: the hypervisor had the CPU.
* ``node_overrun`` -- a node's own work took longer than a period (its /diagnostics/timing worst step in CPU
  time) in those periods: that node held the loop up.
* ``cpu_contention`` -- no host steal and no node's own work (its step in CPU time) over a period, yet the loop's
  clock (the I/O rack's wake-up) was held off HOST_GAP_S or more, skipped ticks, or a step took longer than a
  period in wall time: the threads were held off the CPU by each other (the nodes' processes on the loop CPU, the
  GIL) or by a host stall too short for the steal counter's 10 ms resolution.
* ``lost_message`` -- the rack ran on time and every node's step fit the period, yet the watched input did not
  arrive: it was lost or late on the wire / in a receiver's queue (the link named).

Inputs: the trip (tick, source, event), the nodes' timing rows (clamp_harness.timing.TimingRow) and the steal
samples ((wall ns since the epoch, steal ns of the loop CPU)).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from .timing import CLOCK_MASTER_CODE, NODE_NAMES, PERIOD_S, TimingRow

CAUSES = ('host_stall', 'node_overrun', 'cpu_contention', 'lost_message')
HOST_GAP_S = 2e-3          # the rack woke this late (or skipped a tick): its thread did not run for 2 periods
STEAL_S = 1e-3             # steal of the loop CPU around the trip that counts as the host taking it
WINDOW_PERIODS = 10        # the periods before the trip that are looked at (the watchdog's 5, and 5 before)
STEAL_MARGIN_S = 0.012     # steal is counted in 10 ms clock ticks: the window is widened by that much each side

# which input each watchdog watches (the link a lost message was on)
WATCHED = {('controller', 'watchdog_trip'): '/io/measurement (the rack measures with a fresh /plant/analog)',
           ('io_rack', 'watchdog_trip'): '/controller/command',
           ('io_rack', 'analog_watchdog_trip'): '/plant/analog'}


@dataclass(frozen=True)
class Cause:
    cause: str
    detail: str
    tick: int
    source: str
    event: str

    def as_dict(self) -> dict:
        return {'cause': self.cause, 'detail': self.detail, 'tick': self.tick, 'source': self.source,
                'event': self.event}


def _window_rows(rows: Sequence[TimingRow], first: int, last: int) -> list[TimingRow]:
    """The rows whose window (the `window_ticks` executed steps and `missed` skipped ticks up to `tick`) overlaps
    ticks first..last."""
    return [r for r in rows if r.tick >= first and r.tick - r.window_ticks - r.missed < last]


def _own_step_s(row: TimingRow) -> float:
    return row.worst_step_s if row.worst_cpu_step_s is None else row.worst_cpu_step_s


def steal_in(samples: Sequence[tuple[int, int]], t0_ns: int, t1_ns: int) -> float:
    """Steal of the loop CPU [s] between the last sample before t0 and the first after t1 (0: no samples)."""
    before = [s for t, s in samples if t <= t0_ns]
    after = [s for t, s in samples if t >= t1_ns]
    if not before or not after:
        return 0.0
    return max(0.0, (after[0] - before[-1]) * 1e-9)


def classify(tick: int, source: str, event: str, rows: Sequence[TimingRow],
             steal_samples: Sequence[tuple[int, int]] = ()) -> Cause:
    """The cause of the trip at `tick` by `source`/`event`."""
    first = max(0, tick - WINDOW_PERIODS)
    window = _window_rows(rows, first, tick + 1)
    rack = [r for r in window if r.node_code == CLOCK_MASTER_CODE]
    worst_wake_s = max((r.worst_lateness_s for r in rack), default=0.0)
    skipped = sum(r.missed for r in rack)
    # a node's own work: its step in CPU time (a wall-time step also holds the time it was preempted or the host
    # had the CPU); bags from before the CPU-time field: wall time
    overruns = sorted(((_own_step_s(r), NODE_NAMES[r.node_code]) for r in window
                       if _own_step_s(r) > PERIOD_S and 0 <= r.node_code < len(NODE_NAMES)), reverse=True)
    held = max((r.worst_step_s for r in window), default=0.0)
    t0 = int((first * PERIOD_S - STEAL_MARGIN_S) * 1e9)
    t1 = int(((tick + 1) * PERIOD_S + STEAL_MARGIN_S) * 1e9)
    steal_s = steal_in(steal_samples, t0, t1)
    where = f'ticks {first}-{tick}'
    rack_text = (f'rack woke up to {worst_wake_s * 1e3:.2f} ms late, {skipped} tick(s) skipped' if rack else
                 'no rack timing row covers these ticks')
    if steal_s >= STEAL_S:
        return Cause('host_stall', f'no node ran: host steal {steal_s * 1e3:.0f} ms on the loop CPU ({where}; '
                     f'{rack_text})', tick, source, event)
    if overruns:
        step_s, node = overruns[0]
        return Cause('node_overrun', f'{node} step {step_s * 1e3:.2f} ms (CPU time) > the {PERIOD_S * 1e3:g} ms period ({where}; '
                     f'{rack_text})', tick, source, event)
    if worst_wake_s >= HOST_GAP_S or skipped or held > PERIOD_S:
        return Cause('cpu_contention', f'{rack_text}, a step held up to {held * 1e3:.2f} ms (wall) with no host '
                     f'steal and every node\'s own work (CPU time) within the period: '
                     f'the nodes\' processes / the GIL held the rack\'s clock off ({where})', tick, source, event)
    link = WATCHED.get((source, event), 'the watched input')
    return Cause('lost_message', f'{"rack on time (" + rack_text + ")" if rack else rack_text}, every node step '
                 f'within the period, {link} not '
                 f'in time ({where})', tick, source, event)


def classify_run(faults: Sequence[dict], rows: Sequence[TimingRow],
                 steal_samples: Sequence[tuple[int, int]] = ()) -> dict | None:
    """The cause of a run's first watchdog trip (faults: the run summary's entries {tick, source, event}); None
    when no watchdog tripped."""
    trips = [f for f in faults if str(f.get('event', '')).endswith('watchdog_trip')]
    if not trips:
        return None
    first = min(trips, key=lambda f: int(f.get('tick', 0)))
    return classify(int(first['tick']), str(first.get('source')), str(first.get('event')), rows,
                    steal_samples).as_dict()


def parse_steal(proc_stat: str, cpu: int, ns_per_tick: int = 10_000_000) -> int | None:
    """Steal time [ns] of `cpu` from the text of /proc/stat (its 8th value, in clock ticks); None when absent."""
    label = f'cpu{cpu}'
    for line in proc_stat.splitlines():
        parts = line.split()
        if parts and parts[0] == label and len(parts) > 8:
            return int(parts[8]) * ns_per_tick
    return None
