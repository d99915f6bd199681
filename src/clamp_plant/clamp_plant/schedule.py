"""Which valve telegram drives which period: the plant node's tick bookkeeping (pure, no rclpy).

DESIGN tick schedule: /io/valve tick k carries V_k, held over [t_k, t_{k+1}).

* Lockstep: period k is integrated once /clock k has been seen and V_k is in, in tick order.
* Real time: a telegram is integrated when it arrives. Periods whose telegram is missing hold the last value
  (zero-order hold, integrated first). The first telegram starts the plant's time at its tick. A telegram of
  a period already integrated is dropped.

A telegram of the wrong length is ignored. One with a non-finite value is rejected and counted
(``rejected_nonfinite``); it never reaches the plant, and the valve holds its value.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from clamp_io import topics

_N_FIELDS = len(topics.VALVE_FIELDS)
_TICK = topics.VALVE_FIELDS.index('tick')
_VALVE = topics.VALVE_FIELDS.index('valve_v')
_DIFF = topics.VALVE_FIELDS.index('differential_on')


@dataclass(slots=True)
class Rejected:
    """A valve telegram turned away: its tick (-1 when not finite) and the count so far."""

    tick: int
    count: int


class ValveSchedule:
    """``on_clock(k)`` / ``on_valve(data)`` -> the periods to integrate now, as ``(k, valve_v, differential_on)``."""

    def __init__(self, lockstep: bool):
        self.lockstep = bool(lockstep)
        self.rejected_nonfinite = 0
        self._clock_k = -1
        self._valves: dict[int, tuple[float, bool]] = {}
        self._last_k = -1                      # the last period handed out
        self._held = (0.0, False)              # the valve of that period (the plant starts at 0 V, off)

    @property
    def last_period(self) -> int:
        """The last period handed out (-1: none yet)."""
        return self._last_k

    @property
    def clock_tick(self) -> int:
        """The newest /clock tick seen (-1: none yet)."""
        return self._clock_k

    def on_clock(self, k: int) -> list[tuple[int, float, bool]]:
        self._clock_k = max(self._clock_k, k)
        return self._due()

    def on_valve(self, data) -> list[tuple[int, float, bool]] | Rejected:
        if len(data) != _N_FIELDS:
            return []
        if not all(math.isfinite(v) for v in data):
            self.rejected_nonfinite += 1
            return Rejected(int(data[_TICK]) if math.isfinite(data[_TICK]) else -1, self.rejected_nonfinite)
        self._valves[int(data[_TICK])] = (data[_VALVE], data[_DIFF] > 0.5)
        return self._due()

    def _due(self) -> list[tuple[int, float, bool]]:
        out = []
        if not self.lockstep:
            for k in sorted(self._valves):
                valve = self._valves.pop(k)
                if k <= self._last_k:
                    continue
                if self._last_k < 0:
                    self._last_k = k - 1
                out.extend((missed, *self._held) for missed in range(self._last_k + 1, k))
                out.append((k, *valve))
                self._last_k, self._held = k, valve
            return out
        while (k := self._last_k + 1) in self._valves and k <= self._clock_k:
            valve = self._valves.pop(k)
            out.append((k, *valve))
            self._last_k, self._held = k, valve
        return out
