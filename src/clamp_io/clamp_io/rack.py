"""IoRack: the pure core of the I/O rack, step 1 of the tick schedule (docs/DESIGN.md).

At tick k (period T, t_k = k T)::

    V_k = DAC(U_{k-1})   held over [t_k, t_{k+1})      (valve voltage, analog wiring to the plant)
    M_k = ADC(Y_k)       telegram seq k, Y_k = y(t_k) the plant's analog output at t_k

``step(k, analog, command)`` is given Y_k and the command telegram U_{k-1} (or None when it is
missing). So the analog sample of t_k is in M_k, and the command the controller computed at tick k-1 is at
the valve during [t_k, t_{k+1}). Together with the controller working on M_{k-1} at tick k
(U_k = ctrl(M_{k-1})), this is the "1 ms each way" of section 2.6 / Table 2-3: one telegram hop
of one period from rack to controller and one back. The hop itself is not delayed again inside
the rack (a TelegramLink with zero jitter delivers in the tick it was sent); fault injection can
add 0..N extra periods of jitter.

Command handling: every arriving command telegram is classified by a SequenceMonitor
(in order / late / duplicate, gaps counted lost). Of the in-order ones, a telegram whose
valve_v or differential_on is non-finite is rejected (commands_rejected_nonfinite), one with
|valve_v| > valve_range_v or differential_on not 0/1 is rejected (commands_rejected_range); the
newest valid one is applied. After a rejection with nothing valid to apply, the valve holds
its previous value (nan_policy 'hold') or goes to 0 V ('safe'); with no command at all it holds.
Watchdog: armed once the command stream is established (WATCHDOG_ARM_COMMANDS consecutive valid
commands, so a slow start of the graph does not trip it; tick k0 = the last of them); when ``watchdog_periods`` periods have
passed without a valid new command (k - k0 >= watchdog_periods, counted by tick difference so
skipped ticks count too) it trips (latched): valve 0 V, differential off, until reset().
The same latch trips when the analog sample is stale (``analog_tick`` given and k - analog_tick >=
analog_watchdog_periods: the plant/analog wiring is dead; real time), event 'analog_watchdog_trip'; armed
after WATCHDOG_ARM_COMMANDS consecutive ticks with a sample at most one period old.

Lost-measurement markers (lockstep): the receivers of M_{k} cannot tell a lost telegram from a late
one; in lockstep the rack therefore closes every tick with a marker [k, k, NaN...] when M_k was not
delivered in tick k (lost or delayed by injection), see :func:`measurement_rows`. In real time the
receivers detect gaps by sequence numbers. Fault injection also covers a corrupted measurement
(non-finite position at one tick) and a valve stuck at a voltage (the plant sees it whatever the rack
commands).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Iterable

import numpy as np

from clamp_io import params as rack_params
from clamp_io import topics
from clamp_io.converters import Adc, Dac, check_finite
from clamp_io.errors import ParamError, RackConfigError
from clamp_io.telegram import Arrival, SequenceMonitor, Telegram, TelegramLink, pack, sent_telegrams

# A command telegram is a Telegram whose values start with (valve_v, differential_on), topics.COMMAND_FIELDS.
CommandTelegram = Telegram

_I_VALVE = topics.COMMAND_FIELDS.index('valve_v') - 2
_I_DIFF = topics.COMMAND_FIELDS.index('differential_on') - 2
_I_POS = topics.ANALOG_FIELDS.index('crosshead_position_m') - 1
_I_PA = topics.ANALOG_FIELDS.index('p_a_pa') - 1
_I_PB = topics.ANALOG_FIELDS.index('p_b_pa') - 1
_I_F = topics.ANALOG_FIELDS.index('cylinder_force_n') - 1
ANALOG_VALUES = topics.ANALOG_FIELDS[1:]   # what step() takes as `analog` (no tick)

WATCHDOG_ARM_COMMANDS = 10     # consecutive valid commands that arm the watchdog
_LOST_VALUES = (math.nan,) * (len(topics.MEASUREMENT_FIELDS) - 2)   # the values of a lost marker
COUNTER_NAMES = tuple(f for f in topics.RACK_COUNTER_FIELDS if f not in ('tick', 'faulted'))
_IN_ORDER = Arrival.IN_ORDER   # looked up once: an enum member's attribute access costs more than the test
_NAN = math.nan


@dataclass(frozen=True)
class RackConfig:
    """Validated rack configuration; field names and defaults are those of clamp_io.params.RACK_PARAMS."""

    adc_bits: int = 12
    dac_bits: int = 12
    position_range_m: float = 2.0
    pressure_range_pa: float = 250e5
    force_range_n: float = 2e6
    valve_range_v: float = 10.0
    sample_rate_hz: float = 1000.0
    watchdog_periods: int = 5
    analog_watchdog_periods: int = 5
    analog_max_age_periods: int = 0
    nan_policy: str = 'hold'
    start_time_ns: int = 0
    fault_seed: int = 0
    fault_command_loss_fraction: float = 0.0
    fault_measurement_loss_fraction: float = 0.0
    fault_delay_jitter_periods: int = 0
    fault_position_freeze_start_tick: int = -1
    fault_position_freeze_ticks: int = 0
    fault_position_spike_tick: int = -1
    fault_position_spike_m: float = 0.1
    position_noise_m: float = 0.0
    fault_measurement_bad_tick: int = -1
    fault_measurement_bad_value: str = 'not_a_number'
    fault_valve_stuck_start_tick: int = -1
    fault_valve_stuck_v: float = 0.0

    def __post_init__(self):
        try:
            checked = rack_params.validate(asdict(self))
        except ParamError as exc:
            raise RackConfigError(str(exc)) from exc
        for key, value in checked.items():
            object.__setattr__(self, key, value)

    @classmethod
    def from_params(cls, values: dict | None = None) -> 'RackConfig':
        """From a (partial) parameter dict; unknown keys are refused naming the key."""
        try:
            return cls(**rack_params.validate(values))
        except ParamError as exc:
            raise RackConfigError(str(exc)) from exc

    @property
    def period_s(self) -> float:
        return 1.0 / self.sample_rate_hz


@dataclass(slots=True)
class RackOutput:
    """What the rack produces at tick k (a value, as the controller's Command: slots, not frozen, on the 1 kHz
    path)."""

    tick: int
    measurement: Telegram | None     # delivered to the controller at this tick (None: none, e.g. lost)
    valve_v: float                   # V_k, DAC level, held over [t_k, t_{k+1})
    differential_on: bool
    faulted: bool                    # watchdog latched
    events: tuple[str, ...] = ()     # e.g. 'watchdog_trip', 'command_rejected_nonfinite'
    measurements: tuple[Telegram, ...] = field(default=(), repr=False)   # all delivered this tick (jitter)

    @property
    def valve_telegram(self) -> Telegram:
        """The /io/valve telegram: seq = tick = k, values (valve_v, differential_on)."""
        return Telegram.trusted(self.tick, self.tick, (self.valve_v, 1.0 if self.differential_on else 0.0))

    def valve_row(self) -> list:
        """The /io/valve payload [seq, tick, valve_v, differential_on], ``pack(self.valve_telegram)`` without the
        telegram object (the 1 kHz path)."""
        k = float(self.tick)
        return [k, k, self.valve_v, 1.0 if self.differential_on else 0.0]


def make_command(seq: int, tick: int, valve_v: float, differential_on: bool | float, extra=()) -> Telegram:
    """A command telegram (topics.COMMAND_FIELDS layout, optional extra values)."""
    return Telegram(seq, tick, (float(valve_v), float(differential_on), *extra))


class IoRack:
    """The I/O rack core. ``rng``: numpy Generator for fault injection (default: seeded by config.fault_seed)."""

    def __init__(self, config: RackConfig | None = None, rng: np.random.Generator | None = None):
        self.config = config if config is not None else RackConfig()
        if not isinstance(self.config, RackConfig):
            raise RackConfigError(f'config must be a RackConfig, got {type(self.config).__name__}')
        c = self.config
        self.position_adc = Adc(c.adc_bits, 0.0, c.position_range_m, 'crosshead_position_m')
        self.pressure_a_adc = Adc(c.adc_bits, 0.0, c.pressure_range_pa, 'p_a_pa')
        self.pressure_b_adc = Adc(c.adc_bits, 0.0, c.pressure_range_pa, 'p_b_pa')
        self.force_adc = Adc(c.adc_bits, -c.force_range_n, c.force_range_n, 'cylinder_force_n')
        self.valve_dac = Dac(c.dac_bits, -c.valve_range_v, c.valve_range_v, 'valve_v')
        rng = rng if rng is not None else np.random.default_rng(c.fault_seed)
        cmd_rng, meas_rng = (np.random.default_rng(s) for s in rng.integers(0, 2**63, size=2))
        self.command_link = TelegramLink(c.fault_command_loss_fraction, c.fault_delay_jitter_periods, cmd_rng)
        self.measurement_link = TelegramLink(c.fault_measurement_loss_fraction, c.fault_delay_jitter_periods,
                                             meas_rng)
        # sensor noise: its own stream (seeded by fault_seed) so the fault-injection draws are unchanged
        self._noise_rng = np.random.default_rng((c.fault_seed, 0x6E6F697365)) if c.position_noise_m > 0.0 else None
        # whether _sensor_position has anything to inject (else the sensor passes the analog value through)
        self._position_faults = (c.fault_position_freeze_start_tick >= 0 or c.fault_position_spike_tick >= 0
                                 or self._noise_rng is not None)
        self.monitor = SequenceMonitor()
        self._count = dict.fromkeys(COUNTER_NAMES, 0)
        self._valve_v = 0.0
        self._differential_on = False
        self._faulted = False
        self._last_valid_k: int | None = None   # tick of the last valid command (None: watchdog not armed)
        self._periods_without_command = 0        # rack periods since the last valid command
        self._prev_valid_k: int | None = None
        self._valid_run = 0                      # consecutive ticks with a valid command (arming)
        self._last_position_m: float | None = None
        self._frozen_position_m: float | None = None
        self._last_k: int | None = None
        self._last_analog_k: int | None = None   # tick of the newest analog sample seen (analog watchdog)
        self._periods_without_analog = 0
        self._recent_ticks: list[int] = []       # the last executed ticks (analog_watchdog_periods + 1 of them)
        self._analog_fresh_run = 0
        self._analog_armed = False
        self._hold_from_k: int | None = None     # after the scenario: the first tick held at 0 V (hold())
        self._late_periods = 0.0                 # periods its peers in its thread are behind real time (composed)
        self._held = False

    # ---- public state ----
    @property
    def counters(self) -> dict[str, int]:
        """Copy of all counters (names: COUNTER_NAMES)."""
        out = dict(self._count)
        out['commands_received'] = self.monitor.received
        out['commands_lost'] = self.monitor.lost
        out['commands_late'] = self.monitor.late
        out['commands_duplicate'] = self.monitor.duplicate
        out['commands_dropped_injected'] = self.command_link.dropped
        out['measurements_dropped_injected'] = self.measurement_link.dropped
        return out

    @property
    def faulted(self) -> bool:
        return self._faulted

    def reset(self) -> None:
        """Clear a latched watchdog fault; the valve stays at 0 V until a new valid command."""
        self._faulted = False
        if self._last_valid_k is not None and self._last_k is not None:
            self._last_valid_k = self._last_k   # the watchdog counts periods again from the last tick
            self._periods_without_command = 0
        self._valve_v = 0.0
        self._differential_on = False

    def hold(self, from_k: int) -> None:
        """The scenario is over (clamp_io.lifecycle): from tick ``from_k`` on the valve is 0 V, differential off,
        and neither watchdog counts (nothing more is expected); telegrams are still received, counted and measured.
        Not a fault: no event, no trip counted."""
        self._hold_from_k = int(from_k)

    def inputs_late(self, periods: float) -> None:
        """Real time, composed (clamp_io.runtime.spin): how many periods the peers' work in the rack's own thread -- the
        tick's chain -- is behind real time (schedule.WallClockTicks.after_chain: its time past the next tick's,
        paid back by the slack of the chains that end early). At analog_watchdog_periods of it the next tick latches
        the analog watchdog, as a plant process analog_watchdog_periods behind the rack's ticks does: a peer slower
        than real time trips it instead of slowing the loop down unseen; a late chain now and then does not."""
        self._late_periods = float(periods)

    @property
    def holding(self) -> bool:
        """Whether the last tick was held at 0 V after the scenario (hold())."""
        return self._held

    # ---- the tick ----
    @property
    def last_command_tick(self) -> int | None:
        """Tick at which the last valid command was applied (None: the command watchdog is not armed yet)."""
        return self._last_valid_k

    def step(self, k: int, analog: np.ndarray | None,
             command: CommandTelegram | Iterable[CommandTelegram] | None,
             analog_tick: int | None = None) -> RackOutput:
        """Tick k: ``analog`` = Y_k values in the order ANALOG_VALUES (or None), ``command`` = U_{k-1}
        (one telegram, the telegrams received since the last tick, or None); ``analog_tick``: the tick
        the analog sample is of (real time: Y_j = y(t_j) may be older than k; None = k). After more than
        analog_max_age_periods executed periods without a new sample no measurement telegram goes out (the
        receivers see the telegrams stop, as from a dead I/O channel); see _analog_watchdog."""
        if (type(k) is not int and (isinstance(k, bool) or int(k) != k)) or k < 0:
            raise RackConfigError(f'tick k must be an integer >= 0, got {k!r}')
        k = int(k)
        if self._last_k is not None and k <= self._last_k:
            raise RackConfigError(f'tick k must increase: got {k} after {self._last_k}')
        self._last_k = k
        self._held = self._hold_from_k is not None and k >= self._hold_from_k
        events: list[str] = []
        self._command_path(k, command, events)
        if not self._analog_watchdog(k, analog, analog_tick, events):
            analog = None    # no sample young enough to measure with: no telegram (counted analog_missing)
        delivered = self._measurement_path(k, analog)
        valve_v, differential_on = self._valve_v, self._differential_on
        if self._held:
            valve_v, differential_on = 0.0, False
        stuck = self.config.fault_valve_stuck_start_tick
        if 0 <= stuck <= k:                      # jammed spool: the plant sees the stuck voltage
            if k == stuck:
                events.append('valve_stuck')
            valve_v = self.config.fault_valve_stuck_v
        return RackOutput(k, delivered[-1] if delivered else None, valve_v, differential_on,
                          self._faulted, tuple(events), tuple(delivered))

    def _analog_watchdog(self, k: int, analog, analog_tick: int | None, events: list[str]) -> bool:
        """Whether the analog sample can be measured at tick k, and the analog watchdog. A period is fresh when a
        new sample came in since the last executed one (its tick j advanced; real time, None = taken at k) and
        it is at most analog_watchdog_periods of the rack's executed periods behind: Y_j answers V_{j-1}, and
        the periods counted are the ones the rack executed (sent a V in) from j on, before k. Measured while at
        most analog_max_age_periods executed periods in a row were not fresh; analog_watchdog_periods of them latch
        the safe state: a dead plant (its samples stop) or one slower than real time (they fall behind). Periods the
        rack itself skipped do not count, and the plant catches up on them: after the rack was held up for more
        than analog_watchdog_periods periods, the plant's answer to its last V is fresh (counted in ticks, it was
        stale, and the next M_k went out as a lost marker that tripped the controller's watchdog)."""
        previous = self._last_analog_k
        if analog is not None:
            tick = k if analog_tick is None else int(analog_tick)
            last = self._last_analog_k
            self._last_analog_k = tick if last is None or tick > last else last     # the newest tick
        max_lag = self.config.analog_watchdog_periods
        recent = self._recent_ticks              # the rack's last executed ticks before k, oldest first
        behind = 0
        if self._last_analog_k is not None:
            for e in recent:
                if e >= self._last_analog_k:
                    behind += 1
        fresh = (self._last_analog_k is not None and (previous is None or self._last_analog_k > previous)
                 and (max_lag == 0 or behind <= max_lag))
        recent.append(k)
        if len(recent) > max_lag + 1:
            del recent[0]
        self._analog_fresh_run = self._analog_fresh_run + 1 if fresh else 0
        self._periods_without_analog = 0 if fresh else self._periods_without_analog + 1
        behind_real_time = max_lag > 0 and self._late_periods >= max_lag      # the peers in this thread (inputs_late)
        if self._analog_fresh_run >= WATCHDOG_ARM_COMMANDS:      # armed on an established analog stream
            self._analog_armed = True
        measurable = analog is not None and self._periods_without_analog <= self.config.analog_max_age_periods
        if self._faulted or self._held or self.config.analog_watchdog_periods == 0:
            return measurable
        # the peers' lag is measured, not inferred from the samples: it needs no established stream (a peer slow from
        # the first tick: its catch-up of the skipped periods made the rack skip ever more, 13 ticks in 3 s)
        if ((self._analog_armed and self._periods_without_analog >= self.config.analog_watchdog_periods)
                or behind_real_time):
            self._faulted = True
            self._count['watchdog_trips'] += 1
            events.append('analog_watchdog_trip')
            self._valve_v, self._differential_on = 0.0, False
        return measurable

    def _command_path(self, k: int, command, events: list[str]) -> None:
        for telegram in sent_telegrams(command):
            self.command_link.send(k, telegram)
        applied = None
        rejected = False
        for telegram in self.command_link.deliver(k):
            if self.monitor.receive(telegram.seq) is not _IN_ORDER:
                continue
            if applied is not None:
                self._count['commands_superseded'] += 1
            verdict = self._check_command(telegram)
            if verdict is None:
                applied = telegram
            else:
                rejected = True
                self._count[verdict] += 1
                events.append(verdict.replace('commands_', 'command_'))
        if applied is not None:
            self._valid_run = self._valid_run + 1 if self._prev_valid_k == k - 1 else 1
            self._prev_valid_k = k
            if self._last_valid_k is not None or self._valid_run >= WATCHDOG_ARM_COMMANDS:
                self._last_valid_k = k
                self._periods_without_command = 0
            if not self._faulted:
                self._valve_v = self.valve_dac.quantize(applied.values[_I_VALVE])
                self._differential_on = applied.values[_I_DIFF] == 1.0
            return
        if rejected and self.config.nan_policy == 'safe':
            self._valve_v, self._differential_on = 0.0, False
        # periods are the rack's executed periods: the partner's silence, not the rack's own overrun (its
        # missed ticks are reported as timing); a lockstep run executes every tick, so both counts agree there
        if self._last_valid_k is not None and not self._faulted and not self._held:
            self._periods_without_command += 1
            if self._periods_without_command >= self.config.watchdog_periods:
                self._faulted = True
                self._count['watchdog_trips'] += 1
                events.append('watchdog_trip')
                self._valve_v, self._differential_on = 0.0, False

    def _check_command(self, telegram: Telegram) -> str | None:
        """None if valid, else the name of the rejection counter."""
        if len(telegram.values) < 2:
            return 'commands_rejected_malformed'
        valve_v, diff = telegram.values[_I_VALVE], telegram.values[_I_DIFF]
        if not (math.isfinite(valve_v) and math.isfinite(diff)):
            return 'commands_rejected_nonfinite'
        if abs(valve_v) > self.config.valve_range_v or diff not in (0.0, 1.0):
            return 'commands_rejected_range'
        return None

    def _measurement_path(self, k: int, analog) -> list[Telegram]:
        if analog is None:
            self._count['analog_missing'] += 1
        else:
            self.measurement_link.send(k, self._measure(k, analog))
            self._count['measurements_sent'] += 1
        return self.measurement_link.deliver(k)

    def _measure(self, k: int, analog) -> Telegram:
        a = analog if isinstance(analog, (list, tuple)) else np.asarray(analog, dtype=float).reshape(-1)
        if len(a) != len(ANALOG_VALUES):
            raise RackConfigError(f'analog must hold {len(ANALOG_VALUES)} values {ANALOG_VALUES}, got {len(a)}')
        position_m = check_finite('crosshead_position_m', a[_I_POS])
        if self._position_faults:
            position_m = self._sensor_position(k, position_m)
        else:
            self._last_position_m = position_m
        p_a, p_b, force = a[_I_PA], a[_I_PB], a[_I_F]
        nan = _NAN
        if math.isnan(p_a) and math.isnan(p_b):
            values = (nan, nan, self.force_adc.quantize(check_finite('cylinder_force_n', force)))
        else:
            values = (self.pressure_a_adc.quantize(check_finite('p_a_pa', p_a)),
                      self.pressure_b_adc.quantize(check_finite('p_b_pa', p_b)), nan)
        position = self.position_adc.quantize(position_m)
        if k == self.config.fault_measurement_bad_tick:      # corrupted telegram (receivers reject it)
            position = rack_params.BAD_VALUES[self.config.fault_measurement_bad_value]
        return Telegram.trusted(k, k, (position, *values))

    def _sensor_position(self, k: int, position_m: float) -> float:
        """Position-sensor fault injection (frozen window, spike) on the analog value."""
        c = self.config
        start, n = c.fault_position_freeze_start_tick, c.fault_position_freeze_ticks
        if start >= 0 and start <= k < start + n:
            if self._frozen_position_m is None:
                self._frozen_position_m = self._last_position_m if self._last_position_m is not None else position_m
            out = self._frozen_position_m
        else:
            out = position_m
        self._last_position_m = position_m
        if k == c.fault_position_spike_tick:
            out = out + c.fault_position_spike_m
        if self._noise_rng is not None:
            out = out + c.position_noise_m * float(self._noise_rng.standard_normal())
        return out


