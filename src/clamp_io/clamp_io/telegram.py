"""Telegrams between controller and I/O rack (thesis section 2.6.1): sequence numbers, loss/late
counting, a lossy/jittery link model, and packing for std_msgs/msg/Float64MultiArray.

A telegram is ``[seq, tick, *values]`` as float64; seq and tick are integers in [0, 2**53] so
the float encoding is exact.
"""
from __future__ import annotations

import bisect
import enum
import heapq
import math
from dataclasses import dataclass, field
from typing import Iterable, Sequence

from clamp_io.errors import TelegramError

MAX_EXACT_INT = 2 ** 53   # every integer up to this is exact in float64


def _check_index(name: str, value) -> int:
    if type(value) is int and 0 <= value <= MAX_EXACT_INT:      # the common cases first (1 kHz path)
        return value
    if type(value) is float and value.is_integer() and 0.0 <= value <= MAX_EXACT_INT:
        return int(value)
    if isinstance(value, bool):
        raise TelegramError(f'{name} must be an integer, got {value!r}')
    if isinstance(value, float):
        if not math.isfinite(value) or not value.is_integer():
            raise TelegramError(f'{name} must be an integral number, got {value!r}')
        value = int(value)
    try:
        value = int(value)  # numpy integers
    except (TypeError, ValueError):
        raise TelegramError(f'{name} must be an integer, got {value!r}') from None
    if not 0 <= value <= MAX_EXACT_INT:
        raise TelegramError(f'{name} must be in [0, 2**53], got {value}')
    return value


@dataclass(frozen=True)
class Telegram:
    """One telegram: sender sequence number, tick it was produced at, payload values (may hold NaN)."""

    seq: int
    tick: int
    values: tuple[float, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, 'seq', _check_index('seq', self.seq))
        object.__setattr__(self, 'tick', _check_index('tick', self.tick))
        try:
            values = tuple(map(float, self.values))
        except (TypeError, ValueError) as exc:
            raise TelegramError(f'telegram values must be numbers: {exc}') from None
        object.__setattr__(self, 'values', values)

    @classmethod
    def trusted(cls, seq: int, tick: int, values: tuple) -> 'Telegram':
        """A telegram built by this project's own code from already valid ints and a float tuple
        (skips the checks of __post_init__; the 1 kHz path)."""
        t = object.__new__(cls)
        d = t.__dict__                  # the frozen fields, set once (item by item: no keyword dict per call)
        d['seq'] = seq
        d['tick'] = tick
        d['values'] = values
        return t


def pack(telegram: Telegram) -> list[float]:
    """Telegram -> ``[seq, tick, *values]`` (the ``data`` of a Float64MultiArray)."""
    return [float(telegram.seq), float(telegram.tick), *telegram.values]


def unpack(data: Sequence[float], n_values: int | None = None) -> Telegram:
    """``[seq, tick, *values]`` -> Telegram; with ``n_values``, at least that many values are required."""
    data = list(data)
    if len(data) < 2:
        raise TelegramError(f'a telegram needs at least [seq, tick], got {len(data)} value(s)')
    values = tuple(data[2:])
    if n_values is not None and len(values) < n_values:
        raise TelegramError(f'telegram seq={data[0]!r} has {len(values)} value(s), expected at least {n_values}')
    return Telegram(seq=data[0], tick=data[1], values=values)


class Arrival(enum.Enum):
    """How a received sequence number relates to the ones before it."""

    IN_ORDER = 'in_order'     # newer than every seq so far (possibly after a gap)
    LATE = 'late'             # older than expected and not received before (fills a gap counted lost,
                              # or precedes the first one received)
    DUPLICATE = 'duplicate'   # already received


_IN_ORDER = Arrival.IN_ORDER   # SequenceMonitor.receive's usual answer, looked up once (an enum member's lookup is slow)


