"""Die-kiss contact and clamping through the frame compliance (sections 2.4.3, 2.4.4, Table 3-1).

When the LSP meets the mold (x_lsp below the contact position x_c set by the mold height adjustment),
the interference delta = x_c - x_lsp(q) is taken up by springs in series: the tie bars ('holmrek',
eq. 2.1), the four toggle-bar springs of L4 and L6 (eq. 2.2) and the die-kiss contact law of eq. 2.4,
F = K_dk * d^0.5. For a series chain the force F satisfies

    delta = F / K_lin + (F / K_dk)^2        (K_lin: tie bars in series with the toggle bars)

whose positive root is F = 2 delta / (b + sqrt(b^2 + 4 a delta)), a = 1/K_dk^2, b = 1/K_lin.
Damping is of the Hunt-Crossley form F = F_el(delta) (1 + beta d(delta)/dt): it vanishes with the
interference, so the force is continuous at the die-kiss instant (a Kelvin-Voigt damper on the tangent
stiffness would jump by c v at contact and make the equations discontinuous). beta = 3 (1 - e) / (2 v_i)
with restitution e = 0.5 at v_i = 0.1 m/s gives beta = 7.5 s/m. The contact pushes only (F >= 0).

Which compliances are in the chain (errata, README): Table 3-1's die-kiss stiffness K = 200 M in eq. 2.4
has inconsistent units (N/m printed, N/m^0.5 needed). Taken literally it adds (F/K)^2 = 3.6 mm at 12000
kN, and then the static cylinder force F_clamp(q) j(q) needed to push the toggle to the lock position
peaks at 421 kN, above the 313 kN the thesis cylinder can give (Table 2-2) -- contradicting the
thesis's own clamping simulations (Figs 2-23, 2-26). So the default chain is the frame of section 2.4.3
(tie bars 1.5 mm + toggle bars 2 mm at 12000 kN, peak need 205 kN); `die_kiss_compliance=True` adds
eq. 2.4 literally (a candidate for the validation's stiffness_error).

Mold height adjustment: x_c is placed so that the static clamp force at the lock position
(spec clamping.lock_position, 1 mm) equals clamp_percent x 12000 kN.
"""
from __future__ import annotations

import math

from .errors import PlantError


class ClampContact:
    def __init__(self, compliance, clamping, x_lsp_at_lock_m: float, clamp_percent: float,
                 die_kiss_compliance: bool = False, stiffness_scale: float = 1.0):
        if not 0.0 < clamp_percent <= 100.0:
            raise PlantError(f'clamp_percent must be in (0, 100], got {clamp_percent}')
        if not 0.1 <= stiffness_scale <= 10.0:
            raise PlantError(f'stiffness_scale must be in [0.1, 10], got {stiffness_scale}')
        self.a = 1.0 / compliance.die_kiss_stiffness ** 2 if die_kiss_compliance else 0.0
        self.b = 1.0 / (compliance.linear_stiffness_n_per_m * stiffness_scale)
        self.beta_s_per_m = 7.5
        self.clamp_force_setpoint_n = clamp_percent / 100.0 * clamping.max_clamp_force_n
        self.contact_position_m = x_lsp_at_lock_m + self.interference(self.clamp_force_setpoint_n)

    def interference(self, force_n: float) -> float:
        """delta(F) of the series chain [m]."""
        return self.b * force_n + self.a * force_n * force_n

    def elastic_force(self, delta_m: float) -> float:
        if delta_m <= 0.0:
            return 0.0
        return 2.0 * delta_m / (self.b + math.sqrt(self.b * self.b + 4.0 * self.a * delta_m))

    def crosshead_contact_position(self, kin, q_hi: float) -> float:
        """Crosshead position q where x_lsp(q) equals the contact position (bisection)."""
        lo, hi = 0.0, q_hi
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if kin.lsp_position(mid) < self.contact_position_m:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def force(self, x_lsp_m: float, v_lsp_mps: float) -> float:
        """Clamp force [N] >= 0 on the LSP (pushes it open), for the kinematic LSP position and velocity."""
        delta = self.contact_position_m - x_lsp_m
        if delta <= 0.0:
            return 0.0
        f_el = 2.0 * delta / (self.b + math.sqrt(self.b * self.b + 4.0 * self.a * delta))
        f = f_el * (1.0 - self.beta_s_per_m * v_lsp_mps)      # d(delta)/dt = -v_lsp
        return f if f > 0.0 else 0.0

    def force_array(self, x_lsp_m, v_lsp_mps):
        """`force` over numpy arrays (the same law, term by term; clamp_analysis evaluates recordings with it)."""
        import numpy as np
        delta = self.contact_position_m - np.asarray(x_lsp_m, dtype=float)
        d = np.maximum(delta, 0.0)
        f_el = 2.0 * d / (self.b + np.sqrt(self.b * self.b + 4.0 * self.a * d))
        f = f_el * (1.0 - self.beta_s_per_m * np.asarray(v_lsp_mps, dtype=float))
        return np.where((delta > 0.0) & (f > 0.0), f, 0.0)
