# cython: boundscheck=False, wraparound=False
"""The plant kernel: the one right-hand side on flat data and the one integrator, for both actuators.

`PlantKernel` holds what the 1 kHz path needs as data (the q-tables as grid cells, the friction constants, the
contact, the thesis actuator's held force or the hydraulic actuator's flattened parameters) and steps the state
with an explicit Runge-Kutta method given as a Butcher tableau (`RK4_TABLEAU`, cf. scipy.integrate._ivp.rk).
`PlantKernel.mechanics` is eq. 4.2 without effects (the only copy: `clamp_plant.plant.plant_rhs` adds the effects
to it); `hydraulic_rhs` is the hydraulic actuator's right-hand side (the model of clamp_plant.hydraulics, whose
`HydraulicActuator.force` calls it). With effects, a lag or another actuator, the kernel's derivative is the
Python `plant_rhs` (``general_rhs``) and the same integrator steps it. kernel.pxd gives the compiled build its C
types; the .py is the reference and both give the same samples. The compiled build indexes its buffers without
bounds checks (the directive line above): every public method checks the sizes it is given once, up front.

The choice of the method for the hydraulic actuator (classical RK4, 10 substeps per 1 ms) and its error against
solve_ivp at rtol 1e-9 are in docs/plant_kernel.md (benchmarks/plant_step.py).
"""
from __future__ import annotations

import math
from array import array

from .errors import PlantError, StateError

# Explicit Runge-Kutta methods as data (the Butcher tableau, cf. scipy.integrate._ivp.rk): stage rows a[s][j],
# weights b[s] over a common denominator (b_den), so that the classical RK4 keeps the arithmetic of
# x + h/6 (k1 + 2 k2 + 2 k3 + k4) and x + h/2 k1 exactly (zero entries of a are skipped).
RK4_TABLEAU = (((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)), (1.0, 2.0, 2.0, 1.0), 6.0)


