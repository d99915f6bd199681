"""Per-node timing rows for /diagnostics/timing (pure; the node passes the times in).

Every node reports once per window of `every` ticks (topics.TIMING_LOCKSTEP_EVERY): the worst step
duration and lateness of the window, how many steps exceeded the 500 us processing budget of Table 2-3,
and how many ticks it missed (a tick number skipped). The real-time clock master (the I/O rack's timer)
also appends each tick's lateness, so the harness gets the full distribution at 1/every of the messages.
"""
from __future__ import annotations

from clamp_io import topics

BUDGET_S = 500e-6


class StepTimer:
    def __init__(self, node_name: str, every: int = topics.TIMING_LOCKSTEP_EVERY, keep_lateness: bool = False):
        if every < 1:
            raise ValueError(f'every must be >= 1, got {every}')
        self.node_code = float(topics.NODE_NAMES.index(node_name))
        self.every = every
        self.keep_lateness = keep_lateness
        self._reset()
        self._last_k = None
        self.steps = 0
        self.over_budget = 0
        self.missed = 0
        # the last complete window, by the names of clamp_io.diagnostics (the ~1 Hz aggregate reads it); None before
        self.last_window: dict | None = None

    @property
    def last_tick(self) -> int | None:
        """The newest tick recorded (None: none yet)."""
        return self._last_k

    def _reset(self):
        self._worst_step_s = 0.0
        self._worst_late_s = float('-inf')
        self._n = 0
        self._n_over = 0
        self._n_missed = 0
        self._n_command_late = 0
        self._worst_cpu_s = 0.0
        self._lateness = []

    def record(self, k: int, wall_s: float, step_s: float, lateness_s: float = 0.0,
               command_late: bool = False, cpu_s: float | None = None) -> list | None:
        """Account the step of tick k; the /diagnostics/timing row when the window is complete. ``command_late``
        (the real-time rack): tick k ran without U_{k-1}; counted when the wake-up itself was in time (a tick is
        late once). ``cpu_s``: the step's CPU time (thread time; None: taken as ``step_s``)."""
        if self._last_k is not None and k > self._last_k + 1:
            self._n_missed += k - self._last_k - 1
            self.missed += k - self._last_k - 1
        self._last_k = k
        self.steps += 1
        self._n += 1
        if step_s > BUDGET_S:
            self._n_over += 1
            self.over_budget += 1
        self._worst_step_s = max(self._worst_step_s, step_s)
        self._worst_late_s = max(self._worst_late_s, lateness_s)
        self._worst_cpu_s = max(self._worst_cpu_s, step_s if cpu_s is None else cpu_s)
        if command_late and lateness_s <= BUDGET_S:
            self._n_command_late += 1
        if self.keep_lateness:
            self._lateness.append(lateness_s)
        if self._n < self.every:
            return None
        row = [self.node_code, float(k), wall_s, self._worst_step_s, self._worst_late_s, float(self._n),
               float(self._n_over), float(self._n_missed), float(self._n_command_late),
               self._worst_cpu_s, *self._lateness]
        self.last_window = {'window_ticks': self._n, 'window_worst_step_s': self._worst_step_s,
                            'window_worst_lateness_s': self._worst_late_s, 'window_worst_cpu_step_s': self._worst_cpu_s}
        self._reset()
        return row
