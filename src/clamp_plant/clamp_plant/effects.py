"""Model extensions ("effects"): pluggable, parametrised terms that are off in the thesis model.

An effect is one small class; the plant never changes its equations of motion for one. Three hooks
(each optional, default: no contribution):

- `command(valve_v, step_index, differential_on) -> valve_v`     discrete, once per 1 ms step, before the actuator
                                                  (valve deadband, transport delay, command-side faults)
- `generalized_force(q, v, j, xs) -> (Q_n, dxs)`  inside the ODE, a force on q (+q = opening) and the
                                                  derivatives of the effect's own states `xs`
- `mass(q, j) -> (dM_kg, dM_dq)`                  an addition to the generalized mass M(q) and dM/dq
- `lag_tau_s`                                     first-order actuator lag on the command (state in the ODE)
- `adjust_contact(contact)`                       a parameter change of the clamp contact (applied once when
                                                  the plant is built: clearance, frame stiffness)

`category` is one of the validation categories of the CLI contract. Parameters are SI and validated.
"""
from __future__ import annotations

import math
from collections import deque

from .errors import EffectError


def _check(name, value, lo=None, hi=None):
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise EffectError(f'effect parameter {name!r} must be a finite number, got {value!r}')
    if lo is not None and value < lo:
        raise EffectError(f'effect parameter {name!r} must be >= {lo}, got {value}')
    if hi is not None and value > hi:
        raise EffectError(f'effect parameter {name!r} must be <= {hi}, got {value}')
    return float(value)


class Effect:
    name = 'effect'
    category = 'unexplained'
    n_states = 0
    has_force = False
    has_mass = False
    has_command = False

    def parameters(self) -> dict:
        return {}

    def initial_state(self) -> list:
        return [0.0] * self.n_states

    def command(self, valve_v: float, step_index: int, differential_on: bool = False) -> float:
        return valve_v

    def generalized_force(self, q, v, j, xs):
        return 0.0, ()

    def mass(self, q, j):
        return 0.0, 0.0

    def __repr__(self):
        return f'{type(self).__name__}({self.parameters()})'


def _smooth_sign(v: float, v_eps: float) -> float:
    return math.tanh(v / v_eps)


class CoulombFriction(Effect):
    """Coulomb (dry) friction on a body: F = -F_c sign(v_body), smoothed over v_eps (tanh)."""

    category = 'coulomb_friction'
    has_force = True

    def __init__(self, body: str = 'crosshead', force_n: float = 0.0, v_eps_mps: float = 0.005):
        if body not in ('crosshead', 'lsp'):
            raise EffectError(f"effect parameter 'body' must be 'crosshead' or 'lsp', got {body!r}")
        self.body = body
        self.name = f'coulomb_{body}'
        self.force_n = _check('force_n', force_n, 0.0)
        self.v_eps = _check('v_eps_mps', v_eps_mps, 1e-6)

    def parameters(self):
        return {'body': self.body, 'force_n': self.force_n, 'v_eps_mps': self.v_eps}

    def generalized_force(self, q, v, j, xs):
        if self.body == 'crosshead':
            return -self.force_n * _smooth_sign(v, self.v_eps), ()
        return -self.force_n * _smooth_sign(j * v, self.v_eps) * j, ()


class StribeckFriction(Effect):
    """Stribeck friction: F = -(F_c + (F_s - F_c) exp(-(v/v_s)^2)) sign(v) on a body."""

    category = 'stribeck_friction'
    has_force = True

    def __init__(self, body='crosshead', coulomb_n=0.0, static_n=0.0, stribeck_velocity_mps=0.02,
                 v_eps_mps=0.002):
        if body not in ('crosshead', 'lsp'):
            raise EffectError(f"effect parameter 'body' must be 'crosshead' or 'lsp', got {body!r}")
        self.body = body
        self.name = f'stribeck_{body}'
        self.fc = _check('coulomb_n', coulomb_n, 0.0)
        self.fs = _check('static_n', static_n, 0.0)
        self.vs = _check('stribeck_velocity_mps', stribeck_velocity_mps, 1e-5)
        self.v_eps = _check('v_eps_mps', v_eps_mps, 1e-6)

    def parameters(self):
        return {'body': self.body, 'coulomb_n': self.fc, 'static_n': self.fs,
                'stribeck_velocity_mps': self.vs, 'v_eps_mps': self.v_eps}

    def _f(self, vb):
        return (self.fc + (self.fs - self.fc) * math.exp(-(vb / self.vs) ** 2)) * _smooth_sign(vb, self.v_eps)

    def generalized_force(self, q, v, j, xs):
        if self.body == 'crosshead':
            return -self._f(v), ()
        return -self._f(j * v) * j, ()


