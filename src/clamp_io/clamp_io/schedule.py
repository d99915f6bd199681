"""Which inputs tick k of the I/O rack runs with: the io_rack node's bookkeeping (pure, no rclpy).

DESIGN graph protocol. The node stores what arrives here and runs `IoRack.step` with :meth:`RackSchedule.inputs`.

* Lockstep: /clock t_k = k T makes tick k pending. It is due as soon as /plant/analog tick k (Y_k) and, for
  k >= 1, the command telegram of tick k-1 (U_{k-1}) are in, whatever order they arrive in.
* Real time: the node's clock thread runs every tick itself, with the newest analog sample (its tick feeds
  the rack's analog watchdog once the plant is stepping) and the commands received.

Bad input:
* An analog sample of the wrong length, or a command telegram that does not parse, is counted in
  ``malformed`` and dropped.
* A non-finite analog sample is counted in ``analog_rejected`` and never measured; the last sample holds.
  In lockstep the held sample stands in for the rejected tick, so the tick goes on.
"""
from __future__ import annotations

import json

from clamp_io import topics
from clamp_io.errors import TelegramError
from clamp_io.rack import analog_measurable, split_due
from clamp_io.telegram import Telegram, unpack

_N_ANALOG = len(topics.ANALOG_FIELDS)
_TICK = topics.ANALOG_FIELDS.index('tick')
_N_COMMAND_VALUES = len(topics.COMMAND_FIELDS) - 2


class RackSchedule:
    """``on_analog`` / ``on_command`` / ``on_clock`` store and return the tick due now (lockstep; None: none
    yet); ``inputs(k)`` hands tick k its analog sample, commands and analog tick."""

    def __init__(self, lockstep: bool):
        self.lockstep = bool(lockstep)
        self.malformed = 0
        self.analog_rejected = 0
        self._analog: tuple[int, list[float]] | None = None   # latest (tick, values)
        self._analog_by_tick: dict[int, list[float]] = {}      # lockstep: Y_k by tick
        self._commands: list[Telegram] = []
        self._newest_command_tick = -1
        self._pending_k: int | None = None
        self._last_k = -1

    @property
    def last_tick(self) -> int:
        """The last tick handed its inputs (-1: none yet)."""
        return self._last_k

    def on_analog(self, data) -> tuple[int | None, int | None]:
        """(due tick, None), or (due tick, analog_rejected count) when the sample was rejected as non-finite."""
        if len(data) != _N_ANALOG:
            self.malformed += 1
            return None, None
        tick = int(data[_TICK])
        if not analog_measurable(data[_TICK + 1:]):
            self.analog_rejected += 1
            if self.lockstep and self._analog is not None:    # the tick goes on with the held sample
                self._analog_by_tick[tick] = self._analog[1]
            return self._due(), self.analog_rejected
        self._analog = (tick, data[_TICK + 1:])
        if self.lockstep:
            self._analog_by_tick[tick] = self._analog[1]
        return self._due(), None

    def on_command(self, data) -> int | None:
        try:
            telegram = unpack(data, n_values=_N_COMMAND_VALUES)
        except TelegramError:
            self.malformed += 1
            return None
        self._commands.append(telegram)
        self._newest_command_tick = max(self._newest_command_tick, telegram.tick)
        return self._due()

    def on_clock(self, k: int) -> int | None:
        if k <= self._last_k:
            return None                                    # a duplicate clock message
        self._pending_k = k
        return self._due()

    def _due(self) -> int | None:
        if not self.lockstep:
            return None
        k = self._pending_k
        if k is None or k not in self._analog_by_tick or (k >= 1 and self._newest_command_tick < k - 1):
            return None
        self._pending_k = None
        self._analog = (k, self._analog_by_tick.pop(k))
        for t in [t for t in self._analog_by_tick if t < k]:
            del self._analog_by_tick[t]
        return k

    def inputs(self, k: int) -> tuple[list[float] | None, list[Telegram], int | None] | None:
        """Tick k's (analog values or None, command telegrams due, analog tick for the rack's watchdog or None);
        None when tick k (or a later one) has had its inputs already (a duplicate clock message)."""
        if k <= self._last_k:
            return None
        self._last_k = k
        analog = self._analog[1] if self._analog is not None and self._analog[0] <= k else None
        commands, self._commands = split_due(self._commands, k)            # U_{k-1}; a U_k waits for k+1
        return analog, commands, self._analog_age_tick(analog)

    def _analog_age_tick(self, analog) -> int | None:
        """Real time: the tick j of the analog sample (Y_j = y(t_j); the rack ages it by k - j), once the plant
        is stepping (its samples answer valve telegrams, tick >= 1; before, it repeats y(t_0) on a slow
        timer); else None (taken as of tick k)."""
        if self.lockstep or analog is None or self._analog is None or self._analog[0] < 1:
            return None
        return self._analog[0]


