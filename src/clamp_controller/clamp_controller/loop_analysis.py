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
from clamp_controller.estimators import LowPass1, make_estimator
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
    delay of the estimator, 2 zeta / w for the SVF2 (section 4.5; erratum in docs/errata.md)."""
    if not duration_s > 0.0:
        raise ControllerError(f'ramp_lag_s: duration_s must be > 0, got {duration_s!r}')
    t_s = estimator.sample_time_s
    estimator.reset(0.0)
    n = int(round(duration_s / t_s))
    v = 0.0
    for k in range(n):
        v = estimator.step(0.5 * acceleration_mps2 * (k * t_s) ** 2)
    return (n - 1) * t_s - v / acceleration_mps2


# ---- the hydraulic plant (flow valve, compressible oil, pump, differential) and the flow-valve controller -----

@dataclass(frozen=True)
class HydraulicLoopPoint:
    """One operating point of the flow-valve loop: open- and closed-loop oil-column mode, margins at the plant input."""

    position_m: float
    mold_mass_kg: float
    speed_mps: float
    differential_on: bool
    mass_kg: float
    valve_v: float
    p_a_pa: float
    p_b_pa: float
    kp: float
    oil_open_hz: float
    oil_open_damping: float
    oil_closed_hz: float
    oil_closed_damping: float
    crossover_rad_s: float
    phase_margin_deg: float
    gain_margin_db: float
    phase_crossover_rad_s: float
    max_pole_radius: float          # closed loop, the position mode at z = 1 excluded


def all_margins(freq_rad_s, h):
    """(first gain crossover w, min phase margin deg, min gain margin dB, w of that phase crossover) over EVERY
    crossing of |L| = 1 and of the phase -180 - k 360 deg (a resonance can cross more than once)."""
    mag = np.abs(h)
    phase = np.unwrap(np.angle(h))
    phase = phase - 2 * np.pi * np.ceil(phase[0] / (2 * np.pi))
    i_c = np.nonzero((mag[:-1] - 1.0) * (mag[1:] - 1.0) < 0.0)[0]
    wc, pm = math.nan, math.inf
    for i in i_c:
        w = float(np.interp(0.0, sorted([math.log(mag[i]), math.log(mag[i + 1])]),
                            freq_rad_s[i:i + 2] if mag[i] < mag[i + 1] else freq_rad_s[i:i + 2][::-1]))
        ph = float(np.interp(w, freq_rad_s[i:i + 2], phase[i:i + 2]))
        m = (math.degrees(ph) + 180.0) % 360.0          # distance of the phase from -180 (mod 360)
        m = m if m <= 180.0 else m - 360.0
        if math.isnan(wc):
            wc = w
        pm = min(pm, abs(m))
    gm, wp = math.inf, math.nan
    shifted = (phase + np.pi) / (2 * np.pi)            # integer crossings = phase at -180 - k 360
    k = np.floor(shifted)
    i_p = np.nonzero(k[:-1] != k[1:])[0]
    for i in i_p:
        level = max(k[i], k[i + 1])
        f = (level - shifted[i]) / (shifted[i + 1] - shifted[i])
        m = mag[i] + f * (mag[i + 1] - mag[i])
        if not m > 0.0:
            continue
        g = -20.0 * math.log10(m)
        if g < gm:
            gm, wp = g, float(freq_rad_s[i] + f * (freq_rad_s[i + 1] - freq_rad_s[i]))
    return wc, pm, gm, wp


def _zoh(a, b, t_s):
    from scipy.linalg import expm
    n, m = a.shape[0], b.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = a * t_s, b * t_s
    e = expm(big)
    return e[:n, :n], e[:n, n:]


def _ss(b, a):
    from scipy.signal import tf2ss
    b = np.atleast_1d(np.asarray(b, float))
    a = np.atleast_1d(np.asarray(a, float))
    if len(a) == 1:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[b[-1] / a[0]]])
    return tf2ss(b, a)


def oil_column_mode(eigs_s, spool_pole_s: float):
    """(natural frequency [rad/s], damping) of the oil-column mode among the open-loop eigenvalues of the linearised
    hydraulic plant: without the position mode (smallest |s|), the spool lag (-1/tau) and the pump line (largest
    |s|), three remain, the oil column (v against the compressed oil in A and B) and the pressure-level mode. The
    complex pair when there is one; else (the valve's flow-pressure coefficient overdamps it at large openings) the
    two real poles of largest |s|, as w_n = sqrt(s1 s2), zeta = -(s1 + s2) / (2 w_n) >= 1."""
    rest = sorted(eigs_s, key=abs)[1:-1]
    rest.remove(min(rest, key=lambda s: abs(s - spool_pole_s)))
    cplx = [s for s in rest if s.imag > 1e-9]
    if cplx:
        s = cplx[0]
        return abs(s), -s.real / abs(s)
    s1, s2 = sorted(rest, key=abs)[-2:]
    w = math.sqrt(abs(s1.real * s2.real))
    return w, -(s1.real + s2.real) / (2.0 * w)


def closed_loop_mode(z_poles, t_s: float, w_open: float, band: float = 3.0):
    """(frequency [rad/s], damping) of the least damped closed-loop pole with |s| in [w_open / band, w_open band]
    (s = ln z / T; the poles at z = 0 of the delays and z = 1 of the position excluded); damping 1 with only real
    poles there (nan, nan: none in the band)."""
    best = (math.nan, math.nan)
    for z in z_poles:
        if abs(z) < 1e-9 or abs(z - 1.0) < 1e-6:
            continue
        s = np.log(complex(z)) / t_s
        if w_open / band <= abs(s) <= w_open * band:
            d = -s.real / abs(s)
            if math.isnan(best[1]) or d < best[1]:
                best = (abs(s), d)
    return best


class HydraulicLoop:
    """The flow-valve loop linearised at a steady motion of the hydraulic plant (clamp_plant: the plant's own
    right-hand side, plant_rhs, differentiated numerically) with the controller of the parameters given.

    Plant states q, v, spool, p_A, p_B, p_pump (the plant's layout; the energy states do not feed back; frozen in q:
    the dependence of the other states' rates on q is a parameter of the gain schedule), input the
    valve voltage, outputs q (to the estimator) and F_cyl = p_A A_A - p_B A_B (the measured pressures). Loop
    (DESIGN tick schedule): the controller at tick k uses the samples of k-1 and its command reaches the valve at
    k+1 (z^-2), ZOH plant. Controller: u = PI(z) E(z) q + H(z) F + G(z) (dU/dp_A p_A + dU/dp_B p_B), PI = Kp (1 +
    T/(tau_i (z - 1))) with Kp from flowvalve.scheduled_kp at the operating point's flow gain, E the velocity
    estimator, H = -k_F a(z - 1)/(z - a) (flowvalve.HighPass1), and the feed-forward's own pressure path (it reads
    the measured pressures: a feedback; FlowFeedforward.drop_pressures: with the differential off through the
    correction low pass G, with it on none), its slopes at the operating point. Margins are those of the loop
    broken at the plant input, L = -z^-2 (PI E P_q + H P_F + G (dU/dp_A P_pA + dU/dp_B P_pB)).
    """

    def __init__(self, spec, controller_values=None, hydraulic_params=None, io_delay_ticks: int = 2):
        from clamp_plant.hydraulics import HydraulicActuator
        self.spec = spec
        self.params = ControllerParams({**(controller_values or {}), 'actuator': 'hydraulic'})
        self.io_delay_ticks = int(io_delay_ticks)
        self.actuator = HydraulicActuator(spec, hydraulic_params)
        self._models = {}

    def _model(self, mold_kg):
        if mold_kg not in self._models:
            from clamp_plant.plant import PlantModel
            self._models[mold_kg] = PlantModel(self.spec, self.actuator, (), mold_kg, 100.0)
        return self._models[mold_kg]

    def _state(self, model, q, v, xa, differential_on):
        """The plant state at (q, v) with the hydraulic states xa = (spool, p_A, p_B, p_pump), the pump energy 0
        and the differential changeover settled at the circuit's position (steady motion)."""
        x = [q, v, model.tables.at(q).x_lsp_m, 0.0, 0.0, 0.0]
        return x + list(xa) + [0.0, 1.0 if differential_on else 0.0]

    def operating_point(self, q_m, v_mps, mold_kg, differential_on):
        """(spool, p_A, p_B, p_pump, valve V) of the steady motion at q, v (scipy fsolve on the plant's rhs)."""
        from scipy.optimize import fsolve, root
        from clamp_plant.plant import plant_rhs
        from clamp_controller.flowvalve import FlowFeedforward
        model = self._model(mold_kg)
        nb = model.n_base
        ff = FlowFeedforward(self.actuator, self.params.sample_time_s, compressibility=False)
        load = ReducedForce(model)
        f_cyl = load.cylinder_force(q_m, v_mps)
        pa0, pb0 = ff.planned_pressures(f_cyl, v_mps < 0.0, differential_on)
        u0 = ff.command(q_m, v_mps, pa0, pb0, differential_on).valve_v / self.actuator.full_opening_v
        scale = np.array([1.0, 1e7, 1e7, 1e7])

        def res(z):
            x0, pa, pb, pp = z * scale
            xs = self._state(model, q_m, v_mps, (x0, pa, pb, pp), differential_on)
            d = plant_rhs(0.0, xs, (x0 * self.actuator.full_opening_v, differential_on), model)
            return [d[1], d[nb + 1] * 1e-9, d[nb + 2] * 1e-9, d[nb + 3] * 1e-9]

        z0 = np.array([u0, pa0, pb0, self.actuator.supply_pressure_pa]) / scale
        z, _, _, msg = fsolve(res, z0, full_output=True, xtol=1e-12)
        if max(abs(r) for r in res(z)) > 1e-6:             # the check valve's kink: Levenberg-Marquardt instead
            sol = root(res, z0, method='lm', options={'xtol': 1e-14, 'ftol': 1e-14})
            z, msg = sol.x, sol.message
        if max(abs(r) for r in res(z)) > 1e-6:
            raise ControllerError(f'hydraulic loop: no steady motion at q = {q_m} m, v = {v_mps} m/s, mold '
                                  f'{mold_kg} kg (valve saturated?): {msg.strip()}')
        x0, pa, pb, pp = z * scale
        return x0, pa, pb, pp, x0 * self.actuator.full_opening_v

    def linearise(self, q_m, v_mps, mold_kg, differential_on):
        """(A, B, C, operating point): continuous state space in the states (q, v, spool, p_A, p_B, p_pump),
        input valve [V], outputs (q, F_cyl, p_A, p_B)."""
        from clamp_plant.plant import plant_rhs
        model = self._model(mold_kg)
        nb = model.n_base
        op = self.operating_point(q_m, v_mps, mold_kg, differential_on)
        x0, pa, pb, pp, u0 = op
        xs = np.array(self._state(model, q_m, v_mps, (x0, pa, pb, pp), differential_on))
        idx = [0, 1, nb, nb + 1, nb + 2, nb + 3]
        steps = [1e-5, 1e-5, 1e-6, 1e2, 1e2, 1e2]
        n = len(idx)
        a = np.zeros((n, n))
        for j, (i, h) in enumerate(zip(idx, steps)):
            xp, xm = xs.copy(), xs.copy()
            xp[i] += h
            xm[i] -= h
            dp = np.array(plant_rhs(0.0, list(xp), (u0, differential_on), model))
            dm = np.array(plant_rhs(0.0, list(xm), (u0, differential_on), model))
            a[:, j] = (dp[idx] - dm[idx]) / (2 * h)
        # frozen in q: the stroke moves the operating point (0.1 m in 0.1 s at 1 m/s), so the position dependence of
        # the load and the volumes is a parameter of the schedule, not a small-signal feedback (q' = v stays)
        a[1:, 0] = 0.0
        hu = 1e-4
        dp = np.array(plant_rhs(0.0, list(xs), (u0 + hu, differential_on), model))
        dm = np.array(plant_rhs(0.0, list(xs), (u0 - hu, differential_on), model))
        b = ((dp[idx] - dm[idx]) / (2 * hu)).reshape(n, 1)
        c = np.zeros((4, n))                               # q, F_cyl, p_A, p_B
        c[0, 0] = 1.0
        c[1, 3], c[1, 4] = self.actuator.area_a_m2, -self.actuator.area_b_m2
        c[2, 3] = c[3, 4] = 1.0
        return a, b, c, op

    def _blocks(self, q_m, v_mps, mold_kg, differential_on):
        """The discrete blocks of the loop at an operating point: (ad, bd, c, op, kp, [(b, a) of E, PI, H],
        (dU/dp_A, dU/dp_B) of the feed-forward at the measured pressures)."""
        from clamp_controller.flowvalve import FlowFeedforward, HighPass1, scheduled_kp
        p = self.params
        t = p.sample_time_s
        a, b, c, op = self.linearise(q_m, v_mps, mold_kg, differential_on)
        _, pa, pb, _, _ = op
        ff = FlowFeedforward(self.actuator, t, compressibility=False)
        cmd = lambda pa_, pb_: ff.command(q_m, v_mps, pa_, pb_, differential_on)     # the drops at these pressures
        kp = scheduled_kp(p.fv_loop_gain, cmd(pa, pb).du_dv, p.fv_kp_min_v_per_mps, p.fv_kp_max_v_per_mps)
        # the feed-forward's pressure path (FlowFeedforward.drop_pressures): none with the differential (planned
        # drops), else the slopes of the command in the measured pressures through the correction's low pass
        dpa = dpb = 0.0
        if not differential_on:
            h = 1e3
            dpa = (cmd(pa + h, pb).valve_v - cmd(pa - h, pb).valve_v) / (2 * h)
            dpb = (cmd(pa, pb + h).valve_v - cmd(pa, pb - h).valve_v) / (2 * h)
        ad, bd = _zoh(a, b, t)
        est = make_estimator(p.estimator, t, p.stork_position_hz, p.stork_velocity_hz, p.svf_hz, p.svf_damping)
        hb, ha = HighPass1.transfer_function(p.fv_force_hp_hz, t)
        tfs = [est.transfer_function(t), pid_tf(kp, p.fv_tau_i_s, t),
               (-p.fv_force_feedback_v_per_n * np.array(hb), np.array(ha)),
               LowPass1.coefficients(p.fv_pressure_correction_hz, t)]
        return ad, bd, c, op, kp, a, tfs, (dpa, dpb)

    def _open_loop(self, ad, bd, c, tfs, ff_slopes, w):
        t = self.params.sample_time_s
        z = np.exp(1j * w * t)
        eye = np.eye(ad.shape[0])
        pl = np.array([c @ np.linalg.solve(zz * eye - ad, bd)[:, 0] for zz in z])   # (n_w, 4): q, F, p_A, p_B
        ev = lambda tf: np.polyval(tf[0], z) / np.polyval(tf[1], z)
        e_tf, c_tf, h_tf, lp_tf = tfs
        g = z ** (-self.io_delay_ticks) * (ev(c_tf) * ev(e_tf) * pl[:, 0] + ev(h_tf) * pl[:, 1]
                                           + ev(lp_tf) * (ff_slopes[0] * pl[:, 2] + ff_slopes[1] * pl[:, 3]))
        return -g

    def point(self, q_m, v_mps, mold_kg, differential_on, freq_rad_s=None) -> HydraulicLoopPoint:
        p = self.params
        t = p.sample_time_s
        ad, bd, c, (x0, pa, pb, pp, u0), kp, a, tfs, slopes = self._blocks(q_m, v_mps, mold_kg, differential_on)
        w = np.logspace(-1, math.log10(0.999 * math.pi / t), 6000) if freq_rad_s is None else freq_rad_s
        wc, pm, gm, wp = all_margins(w, self._open_loop(ad, bd, c, tfs, slopes, w))
        # closed loop: plant, measurement delay (q, F, p_A, p_B), estimator, PI, high pass, command delay
        (ae, be, ce, de), (ac, bc, cc, dc), (ah, bh, ch, dh), (al, bl, cl, dl) = (_ss(*tf) for tf in tfs)
        npl, ne, nc, nh, nl = ad.shape[0], ae.shape[0], ac.shape[0], ah.shape[0], al.shape[0]
        nd_out = self.io_delay_ticks - 1                   # command delay states beyond the ZOH step
        off = np.cumsum([0, npl, 4, ne, nc, nh, nl, nd_out])
        N = int(off[-1])
        A = np.zeros((N, N))
        P, M, E, C_, H, LP = (slice(off[i], off[i + 1]) for i in range(6))
        A[M, P] = c                                        # m_{k+1} = y_k
        mq, mf, mpa, mpb = (int(off[1]) + i for i in range(4))
        A[E, E] = ae
        A[E, mq] = be[:, 0]
        A[C_, E] = bc @ ce
        A[C_, C_] = ac
        A[C_, mq] = (bc @ de)[:, 0]
        A[H, H] = ah
        A[H, mf] = bh[:, 0]
        A[LP, LP] = al                                     # the correction low pass of slopes . (p_A, p_B)
        A[LP, mpa] = bl[:, 0] * slopes[0]
        A[LP, mpb] = bl[:, 0] * slopes[1]
        u_row = np.zeros(N)                                # U_k = PI(v_est) + H(F) + LP(slopes . (p_A, p_B))
        u_row[C_] = cc[0]
        u_row[E] = (dc @ ce)[0]
        u_row[mq] += (dc @ de)[0, 0]
        u_row[H] = ch[0]
        u_row[mf] += dh[0, 0]
        u_row[LP] = cl[0]
        u_row[mpa] += dl[0, 0] * slopes[0]
        u_row[mpb] += dl[0, 0] * slopes[1]
        if nd_out > 0:                                     # delay chain d1 <- U, d2 <- d1, ...; plant takes the last
            d0 = int(off[6])
            A[d0] = u_row
            for i in range(1, nd_out):
                A[d0 + i, d0 + i - 1] = 1.0
            A[P, d0 + nd_out - 1] = bd[:, 0]
        else:
            A[P] += np.outer(bd[:, 0], u_row)
        A[P, P] += ad
        zc = np.linalg.eigvals(A)
        keep = np.abs(zc - 1.0) > 1e-6
        radius = float(np.max(np.abs(zc[keep]))) if keep.any() else 0.0
        w_o, d_o = oil_column_mode(list(np.linalg.eigvals(a)), -1.0 / self.actuator.params.spool_time_constant_s)
        w_c, d_c = closed_loop_mode(zc, t, w_o)
        mass = float(self._model(mold_kg).tables.at(q_m).mass_kg)
        return HydraulicLoopPoint(q_m, mold_kg, v_mps, differential_on, mass, u0, pa, pb, kp, w_o / (2 * math.pi),
                                  d_o, w_c / (2 * math.pi), d_c, wc, pm, gm, wp, radius)

    def response(self, q_m, v_mps, mold_kg, differential_on, freq_rad_s=None):
        """(w, L(jw)) of :meth:`point` (the loop broken at the plant input)."""
        t = self.params.sample_time_s
        ad, bd, c, _, _, _, tfs, slopes = self._blocks(q_m, v_mps, mold_kg, differential_on)
        w = np.logspace(-1, math.log10(0.999 * math.pi / t), 2000) if freq_rad_s is None else freq_rad_s
        return w, self._open_loop(ad, bd, c, tfs, slopes, w)


class ReducedForce:
    """The cylinder force a steady motion (q, v, a = 0) needs on a PlantModel, before contact: F_cyl = -(1/2 M' v^2
    + c_chd v + c_lsp j^2 v) (the plant's eq. 4.2 terms at a = 0, read from its tables)."""

    def __init__(self, model):
        self.model = model

    def cylinder_force(self, q_m, v_mps):
        m = self.model
        row = m.tables.at(q_m)
        j = float(row.j)
        return -(0.5 * float(row.dmass_kg_per_m) * v_mps * v_mps + m.c_chd * v_mps + m.c_lsp * j * j * v_mps)


#: the closing stroke of the hydraulic analysis grid: (q [m], speed [m/s], differential) of the planned profile
HYDRAULIC_STROKE = ((1.5, -1.1, True), (1.2, -1.1, True), (0.9, -1.1, True), (0.6, -0.64, True), (0.3, -0.225, False))


def feasible_speed(loop: HydraulicLoop, q_m, v_mps, mold_kg, differential_on, valve_fraction: float = 0.95):
    """The planned speed, or where the steady motion needs more than ``valve_fraction`` of the full valve command
    (the valve, not the pump, limits: the heavy mold at j max on the fast stroke) the largest speed in steps of
    2 % below it that does not."""
    u_lim = valve_fraction * loop.actuator.full_opening_v
    v = v_mps
    for _ in range(60):
        try:
            if abs(loop.operating_point(q_m, v, mold_kg, differential_on)[4]) <= u_lim:
                return v
        except ControllerError:
            pass
        v *= 0.98
    raise ControllerError(f'hydraulic loop: no steady motion below {u_lim:g} V at q = {q_m} m, mold {mold_kg} kg')


def hydraulic_margin_table(spec=None, controller_values=None, hydraulic_params=None, stroke=HYDRAULIC_STROKE,
                           molds=ANALYSIS_MOLDS_KG):
    """HydraulicLoopPoints of the analysis grid (closing stroke at the planned speeds, :func:`feasible_speed`)."""
    if spec is None:
        from clamp_plant.spec import MachineSpec
        spec = MachineSpec.load()
    loop = HydraulicLoop(spec, controller_values, hydraulic_params)
    return [loop.point(q, feasible_speed(loop, q, v, m, d), m, d) for m in molds for q, v, d in stroke]