class PositionDependentFriction(Effect):
    """Viscous friction on the crosshead whose coefficient varies along the stroke (piecewise linear).

    F = -c(q) v with c given at knots `positions_m` by `coefficients_ns_per_m`.
    """

    category = 'position_dependent_friction'
    has_force = True
    name = 'position_friction'

    def __init__(self, positions_m=(0.0, 1.7), coefficients_ns_per_m=(0.0, 0.0)):
        if len(positions_m) != len(coefficients_ns_per_m) or len(positions_m) < 2:
            raise EffectError('effect parameters positions_m and coefficients_ns_per_m need equal length >= 2')
        if any(b <= a for a, b in zip(positions_m, positions_m[1:])):
            raise EffectError('effect parameter positions_m must increase')
        self.xk = [float(x) for x in positions_m]
        self.ck = [_check('coefficients_ns_per_m', c) for c in coefficients_ns_per_m]

    def parameters(self):
        return {'positions_m': list(self.xk), 'coefficients_ns_per_m': list(self.ck)}

    def coefficient(self, q):
        xk, ck = self.xk, self.ck
        if q <= xk[0]:
            return ck[0]
        for i in range(1, len(xk)):
            if q <= xk[i]:
                f = (q - xk[i - 1]) / (xk[i] - xk[i - 1])
                return ck[i - 1] + f * (ck[i] - ck[i - 1])
        return ck[-1]

    def generalized_force(self, q, v, j, xs):
        return -self.coefficient(q) * v, ()


class ViscousFriction(Effect):
    """Extra viscous friction on a body (a change of mu in eq. 2.8), F = -c v_body."""

    category = 'viscous_friction'
    has_force = True

    def __init__(self, body='crosshead', coefficient_ns_per_m=0.0):
        if body not in ('crosshead', 'lsp'):
            raise EffectError(f"effect parameter 'body' must be 'crosshead' or 'lsp', got {body!r}")
        self.body = body
        self.name = f'viscous_{body}'
        self.c = _check('coefficient_ns_per_m', coefficient_ns_per_m)

    def parameters(self):
        return {'body': self.body, 'coefficient_ns_per_m': self.c}

    def generalized_force(self, q, v, j, xs):
        return (-self.c * v, ()) if self.body == 'crosshead' else (-self.c * j * j * v, ())


class MassError(Effect):
    """Mass/inertia error: extra crosshead mass dm_chd and extra LSP mass dm_lsp (reflected with j^2)."""

    category = 'mass_error'
    has_mass = True
    name = 'mass_error'

    def __init__(self, crosshead_kg=0.0, lsp_kg=0.0):
        self.dm_chd = _check('crosshead_kg', crosshead_kg, -3000.0)
        self.dm_lsp = _check('lsp_kg', lsp_kg, -14000.0)

    def parameters(self):
        return {'crosshead_kg': self.dm_chd, 'lsp_kg': self.dm_lsp}

    def mass(self, q, j, dj=0.0):
        return self.dm_chd + self.dm_lsp * j * j, 2.0 * self.dm_lsp * j * dj


