"""A node's ~1 Hz diagnostics aggregate (pure, no rclpy): one ``diagnostic_msgs/DiagnosticStatus`` per node on
/diagnostics (topics.DIAGNOSTICS), built in this one place from what the node already keeps -- its StepTimer
(clamp_io.timing: the totals and the last /diagnostics/timing window), where it is in its life (forming the graph,
running, done, faulted) and its own counters (the I/O rack's /io/counters, the controller's rejected telegrams).
clamp_io.runtime.Diagnostics, the thin part, calls :meth:`Aggregate.status` once a second (steady clock) and sends
the result as a ``DiagnosticArray``; a ROS user reads it with ``ros2 topic echo diagnostics`` or any
diagnostic_msgs tool (rqt_runtime_monitor, diagnostic_aggregator).

Level (DiagnosticStatus OK / WARN / ERROR): ERROR while the node is faulted (a latched watchdog, a plant error);
WARN when, since the last status, a step went over the 500 us budget, a tick was missed, or a WARN_COUNTERS counter
rose; else OK. Values (KeyValue, text): ``state``, ``last_tick``, ``tick_rate_hz`` (ticks per wall second since the
last status), the StepTimer's totals and last window (TIMING_KEYS), then the node's counters by their names.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

# diagnostic_msgs/DiagnosticStatus levels
OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = ('OK', 'WARN', 'ERROR', 'STALE')
PERIOD_S = 1.0          # one status per node per second (steady clock: also in lockstep, whose sim time may crawl)
STATES = ('forming', 'running', 'done', 'faulted')
HARDWARE_ID = 'clamp_emulator'
# the keys every status has, in this order (then the node's own counters)
BASE_KEYS = ('state', 'last_tick', 'tick_rate_hz')
TIMING_KEYS = ('steps', 'steps_over_500us', 'missed_ticks', 'window_ticks', 'window_worst_step_s',
               'window_worst_lateness_s', 'window_worst_cpu_step_s')
# a rise of one of these counters since the last status is a WARN (the rack's and the controller's counts)
WARN_COUNTERS = ('commands_lost', 'commands_late', 'commands_rejected_nonfinite', 'commands_rejected_range',
                 'commands_rejected_malformed', 'analog_missing', 'rejected_nonfinite')
KEYS = BASE_KEYS + TIMING_KEYS     # documented in the topic table (topics.DIAGNOSTICS)


@dataclass(frozen=True)
class Status:
    """One DiagnosticStatus as plain data (runtime.Diagnostics turns it into the message)."""

    level: int
    name: str            # the node's fully qualified name (namespace included: two graphs side by side differ)
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]

    def value(self, key: str) -> str:
        return dict(self.values)[key]


def life_state(graph_formed: bool, done: bool, fault: str | None) -> str:
    """Where the node is: faulted beats done beats running (its loop links matched) beats forming."""
    if fault:
        return 'faulted'
    if done:
        return 'done'
    return 'running' if graph_formed else 'forming'


def _text(value) -> str:
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        if math.isfinite(value) and value == int(value) and abs(value) < 2 ** 53:
            return str(int(value))
        return f'{value:.6g}'
    return str(value)


class Aggregate:
    """The status of one node, once per PERIOD_S: ``status(now_s, ...)`` with the node's current data; rates and
    the WARN rule compare with the previous call."""

    def __init__(self, name: str, hardware_id: str = HARDWARE_ID):
        self.name = name
        self.hardware_id = hardware_id
        self._prev_s: float | None = None
        self._prev_steps = 0
        self._prev_over = 0
        self._prev_missed = 0
        self._prev_counters: dict = {}

    def status(self, now_s: float, state: str, timer=None, last_tick: int | None = None,
               extra: dict | None = None, fault: str | None = None) -> Status:
        """``timer``: the node's StepTimer (None: the node is not timed, the reference); ``last_tick``: the node's
        newest tick when it has no timer; ``extra``: the node's counters (name -> count) and other values (the reference's phase); ``fault``: why it is faulted (None: not)."""
        if state not in STATES:
            raise ValueError(f'state must be one of {", ".join(STATES)}, not {state!r}')
        counters = dict(extra or {})
        values: list[tuple[str, object]] = [('state', state)]
        warnings: list[str] = []
        dt_s = None if self._prev_s is None else now_s - self._prev_s
        rate = math.nan
        if timer is not None:
            steps, over, missed = timer.steps, timer.over_budget, timer.missed
            row = timer.last_window
            tick = timer.last_tick
            rate = (steps - self._prev_steps) / dt_s if dt_s else math.nan
            if over > self._prev_over:
                warnings.append(f'{over - self._prev_over} step(s) over 500 us')
            if missed > self._prev_missed:
                warnings.append(f'{missed - self._prev_missed} tick(s) missed')
            self._prev_steps, self._prev_over, self._prev_missed = steps, over, missed
            values += [('last_tick', -1 if tick is None else tick), ('tick_rate_hz', rate), ('steps', steps),
                       ('steps_over_500us', over), ('missed_ticks', missed)]
            values += [(key, math.nan if row is None else row[key]) for key in TIMING_KEYS[3:]]
        else:
            values += [('last_tick', -1 if last_tick is None else last_tick), ('tick_rate_hz', rate)]
        for key in WARN_COUNTERS:
            if key in counters and counters[key] > self._prev_counters.get(key, 0):
                warnings.append(f'{key} +{_text(counters[key] - self._prev_counters.get(key, 0))}')
        self._prev_counters = counters
        self._prev_s = now_s
        values += list(counters.items())
        if fault:
            level, message = ERROR, f'faulted: {fault}'
        elif warnings and state == 'running':
            level, message = WARN, 'running; since the last status: ' + ', '.join(warnings)
        else:
            level = OK
            message = {'forming': 'forming the graph (waiting for its loop links)',
                       'running': 'running', 'done': 'done (the scenario is over, the valve held at 0 V)',
                       'faulted': 'faulted'}[state]
            if state == 'running' and math.isfinite(rate):
                message += f' at {_text(rate)} ticks/s'
        return Status(level, self.name, message, self.hardware_id, tuple((k, _text(v)) for k, v in values))