class PlantKernel:
    """The plant's one right-hand side on flat data, and the one integrator (the 1 kHz path of
    `clamp_plant.plant.Plant`, the actuator channel of clamp_analysis.hydraulic_channel).

    Data, no second set of equations: the q-tables as grid cells (``cells[8 i:8 i + 8]``: the table values at
    both ends of cell i: M, M', j, x_lsp), the friction constants, the contact (its position read at every step and every
    `mechanics` call: a contact effect applied after the plant is built moves the gate here too), the actuator
    (``kind`` 'thesis': the held force passed to `step`; 'hydraulic': the flattened parameters of `hydraulic_rhs`;
    'general': ``general_rhs(t, x, u, model)``, i.e. plant_rhs with the effects). ``driven=True``: the mechanical
    states are inputs (their derivatives are zero) and only the actuator is integrated (the measured motion
    drives the chambers)."""

    def __init__(self, model, kind: str, general_rhs=None, tableau=RK4_TABLEAU, driven: bool = False):
        if kind not in ('thesis', 'hydraulic', 'general') or (kind == 'general' and general_rhs is None):
            raise PlantError(f"kernel kind must be 'thesis', 'hydraulic' or 'general' (with general_rhs), got {kind!r}")
        tb = model.tables
        self.tables = tb
        self.q0_m, self.inv_dq, self.n_max = tb.q0, tb.inv_dq, tb.n - 1
        mk, dmk, jk, xk = tb.mass_kg, tb.dmass_kg_per_m, tb.j, tb.x_lsp_m
        self.cells = array('d', [v for c in zip(mk, mk[1:], dmk, dmk[1:], jk, jk[1:], xk, xk[1:]) for v in c])
        self.contact = model.contact
        self.gate_m = model.contact.contact_position_m
        self.c_chd, self.c_lsp = model.c_chd, model.c_lsp
        self.model = model
        self.general_rhs = general_rhs
        self.hydraulic = kind == 'hydraulic'
        self.general = kind == 'general'
        self.hp = model.actuator.flat if self.hydraulic else array('d', (0.0,))
        self.driven = bool(driven)
        self.n_base = model.n_base
        self.n = model.n_states
        rows, b, b_den = tableau
        ns = len(b)
        if len(rows) != ns or any(len(r) != s for s, r in enumerate(rows)) or not b_den > 0.0:
            raise PlantError(f'an explicit Runge-Kutta tableau needs row s of length s and b of the same number '
                             f'of stages, and b_den > 0; got {tableau!r}')
        self.n_stages = ns
        self.a = array('d', [r[j] if j < len(r) else 0.0 for r in rows for j in range(ns)])
        self.b = array('d', b)
        self.b_den = float(b_den)
        self.xb = array('d', [0.0] * self.n)
        self.y = array('d', [0.0] * self.n)
        self.k = array('d', [0.0] * (ns * self.n))
        self.extra = array('d', [0.0] * 9)
        self.f_cyl = self.a_mps2 = self.f_clamp = self.mass = self.j = self.x_lsp = self.f = 0.0
        self.i = 0

    def locate(self, q):
        """The table cell i of q; StateError outside the assembled range."""
        s = (q - self.q0_m) * self.inv_dq
        nmax = self.n_max
        if not 0.0 <= s <= nmax:
            tb = self.tables
            raise StateError(f'crosshead position {q:.6g} m left the assembled range '
                             f'[{tb.q0:.4g}, {tb.q_max:.4g}] m')
        i = int(s)
        if i >= nmax:
            i = nmax - 1
        return i

    def mechanics(self, q, v, f_cyl):
        """eq. 4.2 without effects at (q, v) under the cylinder force: ``(Q, M, M', j, v_lsp, x_lsp, F_fric,
        F_clamp, i, f)`` with Q = -F_cyl + F_clamp j - F_fric the generalized force (a = (Q - M' v^2 / 2) / M),
        the table cell i and the fraction f in it. The contact position is read now."""
        self.gate_m = self.contact.contact_position_m
        return self.terms(q, v, f_cyl)

    def terms(self, q, v, f_cyl):
        """`mechanics` with the contact position read at the start of the step (``gate_m``)."""
        s = (q - self.q0_m) * self.inv_dq
        i = self.locate(q)
        f = s - i
        g = 1.0 - f
        cv = self.cells
        c = 8 * i
        m_i, m_i1, dm_i, dm_i1, j_i, j_i1, x_i, x_i1 = (cv[c], cv[c + 1], cv[c + 2], cv[c + 3], cv[c + 4], cv[c + 5],
                                                        cv[c + 6], cv[c + 7])
        mass = g * m_i + f * m_i1
        dmass = g * dm_i + f * dm_i1
        j = g * j_i + f * j_i1
        v_lsp = j * v
        x_lsp = g * x_i + f * x_i1
        # no interference before die-kiss: no clamp force (the first case of ClampContact.force)
        fc = self.contact.force(x_lsp, v_lsp) if self.gate_m - x_lsp > 0.0 else 0.0
        ffr = self.c_chd * v + self.c_lsp * j * v_lsp
        return -f_cyl + fc * j - ffr, mass, dmass, j, v_lsp, x_lsp, ffr, fc, i, f

    def derivative(self, y, u, diff, f_thesis, k, ko):
        """dx/dt of the state y into k[ko:ko + n] (the layout of `plant_rhs` without effects and lag); keeps
        the terms `Plant._output` needs (f_cyl, a_mps2, f_clamp, mass, j, x_lsp, i, f)."""
        if len(y) < self.n or ko < 0 or len(k) < ko + self.n:      # the compiled build indexes unchecked
            raise PlantError(f'derivative: state of {len(y)} and slopes of {len(k)} values from {ko}, '
                             f'for {self.n} states')
        if self.general:
            dx = self.general_rhs(0.0, [y[m] for m in range(self.n)], (u, diff), self.model)
            if len(dx) != self.n:
                raise PlantError(f'general_rhs gave {len(dx)} derivatives for {self.n} states')
            for m in range(self.n):
                k[ko + m] = dx[m]
            return 0
        q = y[0]
        v = y[1]
        nb = self.n_base
        if self.hydraulic:
            if not self.driven:
                self.locate(q)                        # the range check before the actuator sees q
            f_cyl = hydraulic_rhs(self.hp, q, v, y, nb, u, diff, k, ko + nb, self.extra)
        else:
            f_cyl = f_thesis
        self.f_cyl = f_cyl
        if self.driven:
            for m in range(nb):
                k[ko + m] = 0.0
            return 0
        q_total, mass, dmass, j, v_lsp, x_lsp, ffr, fc, i, f = self.terms(q, v, f_cyl)
        a = (q_total - 0.5 * dmass * v * v) / mass
        k[ko] = v
        k[ko + 1] = a
        k[ko + 2] = v_lsp
        k[ko + 3] = -f_cyl * v
        k[ko + 4] = -ffr * v
        k[ko + 5] = fc * v_lsp
        self.a_mps2, self.f_clamp, self.mass, self.j, self.x_lsp, self.i, self.f = a, fc, mass, j, x_lsp, i, f
        return 0

    def evaluate(self, x, u, diff, f_thesis):
        """`derivative` at the state list x: ``(f_cyl, a, f_clamp, mass, j, x_lsp, i, f)`` (`Plant._output`)."""
        if len(x) != self.n:
            raise PlantError(f'the plant state has {self.n} values, got {len(x)}')
        self.gate_m = self.contact.contact_position_m
        xb = self.xb
        for m in range(self.n):
            xb[m] = x[m]
        self.derivative(xb, u, diff, f_thesis, self.k, 0)
        return self.f_cyl, self.a_mps2, self.f_clamp, self.mass, self.j, self.x_lsp, self.i, self.f

    def advance(self, x, u, diff, f_thesis, h, substeps):
        """`step`, then `evaluate` at the new state in one call: ``(x_new, f_cyl, a, f_clamp, mass, j, x_lsp, i,
        f)`` (the 1 kHz path of `Plant.step`)."""
        xn = self.step(x, u, diff, f_thesis, h, substeps)
        self.derivative(self.xb, u, diff, f_thesis, self.k, 0)
        return xn, self.f_cyl, self.a_mps2, self.f_clamp, self.mass, self.j, self.x_lsp, self.i, self.f

    def step(self, x, u, diff, f_thesis, h, substeps):
        """``substeps`` explicit Runge-Kutta steps of length h (the tableau) from the state list x under the
        held input (u, diff) (``f_thesis``: the thesis actuator's force for it); returns the new state list."""
        n = self.n
        xb = self.xb
        if len(x) != n:
            raise PlantError(f'the plant state has {n} values, got {len(x)}')
        self.gate_m = self.contact.contact_position_m          # fixed over the step (effects move it between)
        for m in range(n):
            xb[m] = x[m]
        self.integrate(u, diff, f_thesis, h, substeps)
        return [xb[m] for m in range(n)]

    def integrate(self, u, diff, f_thesis, h, substeps):
        """``substeps`` explicit Runge-Kutta steps of length h (the tableau) of the state held in ``xb``, in place
        (the one integrator: `step` and `drive` call it)."""
        n = self.n
        ns = self.n_stages
        xb = self.xb
        y = self.y
        kb = self.k
        ta = self.a
        tb = self.b
        hb = h / self.b_den
        for _ in range(substeps):
            self.derivative(xb, u, diff, f_thesis, kb, 0)
            for s in range(1, ns):                       # stage s: x + sum_r (a_sr h) k_r, zero a_sr skipped
                for m in range(n):
                    y[m] = xb[m]
                for r in range(s):
                    c = ta[s * ns + r]
                    if c != 0.0:
                        ch = c * h
                        for m in range(n):
                            y[m] = y[m] + ch * kb[r * n + m]
                self.derivative(y, u, diff, f_thesis, kb, s * n)
            for m in range(n):                           # x + h / b_den (b_0 k_0 + b_1 k_1 + ...)
                acc = tb[0] * kb[m]
                for s in range(1, ns):
                    acc = acc + tb[s] * kb[s * n + m]
                xb[m] = xb[m] + hb * acc
        return 0

    def drive(self, x, q, v, u, diff, h, substeps, out):
        """A driven kernel's replay in one call (the actuator channel of clamp_analysis): per sample k the
        mechanical states q[k], v[k] (inputs), then `integrate` under the held (u[k], diff[k] != 0); the state
        after sample k into ``out[k n:(k + 1) n]`` (n states). Returns the number of samples."""
        n = self.n
        ns = len(q)
        if not self.driven:
            raise PlantError('drive: the kernel is not driven (its mechanical states are not inputs)')
        if len(x) != n or len(v) != ns or len(u) != ns or len(diff) != ns or len(out) < ns * n:
            raise PlantError(f'drive: state of {len(x)} values ({n}), {ns} positions, {len(v)} velocities, '
                             f'{len(u)} commands, {len(diff)} circuit flags, output of {len(out)} ({ns * n})')
        xb = self.xb
        self.gate_m = self.contact.contact_position_m
        for m in range(n):
            xb[m] = x[m]
        for kk in range(ns):
            xb[0] = q[kk]
            xb[1] = v[kk]
            self.integrate(u[kk], diff[kk] != 0.0, 0.0, h, substeps)
            for m in range(n):
                out[kk * n + m] = xb[m]
        return ns