class TransportDelay(Effect):
    """Extra transport delay of the valve command by a whole number of 1 ms steps."""

    category = 'transport_delay'
    has_command = True
    name = 'transport_delay'

    def __init__(self, delay_steps: int = 0):
        if not isinstance(delay_steps, int) or isinstance(delay_steps, bool) or not 0 <= delay_steps <= 200:
            raise EffectError(f"effect parameter 'delay_steps' must be an integer in 0..200, got {delay_steps!r}")
        self.delay_steps = delay_steps
        self._buf = deque([0.0] * delay_steps)

    def parameters(self):
        return {'delay_steps': self.delay_steps, 'delay_s': self.delay_steps * 1e-3}

    def command(self, valve_v, step_index, differential_on=False):
        if self.delay_steps == 0:
            return valve_v
        self._buf.append(valve_v)
        return self._buf.popleft()


class ValveDeadband(Effect):
    """Valve deadband (overlapped spool): |u| < u_db gives no opening; outside, u - sign(u) u_db rescaled."""

    category = 'valve_deadband'
    has_command = True
    name = 'valve_deadband'

    def __init__(self, deadband_v=0.0, full_scale_v=10.0):
        self.db = _check('deadband_v', deadband_v, 0.0, 5.0)
        self.fs = _check('full_scale_v', full_scale_v, 1.0)

    def parameters(self):
        return {'deadband_v': self.db}

    def command(self, valve_v, step_index, differential_on=False):
        a = abs(valve_v)
        if a <= self.db:
            return 0.0
        return math.copysign((a - self.db) * self.fs / (self.fs - self.db), valve_v)


class ActuatorLag(Effect):
    """First-order lag of the force build-up (spool + pressure dynamics): tau du_eff/dt = u - u_eff."""

    category = 'actuator_lag'
    name = 'actuator_lag'

    def __init__(self, tau_s=0.0):
        self.lag_tau_s = _check('tau_s', tau_s, 0.0, 1.0)

    def parameters(self):
        return {'tau_s': self.lag_tau_s}


class DifferentialGainError(Effect):
    """Scale of the cylinder gain while the differential circuit is on (Table 2-2's 141 kN is nominal)."""

    category = 'differential_circuit_gain'
    has_command = True
    name = 'differential_gain'

    def __init__(self, scale=1.0):
        self.scale = _check('scale', scale, 0.1, 3.0)

    def parameters(self):
        return {'scale': self.scale}

    def command(self, valve_v, step_index, differential_on=False):
        return valve_v * self.scale if differential_on else valve_v


class ContactOffset(Effect):
    """Clearance / backlash in the clamp chain (APL adjustment, App. A): the die-kiss contact starts
    `offset_m` later in x_lsp than the mold height adjustment assumes, F_clamp'(x_lsp) = F_clamp(x_lsp + offset).

    A parameter of the clamp contact, not a force term: `adjust_contact(contact)` moves the contact
    position of a `ClampContact` once (clamp_plant.build applies it to the plant's contact). Positive
    offset: contact later (nearer the closed end), less clamp force at the lock position.
    """

    category = 'clearance_backlash'
    name = 'contact_offset'

    def __init__(self, offset_m=0.0):
        self.offset_m = _check('offset_m', offset_m, -0.02, 0.02)

    def parameters(self):
        return {'offset_m': self.offset_m}

    def adjust_contact(self, contact) -> None:
        contact.contact_position_m -= self.offset_m      # delta = x_c - (x_lsp + offset)


class ContactStiffnessError(Effect):
    """Scale of the frame (tie bars + toggle bars) stiffness, a parameter of the clamp contact.

    `adjust_contact(contact)` rescales the linear compliance b = 1/K_lin and re-runs the mold height
    adjustment (the static clamp force at the lock position stays at the set point), exactly as a spec
    with every frame stiffness scaled would. Used when a fitted model is applied to a spec that is not
    the model file's own (the model file itself applies the scale to the embedded spec).
    """

    category = 'stiffness_error'
    name = 'contact_stiffness'

    def __init__(self, linear_stiffness_scale=1.0):
        self.scale = _check('linear_stiffness_scale', linear_stiffness_scale, 0.1, 10.0)

    def parameters(self):
        return {'linear_stiffness_scale': self.scale}

    def adjust_contact(self, contact) -> None:
        f_set = contact.clamp_force_setpoint_n
        x_lock = contact.contact_position_m - contact.interference(f_set)
        contact.b = contact.b / self.scale
        contact.contact_position_m = x_lock + contact.interference(f_set)


