"""Per-tick trace of the real-time loop (pure, no rclpy): where the time of a tick goes, node by node.

Off unless the environment names a directory in ``CLAMP_TICK_TRACE`` (benchmarks/late_tick_trace.py sets it);
then every node marks the moments of its part of a tick -- the rack's wake-up, its lock, its publishing, each
node's receipt of an input and its answer -- as (event, tick, wall time [ns], run-queue delay [ns]) rows, and
writes them to ``<dir>/<node>.npy`` when it stops. The run-queue delay is the thread's cumulative time spent
runnable but not running (Linux /proc/thread-self/schedstat, second field): its growth between two marks is
the time the CPU was given to another thread or process (or the host took the CPU away); what a wait has
beyond it is spent blocked: on the GIL, a lock or the wire. Lockstep never traces (the node does not ask).
"""
from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import numpy as np

TRACE_ENV = 'CLAMP_TICK_TRACE'

# events (one code each; the analysis in benchmarks/late_tick_trace.py names them back)
EVENTS = ('epoch',            # rack: tick = 0, t = the epoch t_0 [ns] (the run's grid)
          'rack_wake',        # rack clock thread: sleep returned for tick k
          'rack_locked',      # rack clock thread: the node's lock acquired
          'rack_published',   # rack: M_k and V_k published
          'plant_valve_rx',   # plant: V_k received (callback entry)
          'plant_analog_tx',  # plant: Y_{k+1} published (tick = k+1)
          'rack_analog_rx',   # rack: Y_j received (tick = j)
          'reference_meas_rx',  # reference: M_j received (tick = j)
          'reference_tx',     # reference: R_k published (tick = k)
          'controller_meas_rx',  # controller: M_j received (tick = j)
          'controller_ref_rx',   # controller: R_j received (tick = j)
          'controller_tx',    # controller: U_k published (tick = k)
          'rack_command_rx',  # rack: U_j received (tick = j)
          'gc_start',         # the process's cyclic garbage collector starts (tick = its generation)
          'gc_stop',          # ... and ends
          )
CODE = {name: i for i, name in enumerate(EVENTS)}


def _run_delay_reader():
    """A function returning this thread's cumulative run-queue delay [ns] (0 where /proc has no schedstat)."""
    try:
        fd = os.open('/proc/thread-self/schedstat', os.O_RDONLY)
    except OSError:
        return lambda: 0

    def read() -> int:
        try:
            return int(os.pread(fd, 64, 0).split()[1])
        except (OSError, IndexError, ValueError):
            return 0
    return read


class TickTrace:
    """A bounded in-memory trace of one node; ``mark`` costs a clock read and a /proc read (~3 us)."""

    def __init__(self, node: str, directory: Path, capacity: int = 400_000):
        self.node = node
        self.path = Path(directory) / f'{node}.npy'
        self._rows = np.zeros((capacity, 4), dtype=np.int64)
        self._n = 0
        self._readers: dict[int, object] = {}

    def mark(self, event: str, tick: int, t_ns: int | None = None) -> None:
        if self._n >= len(self._rows):
            return
        ident = threading.get_ident()
        reader = self._readers.get(ident)
        if reader is None:
            reader = self._readers[ident] = _run_delay_reader()
        self._rows[self._n] = (CODE[event], int(tick), time.time_ns() if t_ns is None else int(t_ns), reader())
        self._n += 1

    def dump(self) -> Path:
        """Write the rows so far (temporary name, then moved: a reader never sees half a file)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + '.part')
        with tmp.open('wb') as f:
            np.save(f, self._rows[:self._n])
        tmp.replace(self.path)
        return self.path


def from_environment(node: str, gc_marks: bool = False) -> TickTrace | None:
    """The node's trace when ``CLAMP_TICK_TRACE`` names a directory, else None (no tracing). ``gc_marks``: the
    trace also marks the process's garbage collections (one node per process asks: the rack)."""
    directory = os.environ.get(TRACE_ENV, '')
    if not directory:
        return None
    trace = TickTrace(node, Path(directory))
    if gc_marks:
        import gc

        def on_gc(phase: str, info: dict) -> None:
            trace.mark('gc_start' if phase == 'start' else 'gc_stop', int(info.get('generation', -1)))
        gc.callbacks.append(on_gc)
    return trace


def load(directory: Path) -> dict[str, np.ndarray]:
    """node -> rows (event code, tick, wall ns, run-queue delay ns) of every trace in ``directory``."""
    return {p.stem: np.load(p) for p in sorted(Path(directory).glob('*.npy'))}