# The flattened parameters of `hydraulic_rhs` (HydraulicActuator.flat), in this order (the plant kernel is data:
# PlantKernel passes this vector, no object, to the right-hand side).
FLAT_PARAMETERS = ('full_opening_v', 'inv_tau', 'dp_lam2', 'tank_pressure_pa', 'k_pa', 'k_at', 'k_pb', 'k_bt',
                   'check_valve_cracking_pa', 'supply_pressure_pa', 'inv_band', 'pump_max_flow_m3s',
                   'relief_pressure_pa', 'relief_gain', 'dead_volume_a_m3', 'area_a_m2', 'stroke_m',
                   'dead_volume_b_m3', 'area_b_m2', 'beta', 'pump_line_volume_m3', 'floor', 'inv_tau_changeover',
                   'leakage_conductance_m3_per_s_pa')


def hydraulic_rhs(par, q, v, xs, k, valve_v, differential_on, dxs, kd, extra):
    """The one right-hand side of this model (see the module docstring): the state (spool, p_A, p_B, p_P, w_pump,
    changeover) at ``xs[k:k+6]``, the crosshead at (q, v) -> d/dt of (spool, p_A, p_B, p_P, w_pump, changeover)
    into ``dxs[kd:kd+6]``, ``extra[0:9]`` = (p_A, p_B, p_P acting, Q_PA, Q_AT, Q_PB, Q_BT, Q_pump, Q_relief);
    returns F_cyl (eq. 2.5). ``par``: the flattened parameters, `FLAT_PARAMETERS` order (`HydraulicActuator.flat`).
    The differential changeover: with ``inv_tau_changeover`` 0 (time constant 0) the B->T edge follows
    ``differential_on`` at once and the changeover state is not used (its slope 0); else the state s is a
    first-order lag ds/dt = (target - s) / tau (target 1 with the differential on) and the edge's flow goes a
    fraction s into the pump line (via the check valve), 1 - s to the tank.
    Cross-port leakage (``leakage_conductance_m3_per_s_pa`` G, 0: none): laminar flow past the piston seal,
    Q_leak = G (p_A - p_B) from A to B, out of the A balance and into the B balance."""
    if len(par) != 24 or k < 0 or len(xs) < k + 6 or kd < 0 or len(dxs) < kd + 6 or len(extra) < 9:
        raise PlantError(f'hydraulic_rhs: {len(par)} parameters (24), state of {len(xs)} from {k} (6), slopes of '
                         f'{len(dxs)} from {kd} (6), {len(extra)} extra values (9)')
    fl = par[21]
    x = xs[k]
    p_a = xs[k + 1]
    p_b = xs[k + 2]
    p_p = xs[k + 3]
    if p_a < fl:
        p_a = fl
    if p_b < fl:
        p_b = fl
    if p_p < fl:
        p_p = fl
    u = valve_v / par[0]
    if u > 1.0:
        u = 1.0
    elif u < -1.0:
        u = -1.0
    dx = (u - x) * par[1]                               # spool lag
    lam2 = par[2]
    pt = par[3]
    q_pa = 0.0
    q_at = 0.0
    q_pb = 0.0
    q_bt = 0.0
    q_diff = 0.0
    inv_tc = par[22]                                # differential changeover (1 / tau, 0: at once)
    target = 1.0 if differential_on else 0.0
    if inv_tc > 0.0:
        sw = xs[k + 5]
        dsw = (target - sw) * inv_tc
        if sw > 1.0:
            sw = 1.0
        elif sw < 0.0:
            sw = 0.0
    else:
        sw = target
        dsw = 0.0
    if x > 0.0:                                     # P->A, B->T (Table 2-1, closing force)
        dp = p_p - p_a
        q_pa = par[4] * x * dp / math.sqrt(math.sqrt(dp * dp + lam2))
        if sw >= 1.0:                               # B->T edge into the pump line via the check valve
            dp = p_b - p_p - par[8]
            if dp > 0.0:
                q_bt = par[7] * x * dp / math.sqrt(math.sqrt(dp * dp + lam2))
                q_diff = q_bt
        elif sw <= 0.0:
            dp = p_b - pt
            q_bt = par[7] * x * dp / math.sqrt(math.sqrt(dp * dp + lam2))
        else:                                       # changing over: fraction sw to the pump line, 1 - sw to tank
            dp = p_b - p_p - par[8]
            if dp > 0.0:
                q_diff = sw * par[7] * x * dp / math.sqrt(math.sqrt(dp * dp + lam2))
            dp = p_b - pt
            q_bt = q_diff + (1.0 - sw) * par[7] * x * dp / math.sqrt(math.sqrt(dp * dp + lam2))
    elif x < 0.0:                                   # P->B, A->T
        dp = p_p - p_b
        q_pb = -par[6] * x * dp / math.sqrt(math.sqrt(dp * dp + lam2))
        dp = p_a - pt
        q_at = -par[5] * x * dp / math.sqrt(math.sqrt(dp * dp + lam2))
    s = (par[9] - p_p) * par[10]                    # pressure compensator
    q_pump = par[11] * (0.0 if s <= 0.0 else (1.0 if s >= 1.0 else s))
    p_rel = par[12]                                 # port relief valves to the tank
    g = par[13]
    r_a = g * (p_a - p_rel) if p_a > p_rel else 0.0
    r_b = g * (p_b - p_rel) if p_b > p_rel else 0.0
    r_p = g * (p_p - p_rel) if p_p > p_rel else 0.0
    area_a = par[15]
    area_b = par[18]
    v_a = par[14] + area_a * (par[16] - q)          # dV_A/dt = -A_A v
    v_b = par[17] + area_b * q                      # dV_B/dt = +A_B v
    beta = par[19]
    dxs[kd] = dx
    g_leak = par[23]
    if g_leak > 0.0:                                # cross-port leakage A -> B (laminar, Q = G (p_A - p_B))
        q_leak = g_leak * (p_a - p_b)
        dxs[kd + 1] = beta / v_a * (q_pa - q_at - r_a - q_leak + area_a * v)
        dxs[kd + 2] = beta / v_b * (q_pb - q_bt - r_b + q_leak - area_b * v)
    else:
        dxs[kd + 1] = beta / v_a * (q_pa - q_at - r_a + area_a * v)
        dxs[kd + 2] = beta / v_b * (q_pb - q_bt - r_b - area_b * v)
    dxs[kd + 3] = beta / par[20] * (q_pump - q_pa - q_pb + q_diff - r_p)
    dxs[kd + 4] = p_p * q_pump
    dxs[kd + 5] = dsw
    extra[0] = p_a
    extra[1] = p_b
    extra[2] = p_p
    extra[3] = q_pa
    extra[4] = q_at
    extra[5] = q_pb
    extra[6] = q_bt
    extra[7] = q_pump
    extra[8] = r_a + r_b + r_p
    return p_a * area_a - p_b * area_b             # eq. 2.5
