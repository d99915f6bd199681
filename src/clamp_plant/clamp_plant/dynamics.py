"""Rigid-linkage dynamics of the whole knee-lever reduced to the crosshead coordinate q (Lagrange).

Kinetic energy of every body of Table 3-1 (crosshead, L2, L4, L6 with mass and rotational inertia, LSP
with the mold):

    T = 1/2 M(q) v^2,   M(q) = m_chd + sum_bars [m (xc_q^2 + yc_q^2) + I theta_q^2] + (m_lsp + m_mold) j(q)^2

Lagrange's equation d/dt(dT/dv) - dT/dq = Q gives

    M(q) a + 1/2 M'(q) v^2 = Q                                              (eq. 4.2, corrected)

The thesis's eq. 4.2 writes F = d(m v)/dt = m a + v^2 m', twice the correct velocity term: for a
configuration-dependent mass, dp/dt is not the generalized force (the -dT/dq term removes half of it).
Generalized forces Q on q (signs: docs/DESIGN.md): cylinder -F_cyl, clamp +F_clamp j, viscous friction
(eq. 2.8) -mu_chd m_chd g v - mu_lsp (m_lsp + m_mold) g j^2 v, plus the effects' terms.

The functions of q are tabulated once on a uniform grid (`Tables`) and interpolated linearly in the
1 kHz path; `exact_terms(q)` evaluates them analytically and is used to build and to check the table.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import StateError
from .kinematics import Kinematics

Q_MIN_M = -0.015      # the toggle stretches (j = 0) near q = -0.0186 m: the table ends before that


@dataclass(frozen=True)
class MassTerms:
    mass_kg: float          # M(q)
    dmass_kg_per_m: float   # dM/dq
    j: float                # dx_lsp/dq
    dj_per_m: float         # dj/dq
    x_lsp_m: float
    p_u: float              # sum m_i dXc_i/du (model-frame x momentum coefficient, kg)
    p_uu: float             # sum m_i d2Xc_i/du2 (kg/m)


def exact_terms(kin: Kinematics, bodies, mold_mass_kg: float, q: float) -> MassTerms:
    p = kin.pose(q)
    com = kin.centres_of_mass(q, p)
    m_lsp = bodies.lsp.mass_kg + mold_mass_kg
    parts = (('crosshead', bodies.crosshead.mass_kg, 0.0, 0.0, 0.0),
             ('L2', bodies.l2.mass_kg, bodies.l2.inertia_kgm2, p.theta2_u, p.theta2_uu),
             ('L4', bodies.l4.mass_kg, bodies.l4.inertia_kgm2, p.theta4_u, p.theta4_uu),
             ('L6', bodies.l6.mass_kg, bodies.l6.inertia_kgm2, p.theta6_u, p.theta6_uu),
             ('lsp', m_lsp, 0.0, 0.0, 0.0))
    mass = 0.0
    dmass_du = 0.0
    p_u = 0.0
    p_uu = 0.0
    for name, m, inertia, th_u, th_uu in parts:
        _, _, x_u, y_u, x_uu, y_uu = com[name]
        mass += m * (x_u * x_u + y_u * y_u) + inertia * th_u * th_u
        dmass_du += 2.0 * m * (x_u * x_uu + y_u * y_uu) + 2.0 * inertia * th_u * th_uu
        p_u += m * x_u
        p_uu += m * x_uu
    return MassTerms(mass, -dmass_du, p.x5_u, -p.x5_uu, kin.lsp_position(q, p), p_u, p_uu)


class Tables:
    """Uniform-grid tables of the q-functions for the 1 kHz path (linear interpolation, plain floats)."""

    FIELDS = ('mass_kg', 'dmass_kg_per_m', 'j', 'dj_per_m', 'x_lsp_m', 'p_u', 'p_uu')

    def __init__(self, kin: Kinematics, bodies, mold_mass_kg: float, q_max_m: float, dq_m: float = 2.5e-4):
        self.q0 = Q_MIN_M
        self.dq = dq_m
        self.inv_dq = 1.0 / dq_m
        self.n = int(math.ceil((q_max_m - self.q0) / dq_m)) + 1
        self.q_max = self.q0 + (self.n - 1) * dq_m
        t = exact_terms(kin, bodies, mold_mass_kg, self.q0 + np.arange(self.n) * dq_m)   # vectorised
        for f in self.FIELDS:
            setattr(self, f, np.asarray(getattr(t, f), dtype=float).tolist())   # plain floats for the 1 kHz path

    def locate(self, q: float):
        """Index and fraction for interpolation; raises StateError outside the assembled range."""
        s = (q - self.q0) * self.inv_dq
        if not 0.0 <= s <= self.n - 1:
            raise StateError(f'crosshead position {q:.6g} m left the assembled range '
                             f'[{self.q0:.4g}, {self.q_max:.4g}] m')
        i = int(s)
        if i >= self.n - 1:
            i = self.n - 2
        return i, s - i

    def at(self, q: float) -> MassTerms:
        i, f = self.locate(q)
        return MassTerms(*[(1.0 - f) * getattr(self, c)[i] + f * getattr(self, c)[i + 1] for c in self.FIELDS])