def analog_measurable(values) -> bool:
    """Whether an analog sample (ANALOG_VALUES order) can be measured: a finite position and either both
    chamber pressures finite or both NaN with a finite cylinder force (the thesis actuator has no pressures).
    The node rejects and counts any other sample, so a NaN or inf never reaches the ADC path."""
    if len(values) != len(ANALOG_VALUES) or not math.isfinite(values[_I_POS]):
        return False
    p_a, p_b = values[_I_PA], values[_I_PB]
    if math.isnan(p_a) and math.isnan(p_b):
        return math.isfinite(values[_I_F])
    return math.isfinite(p_a) and math.isfinite(p_b)


def split_due(commands: list, k: int) -> tuple[list, list]:
    """(due, waiting): the command telegrams for tick k (U_{k-1} and older) and those that wait for k+1 (a U_k
    already in). One rule for node.py and the harness."""
    for c in commands:
        if c.tick > k - 1:
            break
    else:                                             # the usual case: everything in is due
        return commands, []
    return [c for c in commands if c.tick <= k - 1], [c for c in commands if c.tick > k - 1]


def lost_marker(k: int) -> Telegram:
    """Lockstep marker 'M_k was not delivered in tick k' (seq k, tick k, every value NaN)."""
    return Telegram.trusted(k, k, _LOST_VALUES)


