"""Inverse models: the reduced model for feed-forward (section 4.2) and the detailed inverse dynamics.

Reduced model (eqs. 4.1-4.3), two masses coupled by the transformation ratio n(x) = j(q):

    m_act(x) = m1 + n(x)^2 m2                                                  (eq. 4.1)
    F = m_act a + 1/2 m_act'(x) v^2 + F_chd,visc + n F_lsp,visc
      = a (m1 + n^2 m2) + v^2 m2 n n' + mu_chd m1 g v + n^2 mu_lsp m2 g v       (eq. 4.3, corrected)

The thesis prints the velocity term as v^2 m2 2 n n' (from F = dp/dt in eq. 4.2); Lagrange's equation
gives half of it (see dynamics.py). m1 = crosshead, m2 = LSP + mold; the bars are neglected (that is the
reduction). n(x) and n'(x) are lookup tables built once from the kinematics (section 4.6).

`force(q, v, a)` is the generalized force on q (+q = opening) the motion needs; the cylinder force
(> 0 closing) that produces it is `cylinder_force(q, v, a) = -force(q, v, a)` (docs/DESIGN.md signs).

`InverseModel` is the same inverse dynamics for the detailed model (every body of Table 3-1, M(q) and
M'(q) exact, clamp contact, the plant's effects), used to compare the force with measurements.
"""
from __future__ import annotations

import numpy as np

from .contact import ClampContact
from .dynamics import Q_MIN_M, Tables
from .kinematics import Kinematics
from .lookup import UniformTable


class ReducedModel:
    def __init__(self, spec, mold_mass_kg: float = 0.0, grid_step_m: float = 1e-3,
                 m1_kg: float | None = None, m2_kg: float | None = None,
                 mu_chd_s_per_m: float | None = None, mu_lsp_s_per_m: float | None = None):
        kin = Kinematics(spec.geometry)
        self.q_grid = np.arange(Q_MIN_M, spec.cylinder.stroke_m + 0.5 * grid_step_m, grid_step_m)
        pose = kin.pose(self.q_grid)
        self.n_table = pose.x5_u                      # j = dX5/dX1
        self.dn_table = -pose.x5_uu                   # dj/dq
        self._n_lookup = UniformTable.on_grid(self.q_grid, self.n_table)
        g = spec.friction.g_mps2
        self.m1 = spec.bodies.crosshead.mass_kg if m1_kg is None else float(m1_kg)
        self.m2 = spec.bodies.lsp.mass_kg + mold_mass_kg if m2_kg is None else float(m2_kg)
        mu_c = spec.friction.mu_crosshead_s_per_m if mu_chd_s_per_m is None else mu_chd_s_per_m
        mu_l = spec.friction.mu_lsp_s_per_m if mu_lsp_s_per_m is None else mu_lsp_s_per_m
        self.c1 = mu_c * self.m1 * g          # eq. 2.8
        self.c2 = mu_l * self.m2 * g
        self.gain_n_per_v = spec.cylinder.gain_n_per_v
        self.gain_differential_n_per_v = spec.cylinder.gain_differential_n_per_v

    def n(self, q):
        return np.interp(q, self.q_grid, self.n_table)

    def dn(self, q):
        return np.interp(q, self.q_grid, self.dn_table)

    def mass(self, q):
        """m_act(x) of eq. 4.1 (scalar q: the table lookup of the 1 kHz path)."""
        n = self._n_lookup(q) if isinstance(q, float) else self.n(q)
        return self.m1 + n * n * self.m2

    def force(self, q, v, a):
        """Generalized force on q [N] needed for the motion (v, a) at q (eq. 4.3, corrected)."""
        n = self.n(q)
        dn = self.dn(q)
        return a * (self.m1 + n * n * self.m2) + v * v * self.m2 * n * dn + self.c1 * v + n * n * self.c2 * v

    def cylinder_force(self, q, v, a):
        """Cylinder force [N] (> 0 pushes towards closing) that produces `force(q, v, a)`."""
        return -self.force(q, v, a)

    def cylinder_gain(self, differential_on: bool) -> float:
        """N/V of the thesis actuator (Table 2-2) for eq. 4.4."""
        return self.gain_differential_n_per_v if differential_on else self.gain_n_per_v


class InverseModel:
    """Detailed inverse dynamics: the cylinder force the full plant model needs for a measured motion."""

    def __init__(self, spec, mold_mass_kg: float = 0.0, clamp_percent: float = 100.0, effects=(),
                 table_step_m: float = 2.5e-4):
        self.spec = spec
        self.kin = Kinematics(spec.geometry)
        self.tables = Tables(self.kin, spec.bodies, mold_mass_kg, spec.cylinder.stroke_m, table_step_m)
        self.contact = ClampContact(spec.compliance, spec.clamping,
                                    self.kin.lsp_position(spec.clamping.lock_position_m), clamp_percent)
        g = spec.friction.g_mps2
        self.c_chd = spec.friction.mu_crosshead_s_per_m * spec.bodies.crosshead.mass_kg * g
        self.c_lsp = spec.friction.mu_lsp_s_per_m * (spec.bodies.lsp.mass_kg + mold_mass_kg) * g
        self.effects = tuple(effects)
        for e in self.effects:               # position effects read the tables (as PlantModel binds them)
            if hasattr(e, 'bind'):
                e.bind(self.contact.contact_position_m, self.tables)
        self._grid = np.arange(self.tables.n) * self.tables.dq + self.tables.q0

    def terms(self, q):
        """Dict of table values interpolated at the array q."""
        q = np.asarray(q, dtype=float)
        return {f: np.interp(q, self._grid, np.asarray(getattr(self.tables, f))) for f in Tables.FIELDS}

    def components(self, q, v, a):
        """The terms of the generalized force balance for the motion, as arrays [N]."""
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        a = np.asarray(a, dtype=float)
        t = self.terms(q)
        j = t['j']
        mass = t['mass_kg'].copy()
        dmass = t['dmass_kg_per_m'].copy()
        q_eff = np.zeros_like(q)
        for e in self.effects:
            if e.has_mass:
                for k in range(q.size):
                    dm, ddm = e.mass(q.flat[k], j.flat[k], t['dj_per_m'].flat[k])
                    mass.flat[k] += dm
                    dmass.flat[k] += ddm
            if e.has_force and e.n_states == 0:
                for k in range(q.size):
                    q_eff.flat[k] += e.generalized_force(q.flat[k], v.flat[k], j.flat[k], ())[0]
        clamp = np.array([self.contact.force(x, jv) for x, jv in zip(np.ravel(t['x_lsp_m']), np.ravel(j * v))])
        clamp = clamp.reshape(q.shape)
        return {'inertia_n': mass * a, 'velocity_n': 0.5 * dmass * v * v,
                'friction_n': self.c_chd * v + self.c_lsp * j * j * v, 'clamp_n': clamp * j,
                'effects_n': q_eff, 'clamp_force_n': clamp, 'j': j}

    def cylinder_force(self, q, v, a):
        """F_cyl [N] (> 0 closing) with  -F_cyl = M a + 1/2 M' v^2 + friction - F_clamp j - Q_effects."""
        c = self.components(q, v, a)
        return -(c['inertia_n'] + c['velocity_n'] + c['friction_n'] - c['clamp_n'] - c['effects_n'])
