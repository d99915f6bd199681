"""Discrete PID of the thesis (20-sim form, section 3.2 / 4.5), algorithm only (no ROS).

Continuous law (20-sim library PID, used in the thesis with K_p, tau_i, tau_d, beta)::

    u(s) = Kp * ( e(s) + 1/(tau_i s) e(s) + tau_d s / (beta tau_d s + 1) * e_d(s) ) + u_offset

``e`` is the control error, ``e_d`` the signal the derivative acts on (``e`` by default; pass
``derivative_error = c*r - y`` for setpoint weighting, ``-y`` for derivative on the measurement),
``u_offset`` a feed-forward added before the output limit so that the anti-windup sees the real
(saturated) actuator command.

Discretisation with sample time ``dt`` (``T`` = 1 ms in the project), state
``(I_k, D_k, ed_{k-1})``:

* P_k = Kp e_k
* D (backward Euler of tau_d s/(beta tau_d s + 1), stable for every beta > 0)::

      D_k = ( beta tau_d D_{k-1} + Kp tau_d (ed_k - ed_{k-1}) ) / (beta tau_d + dt)

* v_k = u_offset_k + P_k + I_k + D_k ;  u_k = clip(v_k, -u_max, +u_max)
* I (forward Euler: the integral enters the output one sample later, no algebraic loop)::

      back_calculation:  I_{k+1} = I_k + dt * ( Kp/tau_i e_k + (u_k - v_k)/Tt )
      clamping:          I_{k+1} = I_k + dt * Kp/tau_i e_k,  unless u_k != v_k and e_k drives
                         v further beyond the limit (then I_{k+1} = I_k)
      none:              I_{k+1} = I_k + dt * Kp/tau_i e_k

  With ``tau_i = inf`` the integrator is a constant bias (used only for bumpless transfer).

Bumpless enable / gain change: the integrator is re-initialised so that the output computed
with the (new) gains from the last error and derivative state equals the last output.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from clamp_controller.errors import PidError

ANTI_WINDUP_MODES = ('back_calculation', 'clamping', 'none')


@dataclass(frozen=True)
class PidGains:
    """PID gains. kp [out/err], tau_i [s] (math.inf = no integral), tau_d [s], beta [-], tt [s], u_max [out]."""

    kp: float
    tau_i: float = math.inf
    tau_d: float = 0.0
    beta: float = 0.1
    u_max: float = 10.0
    anti_windup: str = 'back_calculation'
    tt: float = 0.05

    def __post_init__(self):
        _check(math.isfinite(self.kp) and self.kp >= 0.0, 'kp', self.kp, 'must be finite and >= 0')
        _check(self.tau_i > 0.0, 'tau_i', self.tau_i, 'must be > 0 (math.inf for no integral action)')
        _check(math.isfinite(self.tau_d) and self.tau_d >= 0.0, 'tau_d', self.tau_d, 'must be finite and >= 0')
        _check(0.0 < self.beta <= 1.0, 'beta', self.beta, 'must satisfy 0 < beta <= 1')
        _check(math.isfinite(self.u_max) and self.u_max > 0.0, 'u_max', self.u_max, 'must be finite and > 0')
        _check(self.anti_windup in ANTI_WINDUP_MODES, 'anti_windup', self.anti_windup,
               f'must be one of {ANTI_WINDUP_MODES}')
        _check(math.isfinite(self.tt) and self.tt > 0.0, 'tt', self.tt, 'must be finite and > 0')

    @property
    def has_integral(self) -> bool:
        return math.isfinite(self.tau_i)

    def with_kp(self, kp: float) -> 'PidGains':
        """These gains with another proportional gain (the controller's mass-scheduled Kp, a new value
        nearly every tick). Only kp is checked: every other field is copied from this already validated
        instance, so __post_init__'s rules for them still hold without re-running it."""
        _check(math.isfinite(kp) and kp >= 0.0, 'kp', kp, 'must be finite and >= 0')
        gains = object.__new__(PidGains)
        gains.__dict__.update(self.__dict__, kp=kp)
        return gains


def _check(ok: bool, name: str, value, rule: str):
    if not ok:
        raise PidError(f'PID gain {name!r} = {value!r} {rule}')


@dataclass(slots=True)
class PidOutput:
    """One step: ``command`` = saturated total (offset included), terms p/i/d, ``saturated`` flag (a value, as
    the controller's Command: slots, not frozen, on the 1 kHz path)."""

    command: float
    p: float
    i: float
    d: float
    saturated: bool

    @property
    def unsaturated(self) -> float:
        return self.p + self.i + self.d