EFFECT_CLASSES = {cls.__name__: cls for cls in (
    CoulombFriction, StribeckFriction, PositionDependentFriction, ViscousFriction, MassError,
    TransportDelay, ValveDeadband, ActuatorLag, DifferentialGainError, ContactOffset, ContactStiffnessError)}


def effect_from_dict(d: dict) -> Effect:
    """Build an effect from {'class': name, 'parameters': {...}} (the fitted-model file format)."""
    try:
        cls = EFFECT_CLASSES[d['class']]
    except KeyError:
        raise EffectError(f"unknown effect class {d.get('class')!r}; known: {sorted(EFFECT_CLASSES)}") from None
    params = dict(d.get('parameters', {}))
    params.pop('delay_s', None)
    try:
        return cls(**params)
    except TypeError as exc:
        raise EffectError(f"effect {d['class']}: {exc}") from None


class Obstacle(Effect):
    """An object between the mold halves (mold-protection scenario, section 2.2.2): a linear spring the
    LSP meets `gap_m` before the mold, F = k (x_obstacle - x_lsp) >= 0, pushing the LSP open.

    `gap_m` is measured from the die-kiss contact position of the clamp model (set by the plant).
    """

    category = 'obstacle'
    has_force = True
    name = 'obstacle'

    def __init__(self, stiffness_n_per_m=50e6, gap_m=0.020):
        self.k = _check('stiffness_n_per_m', stiffness_n_per_m, 1.0)
        self.gap_m = _check('gap_m', gap_m, 0.0, 1.3)
        self.x_obstacle_m = None   # set by bind()

    def parameters(self):
        return {'stiffness_n_per_m': self.k, 'gap_m': self.gap_m}

    def bind(self, contact_position_m: float, tables) -> None:
        self.x_obstacle_m = contact_position_m + self.gap_m
        self._tables = tables

    def force_on_lsp(self, x_lsp_m: float) -> float:
        d = self.x_obstacle_m - x_lsp_m
        return self.k * d if d > 0.0 else 0.0

    def generalized_force(self, q, v, j, xs):
        return self.force_on_lsp(self._tables.at(q).x_lsp_m) * j, ()


EFFECT_CLASSES['Obstacle'] = Obstacle


class AplClearance(Effect):
    """Clearance of the APL adjustment mechanism (section 2.4.2, App. A: 2 mm), the APL as a body.

    The APL (mass from Table 3-1) can shift by x_apl in [0, clearance] towards the VSP between its stops
    (stiff seats, 100 GN/m, critically damped: the tie bars are already in the clamp chain); the total force on it (eq. 2.7, > 0 pushes it back onto the
    rear stop) drives it: m_apl x_apl'' = -F_APL + F_stop. The plant's F_APL of the previous sample is used
    (explicit coupling over one 1 ms period; the APL's own motion is slow against it). Shifting the APL
    forward shifts the whole linkage towards the mold: the clamp interference grows by x_apl, so contact
    comes earlier while the APL is pulled forward (deceleration), as the thesis warns for the deceleration
    points. The back-reaction of the APL's acceleration on the linkage is neglected.
    """

    category = 'clearance_backlash'
    has_force = True
    n_states = 2
    name = 'apl_clearance'

    def __init__(self, clearance_m=0.002, apl_mass_kg=16940.0, stop_stiffness_n_per_m=1.0e11):
        self.c = _check('clearance_m', clearance_m, 0.0, 0.01)
        self.m = _check('apl_mass_kg', apl_mass_kg, 1.0)
        self.k = _check('stop_stiffness_n_per_m', stop_stiffness_n_per_m, 1.0)
        self.d = 2.0 * math.sqrt(self.k * self.m)          # critically damped stops
        self.f_apl_n = 0.0
        self._model = None

    def parameters(self):
        return {'clearance_m': self.c, 'apl_mass_kg': self.m, 'stop_stiffness_n_per_m': self.k}

    def bind_model(self, model) -> None:
        self._model = model

    def observe(self, output) -> None:
        """The plant's output of the last sample (F_APL of eq. 2.7)."""
        self.f_apl_n = output.apl_force_n

    def generalized_force(self, q, v, j, xs):
        x, xd = xs[0], xs[1]
        if x < 0.0:                                        # rear stop: pushes forward only (unilateral)
            f_stop = max(0.0, -self.k * x - self.d * xd)
        elif x > self.c:                                   # front stop: pushes back only
            f_stop = min(0.0, -self.k * (x - self.c) - self.d * xd)
        else:
            f_stop = 0.0
        a_apl = (-self.f_apl_n + f_stop) / self.m
        m = self._model
        x_lsp = m.tables.at(q).x_lsp_m
        shift = min(max(x, 0.0), self.c)
        extra = m.contact.force(x_lsp - shift, j * v) - m.contact.force(x_lsp, j * v)
        return extra * j, (xd, a_apl)


