"""Per-node timing rows for /diagnostics/timing (pure; the node passes the times in).

The loop's clock master (the I/O rack in real time) reports every tick: its lateness is the loop's. Every
other node, and every node in lockstep, reports every `every` ticks the worst step duration and lateness
of the window, so the 1 kHz tick carries loop traffic only (topics.TIMING_LOCKSTEP_EVERY).
"""
from __future__ import annotations

from clamp_io import topics


class StepTimer:
    def __init__(self, node_name: str, every: int = 1):
        if every < 1:
            raise ValueError(f'every must be >= 1, got {every}')
        self.node_code = float(topics.NODE_NAMES.index(node_name))
        self.every = every
        self._worst_step_s = 0.0
        self._worst_late_s = float('-inf')
        self.steps = 0
        self.over_budget = 0                 # steps longer than the 500 us budget of Table 2-3

    def record(self, k: int, wall_s: float, step_s: float, lateness_s: float = 0.0) -> list | None:
        """Account one step; the /diagnostics/timing row (topics.TIMING_FIELDS) when one is due."""
        self.steps += 1
        if step_s > 500e-6:
            self.over_budget += 1
        self._worst_step_s = max(self._worst_step_s, step_s)
        self._worst_late_s = max(self._worst_late_s, lateness_s)
        if k % self.every:
            return None
        row = [self.node_code, float(k), wall_s, self._worst_step_s, self._worst_late_s]
        self._worst_step_s, self._worst_late_s = 0.0, float('-inf')
        return row
