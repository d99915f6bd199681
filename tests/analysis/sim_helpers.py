"""Synthetic recordings for the analysis tests: our own Plant (thesis actuator) + an injected effect,
driven by a proportional velocity controller on a smooth closing reference, with the 1 ms + 1 ms I/O
delay of the tick schedule and 12-bit quantisation of position (0..2 m) and force (+-2 MN)."""
from __future__ import annotations

import functools
import math

import numpy as np

from clamp_analysis.measurement import Measurement
from clamp_plant import effects as fx
from clamp_plant.plant import Plant
from clamp_plant.spec import MachineSpec

SPEC = MachineSpec.load()
Q_START, Q_END = 1.62, 0.40


def quantise(x, lo, hi, bits=12):
    step = (hi - lo) / 2 ** bits
    return np.clip(np.round((np.asarray(x) - lo) / step) * step + lo, lo, hi)


def reference(t, v_fast, t_acc=0.3):
    """Cycloidal ramp to -v_fast, cruise, cycloidal ramp down; stops after covering Q_START - Q_END."""
    dist = Q_START - Q_END
    t_c = dist / v_fast - t_acc
    ramp = lambda s: np.clip(s, 0, 1) - np.sin(2 * np.pi * np.clip(s, 0, 1)) / (2 * np.pi)
    up = ramp((t - 0.05) / t_acc)
    down = ramp((t - 0.05 - t_acc - t_c) / t_acc)
    return -v_fast * (up - down)


def simulate(effects=(), mold_mass_kg=0.0, v_fast=0.8, kp_v_per_mps=30.0, seed=0, differential=False,
             extra_force=None, plant=None):
    n = int((1.22 / v_fast + 0.3 + 0.35) * 1000)
    t = np.arange(n) * 1e-3
    v_ref = reference(t, v_fast)
    if plant is None:
        plant = Plant(SPEC, effects=[fx.effect_from_dict(e) for e in effects], mold_mass_kg=mold_mass_kg,
                      q0_m=Q_START)
    q_rows = np.empty(n)
    f_rows = np.empty(n)
    u_rows = np.zeros(n)
    y_prev = (plant.output.crosshead_position_m, plant.output.cylinder_force_n)
    v_f = 0.0
    u_hold = 0.0                    # V_k = U_{k-1}
    alpha = math.exp(-2 * math.pi * 40.0 * 1e-3)
    for k in range(n):
        q_rows[k] = quantise(y_prev[0], 0.0, 2.0)                       # M_k = ADC(Y_{k-1})
        f_rows[k] = quantise(y_prev[1], -2.0e6, 2.0e6)
        if k >= 6:
            v_raw = (q_rows[k - 1] - q_rows[k - 6]) / 5e-3              # controller uses M_{k-1}
            v_f = alpha * v_f + (1 - alpha) * v_raw
        u = float(np.clip(kp_v_per_mps * (v_f - v_ref[k - 1 if k else 0]), -10.0, 10.0))
        u_rows[k] = quantise(u, -10.0, 10.0)
        out = plant.step(u_hold, differential)
        u_hold = u_rows[k]
        y_prev = (out.crosshead_position_m, out.cylinder_force_n)
    if extra_force is not None:
        f_rows = f_rows + extra_force(t)
    return t, q_rows, f_rows, u_rows, v_ref


def make_measurement(rid, effects=(), mold_mass_kg=0.0, v_fast=0.8, **kw) -> Measurement:
    """A synthetic recording; `plant=` (a built Plant starting at Q_START) replaces the effects."""
    t, q, f, u, v_ref = simulate(tuple(effects), mold_mass_kg, v_fast, **kw)
    n = t.size
    return Measurement(recording_id=rid, path=f'<synthetic {rid}>', sidecar={}, t_s=t, crosshead_position_m=q,
                       valve_command_v=u, reference_velocity_mps=v_ref, differential_on=np.zeros(n, bool),
                       phase=np.array(['closing'] * n), p_a_pa=None, p_b_pa=None, cylinder_force_n=f,
                       mold_mass_kg=mold_mass_kg, clamp_percent=100.0, area_a_m2=SPEC.cylinder.area_a_m2,
                       area_b_m2=SPEC.cylinder.area_b_m2, sample_rate_hz=1000.0,
                       force_is_period_mean=True)      # f_rows[k]: the thesis actuator's force over the last period


CONDITIONS = ((0.0, 0.6), (5000.0, 0.9), (15000.0, 0.75), (10000.0, 0.7))   # (mold kg, v_fast); last = holdout


@functools.lru_cache(maxsize=None)
def recordings(key: str):
    """(fit, holdout) recordings with the injected effect `key` (cached per session)."""
    eff = INJECTED[key][1]
    extra = INJECTED[key][2] if len(INJECTED[key]) > 2 else None
    recs = [make_measurement(f'{key}{i}', eff, m, v, extra_force=extra) for i, (m, v) in enumerate(CONDITIONS)]
    return recs[:-1], recs[-1:]


INJECTED = {
    'coulomb': ('coulomb_friction', ({'class': 'CoulombFriction',
                                       'parameters': {'body': 'crosshead', 'force_n': 25000.0}},)),
    'mass': ('mass_error', ({'class': 'MassError', 'parameters': {'crosshead_kg': 0.0, 'lsp_kg': 9000.0}},)),
    'delay': ('transport_delay', ({'class': 'TransportDelay', 'parameters': {'delay_steps': 20}},)),
    'deadband': ('valve_deadband', ({'class': 'ValveDeadband', 'parameters': {'deadband_v': 0.8}},)),
    'posfric': ('position_dependent_friction', ({'class': 'StretchFriction', 'parameters': {
        'coordinate': 'crosshead', 'force_n': 25000.0, 'x_from_m': 0.9, 'x_to_m': 1.3}},)),
    'sine': ('unexplained', (), lambda t: 20000.0 * np.sin(2 * np.pi * 3.7 * t + 0.3)),
}