EFFECT_CLASSES['AplClearance'] = AplClearance


def stretch_window(x, x_from_m, x_to_m, edge_m, tanh=math.tanh):
    """1 on the stretch [x_from, x_to] of a coordinate, 0 outside, tanh edges of width `edge_m` (the ends in
    either order). `tanh=numpy.tanh` evaluates it over arrays (clamp_analysis' candidate uses this one copy)."""
    lo, hi = (x_from_m, x_to_m) if x_from_m <= x_to_m else (x_to_m, x_from_m)
    return 0.5 * (tanh((x - lo) / edge_m) - tanh((x - hi) / edge_m))


class StretchFriction(Effect):
    """Coulomb friction on a located stretch of a body's travel (a rough patch of a guide, a worn bush):
    F = -F_c w(x) sign(v_body) on the body while its own coordinate x (the crosshead's q or the LSP's x_lsp)
    lies in [x_from, x_to] (`stretch_window`); on the LSP it acts on q through j (virtual work)."""

    category = 'position_dependent_friction'
    has_force = True

    def __init__(self, coordinate='lsp', force_n=0.0, x_from_m=0.0, x_to_m=0.0, v_eps_mps=0.005, edge_m=0.005):
        if coordinate not in ('crosshead', 'lsp'):
            raise EffectError(f"effect parameter 'coordinate' must be 'crosshead' or 'lsp', got {coordinate!r}")
        self.coordinate = coordinate
        self.name = f'stretch_friction_{coordinate}'
        self.force_n = _check('force_n', force_n, 0.0)
        self.x_from_m = _check('x_from_m', x_from_m, -0.1, 2.0)
        self.x_to_m = _check('x_to_m', x_to_m, -0.1, 2.0)
        self.v_eps = _check('v_eps_mps', v_eps_mps, 1e-6)
        self.edge_m = _check('edge_m', edge_m, 1e-5, 0.1)
        self._tables = None

    def parameters(self):
        return {'coordinate': self.coordinate, 'force_n': self.force_n, 'x_from_m': self.x_from_m,
                'x_to_m': self.x_to_m, 'v_eps_mps': self.v_eps, 'edge_m': self.edge_m}

    def bind(self, contact_position_m: float, tables) -> None:
        self._tables = tables

    def generalized_force(self, q, v, j, xs):
        if self.coordinate == 'crosshead':
            x, vb, lever = q, v, 1.0
        else:
            x, vb, lever = self._tables.at(q).x_lsp_m, j * v, j
        w = stretch_window(x, self.x_from_m, self.x_to_m, self.edge_m)
        return -self.force_n * w * _smooth_sign(vb, self.v_eps) * lever, ()


EFFECT_CLASSES['StretchFriction'] = StretchFriction