class Pid:
    """The discrete PID above; ``step(error, dt, ...)`` like control_toolbox's computeCommand."""

    def __init__(self, gains: PidGains):
        if not isinstance(gains, PidGains):
            raise PidError(f'gains must be a PidGains, got {type(gains).__name__}')
        self._gains = gains
        self._enabled = True
        self._integral = 0.0
        self._d_term = 0.0
        self._prev_derivative_error: float | None = None
        self._last_error = 0.0
        self._last_offset = 0.0
        self._last_command = 0.0

    @property
    def gains(self) -> PidGains:
        return self._gains

    @property
    def enabled(self) -> bool:
        return self._enabled

    @property
    def integral(self) -> float:
        """Integrator state I_k (output units)."""
        return self._integral

    @property
    def last_command(self) -> float:
        return self._last_command

    def reset(self, integral: float = 0.0):
        """Forget the history: I = ``integral``, D filter at rest, no derivative kick on the next step."""
        self._integral = float(integral)
        self._d_term = 0.0
        self._prev_derivative_error = None
        self._last_error = 0.0
        self._last_offset = 0.0
        self._last_command = 0.0

    def disable(self):
        """While disabled, step() only tracks the error (output = clipped offset)."""
        self._enabled = False

    def enable(self, command: float, error: float, derivative_error: float | None = None,
               u_offset: float = 0.0):
        """Bumpless enable: the next step with ``error`` gives ``command`` (clipped to +-u_max)."""
        u_max = self._gains.u_max
        command = min(max(float(command), -u_max), u_max)
        self._d_term = 0.0
        self._prev_derivative_error = float(error if derivative_error is None else derivative_error)
        self._integral = command - u_offset - self._gains.kp * float(error)
        self._enabled = True

    def set_gains(self, gains: PidGains, bumpless: bool = True):
        """Change gains; with ``bumpless`` the output for the last error does not jump."""
        if not isinstance(gains, PidGains):
            raise PidError(f'gains must be a PidGains, got {type(gains).__name__}')
        old = self._gains
        if gains is old or (gains.kp == old.kp and gains == old):    # kp first: the scheduled Kp changes per tick
            return
        if bumpless and self._enabled:
            # D_k is kept as a filtered derivative of ed scaled by Kp tau_d: rescale it.
            derivative = self._d_term / (old.kp * old.tau_d) if old.kp * old.tau_d > 0.0 else 0.0
            new_d = gains.kp * gains.tau_d * derivative
            last_unsat = old.kp * self._last_error + self._integral + self._d_term
            self._d_term = new_d
            self._integral = last_unsat - gains.kp * self._last_error - new_d
        self._gains = gains

    def rescale_output(self, factor: float):
        """Scale the output for the last error by ``factor`` (through the integrator): used when the
        plant gain behind the output changes by 1/factor, so that the force the output stands for stays
        continuous (controller: differential circuit switched)."""
        if not (math.isfinite(factor) and factor > 0.0):
            raise PidError(f'rescale_output factor = {factor!r} must be finite and > 0')
        last = self._gains.kp * self._last_error + self._integral + self._d_term
        self._integral = factor * last - self._gains.kp * self._last_error - self._d_term

    def step(self, error: float, dt: float, derivative_error: float | None = None,
             u_offset: float = 0.0) -> PidOutput:
        """Compute u_k from e_k (see module docstring); ``dt`` [s] > 0."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise PidError(f'PID step dt = {dt!r} must be finite and > 0')
        if not math.isfinite(error):
            raise PidError(f'PID step error = {error!r} must be finite')
        g = self._gains
        e = float(error)
        ed = e if derivative_error is None else float(derivative_error)
        prev_ed = ed if self._prev_derivative_error is None else self._prev_derivative_error
        self._prev_derivative_error = ed
        self._last_error = e
        self._last_offset = float(u_offset)
        if not self._enabled:
            u = min(max(float(u_offset), -g.u_max), g.u_max)
            self._last_command = u
            return PidOutput(u, 0.0, 0.0, 0.0, u != u_offset)
        kp, tau_d, tau_i, u_max = g.kp, g.tau_d, g.tau_i, g.u_max     # each gain read once (the 1 kHz path)
        p = kp * e
        if tau_d > 0.0:
            btd = g.beta * tau_d
            self._d_term = (btd * self._d_term + kp * tau_d * (ed - prev_ed)) / (btd + dt)
        else:
            self._d_term = 0.0
        i = self._integral
        v = u_offset + p + i + self._d_term
        u = min(max(v, -u_max), u_max)
        saturated = u != v
        if math.isfinite(tau_i):                 # g.has_integral, without the property call
            rate = kp / tau_i * e
            if g.anti_windup == 'back_calculation':
                self._integral = i + dt * (rate + (u - v) / g.tt)
            elif g.anti_windup == 'clamping':
                if not (saturated and rate * (v - u) > 0.0):
                    self._integral = i + dt * rate
            else:
                self._integral = i + dt * rate
        self._last_command = u
        return PidOutput(u, p, i, self._d_term, saturated)
