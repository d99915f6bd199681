"""Small fake reduced model and fake plant (thesis force actuator) for the controller tests."""
import math
from dataclasses import dataclass

import numpy as np

M1 = 4000.0          # crosshead + bars [kg]
M2 = 14680.0         # LSP [kg]
MU_CHD, MU_LSP, G = 1.25, 0.01, 9.81


def n_ratio(q):
    return 1.5 * math.sin(math.pi * q / 1.8)


def dn_ratio(q):
    return 1.5 * math.pi / 1.8 * math.cos(math.pi * q / 1.8)


class FakeReducedModel:
    """eq. 4.3 (corrected) with a made-up n(q): F_q = m_act a + m2 n n' v^2 + friction."""

    def __init__(self, m2=M2):
        self.m2 = m2
        self.calls = 0

    def m_act(self, q):
        return M1 + n_ratio(q) ** 2 * self.m2

    def force(self, q, v, a):
        self.calls += 1
        n = n_ratio(q)
        return (self.m_act(q) * a + self.m2 * n * dn_ratio(q) * v * v
                + (MU_CHD * M1 * G + n * n * MU_LSP * self.m2 * G) * v)


class CoulombModel(FakeReducedModel):
    def force(self, q, v, a):
        return super().force(q, v, a) + 2000.0 * math.copysign(1.0, v) * (v != 0)


@dataclass
class Ref:
    v_ref_mps: float
    a_ref_mps2: float = 0.0
    phase: str = 'closing'
    differential_on: bool = False
    target_position_m: float | None = None


class FakePlant:
    """Lagrange dynamics of the fake model driven by F_cyl = gain * valve (towards -q), RK-free Euler substeps."""

    def __init__(self, model, q0=1.62, gain=31300.0, gain_diff=14100.0, substeps=10, adc_bits=12):
        self.model = model
        self.q, self.v = q0, 0.0
        self.gain, self.gain_diff = gain, gain_diff
        self.substeps = substeps
        self.lsb = 2.0 / 2 ** adc_bits
        self.external_force_n = 0.0     # extra generalized force on q (e.g. an obstacle)

    def measured_position(self):
        return round(self.q / self.lsb) * self.lsb

    def step(self, valve_v, differential_on, dt=1e-3):
        h = dt / self.substeps
        gain = self.gain_diff if differential_on else self.gain
        for _ in range(self.substeps):
            q, v = self.q, self.v
            m = self.model.m_act(q)
            passive = self.model.force(q, v, 0.0)       # m2 n n' v^2 + friction
            a = (-gain * valve_v + self.external_force_n - passive) / m
            self.v = v + h * a
            self.q = q + h * self.v


def closing_profile(t, v_max=0.9, t_acc=0.3):
    """Cycloidal acceleration to -v_max, then constant."""
    if t <= 0:
        return 0.0, 0.0
    if t < t_acc:
        x = t / t_acc
        return -v_max * (x - math.sin(2 * math.pi * x) / (2 * math.pi)), \
            -v_max / t_acc * (1 - math.cos(2 * math.pi * x))
    return -v_max, 0.0


def run_loop(ctrl, plant, ref_fn, n_ticks, force_fn=None):
    """DESIGN tick schedule: U_k = ctrl(M_{k-1}, R_{k-1}); V_k = U_{k-1}."""
    T = 1e-3
    rows = []
    m_prev = plant.measured_position()
    r_prev = ref_fn(0, plant)
    u_prev = (0.0, False)
    f_prev = 0.0
    for k in range(1, n_ticks):
        valve, diff = u_prev
        m_now, f_now = plant.measured_position(), (force_fn(plant) if force_fn else 0.0)
        cmd = ctrl.step(k * T, m_prev, r_prev, f_prev)
        plant.step(valve, diff)
        rows.append((k * T, plant.q, plant.v, r_prev.v_ref_mps, cmd.valve_v, cmd.v_est_mps, cmd.u_ff_v,
                     cmd.u_pid_v, cmd.stopped, cmd.events))
        r_prev = ref_fn(k, plant)
        m_prev, f_prev = m_now, f_now
        u_prev = (cmd.valve_v, cmd.differential_on)
    return rows
