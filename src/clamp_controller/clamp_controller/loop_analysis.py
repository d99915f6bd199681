"""Linearised velocity loop of the clamp (section 4.5): frequency response, gain and phase margins.

Loop (DESIGN tick schedule, T = 1 ms), all discrete in z:

    L(z) = C(z) * z^-2 * P(z) * E(z)

* P(z): ZOH discretisation of the crosshead position response to the valve voltage for the
  thesis actuator (force source, Fig. 2-15), linearised at a crosshead position q:
  x(s)/u(s) = g / (s (M s + c)), M = M(q) the plant's generalised mass (clamp_plant tables, every
  body), c = c_chd + c_lsp j(q)^2 (viscous friction, eq. 2.8), g = 31300 N/V (14100 with the
  differential circuit). The velocity term 1/2 M' v^2 is a speed-dependent load, not part of the
  small-signal loop at constant speed (neglected).
* z^-2: the 1 ms + 1 ms I/O delay (the controller at tick k uses M_{k-1}; U_k reaches the valve
  at tick k+1).
* E(z): the velocity estimator's discrete transfer function (position -> velocity; Stork, SVF1, SVF2).
* C(z) = Kp (1 + T / (tau_i (z - 1))): the PID with forward-Euler integral (pid.py), tau_d = 0;
  Kp from the controller's gain schedule Kp = max(Kp_segment, w_c m_act(q) / g).

The sign inversion of the valve axis (e = v_est - v_set, positive valve closes) is a convention
and cancels: the loop is analysed as a standard negative-feedback loop.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from clamp_controller.errors import ControllerError
from clamp_controller.estimators import make_estimator
from clamp_controller.params import ControllerParams, thesis_law


@dataclass(frozen=True)
class LoopPoint:
    position_m: float
    mold_mass_kg: float
    mass_kg: float
    kp: float
    tau_i_s: float
    differential_on: bool
    crossover_rad_s: float
    phase_margin_deg: float
    gain_margin_db: float
    phase_crossover_rad_s: float


def plant_position_tf(mass_kg: float, damping_n_s_per_m: float, gain_n_per_v: float, t_s: float):
    """ZOH discretisation of g / (s (M s + c)) -> (b, a) in descending powers of z."""
    if not (mass_kg > 0 and damping_n_s_per_m > 0 and gain_n_per_v > 0):
        raise ControllerError('plant_position_tf: mass, damping and gain must be > 0')
    a_ = damping_n_s_per_m / mass_kg
    k = gain_n_per_v / damping_n_s_per_m           # x = k / (s (s/a + 1))
    p = math.exp(-a_ * t_s)
    # ZOH of k a / (s (s + a)): b1 z + b0 over (z - 1)(z - p)
    b1 = k * (t_s - (1.0 - p) / a_)
    b0 = k * ((1.0 - p) / a_ - t_s * p)
    return np.array([b1, b0]), np.polymul([1.0, -1.0], [1.0, -p])


def pid_tf(kp: float, tau_i_s: float, t_s: float):
    """C(z) = Kp (1 + T/(tau_i (z - 1))) = Kp (z - 1 + T/tau_i) / (z - 1); tau_i = inf: P only."""
    if not math.isfinite(tau_i_s):
        return np.array([kp]), np.array([1.0])
    return kp * np.array([1.0, -1.0 + t_s / tau_i_s]), np.array([1.0, -1.0])


def open_loop(freq_rad_s, b_a_list, t_s: float):
    z = np.exp(1j * np.asarray(freq_rad_s) * t_s)
    h = np.ones_like(z)
    for b, a in b_a_list:
        h = h * np.polyval(b, z) / np.polyval(a, z)
    return h


def margins(freq_rad_s, h):
    """(crossover w, phase margin deg, gain margin dB, phase-crossover w) of an open-loop response."""
    mag = np.abs(h)
    phase = np.unwrap(np.angle(h))
    # shift so that the low-frequency phase is in (-360, 0]
    phase = phase - 2 * np.pi * np.ceil(phase[0] / (2 * np.pi))
    i_c = np.nonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))[0]
    if i_c.size:
        i = int(i_c[0])
        wc = float(np.interp(0.0, [-np.log(mag[i]), -np.log(mag[i + 1])], freq_rad_s[i:i + 2]))
        pm = 180.0 + math.degrees(float(np.interp(wc, freq_rad_s[i:i + 2], phase[i:i + 2])))
    else:
        wc, pm = math.nan, math.inf
    i_p = np.nonzero((phase[:-1] > -np.pi) & (phase[1:] <= -np.pi))[0]
    if i_p.size:
        i = int(i_p[0])
        wp = float(np.interp(-np.pi, [phase[i + 1], phase[i]], [freq_rad_s[i + 1], freq_rad_s[i]]))
        gm = -20.0 * math.log10(float(np.interp(wp, freq_rad_s[i:i + 2], mag[i:i + 2])))
    else:
        wp, gm = math.nan, math.inf
    return wc, pm, gm, wp


class VelocityLoop:
    """The linearised loop of one controller configuration on the plant of a machine spec."""

    def __init__(self, spec, controller_values=None, io_delay_ticks: int = 2):
        from clamp_plant.dynamics import Tables
        from clamp_plant.kinematics import Kinematics
        from clamp_plant.reduced import ReducedModel
        self.spec = spec
        self.params = thesis_law(ControllerParams(controller_values or {}))   # control_law 'thesis': fixed Kp
        self.io_delay_ticks = int(io_delay_ticks)
        self._kin = Kinematics(spec.geometry)
        self._tables = {}
        self._reduced = {}
        self._Tables, self._Reduced = Tables, ReducedModel

    def _tab(self, mold_kg):
        if mold_kg not in self._tables:
            s = self.spec
            self._tables[mold_kg] = self._Tables(self._kin, s.bodies, mold_kg, s.cylinder.stroke_m, 2.5e-4)
            self._reduced[mold_kg] = self._Reduced(s, mold_mass_kg=mold_kg)
        return self._tables[mold_kg], self._reduced[mold_kg]

    def components(self, q_m: float, mold_mass_kg: float, segment: str = 'closing', differential_on: bool = False):
        """[(b, a), ...] of C, delay, P, E at a position, and the LoopPoint parameters."""
        p = self.params
        t = p.sample_time_s
        tab, red = self._tab(mold_mass_kg)
        mass = float(tab.at(q_m).mass_kg)
        j = self._kin.transformation_ratio(q_m)
        g = self.spec.friction.g_mps2
        c = (self.spec.friction.mu_crosshead_s_per_m * self.spec.bodies.crosshead.mass_kg * g
             + self.spec.friction.mu_lsp_s_per_m * (self.spec.bodies.lsp.mass_kg + mold_mass_kg) * g * j * j)
        gain = p.cylinder_gain_differential_n_per_v if differential_on else p.cylinder_gain_n_per_v
        gains = p.segment_gains(segment, differential_on)
        kp = gains.kp
        if p.velocity_crossover_rad_s > 0.0:
            kp = max(kp, p.velocity_crossover_rad_s * float(red.mass(q_m)) / gain)
        est = make_estimator(p.estimator, t, p.stork_position_hz, p.stork_velocity_hz, p.svf_hz, p.svf_damping)
        parts = [pid_tf(kp, gains.tau_i, t), (np.array([1.0]), np.r_[1.0, np.zeros(self.io_delay_ticks)]),
                 plant_position_tf(mass, c, gain, t), est.transfer_function(t)]
        return parts, mass, kp, gains.tau_i

    def point(self, q_m: float, mold_mass_kg: float, segment: str = 'closing', differential_on: bool = False,
              freq_rad_s=None) -> LoopPoint:
        t = self.params.sample_time_s
        w = np.logspace(-1, math.log10(0.999 * math.pi / t), 4000) if freq_rad_s is None else freq_rad_s
        parts, mass, kp, ti = self.components(q_m, mold_mass_kg, segment, differential_on)
        wc, pm, gm, wp = margins(w, open_loop(w, parts, t))
        return LoopPoint(q_m, mold_mass_kg, mass, kp, ti, differential_on, wc, pm, gm, wp)

    def response(self, q_m, mold_mass_kg, segment='closing', differential_on=False, freq_rad_s=None):
        t = self.params.sample_time_s
        w = np.logspace(-1, math.log10(0.999 * math.pi / t), 2000) if freq_rad_s is None else freq_rad_s
        parts, *_ = self.components(q_m, mold_mass_kg, segment, differential_on)
        return w, open_loop(w, parts, t)


#: the analysis grid of the issue: 5 crosshead positions x empty / 15 t mold
ANALYSIS_POSITIONS_M = (1.5, 1.2, 0.9, 0.6, 0.3)
ANALYSIS_MOLDS_KG = (0.0, 15000.0)


def segment_at(q_m: float, x_mp_m: float = 0.41, q_diff_off_m: float = 0.45):
    """(segment, differential_on) of the closing stroke at q (stock profile: differential off below q_diff_off)."""
    return ('mold_protection' if q_m <= x_mp_m else 'closing'), q_m > q_diff_off_m


def margin_table(spec=None, controller_values=None, positions=ANALYSIS_POSITIONS_M, molds=ANALYSIS_MOLDS_KG):
    """LoopPoints of the analysis grid (closing stroke)."""
    if spec is None:
        from clamp_plant.spec import MachineSpec
        spec = MachineSpec.load()
    loop = VelocityLoop(spec, controller_values)
    rows = []
    for m in molds:
        for q in positions:
            seg, diff = segment_at(q)
            rows.append(loop.point(q, m, seg, diff))
    return rows


def ramp_lag_s(estimator, duration_s: float, acceleration_mps2: float = 1.0) -> float:
    """Time lag of a velocity estimator's output behind the true velocity a t when its position input is a t^2 / 2
    (constant acceleration from rest), after ``duration_s`` (long against its settling): the low-frequency group
    delay of the estimator, 2 zeta / w for the SVF2 (section 4.5; erratum in docs/errata_additions.md)."""
    if not duration_s > 0.0:
        raise ControllerError(f'ramp_lag_s: duration_s must be > 0, got {duration_s!r}')
    t_s = estimator.sample_time_s
    estimator.reset(0.0)
    n = int(round(duration_s / t_s))
    v = 0.0
    for k in range(n):
        v = estimator.step(0.5 * acceleration_mps2 * (k * t_s) ** 2)
    return (n - 1) * t_s - v / acceleration_mps2