@dataclass
class SequenceMonitor:
    """Exact receive / loss / late / duplicate accounting of one telegram stream.

    ``receive(seq)`` for every telegram that arrives. With ``next_expected`` the first expected
    seq (None: the first one received). Invariants, at any time:
    ``in_order + late == distinct seqs received``; ``lost`` = number of seqs between the start
    and the newest received that have not arrived (yet); ``received = in_order + late + duplicate``.
    Telegrams lost after the newest received one cannot be known until a newer one arrives;
    seqs before the start are never counted lost (one arriving is LATE, again DUPLICATE).
    """

    next_expected: int | None = None
    received: int = 0
    in_order: int = 0
    lost: int = 0
    late: int = 0
    duplicate: int = 0
    _start: int | None = field(default=None, repr=False)
    _gaps: list = field(default_factory=list, repr=False)   # sorted disjoint [lo, hi) of missing seqs
    _before_start: set = field(default_factory=set, repr=False)   # seqs < start that arrived

    def receive(self, seq: int) -> Arrival:
        if type(seq) is not int:
            seq = _check_index('seq', seq)
        self.received += 1
        if self.next_expected is None:
            self.next_expected = seq
        if self._start is None:
            self._start = self.next_expected
        if seq >= self.next_expected:
            if seq > self.next_expected:
                self._gaps.append([self.next_expected, seq])
                self.lost += seq - self.next_expected
            self.next_expected = seq + 1
            self.in_order += 1
            return _IN_ORDER
        i = bisect.bisect_right(self._gaps, [seq, math.inf]) - 1
        if i >= 0 and self._gaps[i][0] <= seq < self._gaps[i][1]:
            lo, hi = self._gaps.pop(i)
            for piece in ([seq + 1, hi], [lo, seq]):
                if piece[1] > piece[0]:
                    self._gaps.insert(i, piece)
            self.lost -= 1
            self.late += 1
            return Arrival.LATE
        if seq < self._start and seq not in self._before_start:
            self._before_start.add(seq)
            self.late += 1
            return Arrival.LATE
        self.duplicate += 1
        return Arrival.DUPLICATE

    def counts(self) -> dict[str, int]:
        return {'received': self.received, 'in_order': self.in_order, 'lost': self.lost,
                'late': self.late, 'duplicate': self.duplicate}


class TelegramLink:
    """One direction of the rack <-> controller line with injected faults.

    Each sent telegram is dropped with probability ``loss_fraction`` or delivered after a delay
    drawn uniformly from ``0 .. max_jitter_periods`` periods (0 = the nominal hop: delivered in
    the tick it was sent, see the tick schedule in docs/DESIGN.md). ``rng`` is a numpy Generator
    (drawn from only when the corresponding fault is on).
    """

    def __init__(self, loss_fraction: float = 0.0, max_jitter_periods: int = 0, rng=None):
        if not 0.0 <= loss_fraction < 1.0:
            raise TelegramError(f'loss_fraction must be in [0, 1), got {loss_fraction!r}')
        if isinstance(max_jitter_periods, bool) or int(max_jitter_periods) != max_jitter_periods or max_jitter_periods < 0:
            raise TelegramError(f'max_jitter_periods must be an integer >= 0, got {max_jitter_periods!r}')
        if (loss_fraction > 0 or max_jitter_periods > 0) and rng is None:
            raise TelegramError('a TelegramLink with loss or jitter needs an rng (numpy Generator)')
        self.loss_fraction = float(loss_fraction)
        self.max_jitter_periods = int(max_jitter_periods)
        self._rng = rng
        self._nominal = rng is None or (self.loss_fraction == 0.0 and self.max_jitter_periods == 0)   # no faults
        self._queue: list = []    # heap of (arrival_tick, order, telegram)
        self._order = 0
        self.sent = 0
        self.dropped = 0

    def send(self, k: int, telegram: Telegram) -> bool:
        """Hand a telegram to the link at tick k; False if the link dropped it."""
        self.sent += 1
        if self._nominal:
            self._queue.append((k, self._order, telegram))     # nominal hop: arrives in order, this tick
            self._order += 1
            return True
        if self.loss_fraction > 0 and self._rng.random() < self.loss_fraction:
            self.dropped += 1
            return False
        delay = int(self._rng.integers(0, self.max_jitter_periods + 1)) if self.max_jitter_periods else 0
        heapq.heappush(self._queue, (k + delay, self._order, telegram))
        self._order += 1
        return True

    def deliver(self, k: int) -> list[Telegram]:
        """Telegrams arriving at tick k (all due by then), in arrival order."""
        if self._nominal:
            out = [item[2] for item in self._queue]              # no faults: FIFO, all due now
            self._queue.clear()
            return out
        out = []
        while self._queue and self._queue[0][0] <= k:
            out.append(heapq.heappop(self._queue)[2])
        return out

    @property
    def in_flight(self) -> int:
        return len(self._queue)


def sent_telegrams(items: Telegram | Iterable[Telegram] | None) -> list[Telegram]:
    """Normalize None / one telegram / an iterable of telegrams to a list."""
    if items is None:
        return []
    if isinstance(items, Telegram):
        return [items]
    out = list(items)
    for t in out:
        if not isinstance(t, Telegram):
            raise TelegramError(f'expected Telegram, got {type(t).__name__}')
    return out
