"""Knee-lever kinematics (Appendix B, eqs. B.1-B.5), with exact first and second derivatives.

Model frame (eq. B.1): X1 = x_offset - q, origin at the APL pivot (point 4), x towards the VSP, y up.
All geometric functions are written in u = X1; d/dq = -d/du, d2/dq2 = d2/du2 (sign conventions:
docs/DESIGN.md). Derivatives are analytic (chain rule through eqs. B.2-B.5), not finite differences.
Gravity is not modelled: the bottom half mirrors the top half (y -> -y), so the potential energy of a
bar pair does not change with q (section 2.4.1, masses doubled for the top-half model).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import AssemblyError


@dataclass(frozen=True)
class Pose:
    """Configuration at one crosshead position; `_u`/`_uu` are d/dX1 and d2/dX1^2."""

    q_m: float
    x1: float
    x2: float
    y2: float
    x5: float
    # first and second derivatives with respect to u = X1
    x2_u: float
    y2_u: float
    x5_u: float
    x2_uu: float
    y2_uu: float
    x5_uu: float
    theta2: float
    theta4: float
    theta6: float
    theta2_u: float
    theta4_u: float
    theta6_u: float
    theta2_uu: float
    theta4_uu: float
    theta6_uu: float


def _angle(dx, dy, dx_u, dy_u, dx_uu, dy_uu):
    """theta = atan2(dy, dx) and its first two derivatives (scalars or arrays)."""
    n = dx * dx + dy * dy
    num = dx * dy_u - dy * dx_u
    num_u = dx * dy_uu - dy * dx_uu
    n_u = 2.0 * (dx * dx_u + dy * dy_u)
    th_u = num / n
    th_uu = (num_u * n - num * n_u) / (n * n)
    return np.arctan2(dy, dx), th_u, th_uu


class Kinematics:
    """Positions, angles and their q-derivatives of the top-half knee-lever (Appendix B)."""

    def __init__(self, geometry):
        self.g = geometry
        self._x5_closed = None
        self._x5_closed = self.pose(0.0).x5

    def check_assembles(self, q_lo: float, q_hi: float, key_hint: str = 'geometry', n: int = 341) -> None:
        """Raise AssemblyError naming `key_hint` if the linkage cannot assemble anywhere on [q_lo, q_hi]."""
        try:
            self.pose(np.linspace(q_lo, q_hi, n))
        except AssemblyError as exc:
            raise AssemblyError(f'machine spec {key_hint}: {exc}') from None

    def pose(self, q) -> Pose:
        """Configuration at q (a float or an array of positions; array in, arrays out)."""
        g = self.g
        q = np.asarray(q, dtype=float) if not isinstance(q, float) else q
        if not np.all(np.isfinite(q)):
            raise AssemblyError(f'crosshead position is not finite ({q})')
        u = g.x_offset_m - q                                   # eq. B.1
        h = g.y4_m - g.l1_m
        r2 = u * u + h * h
        r = np.sqrt(r2)                                        # eq. B.2, L14
        alpha_u = h / r2                                       # eq. B.3: alpha = atan(X1/(Y4-L1)), h > 0
        alpha = np.arctan2(u, h)
        alpha_uu = -2.0 * u * h / (r2 * r2)
        k = g.l4_m * g.l4_m - g.l2_m * g.l2_m
        c = (k + r2) / (2.0 * g.l4_m * r)                      # eq. B.4, cos(beta)
        bad = ~((c > -1.0) & (c < 1.0))
        if np.any(bad):
            qb = np.ravel(q)[np.argmax(np.ravel(bad))] if np.ndim(q) else q
            cb = np.ravel(c)[np.argmax(np.ravel(bad))] if np.ndim(c) else c
            raise AssemblyError(f'knee-lever cannot assemble at crosshead position {float(qb):.6g} m '
                                f'(cos(beta) = {float(cb):.6g} outside (-1, 1))')
        r_u = u / r
        r_uu = h * h / (r2 * r)
        c_r = -k / (2.0 * g.l4_m * r2) + 1.0 / (2.0 * g.l4_m)
        c_rr = k / (g.l4_m * r2 * r)
        c_u = c_r * r_u
        c_uu = c_rr * r_u * r_u + c_r * r_uu
        s = np.sqrt(1.0 - c * c)
        beta = np.arccos(c)                                    # '+acos' branch (spec geometry.beta_branch)
        beta_u = -c_u / s
        beta_uu = -c_uu / s - c * c_u * c_u / (s * s * s)
        phi = alpha + beta
        phi_u = alpha_u + beta_u
        phi_uu = alpha_uu + beta_uu
        sp, cp = np.sin(phi), np.cos(phi)
        x2 = g.l4_m * sp                                       # eq. B.4
        y2 = g.y4_m - g.l4_m * cp
        x2_u = g.l4_m * cp * phi_u
        y2_u = g.l4_m * sp * phi_u
        x2_uu = g.l4_m * (-sp * phi_u * phi_u + cp * phi_uu)
        y2_uu = g.l4_m * (cp * phi_u * phi_u + sp * phi_uu)
        d = y2 - g.y5_m
        if np.any(np.abs(d) >= g.l6_m):
            raise AssemblyError(f'knee-lever cannot assemble at crosshead position {q} m (|Y2 - Y5| >= L6)')
        w = np.sqrt(g.l6_m * g.l6_m - d * d)                 # L6 cos(arcsin((Y2 - Y5) / L6))
        w_u = -d * y2_u / w
        w_uu = -(y2_u * y2_u + d * y2_uu) / w - d * d * y2_u * y2_u / (w * w * w)
        x5 = x2 + w                                            # eq. B.5
        x5_u = x2_u + w_u
        x5_uu = x2_uu + w_uu
        # bar angles (spec conventions.bar_angles): L2 pin1->knee, L4 knee->APL pivot, L6 knee->LSP pin
        th2 = _angle(x2 - u, y2 - g.l1_m, x2_u - 1.0, y2_u, x2_uu, y2_uu)
        th4 = _angle(-x2, g.y4_m - y2, -x2_u, -y2_u, -x2_uu, -y2_uu)
        th6 = _angle(w, g.y5_m - y2, w_u, -y2_u, w_uu, -y2_uu)
        return Pose(q, u, x2, y2, x5, x2_u, y2_u, x5_u, x2_uu, y2_uu, x5_uu,
                    th2[0], th4[0], th6[0], th2[1], th4[1], th6[1], th2[2], th4[2], th6[2])

    # --- quantities in the physical frame ----------------------------------------------------------
    def lsp_position(self, q: float, pose: Pose | None = None) -> float:
        """x_lsp = X5(q=0) - X5(q) [m]; 0 with the toggle stretched (``pose``: `pose(q)` if already known)."""
        return self._x5_closed - (self.pose(q) if pose is None else pose).x5

    def transformation_ratio(self, q: float) -> float:
        """j = dx_lsp/dq = dX5/dX1 (App. D, eq. D.1); >= 0."""
        return self.pose(q).x5_u

    def transformation_ratio_slope(self, q: float) -> float:
        """dj/dq = -d2X5/dX1^2 (exact)."""
        return -self.pose(q).x5_uu

    def bar_angles_deg(self, q: float) -> tuple:
        p = self.pose(q)
        return tuple(math.degrees(a) for a in (p.theta2, p.theta4, p.theta6))

    def centres_of_mass(self, q: float, pose: Pose | None = None) -> dict:
        """Model-frame centres of mass (bar midpoints) and their u-derivatives: name -> (x, y, x_u, y_u, x_uu, y_uu)
        (``pose``: `pose(q)` if already known)."""
        p = self.pose(q) if pose is None else pose
        g = self.g
        return {
            'crosshead': (p.x1, g.l1_m, 1.0, 0.0, 0.0, 0.0),
            'L2': ((p.x1 + p.x2) / 2, (g.l1_m + p.y2) / 2, (1.0 + p.x2_u) / 2, p.y2_u / 2, p.x2_uu / 2, p.y2_uu / 2),
            'L4': (p.x2 / 2, (g.y4_m + p.y2) / 2, p.x2_u / 2, p.y2_u / 2, p.x2_uu / 2, p.y2_uu / 2),
            'L6': ((p.x2 + p.x5) / 2, (p.y2 + g.y5_m) / 2, (p.x2_u + p.x5_u) / 2, p.y2_u / 2,
                   (p.x2_uu + p.x5_uu) / 2, p.y2_uu / 2),
            'lsp': (p.x5, g.y5_m, p.x5_u, 0.0, p.x5_uu, 0.0),
        }

    def table(self, q_values) -> list:
        """Rows {x_chd_m, x_lsp_m, j, dj_dx} for `clamp kinematics`."""
        rows = []
        for q in q_values:
            p = self.pose(float(q))
            rows.append({'x_chd_m': float(q), 'x_lsp_m': self._x5_closed - p.x5, 'j': p.x5_u, 'dj_dx': -p.x5_uu})
        return rows


def kinematics_table(at=None, spec_path=None, step_m: float = 0.01) -> list:
    """`clamp kinematics`: rows {x_chd_m, x_lsp_m, j, dj_dx} at `at` (default 0..1.62 m every 10 mm)."""
    from .spec import MachineSpec
    spec = MachineSpec.load(spec_path)
    kin = Kinematics(spec.geometry)
    if at is None:
        n = int(round(spec.profile.open_position_m / step_m))
        at = [round(i * step_m, 10) for i in range(n + 1)]
    return kin.table([float(q) for q in at])