def is_lost_marker(data) -> bool:
    """True for a packed measurement telegram whose values are all NaN (a lost-measurement marker)."""
    return len(data) > 2 and all(math.isnan(v) for v in data[2:])


def measurement_rows(out: RackOutput) -> list[list[float]]:
    """The /io/measurement payloads of tick k: every telegram delivered this tick (injected jitter may
    deliver several, in arrival order) and a :func:`lost_marker` when M_k itself was not among them (lost,
    delayed, or no analog sample young enough to measure), so receivers never wait for it (lockstep) and,
    in real time, count the ticks without a usable measurement in the rack's periods (their watchdogs trip
    on a dead plant although the rack's clock goes on). One rule for node.py and the harness."""
    delivered = out.measurements
    if len(delivered) == 1 and delivered[0].seq == out.tick:     # the nominal tick: M_k itself, alone
        return [pack(delivered[0])]
    rows = [pack(t) for t in delivered]
    if not any(t.seq == out.tick for t in delivered):
        rows.append(pack(lost_marker(out.tick)))
    return rows


def event_detail(rack: 'IoRack', out: 'RackOutput') -> dict:
    """Detail of a /supervisor/events message of the rack at a tick: the valve output and the tick of the
    last valid command applied (None before the watchdog is armed) - one definition for node and loop."""
    return {'valve_v': out.valve_v, 'last_command_tick': rack.last_command_tick}


