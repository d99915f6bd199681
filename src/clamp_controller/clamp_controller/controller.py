"""The clamp controller: estimator + velocity PID + feed-forward + supervisor (Fig. 4-4, 4-9).

Per tick (period T, DESIGN tick schedule: called at tick k with M_{k-1}, R_{k-1})::

    v_est  = estimator(q_meas)                                  # section 4.4, App. F
    v_set  = v_ref [+ position PI(q_target - q_meas)]           # final positioning (lock / opening)
    u_ff   = -model.force(q_meas, v_ref, a_ref) / gain(diff)    # eqs. 4.3-4.4 (if use_ff)
    valve  = clip(u_ff + PID(v_est - v_set), +-u_max)           # PID on the valve axis

Sign: a positive valve command pushes the crosshead towards -q (DESIGN.md), so the PID error on
the valve axis is e = v_est - v_set (crosshead too fast in +q -> more closing force).

Gain schedule (bumpless on every change): ``closing`` (q > x_mp), ``mold_protection``
(closing, q <= x_mp), ``clamping`` (phases clamping, hold, easing), ``opening``; Kp times
``kp_differential_factor`` while the differential circuit is on. Phases ``hold``, ``idle`` and
``done`` without a target position (with ``hold_valve_zero``) let the valve decay to 0 V; with a
target position the PI position loop runs (reference: lock at q_lock, configured opening). A supervisor STOP (obstacle, sensor fault)
sets v_set = 0 without feed-forward until standstill, then lets the valve decay to 0 V; latched
until :meth:`reset_stop`. Deterministic: no clock reads, no randomness.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from clamp_controller.errors import ControllerError
from clamp_controller.estimators import make_estimator
from clamp_controller.feedforward import Feedforward
from clamp_controller.params import ControllerParams, thesis_law
from clamp_controller.pid import Pid
from clamp_controller.supervisor import Event, Supervisor

PHASES = ('idle', 'closing', 'clamping', 'hold', 'easing', 'opening', 'done')   # = clamp_io.topics.PHASE_NAMES
_ZERO_VALVE_PHASES = ('hold', 'idle', 'done')     # without a target position: valve decays to 0 V
_PHASE_SET = frozenset(PHASES)
_VALVE_ZERO_SNAP_V = 1e-3     # a decaying valve command below this (< half a 12-bit DAC step) is 0 V


@dataclass(slots=True)
class Command:
    """Controller output of one tick (valve command [V] plus diagnostics). A value: built once per tick and
    never changed (dataclasses.replace makes a changed copy); slots rather than frozen, which costs ~1 us more
    per construction on the 1 kHz path."""

    valve_v: float
    differential_on: bool
    v_est_mps: float
    u_pid_v: float
    u_ff_v: float
    events: tuple[Event, ...] = ()
    v_set_mps: float = 0.0
    segment: str = ''
    stopped: bool = False
    hold_request: bool = False        # switched to hold by its own trigger; the reference is asked to follow (stock)


def reference_terms(reference):
    """(phase, v_ref [m/s], a_ref [m/s^2], differential_on, target_position_m, has_target) of a reference sample
    (duck-typed: telegrams.ReferenceSample or clamp_reference's Reference), the phase checked."""
    phase = reference.phase
    if phase not in _PHASE_SET:
        raise ControllerError(f'reference phase {phase!r} is not one of {PHASES}')
    v_ref = float(reference.v_ref_mps)
    a_ref = float(getattr(reference, 'a_ref_mps2', 0.0) or 0.0)
    differential_on = bool(getattr(reference, 'differential_on', False))
    target = getattr(reference, 'target_position_m', None)
    has_target = target is not None and math.isfinite(float(target))
    return phase, v_ref, a_ref, differential_on, target, has_target


def segment_for(phase: str, position_m: float, mold_protection_start_m: float) -> str:
    """Gain-schedule segment of a reference phase at a measured position."""
    if phase == 'opening':
        return 'opening'
    if phase in ('clamping', 'hold', 'easing'):
        return 'clamping'
    if phase == 'closing' and position_m <= mold_protection_start_m:
        return 'mold_protection'
    return 'closing'


class Controller:
    """``Controller(params, model=None)``; ``step(t_s, measured_position_m, reference, measured_force_n)``."""

    def __init__(self, params: ControllerParams | Mapping[str, Any] | None = None, model=None, spec=None,
                 mass_model=None):
        """``model``: eq. 4.3 feed-forward model (needed when use_ff); ``spec``: machine spec for the
        clamp-load model (clamp_ff); ``mass_model``: object with ``mass(q) -> kg`` (m_act of eq. 4.1)
        for the gain schedule (default: ``model``)."""
        if not isinstance(params, ControllerParams):
            params = ControllerParams(params)
        params = thesis_law(params)          # control_law 'thesis': the switches it sets (params.thesis_law)
        self.params = params
        if params.use_ff and model is None:
            raise ControllerError("controller parameter 'use_ff' is true but no reduced model was given")
        self.feedforward = None if model is None else Feedforward(
            model, params.cylinder_gain_n_per_v, params.cylinder_gain_differential_n_per_v,
            grid_step_m=params.ff_grid_step_m, lookup=params.ff_lookup)
        self.estimator = make_estimator(params.estimator, params.sample_time_s, params.stork_position_hz,
                                        params.stork_velocity_hz, params.svf_hz, params.svf_damping)
        self.supervisor = Supervisor(params.supervisor_limits())
        self.velocity_pid = Pid(params.segment_gains('closing'))
        self.position_pid = Pid(params.position_gains(opening=False))
        self.position_pid.disable()
        self._decay = math.exp(-params.sample_time_s / params.soft_stop_tau_s)
        self._initialised = False
        self._last_valve_v = 0.0
        self._standstill_s = 0.0
        self._stop_hold = False
        self._stop_entered = False
        self._last_differential_on = None
        self._gain_cache = {}
        self._position_gains = {opening: params.position_gains(opening=opening) for opening in (False, True)}
        self.spec = spec
        if mass_model is None and callable(getattr(model, 'mass', None)):
            mass_model = model
        self.mass_model = mass_model
        self.clamp_model = None
        self.clamp_grid = None       # the clamp load model's kinematics, computed here, not in the tick (ClampLoadGrid)
        if params.clamp_ff and spec is not None:
            from clamp_controller.feedforward import ClampLoadGrid
            self.clamp_grid = ClampLoadGrid(spec)
        self._brake = None           # sensor-fault stop: [predicted q, predicted v, deceleration] (open loop)

    # ---- state ------------------------------------------------------------------------------
    def reset(self, position_m: float):
        """Standstill at ``position_m``: estimator without start-up transient, PIDs cleared."""
        self.estimator.reset(float(position_m))
        self.velocity_pid.reset()
        self.position_pid.reset()
        self.position_pid.disable()
        self._last_valve_v = 0.0
        self._standstill_s = 0.0
        self._stop_hold = False
        self._stop_entered = False
        self._brake = None
        self._initialised = True

    def reset_stop(self, t_s: float, position_m: float) -> tuple[Event, ...]:
        """Operator reset of a latched supervisor stop."""
        self._stop_hold = False
        self._stop_entered = False
        self._standstill_s = 0.0
        self._brake = None
        return self.supervisor.reset_stop(self._tick(t_s), t_s, position_m)

    @property
    def stopped(self) -> bool:
        return self.supervisor.stopped

    def _tick(self, t_s: float) -> int:
        return int(round(t_s / self.params.sample_time_s))

    # ---- one tick ---------------------------------------------------------------------------
    def step(self, t_s: float, measured_position_m: float, reference, measured_force_n: float = math.nan) -> Command:
        p = self.params
        dt = p.sample_time_s
        q = float(measured_position_m)
        if not math.isfinite(q):
            raise ControllerError(f'measured_position_m = {measured_position_m!r} must be finite')
        phase, v_ref, a_ref, differential_on, target, has_target = reference_terms(reference)

        if not self._initialised:
            self.reset(q)
        v_est = self.estimator.step(q)
        events = self.supervisor.step(int(round(t_s / dt)), t_s, dt, q, v_est, v_ref, phase, float(measured_force_n))
        segment = segment_for(phase, q, p.mold_protection_start_m)

        if self.supervisor.stopped:
            if self.supervisor.stop_reason == 'sensor_fault' and self._brake is not False:
                brake = self._sensor_fault_brake(q, v_ref, v_est, segment, events)
                if brake is not None:
                    return brake
            return self._stop_step(v_est, segment, events)
        if p.hold_valve_zero and phase in _ZERO_VALVE_PHASES and not has_target:
            return self._decay_step(v_est, segment, events, False, differential_on)   # positional: a C call

        # velocity set point, with the position loop for the final positioning
        v_set = v_ref
        if has_target:
            gains = self._position_gains[phase == 'opening']
            if not self.position_pid.enabled:
                # continuous with the reference's final law v = -k (q - q_target): start with the
                # P term acting and an empty integrator (a zero start would stall the last millimetres)
                self.position_pid.set_gains(gains, bumpless=False)
                self.position_pid.enable(gains.kp * (float(target) - q), float(target) - q)
            else:
                self.position_pid.set_gains(gains)
            v_set = v_ref + self.position_pid.step(float(target) - q, dt).command
        elif self.position_pid.enabled:
            self.position_pid.disable()

        u_ff = 0.0
        if p.use_ff and self.feedforward is not None:
            u_ff = self.feedforward.valve_v(q, v_ref, a_ref, differential_on)
        u_ff += self._clamp_valve_v(phase, q, differential_on)
        return self._pid_step(v_est, v_set, u_ff, segment, differential_on, events, False, q)   # positional: a C call

    def _clamp_valve_v(self, phase: str, q: float, differential_on: bool) -> float:
        """Clamp-load compensation (feedforward.ClampLoadModel) from the clamping phase on."""
        p = self.params
        if not p.clamp_ff or self.spec is None:
            return 0.0
        if phase in ('clamping', 'hold', 'easing', 'done'):
            if self.clamp_model is None and phase == 'clamping':
                from clamp_controller.feedforward import ClampLoadModel
                q_c = p.clamp_contact_position_m if p.clamp_contact_position_m > 0.0 else q - p.clamp_contact_margin_m
                self.clamp_model = ClampLoadModel(self.spec, q_c, grid=self.clamp_grid)
            if self.clamp_model is not None:
                gain = p.cylinder_gain_differential_n_per_v if differential_on else p.cylinder_gain_n_per_v
                return self.clamp_model.load_n(q) / gain
        elif phase in ('opening', 'closing', 'idle'):
            self.clamp_model = None       # next closing: new contact position
        return 0.0

    def _pid_step(self, v_est, v_set, u_ff, segment, differential_on, events, stopped=False, q=None) -> Command:
        p = self.params
        pid = self.velocity_pid
        error = v_est - v_set                                    # valve axis (see module docstring)
        derivative_error = v_est - p.derivative_setpoint_weight * v_set
        key = (segment, differential_on)
        gains = self._gain_cache.get(key)
        if gains is None:
            gains = self._gain_cache[key] = p.segment_gains(segment, differential_on)
        if p.velocity_crossover_rad_s > 0.0 and self.mass_model is not None and q is not None:
            # constant crossover w_c = Kp gain / m_act(q) (loop_analysis): Kp follows the mass
            gain_n_per_v = p.cylinder_gain_differential_n_per_v if differential_on else p.cylinder_gain_n_per_v
            kp = p.velocity_crossover_rad_s * float(self.mass_model.mass(q)) / gain_n_per_v
            if kp > gains.kp:
                kp_key = (key, round(kp, 3))
                scheduled = self._gain_cache.get(kp_key)
                if scheduled is None:
                    scheduled = self._gain_cache[kp_key] = gains.with_kp(kp_key[1])
                gains = scheduled
        pid.set_gains(gains)
        if (p.force_continuous_switch and pid.enabled and self._last_differential_on is not None
                and differential_on != self._last_differential_on):
            g_old = p.cylinder_gain_differential_n_per_v if self._last_differential_on else p.cylinder_gain_n_per_v
            g_new = p.cylinder_gain_differential_n_per_v if differential_on else p.cylinder_gain_n_per_v
            pid.rescale_output(g_old / g_new)        # PID force continuous across the circuit switch
        self._last_differential_on = differential_on
        if stopped and not self._stop_entered:    # FF drops out: re-initialise bumplessly
            self._stop_entered = True
            pid.disable()
        if not pid.enabled:
            pid.enable(self._last_valve_v, error, derivative_error, u_ff)
        out = pid.step(error, p.sample_time_s, derivative_error, u_ff)
        self._last_valve_v = out.command
        return Command(out.command, differential_on, v_est, out.command - u_ff, u_ff, events, v_set, segment,
                       stopped)

    def _decay_step(self, v_est, segment, events, stopped, differential_on=False) -> Command:
        self.velocity_pid.disable()
        self.position_pid.disable()
        valve = self._last_valve_v * self._decay
        if abs(valve) < _VALVE_ZERO_SNAP_V:
            valve = 0.0
        self._last_valve_v = valve
        return Command(valve, differential_on, v_est, valve, 0.0, events, 0.0, segment, stopped)

    def _sensor_fault_brake(self, q, v_ref, v_est, segment, events) -> Command | None:
        """Open-loop braking after a sensor fault (the position measurement cannot be trusted): from the
        reference speed at the fault -- what the crosshead was doing while the loop still tracked it -- to rest
        at `sensor_fault_brake_mps2`, the valve from the feed-forward model along the predicted motion
        (v <- v - sign(v) a T, q <- q + v T); None once at rest (or when off), then the stop goes on as for
        any other (valve decays to 0 V)."""
        p = self.params
        if self._brake is None:
            if p.sensor_fault_brake_mps2 <= 0.0 or self.feedforward is None or abs(v_ref) < p.standstill_speed_mps:
                self._brake = False
                return None
            self._brake = [q, v_ref, p.sensor_fault_brake_mps2]
        q_pred, v_pred, a = self._brake
        a_signed = a if v_pred < 0.0 else -a          # against the motion
        v_next = v_pred + a_signed * p.sample_time_s
        if v_next * v_pred <= 0.0:                    # at rest within this period
            self._brake = False
            self._last_valve_v = 0.0
            return None
        u = max(-p.u_max_v, min(p.u_max_v, self.feedforward.valve_v(q_pred, v_pred, a_signed, False)))
        self._brake = [q_pred + v_pred * p.sample_time_s, v_next, a]
        self._last_valve_v = u
        self._stop_entered = True                     # the closed-loop stop starts from rest later
        self.velocity_pid.disable()
        self.position_pid.disable()
        return Command(u, False, v_est, 0.0, u, events, v_next, segment, True)

    def _stop_step(self, v_est, segment, events) -> Command:
        p = self.params
        if abs(v_est) < p.standstill_speed_mps:
            self._standstill_s += p.sample_time_s
        else:
            self._standstill_s = 0.0
        if self._standstill_s >= p.standstill_time_s - 1e-12:
            self._stop_hold = True
        hold_velocity = p.stop_hold_velocity and self.supervisor.stop_reason == 'obstacle'
        if self._stop_hold and not hold_velocity:
            return self._decay_step(v_est, segment, events, True)
        self.position_pid.disable()
        if not self._stop_entered:
            # relieve the obstacle at once; the v = 0 loop then holds it. Sensor fault: the valve may
            # have been driven into saturation by the frozen estimate itself; start the stop from 0 V
            self._last_valve_v = 0.0
        return self._pid_step(v_est, 0.0, 0.0, segment, False, events, True)
