"""The rigid-linkage simplification measured (issue 19, must-show 5): the Table 3-1 springs and dampers the
plant leaves out, and what they would change in the clamp force and the APL force.

The plant (clamp_plant.contact) takes the clamp chain as springs in series -- tie bars ('holmrek', eq. 2.1)
and the four toggle-bar x springs of L4 + L6 (eq. 2.2) -- with a Hunt-Crossley contact damping, and every
bar rigid otherwise. Table 3-1 has more: a damper on each of those springs (tie bars R = 60 MNs/m, bars x
1 MNs/m), y springs of the bars (3.5 / 8 / 8 GN/m) and of the APL bearings (500 MN/m, eq. 2.3), and the
die-kiss damping (1 kNs/m). Two of them act on the clamp force at first order:

* **Dampers of the chain** (Kelvin-Voigt, one per spring, in series): :func:`kelvin_voigt_chain_force` drives
  the chain with the interference delta(t) of a recorded run and returns the force it would carry; the
  difference to the springs alone is the dampers' effect while the force builds up (none at rest: a damper
  carries no static force). Time constants R/K: tie bars 7.5 ms, toggle bars 0.04 ms.
* **APL bearing in y** (eq. 2.3): the y component of the L4 force, F sin(theta4), moves the APL pivot by
  dy = F sin(theta4) / K_apl_y; with the toggle almost stretched this shortens the chain in x by
  dX5(dy) (the knee-lever geometry, :func:`apl_bearing_shortening_m`). At the same mold height and lock
  position the chain then carries less force: :func:`clamp_force_with_apl_bearing_n`.

The bars' y springs carry only the bars' own transverse loads (a two-force bar carries none at rest; gravity
and inertia give ~10 kN, i.e. ~1 um on 8 GN/m) and the die-kiss damper 1 kNs/m x 0.24 m/s = 240 N: both are
stated as negligible by :func:`negligible_terms`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .errors import AnalysisError


@dataclass(frozen=True)
class ChainElement:
    """One spring of the clamp chain with its Table 3-1 damper (series chain)."""

    name: str
    stiffness_n_per_m: float
    damping_ns_per_m: float

    @property
    def time_constant_s(self) -> float:
        return self.damping_ns_per_m / self.stiffness_n_per_m


def chain_elements(compliance) -> tuple[ChainElement, ...]:
    """The clamp chain of clamp_plant.contact with the dampers Table 3-1 gives each spring (spec Compliance)."""
    c = compliance
    return (ChainElement('tie bars', c.tie_bar_stiffness_n_per_m, c.tie_bar_damping_ns_per_m),
            ChainElement('L4 x (2 springs)', c.l4_stiffness_n_per_m / 2.0, c.toggle_damping_ns_per_m / 2.0),
            ChainElement('L6 x (2 springs)', c.l6_stiffness_n_per_m / 2.0, c.toggle_damping_ns_per_m / 2.0))


def chain_interference_m(spec, kinematics_factory, contact_factory, q_m, clamp_percent: float = 100.0):
    """(interference delta(q) [m] of the clamp chain along a recorded crosshead position, the contact): the
    plant's own contact placement (clamp_plant.contact.ClampContact: the mold height set for clamp_percent at the
    lock position), x_c - x_lsp(q), 0 before die-kiss. The factories are clamp_plant's Kinematics and
    ClampContact (the plant's default chain, no effects)."""
    kin = kinematics_factory(spec.geometry)
    contact = contact_factory(spec.compliance, spec.clamping, kin.lsp_position(spec.clamping.lock_position_m),
                              clamp_percent)
    x = np.array([kin.lsp_position(float(q)) for q in np.asarray(q_m, float)])
    return np.maximum(contact.contact_position_m - x, 0.0), contact


def kelvin_voigt_chain_force(t_s, delta_m, elements) -> np.ndarray:
    """Force through a series chain of Kelvin-Voigt elements (k_i, c_i) whose total elongation is the given
    interference delta(t) [m]: F = k_i d_i + c_i dd_i/dt for every i, sum d_i = delta. Implicit Euler per
    sample (the chain is linear; elements with c_i / k_i below a tenth of the step are springs). The chain
    only pushes: where the springs alone would pull (delta below the relaxed elements), F = 0 and the damped
    elements relax freely."""
    t = np.asarray(t_s, float)
    delta = np.asarray(delta_m, float)
    if t.ndim != 1 or t.shape != delta.shape or t.size < 2:
        raise AnalysisError(f't_s and delta_m must be 1-D arrays of equal length >= 2, got {t.shape}, {delta.shape}')
    if not np.all(np.diff(t) > 0.0):
        raise AnalysisError('t_s must be strictly increasing')
    if not elements:
        raise AnalysisError('the chain needs at least one element')
    for e in elements:
        if not (e.stiffness_n_per_m > 0.0 and e.damping_ns_per_m >= 0.0):
            raise AnalysisError(f'chain element {e.name!r}: stiffness must be > 0 and damping >= 0')
    dt_min = float(np.min(np.diff(t)))
    springs = [e for e in elements if e.time_constant_s < 0.1 * dt_min]
    damped = [e for e in elements if e.time_constant_s >= 0.1 * dt_min]
    k_s = 1.0 / sum(1.0 / e.stiffness_n_per_m for e in springs) if springs else math.inf
    k = np.array([e.stiffness_n_per_m for e in damped])
    c = np.array([e.damping_ns_per_m for e in damped])
    d = np.zeros(len(damped))          # elongations of the damped elements
    force = np.zeros(t.size)
    for n in range(1, t.size):
        h = t[n] - t[n - 1]
        # implicit Euler: c_i (d_i' - d_i) / h = F' - k_i d_i',  F' = k_s (delta - sum d')  (k_s finite)
        if math.isfinite(k_s):
            a = np.diag(c / h + k) + k_s * np.ones((len(d), len(d)))
            d_new = np.linalg.solve(a, c / h * d + k_s * delta[n]) if len(d) else d
            f = k_s * (delta[n] - d_new.sum())
        else:                          # every element damped: F common, sum d = delta
            w = 1.0 / (c / h + k)
            f = (delta[n] - np.sum(w * c / h * d)) / np.sum(w)
            d_new = w * (c / h * d + f)
        if f < 0.0:                    # the chain lifts off: no force, the dampers relax
            f = 0.0
            d_new = d * (c / h) / (c / h + k)
        d = d_new
        force[n] = f
    return force


def apl_bearing_shortening_m(kinematics_factory, geometry, q_m: float, dy_m: float) -> float:
    """Shortening of the chain in x [m] (LSP pin X5 towards the APL) when the APL pivot moves dy_m up in y,
    from the knee-lever geometry (App. B): X5(q; Y4) - X5(q; Y4 + dy). ``kinematics_factory(geometry)`` is
    clamp_plant.kinematics.Kinematics."""
    x5 = kinematics_factory(geometry).pose(q_m).x5
    x5_moved = kinematics_factory(replace(geometry, y4_m=geometry.y4_m + dy_m)).pose(q_m).x5
    return float(abs(x5 - x5_moved))


@dataclass(frozen=True)
class BearingEffect:
    apl_y_stiffness_n_per_m: float
    theta4_deg: float
    dy_at_rigid_force_m: float       # bearing travel at the rigid chain's force
    dx_at_rigid_force_m: float       # the chain's shortening in x it causes
    chain_interference_m: float      # interference of the rigid chain at that force
    clamp_force_rigid_n: float
    clamp_force_with_bearing_n: float

    @property
    def change_percent(self) -> float:
        return 100.0 * (self.clamp_force_with_bearing_n - self.clamp_force_rigid_n) / self.clamp_force_rigid_n


def clamp_force_with_apl_bearing_n(spec, kinematics_factory, clamp_force_n: float, q_lock_m: float) -> BearingEffect:
    """Static clamp force at the lock position with the APL bearing's y spring in the chain, for a mold height
    set so that the rigid chain gives ``clamp_force_n`` there: F solves F / K_lin + dX5(F sin(theta4) / K_y)
    = clamp_force_n / K_lin (fixed point; dX5 from the geometry)."""
    k_lin = spec.compliance.linear_stiffness_n_per_m
    apl_y_stiffness_n_per_m = spec.compliance.apl_bearing_y_stiffness_n_per_m
    kin = kinematics_factory(spec.geometry)
    theta4 = kin.pose(q_lock_m).theta4
    s = abs(math.sin(theta4))
    delta = clamp_force_n / k_lin
    f = clamp_force_n
    for _ in range(50):
        dx = apl_bearing_shortening_m(kinematics_factory, spec.geometry, q_lock_m, f * s / apl_y_stiffness_n_per_m)
        f_new = k_lin * (delta - dx)
        if abs(f_new - f) < 1e-6 * clamp_force_n:
            f = f_new
            break
        f = f_new
    dy0 = clamp_force_n * s / apl_y_stiffness_n_per_m
    return BearingEffect(apl_y_stiffness_n_per_m, math.degrees(theta4) % 360.0, dy0,
                         apl_bearing_shortening_m(kinematics_factory, spec.geometry, q_lock_m, dy0), delta,
                         clamp_force_n, f)


def negligible_terms(spec, die_kiss_speed_mps: float, bar_acceleration_mps2: float = 10.0) -> dict:
    """Order-of-magnitude figures of the Table 3-1 terms left out as negligible: the die-kiss damper's force at
    the die-kiss speed, and the transverse deflection of the heaviest bar (L6) under its weight plus inertia."""
    b = spec.bodies
    load = b.l6.mass_kg * (spec.friction.g_mps2 + bar_acceleration_mps2)
    bar_y_stiffness_n_per_m = spec.compliance.toggle_y_stiffness_n_per_m[2]        # L6
    return {'die_kiss_damper_force_n': spec.compliance.die_kiss_damping_ns_per_m * die_kiss_speed_mps,
            'bar_transverse_load_n': load, 'bar_transverse_deflection_m': load / bar_y_stiffness_n_per_m}
