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

    def die_kiss_position_m(self) -> float:
        """Crosshead position where the LSP meets the mold (x_lsp(q) = contact position)."""
        return self.contact.crosshead_contact_position(self.kin, self.spec.profile.open_position_m)


def plant_rhs(t, x, u, model: PlantModel, want_extra: bool = False):
    """dx/dt of the plant for the held input u = (valve_v, differential_on).

    M(q) a + 1/2 M'(q) v^2 = -F_cyl + F_clamp j - c_chd v - c_lsp j^2 v + sum Q_effects   (eq. 4.2, corrected)
    """
    q = x[0]
    v = x[1]
    tb = model.tables
    s = (q - tb.q0) * tb.inv_dq
    if not 0.0 <= s <= tb.n - 1:
        raise StateError(f'crosshead position {q:.6g} m left the assembled range [{tb.q0:.4g}, {tb.q_max:.4g}] m')
    i = int(s)
    if i >= tb.n - 1:
        i = tb.n - 2
    f = s - i
    g_ = 1.0 - f
    mass = g_ * tb.mass_kg[i] + f * tb.mass_kg[i + 1]
    dmass = g_ * tb.dmass_kg_per_m[i] + f * tb.dmass_kg_per_m[i + 1]
    j = g_ * tb.j[i] + f * tb.j[i + 1]
    x_lsp = g_ * tb.x_lsp_m[i] + f * tb.x_lsp_m[i + 1]
    valve_v, diff = u
    if model.lag_tau_s > 0.0:
        u_eff = x[6]
        du_lag = (valve_v - u_eff) / model.lag_tau_s
    else:
        u_eff = valve_v
    nb = model.n_base
    xa = x[nb:nb + model.n_act]
    f_cyl, dxa = model.actuator.force(q, v, xa, u_eff, diff)
    v_lsp = j * v
    f_clamp = model.contact.force(x_lsp, v_lsp)
    f_fric = model.c_chd * v + model.c_lsp * j * v_lsp
    q_total = -f_cyl + f_clamp * j - f_fric
    d_eff = []
    for e, off in zip(model.force_effects, model.effect_offsets):
        qe, dxe = e.generalized_force(q, v, j, x[off:off + e.n_states])
        q_total += qe
        d_eff.extend(dxe)
    for e in model.mass_effects:
        dj = g_ * tb.dj_per_m[i] + f * tb.dj_per_m[i + 1]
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


