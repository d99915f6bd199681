"""The plant stepper: rigid knee-lever + clamp compliance + actuator + effects, 1 ms zero-order-hold steps.

`plant_rhs(t, x, u, model)` is the dynamics in python-control's `f(t, x, u, params)` form (used by the
solve_ivp reference integration); `Plant.step(valve_v, differential_on)` advances one sample period with
a fixed-step RK4 (the method and its error against solve_ivp at rtol 1e-9 are measured by
`benchmarks/plant_step.py` and `tests/plant/test_integration.py`).

State vector x (plain floats, fixed layout, see `Plant.state_names`):
    q, v, x_lsp_int, w_cyl, w_fric, w_clamp, [u_lag], actuator states..., effect states...
x_lsp_int integrates j(q) v (the velocity-based kinematics of App. B.3, checked against eq. B.5);
w_* are the work done on the mechanism by the cylinder, friction and the clamp (energy bookkeeping).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .actuators import ThesisActuator
from .contact import ClampContact
from .dynamics import Tables
from .errors import PlantError, StateError
from .hydraulics import HydraulicActuator
from .kernel import PlantKernel
from .kinematics import Kinematics

_NAN = math.nan


@dataclass(slots=True)
class PlantOutput:
    t_s: float
    crosshead_position_m: float
    crosshead_velocity_mps: float
    crosshead_acceleration_mps2: float
    lsp_position_m: float
    lsp_position_integrated_m: float
    lsp_velocity_mps: float
    cylinder_force_n: float
    clamp_force_n: float
    apl_force_n: float
    l4_force_n: float
    p_a_pa: float
    p_b_pa: float
    valve_applied_v: float
    kinetic_energy_j: float
    work_cylinder_j: float
    work_friction_j: float
    work_clamp_j: float
    in_contact: bool


class PlantModel:
    """Everything the right-hand side needs, built once (tables, contact, actuator, effects)."""

    def __init__(self, spec, actuator=None, effects=(), mold_mass_kg: float = 0.0, clamp_percent: float = 100.0,
                 table_step_m: float = 2.5e-4):
        if not (math.isfinite(mold_mass_kg) and 0.0 <= mold_mass_kg <= spec.bodies.mold_max_on_lsp_kg):
            raise PlantError(f'mold_mass_kg must be in [0, {spec.bodies.mold_max_on_lsp_kg:g}] kg, got {mold_mass_kg}')
        self.spec = spec
        self.mold_mass_kg = float(mold_mass_kg)
        self.clamp_percent = float(clamp_percent)
        self.kin = Kinematics(spec.geometry)
        self.tables = Tables(self.kin, spec.bodies, mold_mass_kg, spec.cylinder.stroke_m, table_step_m)
        self.contact = ClampContact(spec.compliance, spec.clamping,
                                    self.kin.lsp_position(spec.clamping.lock_position_m), clamp_percent)
        self.actuator = actuator if actuator is not None else ThesisActuator(spec.cylinder)
        self.effects = tuple(effects)
        for e in self.effects:
            if hasattr(e, 'bind'):
                e.bind(self.contact.contact_position_m, self.tables)
            if hasattr(e, 'bind_model'):
                e.bind_model(self)
        self.observers = tuple(e for e in self.effects if hasattr(e, 'observe'))
        g = spec.friction.g_mps2
        self.c_chd = spec.friction.mu_crosshead_s_per_m * spec.bodies.crosshead.mass_kg * g     # eq. 2.8
        self.c_lsp = spec.friction.mu_lsp_s_per_m * (spec.bodies.lsp.mass_kg + mold_mass_kg) * g
        self.force_effects = tuple(e for e in self.effects if e.has_force)
        self.mass_effects = tuple(e for e in self.effects if e.has_mass)
        self.command_effects = tuple(e for e in self.effects if e.has_command)
        lags = [e.lag_tau_s for e in self.effects if getattr(e, 'lag_tau_s', 0.0) > 0.0]
        self.lag_tau_s = lags[0] if lags else 0.0
        self.n_base = 6 + (1 if self.lag_tau_s > 0.0 else 0)
        self.n_act = self.actuator.n_states
        offsets = []
        k = self.n_base + self.n_act
        for e in self.force_effects:
            offsets.append(k)
            k += e.n_states
        self.effect_offsets = tuple(offsets)
        self.n_states = k
        if not n_free(self):                 # effects or a lag: the kernel steps plant_rhs
            kind = 'general'
        elif isinstance(self.actuator, HydraulicActuator):
            kind = 'hydraulic'
        elif isinstance(self.actuator, ThesisActuator):
            kind = 'thesis'
        else:
            kind = 'general'
        self.kernel = PlantKernel(self, kind, plant_rhs)

    def die_kiss_position_m(self) -> float:
        """Crosshead position where the LSP meets the mold (x_lsp(q) = contact position)."""
        return self.contact.crosshead_contact_position(self.kin, self.spec.profile.open_position_m)


def plant_rhs(t, x, u, model: PlantModel, want_extra: bool = False):
    """dx/dt of the plant for the held input u = (valve_v, differential_on): the mechanics of
    `PlantKernel.mechanics` (the one copy of eq. 4.2), the actuator's force and the effects' terms.

    M(q) a + 1/2 M'(q) v^2 = -F_cyl + F_clamp j - c_chd v - c_lsp j^2 v + sum Q_effects   (eq. 4.2, corrected)
    """
    q = x[0]
    v = x[1]
    valve_v, diff = u
    if model.lag_tau_s > 0.0:
        u_eff = x[6]
        du_lag = (valve_v - u_eff) / model.lag_tau_s
    else:
        u_eff = valve_v
    nb = model.n_base
    xa = x[nb:nb + model.n_act]
    kernel = model.kernel
    kernel.locate(q)                                  # the range check before the actuator sees q
    f_cyl, dxa = model.actuator.force(q, v, xa, u_eff, diff)
    q_total, mass, dmass, j, v_lsp, x_lsp, f_fric, f_clamp, i, f = kernel.mechanics(q, v, f_cyl)
    d_eff = []
    for e, off in zip(model.force_effects, model.effect_offsets):
        qe, dxe = e.generalized_force(q, v, j, x[off:off + e.n_states])
        q_total += qe
        d_eff.extend(dxe)
    if model.mass_effects:
        tb = model.tables
        dj = (1.0 - f) * tb.dj_per_m[i] + f * tb.dj_per_m[i + 1]
        for e in model.mass_effects:
            dm, ddm = e.mass(q, j, dj)
            mass += dm
            dmass += ddm
    a = (q_total - 0.5 * dmass * v * v) / mass
    dx = [v, a, v_lsp, -f_cyl * v, -f_fric * v, f_clamp * v_lsp]
    if model.lag_tau_s > 0.0:
        dx.append(du_lag)
    dx.extend(dxa)
    dx.extend(d_eff)
    if want_extra:
        return dx, (mass, j, x_lsp, f_cyl, f_clamp, f_fric, a, i, f, u_eff)
    return dx


def n_free(model) -> bool:
    """True when no effect and no lag act (the thesis model)."""
    return not model.effects and model.lag_tau_s == 0.0


class Plant:
    """Fixed-step plant integrator with a public `step()` (cf. scipy.integrate OdeSolver).

    Validates in the constructor; `step(valve_v, differential_on)` holds the input over one period
    `dt_s` and integrates it with `substeps` RK4 steps; returns the `PlantOutput` at the end of the period.
    """

    def __init__(self, spec, actuator=None, effects=(), mold_mass_kg=0.0, clamp_percent=100.0,
                 q0_m=None, v0_mps=0.0, dt_s=1e-3, substeps=None, t0_s=0.0, model=None):
        self.model = model if model is not None else PlantModel(spec, actuator, effects, mold_mass_kg, clamp_percent)
        m = self.model
        if not (math.isfinite(dt_s) and 0.0 < dt_s <= 0.01):
            raise PlantError(f'dt_s must be in (0, 0.01] s, got {dt_s}')
        q0 = m.spec.profile.open_position_m if q0_m is None else float(q0_m)
        if not (math.isfinite(q0) and m.tables.q0 <= q0 <= m.tables.q_max):
            raise PlantError(f'q0_m must lie in the assembled range [{m.tables.q0:.4g}, {m.tables.q_max:.4g}] m, got {q0_m}')
        if substeps is None:
            substeps = 1 if m.n_act == 0 and m.lag_tau_s == 0.0 else 10
        if not (isinstance(substeps, int) and 1 <= substeps <= 1000):
            raise PlantError(f'substeps must be an integer in 1..1000, got {substeps}')
        self.dt_s = float(dt_s)
        self.substeps = substeps
        self.t_s = float(t0_s)
        self.step_index = 0
        x = [q0, float(v0_mps), m.tables.at(q0).x_lsp_m, 0.0, 0.0, 0.0]
        if m.lag_tau_s > 0.0:
            x.append(0.0)
        x.extend(m.actuator.initial_state(q0, v0_mps))
        for e in m.force_effects:
            x.extend(e.initial_state())
        self.x = x
        # the kernel's fast path: no effects, no lag, an actuator it holds as data (plant_rhs otherwise)
        self._thesis = isinstance(m.actuator, ThesisActuator)
        self._fast = not m.kernel.general
        self._kernel = m.kernel
        self._h = self.dt_s / self.substeps
        self.last_valve_v = 0.0
        self.last_differential = False
        self.output = self._output((0.0, False))

    @property
    def state_names(self):
        names = ['q', 'v', 'x_lsp_int', 'w_cyl', 'w_fric', 'w_clamp']
        if self.model.lag_tau_s > 0.0:
            names.append('u_lag')
        names.extend(self.model.actuator.state_names)
        for e in self.model.force_effects:
            names.extend(f'{e.name}.{k}' for k in range(e.n_states))
        return tuple(names)

    def step(self, valve_v: float, differential_on: bool = False) -> PlantOutput:
        if not math.isfinite(valve_v):
            raise PlantError(f'valve command must be finite, got {valve_v}')
        for e in self.model.observers:
            e.observe(self.output)
        u_v = valve_v
        for e in self.model.command_effects:
            u_v = e.command(u_v, self.step_index, differential_on)
        u = (u_v, bool(differential_on))
        h = self._h                                      # dt_s / substeps
        x = self.x
        t = self.t_s
        model = self.model
        f_cyl = None
        terms = None
        if self._fast:
            if self._thesis:                             # the thesis actuator: the force of the held input
                f_cyl = model.actuator.force(0.0, 0.0, (), u_v, u[1])[0]
            terms = self._kernel.advance(x, u_v, u[1], 0.0 if f_cyl is None else f_cyl, h, self.substeps)
            x = terms[0]
        else:
            x = self._kernel.step(x, u_v, u[1], 0.0, h, self.substeps)
        if not math.isfinite(sum(x)):                   # NaN or inf anywhere in the state
            raise StateError(f'plant state became non-finite at t = {t:.6f} s')
        self.x = x
        self.step_index += 1
        self.t_s = self.t_s + self.dt_s
        self.last_valve_v = valve_v
        self.last_differential = bool(differential_on)
        self.output = self._output(u, f_cyl, terms)
        return self.output

    def _output(self, u, f_cyl=None, terms=None) -> PlantOutput:
        """The PlantOutput of the state for the held input u (``f_cyl``: the thesis actuator's force for it,
        known on the fast path; ``terms``: `PlantKernel.advance`'s, at this state)."""
        m = self.model
        x = self.x
        q, v = x[0], x[1]
        if self._fast:
            if self._thesis and f_cyl is None:
                f_cyl = m.actuator.force(q, v, (), u[0], u[1])[0]
            if terms is None:
                terms = (x,) + self._kernel.evaluate(x, u[0], u[1], 0.0 if f_cyl is None else f_cyl)
            _, f_cyl, a, f_clamp, mass, j, x_lsp, i, f = terms
            if self._thesis:
                p_a = p_b = _NAN                         # ThesisActuator.pressures: the model has none
            else:
                nb = m.n_base
                p_a, p_b = m.actuator.pressures(q, v, x[nb:nb + m.n_act])
        else:
            _, (mass, j, x_lsp, f_cyl, f_clamp, _, a, i, f, _) = plant_rhs(self.t_s, x, u, m, want_extra=True)
            nb = m.n_base
            p_a, p_b = m.actuator.pressures(q, v, x[nb:nb + m.n_act])
        tb = m.tables
        p_u = (1 - f) * tb.p_u[i] + f * tb.p_u[i + 1]
        p_uu = (1 - f) * tb.p_uu[i] + f * tb.p_uu[i + 1]
        # total force on the APL (eq. 2.7) from the x-momentum balance of the moving bodies; > 0 pushes it back
        dp_dt = -p_u * a + p_uu * v * v
        f_fric_x = m.c_chd * v + m.c_lsp * j * v      # model-frame x components of the eq. 2.8 forces
        f_apl = dp_dt + f_clamp - f_fric_x
        return PlantOutput(self.t_s, q, v, a, x_lsp, x[2], j * v, f_cyl, f_clamp, f_apl, f_apl - f_cyl,
                           p_a, p_b, u[0], 0.5 * mass * v * v, x[3], x[4], x[5], f_clamp > 0.0)