def counter_row(rack: 'IoRack', k: int, malformed: int = 0) -> list[float]:
    """/io/counters payload at tick k (topics.RACK_COUNTER_FIELDS); `malformed` counts telegrams the
    transport could not even parse (the node's own count)."""
    c = rack.counters
    c['commands_rejected_malformed'] += malformed
    row = {'tick': float(k), 'faulted': float(rack.faulted), **{n: float(v) for n, v in c.items()}}
    return [row[f] for f in topics.RACK_COUNTER_FIELDS]


def counters_interval(sample_rate_hz: float) -> int:
    """Ticks between two /io/counters messages: sample_rate / counters-rate (100 ticks at 1 kHz)."""
    return max(1, round(sample_rate_hz / topics.IO_COUNTERS.rate_hz))


def counters_due(k: int, sample_rate_hz: float) -> bool:
    """/io/counters goes out every :func:`counters_interval` ticks, from tick 0."""
    return k % counters_interval(sample_rate_hz) == 0


def analog_vector(crosshead_position_m: float, p_a_pa: float = math.nan, p_b_pa: float = math.nan,
                  cylinder_force_n: float = math.nan) -> np.ndarray:
    """An ``analog`` argument for IoRack.step in the ANALOG_VALUES order."""
    return np.array([crosshead_position_m, p_a_pa, p_b_pa, cylinder_force_n], dtype=float)


def config_field_names() -> tuple[str, ...]:
    return tuple(f.name for f in fields(RackConfig))