class ThesisTerms:
    """The right-hand side of `plant_rhs` for the thesis actuator without effects (the same equations), on
    scalars with the tables and constants bound once: the 1 kHz path of `Plant` (its C types for the compiled
    build are in plant.pxd). ``cells[i]`` holds the table values at both ends of grid cell i, so one index gives
    all of them."""

    def __init__(self, model: PlantModel):
        tb = model.tables
        self.tables = tb
        self.q0_m, self.inv_dq, self.n_max = tb.q0, tb.inv_dq, tb.n - 1
        mk, dmk, jk, xk = tb.mass_kg, tb.dmass_kg_per_m, tb.j, tb.x_lsp_m
        self.cells = list(zip(mk, mk[1:], dmk, dmk[1:], jk, jk[1:], xk, xk[1:]))
        self.contact_force = model.contact.force
        self.contact_position_m = model.contact.contact_position_m
        self.c_chd, self.c_lsp = model.c_chd, model.c_lsp

    def at(self, q, v, f_cyl):
        """``(a, v_lsp, f_fric, f_clamp, mass, j, x_lsp, i, f)`` at (q, v) under the cylinder force ``f_cyl``:
        the acceleration, the terms `Plant._output` needs, and the table cell i with the fraction f in it."""
        s = (q - self.q0_m) * self.inv_dq
        nmax = self.n_max
        if not 0.0 <= s <= nmax:
            tb = self.tables
            raise StateError(f'crosshead position {q:.6g} m left the assembled range '
                             f'[{tb.q0:.4g}, {tb.q_max:.4g}] m')
        i = int(s)
        if i >= nmax:
            i = nmax - 1
        f = s - i
        g = 1.0 - f
        m_i, m_i1, dm_i, dm_i1, j_i, j_i1, x_i, x_i1 = self.cells[i]
        mass = g * m_i + f * m_i1
        j = g * j_i + f * j_i1
        v_lsp = j * v
        x_lsp = g * x_i + f * x_i1
        # no interference before die-kiss: no clamp force (the first case of ClampContact.force)
        fc = self.contact_force(x_lsp, v_lsp) if self.contact_position_m - x_lsp > 0.0 else 0.0
        ffr = self.c_chd * v + self.c_lsp * j * v_lsp
        a = (-f_cyl + fc * j - ffr - 0.5 * (g * dm_i + f * dm_i1) * v * v) / mass
        return a, v_lsp, ffr, fc, mass, j, x_lsp, i, f

    def rk4(self, x, f_cyl, h):
        """One classical RK4 step of length h of the state x (the force ``f_cyl`` is constant over the held
        step). The state derivatives: q' = v, v' = a, x_lsp_int' = v_lsp, w_cyl' = -f_cyl v,
        w_fric' = -f_fric v, w_clamp' = f_clamp v_lsp."""
        q, v = x[0], x[1]
        a1, l1, fr1, fc1, _, _, _, _, _ = self.at(q, v, f_cyl)
        q2, v2 = q + 0.5 * h * v, v + 0.5 * h * a1
        a2, l2, fr2, fc2, _, _, _, _, _ = self.at(q2, v2, f_cyl)
        q3, v3 = q + 0.5 * h * v2, v + 0.5 * h * a2
        a3, l3, fr3, fc3, _, _, _, _, _ = self.at(q3, v3, f_cyl)
        q4, v4 = q + h * v3, v + h * a3
        a4, l4, fr4, fc4, _, _, _, _, _ = self.at(q4, v4, f_cyl)
        h6 = h / 6.0
        return [q + h6 * (v + 2.0 * v2 + 2.0 * v3 + v4), v + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
                x[2] + h6 * (l1 + 2.0 * l2 + 2.0 * l3 + l4),
                x[3] - h6 * f_cyl * (v + 2.0 * v2 + 2.0 * v3 + v4),
                x[4] + h6 * (-fr1 * v + 2.0 * (-fr2 * v2) + 2.0 * (-fr3 * v3) + -fr4 * v4),
                x[5] + h6 * (fc1 * l1 + 2.0 * (fc2 * l2) + 2.0 * (fc3 * l3) + fc4 * l4)]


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
        self._fast = (isinstance(m.actuator, ThesisActuator) and n_free(m) and self.substeps == 1)
        self._terms = ThesisTerms(m) if self._fast else None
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
        n = len(x)
        f_cyl = None
        if self._fast:                                   # the thesis actuator: the force of the held input
            f_cyl = model.actuator.force(0.0, 0.0, (), u_v, u[1])[0]
            x = self._terms.rk4(x, f_cyl, h)
        for _ in range(0 if self._fast else self.substeps):   # classical RK4
            k1 = plant_rhs(t, x, u, model)
            x2 = [x[i] + 0.5 * h * k1[i] for i in range(n)]
            k2 = plant_rhs(t + 0.5 * h, x2, u, model)
            x3 = [x[i] + 0.5 * h * k2[i] for i in range(n)]
            k3 = plant_rhs(t + 0.5 * h, x3, u, model)
            x4 = [x[i] + h * k3[i] for i in range(n)]
            k4 = plant_rhs(t + h, x4, u, model)
            x = [x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(n)]
            t += h
        if not math.isfinite(sum(x)):                   # NaN or inf anywhere in the state
            raise StateError(f'plant state became non-finite at t = {t:.6f} s')
        self.x = x
        self.step_index += 1
        self.t_s = self.t_s + self.dt_s
        self.last_valve_v = valve_v
        self.last_differential = bool(differential_on)
        self.output = self._output(u, f_cyl)
        return self.output

    def _output(self, u, f_cyl=None) -> PlantOutput:
        """The PlantOutput of the state for the held input u (``f_cyl``: the thesis actuator's force for it,
        known on the fast path)."""
        m = self.model
        x = self.x
        q, v = x[0], x[1]
        if self._fast:
            if f_cyl is None:
                f_cyl = m.actuator.force(q, v, (), u[0], u[1])[0]
            a, _, _, f_clamp, mass, j, x_lsp, i, f = self._terms.at(q, v, f_cyl)
            p_a = p_b = _NAN                             # ThesisActuator.pressures: the model has none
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