# ---- the tick rules every node shares (one clock-to-tick conversion, one real-time due rule) ----

def clock_tick(sec: int, nanosec: int, period_ns: int) -> int:
    """Tick k of a /clock stamp (lockstep: the clock master publishes t_k = k T): THE clock-to-tick conversion
    of the graph, in integer nanoseconds."""
    return round((sec * 1_000_000_000 + nanosec) / period_ns)


class MeasurementTicks:
    """Real time, for the nodes the I/O rack's measurements drive (reference, controller): M_j arrives during
    period j, so tick j+1 is due now (R_{j+1} = ref(M_j), U_{j+1} = ctrl(M_j, R_j)). Only the newest due tick is
    computed: a tick skipped by a stall is not caught up (the rack applies the newest command, the controller
    the newest reference)."""

    def __init__(self):
        self.last_tick = -1

    def on_measurement_seq(self, seq: int) -> int | None:
        """The tick due now after measurement telegram ``seq``, or None (not newer than the last one computed)."""
        k = int(seq) + 1
        if k <= self.last_tick:
            return None
        self.last_tick = k
        return k


class WallClockTicks:
    """Real time: the I/O rack's tick grid on the shared epoch t_0 (wall clock, integer ns). Tick k is due at
    t_k + phase; a wake-up after the next tick's time skips to the tick due then (not caught up: the StepTimer
    counts the skipped ones). One rule for the rack's clock thread and for the composed loop (clamp_harness.container),
    whose single thread runs the rack's tick between the executor's callbacks."""

    def __init__(self, t0_ns: int, period_ns: int, phase_ns: int):
        self.t0_ns, self.period_ns, self.phase_ns = int(t0_ns), int(period_ns), int(phase_ns)
        self.next_k = 0
        self.behind_periods = 0.0       # the composed loop's chain behind real time (after_chain)

    def wake_ns(self) -> int:
        """When the next tick is due."""
        return self.t0_ns + self.next_k * self.period_ns + self.phase_ns

    def due(self, now_ns: int) -> int | None:
        """The tick to run at wall time now_ns (None: not yet due); the next one is due after it."""
        if now_ns < self.wake_ns():
            return None
        k = max(self.next_k, (now_ns - self.t0_ns - self.phase_ns) // self.period_ns)
        self.next_k = k + 1
        return k

    def after_chain(self, now_ns: int) -> float:
        """The composed loop, after the tick's chain ended at now_ns: how many periods the chain -- the peers' work in
        the rack's thread -- is behind real time. Its end past the next tick's time adds to it, a chain that ends
        before pays it back by its slack, never below 0: a peer slower than real time piles it up (as a plant process
        falls behind the rack's ticks), a late chain now and then is paid back within a few ticks."""
        self.behind_periods = max(0.0, self.behind_periods + (now_ns - self.wake_ns()) / self.period_ns)
        return self.behind_periods

    def lateness_s(self, k: int, now_ns: int) -> float:
        """How long after t_k the tick runs [s] (the phase included)."""
        return (now_ns - (self.t0_ns + k * self.period_ns)) * 1e-9


WAIT_FOR_PEERS_PARAM = 'wait_for_peers'   # node parameter: hold tick 0 until the loop's other nodes are matched


def links_waiting(outputs, inputs) -> list[str]:
    """What a node still waits for before it takes its first tick: the links of `topics.loop_links` that are not
    yet in its view of the graph or not yet matched. ``outputs`` / ``inputs``: (topic name, nodes expected at the
    other end, nodes of the graph at the other end (the harness not counted), endpoints matched, endpoints in the
    graph (the harness counted)). Empty: every link is there and matched, so no message of tick 0 is lost (the loop
    topics are volatile: a message sent before its reader matched never arrives)."""
    waiting = []
    for ends, rows in (('subscribers', outputs), ('publishers', inputs)):
        for topic, expected, nodes_in_graph, matched, in_graph in rows:
            if nodes_in_graph < expected:
                waiting.append(f'{topic}: {nodes_in_graph} of {expected} {ends} in the graph')
            elif matched < in_graph:
                waiting.append(f'{topic}: {matched} of {in_graph} {ends} matched')
    return waiting


class GraphFormation:
    """Real time without a given epoch: the I/O rack, the loop's clock, starts tick 0 once every node of the loop
    has reported its links matched on /graph/ready, and only when the nodes that run a machine spec run the same
    one (their digests agree)."""

    def __init__(self, nodes: tuple[str, ...] = topics.LOOP_NODES):
        self.nodes = tuple(nodes)
        self.digests: dict[str, str] = {}

    def on_ready(self, data: str) -> None:
        """A /graph/ready message (topics.GRAPH_READY: JSON {node, spec_digest}); a malformed one is ignored."""
        try:
            msg = json.loads(data)
            node, digest = str(msg['node']), str(msg.get('spec_digest', ''))
        except (ValueError, KeyError, TypeError):
            return
        if node in self.nodes:
            self.digests[node] = digest

    def waiting(self) -> list[str]:
        """The nodes not yet ready."""
        return [n for n in self.nodes if n not in self.digests]

    def mismatch(self) -> str | None:
        """The refusal when the nodes run different machine specs (None: they agree)."""
        runs = {n: d for n, d in self.digests.items() if d}
        if len(set(runs.values())) > 1:
            return 'the nodes run different machine specs: ' + ', '.join(f'{n} {d[:12]}' for n, d in sorted(runs.items()))
        return None

    @property
    def complete(self) -> bool:
        return not self.waiting() and self.mismatch() is None


# The chain of one real-time tick, in causal order: (receiving node, topic) for every loop link between the four nodes.
# The rack's tick k publishes V_k and M_k; the plant answers V_k with Y_{k+1}; the reference answers M_k with R_{k+1};
# the controller answers M_k with U_{k+1} (from R_k: it takes R_{k+1} only after U_{k+1} is out, as lockstep's
# U_{k+1} = ctrl(M_k, R_k)); then the rack stores Y_{k+1} and U_{k+1} for its next ticks, and the reference sees U_{k+1}.
# The composed loop (clamp_io.runtime.spin with a chain) takes these inputs in this order right after the rack's tick,
# so the whole chain of tick k runs within tick k in one pass -- the order a free executor queue has too when it is not
# behind -- instead of waiting in the executor's queue behind older work. Every loop link of topics.loop_links is here
# once (tests/io/test_tick_rules.py).
TICK_CHAIN = (('plant', topics.IO_VALVE.name), ('reference', topics.IO_MEASUREMENT.name),
              ('controller', topics.IO_MEASUREMENT.name), ('io_rack', topics.PLANT_ANALOG.name),
              ('controller', topics.REFERENCE_SETPOINT.name), ('io_rack', topics.CONTROLLER_COMMAND.name),
              ('reference', topics.CONTROLLER_COMMAND.name))
