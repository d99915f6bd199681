"""Safety supervision on the controller's own signals (sections 2.2.2, 4.3, 4.7.1).

Works on the ESTIMATED speed and the MEASURED cylinder force (the harness separately supervises
the plant's true speed). Zones (crosshead position q, closing = q decreasing):

* mold-protection speed limit: |v_est| > 0.68 m/s while closing with x_dk <= q <= x_mp (0.27..0.41 m)
  -> event ``speed_limit_mold_protection`` (on the rising edge, value = speed);
* die-kiss speed limit: |v_est| > 0.24 m/s while closing from q <= x_dk until die-kiss contact
  -> event ``speed_limit_die_kiss``;
* die-kiss contact (latched): the reference leaves the closing phase (clamping/hold/easing), or
  q <= x_dk and the measured force rises above ``die_kiss_contact_force_n`` -> event ``die_kiss``;
* mold protection: closing, q <= x_mp, before die-kiss contact, measured force
  > ``mold_protection_force_n`` (80 kN) for ``mold_protection_debounce_s`` -> event ``obstacle``
  and a latched STOP;
* plausibility (frozen position sensor): |v_ref| > 0.3 m/s but |v_est| < ``plausibility_min_speed_mps``
  for longer than 20 ms -> event ``sensor_fault`` and a latched STOP (with the estimator's decay a freeze at
  1.25 m/s is detected after 46 ms: within the 50 ms of issue 6). Below 0.3 m/s the flow-valve controller adds a
  check on evidence the position sensor does not give (flowvalve.MotionWitness, :meth:`Supervisor.trip`).

Because a force rise below x_dk is taken as the die-kiss contact, an obstacle is only recognised
between x_mp and the contact; the reference's phase (which knows the mold height) is the primary
die-kiss signal.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from clamp_controller.errors import SupervisorError

EVENT_KINDS = ('speed_limit_mold_protection', 'speed_limit_die_kiss', 'die_kiss', 'obstacle',
               'sensor_fault', 'stop_reset')
STOP_KINDS = ('obstacle', 'sensor_fault')
CONTACT_PHASES = ('clamping', 'hold', 'easing')
_REARM_PHASES = ('opening', 'idle', 'done')       # the die-kiss latch clears in these


@dataclass(frozen=True)
class Event:
    """A supervisor event: tick, time [s], measured position [m], kind, value (speed [m/s] or force [N])."""

    tick: int
    t_s: float
    position_m: float
    kind: str
    value: float


@dataclass(frozen=True)
class SupervisorLimits:
    mold_protection_start_m: float = 0.41
    mold_protection_speed_mps: float = 0.68
    die_kiss_position_m: float = 0.27
    die_kiss_speed_mps: float = 0.24
    mold_protection_force_n: float = 80.0e3
    mold_protection_debounce_s: float = 0.003
    die_kiss_contact_force_n: float = 40.0e3
    plausibility_reference_speed_mps: float = 0.3
    plausibility_min_speed_mps: float = 0.02
    plausibility_time_s: float = 0.02

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise SupervisorError(f'supervisor limit {name!r} = {value!r} must be finite and >= 0')
        if not self.die_kiss_position_m < self.mold_protection_start_m:
            raise SupervisorError(f"supervisor limit 'die_kiss_position_m' = {self.die_kiss_position_m} must be "
                                  f"below 'mold_protection_start_m' = {self.mold_protection_start_m}")


class Supervisor:
    """Evaluate the limits once per tick; ``stopped`` is latched until :meth:`reset_stop`."""

    def __init__(self, limits: SupervisorLimits = SupervisorLimits()):
        if not isinstance(limits, SupervisorLimits):
            raise SupervisorError(f'limits must be a SupervisorLimits, got {type(limits).__name__}')
        self.limits = limits
        self.stopped = False
        self.stop_reason: str | None = None
        self.die_kiss_detected = False
        self._over_mp = False
        self._over_dk = False
        self._force_high_s = 0.0
        self._frozen_s = 0.0

    def reset_stop(self, tick: int, t_s: float, position_m: float) -> tuple[Event, ...]:
        """Release the latched stop (operator reset)."""
        if not self.stopped:
            return ()
        self.stopped = False
        self.stop_reason = None
        self._force_high_s = 0.0
        self._frozen_s = 0.0
        return (Event(tick, t_s, position_m, 'stop_reset', 0.0),)

    def step(self, tick: int, t_s: float, dt_s: float, position_m: float, v_est_mps: float,
             v_ref_mps: float, phase: str, measured_force_n: float) -> tuple[Event, ...]:
        lim = self.limits
        events = []
        speed = abs(v_est_mps)
        closing = phase == 'closing'
        if not closing and phase in _REARM_PHASES:
            self.die_kiss_detected = False
        force_ok = math.isfinite(measured_force_n)

        # die-kiss contact (latched until the next opening)
        if not self.die_kiss_detected and (
                phase in CONTACT_PHASES or
                (closing and position_m <= lim.die_kiss_position_m and force_ok
                 and measured_force_n > lim.die_kiss_contact_force_n)):
            self.die_kiss_detected = True
            events.append(Event(tick, t_s, position_m, 'die_kiss', float(measured_force_n) if force_ok else math.nan))

        # speed limits on the estimated speed (rising edges); outside the closing phase neither zone applies
        if closing:
            in_mp = lim.die_kiss_position_m <= position_m <= lim.mold_protection_start_m
            over = in_mp and speed > lim.mold_protection_speed_mps
            if over and not self._over_mp:
                events.append(Event(tick, t_s, position_m, 'speed_limit_mold_protection', float(speed)))
            self._over_mp = over
            in_dk = position_m < lim.die_kiss_position_m and not self.die_kiss_detected
            over = in_dk and speed > lim.die_kiss_speed_mps
            if over and not self._over_dk:
                events.append(Event(tick, t_s, position_m, 'speed_limit_die_kiss', float(speed)))
            self._over_dk = over
        else:
            self._over_mp = self._over_dk = False

        if self.stopped:
            return tuple(events)

        # mold protection: force rise before die-kiss inside the zone
        guarded = closing and position_m <= lim.mold_protection_start_m and not self.die_kiss_detected
        if guarded and force_ok and measured_force_n > lim.mold_protection_force_n:
            self._force_high_s += dt_s
        else:
            self._force_high_s = 0.0
        if self._force_high_s >= lim.mold_protection_debounce_s - 1e-12:
            self._latch('obstacle')
            events.append(Event(tick, t_s, position_m, 'obstacle', float(measured_force_n)))
            return tuple(events)

        # plausibility: the reference asks for motion, the estimate shows none
        if abs(v_ref_mps) > lim.plausibility_reference_speed_mps and speed < lim.plausibility_min_speed_mps:
            self._frozen_s += dt_s
        else:
            self._frozen_s = 0.0
        if self._frozen_s > lim.plausibility_time_s + 1e-12:
            self._latch('sensor_fault')
            events.append(Event(tick, t_s, position_m, 'sensor_fault', float(speed)))
        return tuple(events) if events else ()

    def trip(self, reason: str, tick: int, t_s: float, position_m: float, value: float) -> tuple[Event, ...]:
        """Latch a stop that a check outside this module found (the flow-valve controller's motion witness,
        flowvalve.MotionWitness: the frozen sensor at low reference speed); the event as the supervisor's own.
        Already stopped: nothing."""
        if reason not in STOP_KINDS:
            raise SupervisorError(f'stop reason {reason!r} is not one of {STOP_KINDS}')
        if self.stopped:
            return ()
        self._latch(reason)
        return (Event(tick, t_s, position_m, reason, float(value)),)

    def _latch(self, reason: str):
        self.stopped = True
        self.stop_reason = reason
