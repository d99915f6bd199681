"""Verification experiments of section 2.7 on the plant alone (used by tests/plant and benchmarks).

Section 2.7.1's set-up: the crosshead velocity is taken directly from the model (no delay, no noise) and a
simple controller makes it follow a reference; here the controller is the detailed inverse model as
feed-forward plus a PI on the true velocity, so the plant follows a modified-sine move closely.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .plant import Plant
from .reduced import InverseModel


def modified_sine_move(q_start_m: float, q_end_m: float, duration_s: float, dt_s: float = 1e-3):
    """Point-to-point move with a cycloidal ('modified sine') acceleration profile (Fig 2-22).

    s(tau) = tau - sin(2 pi tau) / (2 pi), tau = t / T: zero velocity and acceleration at both ends.
    Returns arrays t, q, v, a sampled at dt_s (inclusive of both ends).
    """
    n = int(round(duration_s / dt_s))
    t = np.arange(n + 1) * dt_s
    tau = t / duration_s
    d = q_end_m - q_start_m
    q = q_start_m + d * (tau - np.sin(2 * np.pi * tau) / (2 * np.pi))
    v = d / duration_s * (1 - np.cos(2 * np.pi * tau))
    a = d / duration_s ** 2 * 2 * np.pi * np.sin(2 * np.pi * tau)
    return t, q, v, a


@dataclass
class DrivenRun:
    t_s: np.ndarray
    q_ref_m: np.ndarray
    outputs: list

    def col(self, name):
        return np.array([getattr(o, name) for o in self.outputs])


def driven_stroke(spec, t, q_ref, v_ref, a_ref, mold_mass_kg=0.0, clamp_percent=100.0, actuator=None,
                  effects=(), kp_v_per_mps=40.0, ti_s=0.05, kx_per_s=20.0, limit=True) -> DrivenRun:
    """Drive the plant along (q_ref, v_ref, a_ref) with inverse-model feed-forward + PI on the true velocity.

    The valve command is u = (F_ff + K (v_cmd - v)) / gain with v_cmd = v_ref + kx (q_ref - q);
    `limit=False` lifts the +-10 V limit (to measure the force a motion needs, Fig 2-29).
    """
    plant = Plant(spec, actuator=actuator, effects=effects, mold_mass_kg=mold_mass_kg,
                  clamp_percent=clamp_percent, q0_m=float(q_ref[0]), v0_mps=float(v_ref[0]))
    inv = InverseModel(spec, mold_mass_kg, clamp_percent)
    gain = spec.cylinder.gain_n_per_v
    if not limit:
        plant.model.actuator.limit_v = math.inf
    integ = 0.0
    outs = []
    f_ff = inv.cylinder_force(q_ref, v_ref, a_ref)
    o = plant.output
    for k in range(len(t) - 1):
        v_cmd = v_ref[k] + kx_per_s * (q_ref[k] - o.crosshead_position_m)
        e = v_cmd - o.crosshead_velocity_mps
        integ += e * 1e-3
        # velocity error > 0 (too slow towards +q) needs a force towards +q, i.e. a negative (opening) cylinder force
        u = (f_ff[k] - kp_v_per_mps * gain / 10.0 * (e + integ / ti_s)) / gain
        o = plant.step(u, False)
        outs.append(o)
    return DrivenRun(t[1:], q_ref[1:], outs)


def energy_balance(run: DrivenRun) -> dict:
    """Kinetic-energy change against the work of the cylinder, friction and clamp over the run."""
    ek = run.col('kinetic_energy_j')
    w = run.col('work_cylinder_j') + run.col('work_friction_j') + run.col('work_clamp_j')
    e0 = run.outputs[0]
    w0 = e0.work_cylinder_j + e0.work_friction_j + e0.work_clamp_j
    d_ek = ek - ek[0]
    d_w = w - w0
    scale = np.max(np.abs(run.col('work_cylinder_j') - e0.work_cylinder_j))
    return {'max_abs_error_j': float(np.max(np.abs(d_ek - d_w))), 'input_work_scale_j': float(scale),
            'relative_error': float(np.max(np.abs(d_ek - d_w)) / scale)}
