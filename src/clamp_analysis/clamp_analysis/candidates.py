"""Library of candidate effects, one class per physical effect, each in the category of the CLI contract.

A candidate has named parameters with bounds and an initial value, and belongs to one residual channel:

- mechanics: `delta(prep, theta)` is the change of the inverse-dynamics cylinder force the effect causes
  for the measured motion. With a generalized force Q_e on q the model force becomes
  F_cyl = -(M a + 1/2 M' v^2 + friction - F_clamp j - Q_e) (eq. 4.2), so delta = Q_e for forces and
  delta = -(dM a + 1/2 dM' v^2) for mass errors.
- actuator: a stage of the actuator chain u -> deadband -> extra delay -> lag -> clip*gain(diff) -> + force
  terms (see `actuator_force`).

`fit(preps, channel, [(candidate, theta0), ...])` fits all parameters of the given effects jointly by
scipy.optimize.least_squares with bounds (a problem linear in the parameters converges in one
Gauss-Newton step, so linear candidates are solved exactly); the covariance is the HAC (Newey-West) sandwich
of `covariance` over the recordings' rows (the residual is correlated in time and the model misspecified),
giving 95 % confidence intervals. The friction candidates' regressors go through the measured force's
low-pass (`Candidate.prime`, `residuals.prepare`).
`to_effect(theta, mold_mass_kg)` turns a fitted candidate into a clamp_plant effect dict for the model file.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal

from .errors import FitError
from .residuals import delayed, effective_sample_size

V_EPS_MPS = 0.005


class Candidate:
    name = 'candidate'
    grid: tuple = ()               # alternative start vectors for the last (new) effect of a fit
    category = 'unexplained'
    channel = 'mechanics'
    pointwise = True               # delta at a sample needs that sample only (a fit may use the fit samples alone)
    stage = 0                      # actuator chain position
    param_names: tuple = ()
    units: tuple = ()
    x0: tuple = ()
    lower: tuple = ()
    upper: tuple = ()

    @property
    def n_params(self):
        return len(self.param_names)

    def delta(self, prep, theta):
        raise NotImplementedError

    def prime(self, prep):
        """Store on the full recording what `delta` needs of its whole time series (a low-passed regressor), so
        that a fit on the fit samples alone (`Prepared.subset`) still sees it. Default: nothing."""

    @staticmethod
    def smoothed_series(prep, key, make):
        """prep.comps[key], made (S applied to `make(prep)`, the measured force's low-pass) on the full
        recording the first time; a subset has it from its full recording (fit primes before subsetting)."""
        x = prep.comps.get(key)
        if x is None:
            if prep.extra.get('subset'):
                raise FitError(f'{key} was not primed before the recording was subset')
            x = prep.comps[key] = prep.smooth(make(prep))
        return x

    def params_dict(self, theta):
        return {f'{n}': float(t) for n, t in zip(self.param_names, theta)}

    def canonical(self, theta, se):
        """The one representation of a fitted (theta, se) (the model is the same for both)."""
        return theta, se

    def to_effect(self, theta, mold_mass_kg, spec):
        """{'class', 'parameters'} for clamp_plant.effects.effect_from_dict, or {'spec_changes': ...}."""
        return {'class': None, 'parameters': self.params_dict(theta)}


# ------------------------------------------------------------------------------------------- mechanics
class CoulombCrosshead(Candidate):
    name = 'coulomb_crosshead'
    category = 'coulomb_friction'
    param_names = ('force_n',)
    units = ('N',)
    x0, lower, upper = (1.0e3,), (0.0,), (3.0e5,)

    # the friction force is a step in sign(v): the measured force carries S(sign v), not sign(S v) (S the
    # low-pass of the force and the motion, residuals.prepare); the regressor is therefore S(tanh(v / v_eps))
    def prime(self, prep):
        self.smoothed_series(prep, 's_sign_v_crosshead', self._sign)

    @staticmethod
    def _sign(p):
        return np.tanh(p.comps['v_sign_mps'] / V_EPS_MPS)

    def delta(self, prep, theta):
        return -theta[0] * self.smoothed_series(prep, 's_sign_v_crosshead', self._sign)

    def to_effect(self, theta, mold_mass_kg, spec):
        return {'class': 'CoulombFriction', 'parameters': {'body': 'crosshead', 'force_n': float(theta[0]),
                                                             'v_eps_mps': V_EPS_MPS}}


class CoulombLsp(Candidate):
    """Dry friction of the LSP (+ mold) on its guides, proportional to its weight: F = mu (m_lsp + m_mold) g."""

    name = 'coulomb_lsp'
    category = 'coulomb_friction'
    param_names = ('friction_coefficient',)
    units = ('1',)
    x0, lower, upper = (0.01,), (0.0,), (1.0,)

    def __init__(self, spec):
        self.m_lsp = spec.bodies.lsp.mass_kg
        self.g = spec.friction.g_mps2

    @staticmethod
    def _lever_sign(p):
        j = p.comps['j']
        return j * np.tanh(j * p.comps['v_sign_mps'] / V_EPS_MPS)

    def prime(self, prep):
        self.smoothed_series(prep, 's_sign_v_lsp', self._lever_sign)

    def delta(self, prep, theta):
        fc = theta[0] * (self.m_lsp + prep.mold_mass_kg) * self.g
        return -fc * self.smoothed_series(prep, 's_sign_v_lsp', self._lever_sign)   # S(j sign(j v)), as above

    def to_effect(self, theta, mold_mass_kg, spec):
        fc = float(theta[0]) * (self.m_lsp + mold_mass_kg) * self.g
        return {'class': 'CoulombFriction', 'parameters': {'body': 'lsp', 'force_n': fc, 'v_eps_mps': V_EPS_MPS},
                'weight_proportional': {'force_n': float(theta[0])}}


class ViscousCrosshead(Candidate):
    name = 'viscous_crosshead'
    category = 'viscous_friction'
    param_names = ('coefficient_ns_per_m',)
    units = ('N s/m',)
    x0, lower, upper = (0.0,), (0.0,), (1.0e6,)          # friction >= 0

    def delta(self, prep, theta):
        return -theta[0] * prep.v_mps

    def to_effect(self, theta, mold_mass_kg, spec):
        return {'class': 'ViscousFriction', 'parameters': {'body': 'crosshead', 'coefficient_ns_per_m': float(theta[0])}}


class ViscousLsp(Candidate):
    name = 'viscous_lsp'
    category = 'viscous_friction'
    param_names = ('coefficient_ns_per_m',)
    units = ('N s/m',)
    x0, lower, upper = (0.0,), (0.0,), (1.0e6,)          # friction >= 0

    def delta(self, prep, theta):
        j = prep.comps['j']
        return -theta[0] * j * j * prep.v_mps

    def to_effect(self, theta, mold_mass_kg, spec):
        return {'class': 'ViscousFriction', 'parameters': {'body': 'lsp', 'coefficient_ns_per_m': float(theta[0])}}


class StribeckCrosshead(Candidate):
    name = 'stribeck_crosshead'
    category = 'stribeck_friction'
    param_names = ('coulomb_n', 'static_n', 'stribeck_velocity_mps')
    units = ('N', 'N', 'm/s')
    x0, lower, upper = (1.0e3, 2.0e3, 0.05), (0.0, 0.0, 0.002), (3.0e5, 6.0e5, 0.5)
    pointwise = False              # S over the whole series (the friction is nonlinear in v: S after it)

    def delta(self, prep, theta):
        fc, fs, vs = theta
        v = prep.v_mps
        sign = prep.memo(('tanh', 'crosshead'), lambda: np.tanh(prep.comps['v_sign_mps'] / V_EPS_MPS))
        return prep.smooth(-(fc + (fs - fc) * np.exp(-(v / vs) ** 2)) * sign)

    def to_effect(self, theta, mold_mass_kg, spec):
        return {'class': 'StribeckFriction', 'parameters': {
            'body': 'crosshead', 'coulomb_n': float(theta[0]), 'static_n': float(theta[1]),
            'stribeck_velocity_mps': float(theta[2]), 'v_eps_mps': V_EPS_MPS}}


class StretchFrictionCandidate(Candidate):
    """Coulomb friction on a located stretch of one body's coordinate (a rough patch of a guide):
    Q = -F_c w(x) sign(v_body) lever, x the crosshead's q (lever 1) or the LSP's x_lsp (lever j); the stretch
    [x_from, x_to] is fitted (start: the best stretch of bins of the current residual, F_c >= 0 by
    non-negative least squares per stretch), the window is clamp_plant's `stretch_window` (one copy)."""

    category = 'position_dependent_friction'
    param_names = ('force_n', 'x_from_m', 'x_to_m')
    units = ('N', 'm', 'm')
    edge_m = 0.005
    n_bins = 40

    def __init__(self, spec, coordinate: str):
        from clamp_plant.kinematics import Kinematics
        self.coordinate = coordinate
        self.name = f'stretch_friction_{coordinate}'
        stroke = spec.cylinder.stroke_m
        if coordinate == 'crosshead':
            x_lo, x_hi = 0.0, stroke
        else:
            kin = Kinematics(spec.geometry)
            xs = [kin.lsp_position(q) for q in np.linspace(0.0, stroke, 60)]
            x_lo, x_hi = min(xs), max(xs)
        self.x_range = (x_lo, x_hi)
        self.x0 = (1.0e3, x_lo + 0.25 * (x_hi - x_lo), x_lo + 0.5 * (x_hi - x_lo))
        self.lower = (0.0, x_lo, x_lo)
        self.upper = (3.0e5, x_hi, x_hi)

    def coord(self, prep):
        """(x, v_body, lever) of the body along the recording."""
        if self.coordinate == 'crosshead':
            return prep.q_m, prep.comps['v_sign_mps'], 1.0
        j = prep.comps['j']
        return prep.comps['x_lsp_m'], j * prep.comps['v_sign_mps'], j

    pointwise = False              # S over the whole series (window and sign are nonlinear: S after them)

    def delta(self, prep, theta):
        from clamp_plant.effects import stretch_window
        x, vb, lever = self.coord(prep)
        w = stretch_window(x, theta[1], theta[2], self.edge_m, tanh=np.tanh)
        # the sign term does not depend on theta: made once per recording (the same values)
        sign = prep.memo(('tanh', self.coordinate), lambda: np.tanh(vb / V_EPS_MPS))
        return prep.smooth(-theta[0] * w * sign * lever)

    def params_dict(self, theta):
        lo, hi = sorted((float(theta[1]), float(theta[2])))
        return {'force_n': float(theta[0]), 'coordinate': self.coordinate, 'x_from_m': lo, 'x_to_m': hi}

    def canonical(self, theta, se):
        if theta[1] > theta[2]:          # the window takes its ends in either order: keep x_from < x_to
            theta, se = np.array(theta, float)[[0, 2, 1]], np.array(se, float)[[0, 2, 1]]
        return theta, se

    def initial(self, preps, residuals, sel):
        """Start vector from the residual the other effects leave: for every stretch of bins [i, k] of the
        coordinate, the non-negative LS force and its SSE reduction (r.g)^2 / g.g from per-bin sums."""
        x_lo, x_hi = self.x_range
        edges = np.linspace(x_lo, x_hi, self.n_bins + 1)
        rg = np.zeros(self.n_bins)
        gg = np.zeros(self.n_bins)
        for p, r, s in zip(preps, residuals, sel):
            x, vb, lever = self.coord(p)
            g = -(np.tanh(vb / V_EPS_MPS) * lever * np.ones_like(x))[s]
            b = np.clip(np.digitize(x[s], edges) - 1, 0, self.n_bins - 1)
            rg += np.bincount(b, weights=r * g, minlength=self.n_bins)
            gg += np.bincount(b, weights=g * g, minlength=self.n_bins)
        crg = np.concatenate([[0.0], np.cumsum(rg)])
        cgg = np.concatenate([[0.0], np.cumsum(gg)])
        best = (0.0, None)
        for i in range(self.n_bins):
            a = crg[i + 1:] - crg[i]
            d = cgg[i + 1:] - cgg[i]
            ok = (a > 0.0) & (d > 0.0)
            if not np.any(ok):
                continue
            gain = np.where(ok, a * a / np.where(d > 0, d, 1.0), 0.0)
            k = int(np.argmax(gain))
            if gain[k] > best[0]:
                best = (float(gain[k]), (float(a[k] / d[k]), edges[i], edges[i + k + 1]))
        if best[1] is None:
            return np.asarray(self.x0, dtype=float)
        return np.asarray(best[1], dtype=float)

    def to_effect(self, theta, mold_mass_kg, spec):
        d = self.params_dict(theta)
        return {'class': 'StretchFriction', 'parameters': {
            'coordinate': self.coordinate, 'force_n': d['force_n'], 'x_from_m': d['x_from_m'],
            'x_to_m': d['x_to_m'], 'v_eps_mps': V_EPS_MPS, 'edge_m': self.edge_m}}


class MassErrorCandidate(Candidate):
    """Mass errors of the crosshead and of the LSP (reflected with j^2). Bounded so that each body keeps a
    mass > 0: the lower bounds are clamp_plant's MassError limits (-3000 kg of the 3500 kg crosshead,
    -14000 kg of the 14680 kg LSP)."""

    name = 'mass_error'
    category = 'mass_error'
    param_names = ('crosshead_kg', 'lsp_kg')
    units = ('kg', 'kg')
    x0, lower, upper = (0.0, 0.0), (-3000.0, -14000.0), (20000.0, 40000.0)

    def delta(self, prep, theta):
        j, dj = prep.comps['j'], prep.comps['dj_per_m']
        v, a = prep.v_mps, prep.a_mps2
        # dM = dm_chd + dm_lsp j^2, dM' = 2 dm_lsp j j'
        return -(theta[0] * a + theta[1] * (j * j * a + j * dj * v * v))

    def to_effect(self, theta, mold_mass_kg, spec):
        return {'class': 'MassError', 'parameters': {'crosshead_kg': float(theta[0]), 'lsp_kg': float(theta[1])}}


def _contact_force(contact, x_lsp, v_lsp, a=None, b=None, x_c=None):
    """clamp_plant's ClampContact law over arrays (`force_array`, the plant's own law), for a copy of
    `contact` with a, b, x_c replaced."""
    c = copy.copy(contact)
    if a is not None:
        c.a = a
    if b is not None:
        c.b = b
    if x_c is not None:
        c.contact_position_m = x_c
    return c.force_array(x_lsp, v_lsp)


class StiffnessError(Candidate):
    """Scale of the frame/toggle (linear) stiffness and of the die-kiss stiffness K (eq. 2.4), with the mold
    height re-adjusted so that the static clamp force at the lock position stays at the set point."""

    name = 'stiffness_error'
    category = 'stiffness_error'
    param_names = ('linear_stiffness_scale', 'die_kiss_stiffness_scale')
    units = ('1', '1')
    x0, lower, upper = (1.0, 1.0), (0.05, 0.05), (20.0, 1000.0)

    def contact(self, prep, s_lin, s_dk):
        c = prep.inverse.contact
        a = c.a / (s_dk * s_dk)
        b = c.b / s_lin
        f_set = c.clamp_force_setpoint_n
        x_lock = c.contact_position_m - c.interference(f_set)
        x_c = x_lock + b * f_set + a * f_set * f_set
        j = prep.comps['j']
        return _contact_force(c, prep.comps['x_lsp_m'], j * prep.v_mps, a, b, x_c)

    def delta(self, prep, theta):
        f_new = self.contact(prep, theta[0], theta[1])
        return (f_new - prep.comps['clamp_force_n']) * prep.comps['j']

    def to_effect(self, theta, mold_mass_kg, spec):
        c = spec.compliance
        return {'class': None, 'spec_changes': {
            'compliance.die_kiss_stiffness': c.die_kiss_stiffness * float(theta[1]),
            'compliance.linear_stiffness_scale': float(theta[0])}, 'parameters': self.params_dict(theta)}


class ContactOffset(Candidate):
    """Clearance/backlash in the clamp chain (APL adjustment, App. A): the contact starts `offset_m` later
    in x_lsp than the mold height adjustment assumes (no re-adjustment)."""

    name = 'contact_offset'
    category = 'clearance_backlash'
    param_names = ('offset_m',)
    units = ('m',)
    x0, lower, upper = (0.0,), (0.0,), (0.01,)          # a clearance: >= 0

    def delta(self, prep, theta):
        c = prep.inverse.contact
        j = prep.comps['j']
        f_new = _contact_force(c, prep.comps['x_lsp_m'] + theta[0], j * prep.v_mps)
        return (f_new - prep.comps['clamp_force_n']) * j

    def to_effect(self, theta, mold_mass_kg, spec):
        return {'class': None, 'spec_changes': {'contact_offset_m': float(theta[0])},
                'parameters': self.params_dict(theta)}


class AplClearanceCandidate(Candidate):
    """Clearance of the APL adjustment (clamp_plant.effects.AplClearance, section 2.4.2, App. A): the APL (a
    body of the spec's mass) shifts by x_apl in [0, clearance] towards the mold while the total force on it
    (eq. 2.7, from the measured motion: F_APL = -p_u a + p_uu v^2 + F_clamp - friction_x, as the plant's
    output) pulls it forward, m_apl x_apl'' = -F_APL, stops inelastic; the shift adds clamp interference,
    Q = (F_clamp(x_lsp - x_apl) - F_clamp(x_lsp)) j."""

    name = 'apl_clearance'
    category = 'clearance_backlash'
    pointwise = False              # the APL's motion integrates the force history
    param_names = ('clearance_m',)
    units = ('m',)
    x0, lower, upper = (0.001,), (0.0,), (0.01,)          # a clearance: >= 0
    grid = tuple((c,) for c in (0.0005, 0.001, 0.002, 0.004, 0.008))

    def __init__(self, spec):
        self.m_apl = spec.bodies.apl.mass_kg

    def apl_force(self, prep):
        f = prep.extra.get('apl_force_n')
        if f is None:
            inv = prep.inverse
            t = inv.terms(prep.q_m)
            v, a, j = prep.v_mps, prep.a_mps2, prep.comps['j']
            f = -t['p_u'] * a + t['p_uu'] * v * v + prep.comps['clamp_force_n'] - (inv.c_chd * v + inv.c_lsp * j * v)
            prep.extra['apl_force_n'] = f
        return f

    step_samples = 4                       # the APL's integration step: 4 samples (its motion is slow)

    def shift(self, prep, clearance_m):
        f = self.apl_force(prep)
        m = self.step_samples
        n = f.size
        nb = -(-n // m)
        fb = np.concatenate([f, np.repeat(f[-1:], nb * m - n)]).reshape(nb, m).mean(axis=1)
        acc = (-fb / self.m_apl).tolist()
        dt = m / prep.fs_hz
        out = [0.0] * nb
        x = xd = 0.0
        c = float(clearance_m)
        for k in range(nb):                # exact for the step's mean force, between inelastic stops
            x += dt * xd + 0.5 * dt * dt * acc[k]
            xd += dt * acc[k]
            if x < 0.0:
                x, xd = 0.0, (xd if xd > 0.0 else 0.0)
            elif x > c:
                x, xd = c, (xd if xd < 0.0 else 0.0)
            out[k] = x
        tb = (np.arange(nb) + 1.0) * m - 1.0          # state at the end of each step
        return np.interp(np.arange(n, dtype=float), tb, np.asarray(out), left=0.0)

    def delta(self, prep, theta):
        sh = self.shift(prep, theta[0])
        j = prep.comps['j']
        if not np.any(sh > 0.0):
            return np.zeros(sh.size)
        f_new = _contact_force(prep.inverse.contact, prep.comps['x_lsp_m'] - sh, j * prep.v_mps)
        return (f_new - prep.comps['clamp_force_n']) * j

    def to_effect(self, theta, mold_mass_kg, spec):
        return {'class': 'AplClearance', 'parameters': {'clearance_m': float(theta[0]), 'apl_mass_kg': self.m_apl}}


# -------------------------------------------------------------------------------------------- actuator
class ActuatorCandidate(Candidate):
    channel = 'actuator'

    def command(self, prep, u, theta):          # stage < 3: transform the command
        return u

    def gain_scale(self, prep, theta):          # stage 3
        return 1.0

    def force_term(self, prep, u_eff, theta):   # stage 4
        return 0.0

    def to_effect(self, theta, mold_mass_kg, spec):
        """Candidates without a clamp_plant effect class become actuator parameters (HydraulicActuator)."""
        return {'class': None, 'actuator_parameters': {self.name: self.params_dict(theta)},
                'parameters': self.params_dict(theta)}


class TransportDelayCandidate(ActuatorCandidate):
    name = 'transport_delay'
    category = 'transport_delay'
    stage = 1
    param_names = ('delay_s',)
    units = ('s',)
    x0, lower, upper = (0.005,), (0.0,), (0.15,)
    grid = tuple((d,) for d in np.arange(0.0, 0.1001, 0.004))

    def command(self, prep, u, theta):
        d = theta[0] * prep.fs_hz
        k = np.arange(u.size, dtype=float)
        return np.interp(k - d, k, u)

    def to_effect(self, theta, mold_mass_kg, spec):
        return {'class': 'TransportDelay', 'parameters': {'delay_steps': int(round(theta[0] * 1000.0))}}


class ValveDeadbandCandidate(ActuatorCandidate):
    name = 'valve_deadband'
    category = 'valve_deadband'
    stage = 0
    param_names = ('deadband_v',)
    units = ('V',)
    x0, lower, upper = (0.2,), (0.0,), (4.0,)
    grid = tuple((d,) for d in (0.05, 0.2, 0.5, 1.0, 1.5, 2.5))

    def command(self, prep, u, theta):
        db = theta[0]
        a = np.abs(u)
        return np.where(a <= db, 0.0, np.sign(u) * (a - db) * 10.0 / (10.0 - db))

    def to_effect(self, theta, mold_mass_kg, spec):
        return {'class': 'ValveDeadband', 'parameters': {'deadband_v': float(theta[0])}}


class ActuatorLagCandidate(ActuatorCandidate):
    name = 'actuator_lag'
    category = 'actuator_lag'
    stage = 2
    param_names = ('tau_s',)
    units = ('s',)
    x0, lower, upper = (0.01,), (1e-4,), (0.5,)
    grid = tuple((d,) for d in (0.002, 0.005, 0.01, 0.02, 0.05, 0.1))

    def command(self, prep, u, theta):
        alpha = math.exp(-1.0 / (prep.fs_hz * theta[0]))
        y, _ = signal.lfilter([1.0 - alpha], [1.0, -alpha], u, zi=[alpha * u[0]])
        return y

    def to_effect(self, theta, mold_mass_kg, spec):
        return {'class': 'ActuatorLag', 'parameters': {'tau_s': float(theta[0])}}


class DifferentialGainCandidate(ActuatorCandidate):
    name = 'differential_gain'
    category = 'differential_circuit_gain'
    stage = 3
    param_names = ('scale',)
    units = ('1',)
    x0, lower, upper = (1.0,), (0.1,), (3.0,)

    def gain_scale(self, prep, theta):
        return np.where(delayed(prep.differential_on, prep.command_delay), theta[0], 1.0)

    def to_effect(self, theta, mold_mass_kg, spec):
        return {'class': 'DifferentialGainError', 'parameters': {'scale': float(theta[0])}}


class ValvePressureFlowCandidate(ActuatorCandidate):
    """Orifice pressure drop (Q = K u sqrt(dp)): the force the valve can deliver falls with the flow the
    motion demands, dF = -k v|v| / u_eff^2 (sign: against the motion), u_eff >= 0.5 V."""

    name = 'valve_pressure_flow'
    category = 'valve_pressure_flow'
    stage = 4
    param_names = ('k_n_v2_s2_per_m2',)
    units = ('N V^2 s^2/m^2',)
    x0, lower, upper = (0.0,), (0.0,), (1.0e8,)

    def force_term(self, prep, u_eff, theta):
        ue = np.maximum(np.abs(u_eff), 0.5)
        return theta[0] * prep.v_mps * np.abs(prep.v_mps) / (ue * ue)


class PumpFlowLimitCandidate(ActuatorCandidate):
    """Pump flow limit: when the flow A_eff |v| exceeds Q_max the pressure collapses, the force falls by
    k (A_eff |v| - Q_max) against the motion."""

    name = 'pump_flow_limit'
    category = 'pump_flow_limit'
    stage = 4
    param_names = ('max_flow_m3s', 'k_n_s_per_m3')
    units = ('m^3/s', 'N s/m^3')
    x0, lower, upper = (0.015, 0.0), (0.001, 0.0), (0.05, 1.0e9)
    grid = tuple((qm, k) for qm in (0.003, 0.006, 0.01, 0.015, 0.02) for k in (1e6, 1e7))

    def __init__(self, spec):
        self.a_a = spec.cylinder.area_a_m2
        self.a_b = spec.cylinder.area_b_m2

    def force_term(self, prep, u_eff, theta):
        dif = delayed(prep.differential_on, prep.command_delay)
        area = np.where(dif, self.a_a - self.a_b, self.a_a)
        flow = area * np.abs(prep.v_mps)
        return theta[1] * np.maximum(flow - theta[0], 0.0) * np.sign(prep.v_mps)


class HydraulicComplianceCandidate(ActuatorCandidate):
    """Oil compliance: the force follows the command with a first-order lag whose time constant grows with
    the oil volume of chamber A, tau = c V_A(q), V_A = A_A (q_end - q) + V_0 (V_0 = 10 % of full)."""

    name = 'hydraulic_compliance'
    category = 'hydraulic_compliance'
    stage = 2
    param_names = ('tau_per_m3_s',)
    units = ('s/m^3',)
    x0, lower, upper = (0.2,), (1e-3,), (20.0,)

    def __init__(self, spec):
        self.a_a = spec.cylinder.area_a_m2
        self.q_end = spec.cylinder.stroke_m

    def command(self, prep, u, theta):
        vol = self.a_a * (self.q_end - prep.q_m) + 0.1 * self.a_a * self.q_end
        tau = np.maximum(theta[0] * vol, 1e-4)
        alpha = np.exp(-1.0 / (prep.fs_hz * tau))
        return varying_lag(u, alpha)


def varying_lag(u, alpha):
    """y[k] = alpha[k] y[k-1] + (1 - alpha[k]) u[k], y[-1] = u[0]: a first-order lag with a time-varying pole
    (a recursion: on plain floats, faster than any block-vectorised form measured for 6500 samples)."""
    al = np.asarray(alpha, dtype=float).tolist()
    ul = np.asarray(u, dtype=float).tolist()
    y = [0.0] * len(ul)
    s = ul[0]
    for k in range(len(ul)):
        a = al[k]
        s = a * s + (1.0 - a) * ul[k]
        y[k] = s
    return np.asarray(y)


def library(spec):
    """All candidates (fresh instances)."""
    return [CoulombCrosshead(), CoulombLsp(spec), ViscousCrosshead(), ViscousLsp(), StribeckCrosshead(),
            StretchFrictionCandidate(spec, 'lsp'), StretchFrictionCandidate(spec, 'crosshead'),
            MassErrorCandidate(), StiffnessError(), ContactOffset(), AplClearanceCandidate(spec),
            TransportDelayCandidate(), ValveDeadbandCandidate(), ActuatorLagCandidate(),
            DifferentialGainCandidate(), ValvePressureFlowCandidate(), PumpFlowLimitCandidate(spec),
            HydraulicComplianceCandidate(spec)]


# (accepted effects, the simpler model that may replace them): a supermodel -> its special case; look-alikes
# that share one physical effect between them -> either one alone (validate._simplify)
REDUCTIONS = (
    (('stribeck_crosshead',), 'coulomb_crosshead'),
    (('stretch_friction_lsp', 'stretch_friction_crosshead'), 'stretch_friction_lsp'),
    (('stretch_friction_lsp', 'stretch_friction_crosshead'), 'stretch_friction_crosshead'),
)


# ---------------------------------------------------------------------------------------- model eval
def actuator_force(prep, spec, effects):
    """Thesis actuator (Table 2-2) with the actuator-channel effects applied in chain order."""
    cyl = spec.cylinder
    u = delayed(prep.valve_v, prep.command_delay).astype(float)
    effects = sorted(effects, key=lambda e: e[0].stage)
    chain = [(c, np.asarray(th, dtype=float)) for c, th in effects if c.stage < 3]
    if chain:                # the command chain, kept per exact parameters (`whole_series_delta`'s reasons)

        def command(u=u):
            for c, th in chain:
                u = c.command(prep, u, th)
            return u
        u = prep.memo(('command chain',) + tuple((c, th.tobytes()) for c, th in chain), command)
    gain = np.where(delayed(prep.differential_on, prep.command_delay), cyl.gain_differential_n_per_v,
                    cyl.gain_n_per_v)
    for c, th in effects:
        if c.stage == 3:
            gain = gain * c.gain_scale(prep, th)
    u_c = np.clip(u, -cyl.input_limit_v, cyl.input_limit_v)
    f = u_c * gain
    for c, th in effects:
        if c.stage == 4:
            f = f + c.force_term(prep, u_c, th)
    return prep.smooth(f)          # the same zero-phase smoothing as the measured force


def whole_series_delta(prep, c, theta):
    """c.delta(prep, theta) of a whole-series (not pointwise) candidate, kept on the recording per exact theta
    (`Prepared.memo`): a fit's finite-difference Jacobian steps every other effect's parameters with this one's
    unchanged, and a new candidate's fit starts from the current model's values; the low-pass of the Stribeck and
    stretch regressors and the APL's integration are then run once per distinct theta, not once per evaluation.
    A hit is the very array the call would return (the key is theta's bytes)."""
    th = np.asarray(theta, dtype=float)
    return prep.memo((c, th.tobytes()), lambda: c.delta(prep, th))


def mechanics_force_at(prep, sub, idx, effects):
    """model_force(prep, .., 'mechanics', effects)[idx], with the pointwise effects evaluated on `sub`
    (prep.subset(idx), primed) alone: the same sum, term by term in the same order, at those samples."""
    f = sub.force_model_n.copy()
    for c, th in effects:
        f = f + (c.delta(sub, th) if c.pointwise else whole_series_delta(prep, c, th)[idx])
    return f


def model_force(prep, spec, channel, effects):
    if channel == 'mechanics':
        f = prep.force_model_n.copy()
        for c, th in effects:
            f = f + (c.delta(prep, th) if c.pointwise or prep.extra.get('subset') else whole_series_delta(prep, c, th))
        return f
    return actuator_force(prep, spec, effects)


@dataclass
class FitResult:
    thetas: list              # per effect, np.ndarray
    stderr: list              # per effect, np.ndarray
    cost: float
    n_samples: int
    n_eff: float
    cov: np.ndarray = None    # joint covariance of all parameters (concatenated in effect order), SI units
    jac: np.ndarray = None    # Jacobian of the residual [kN per unit] at the optimum (fit order)
    resid: np.ndarray = None  # residual [kN] at the optimum, the recordings' rows one after another
    segments: tuple = ()      # rows per recording in `resid`


def fit(preps, spec, channel, effects, decimation: int = 5, max_nfev: int = 60,
        split_pointwise: bool = True, uncertainty: bool = True) -> FitResult:
    """Joint bounded least squares of all parameters of `effects` [(candidate, theta0)] on `preps`.
    `split_pointwise`: in a mechanics fit with whole-series effects, evaluate the pointwise ones at the fit
    samples alone (the same values; False: every effect on the whole recording, the reference path).
    `uncertainty` False: no covariance (cov and stderr NaN; the fitted values the same), for the cross-validation
    fits, which keep only the values."""
    if not effects:
        raise FitError('fit needs at least one effect')
    cands = [c for c, _ in effects]
    sizes = [c.n_params for c in cands]
    x0 = np.concatenate([np.asarray(t, dtype=float) for _, t in effects])
    lo = np.concatenate([np.asarray(c.lower, dtype=float) for c in cands])
    hi = np.concatenate([np.asarray(c.upper, dtype=float) for c in cands])
    x0 = np.clip(x0, lo, hi)
    span = hi - lo
    x0 = np.where(x0 <= lo, lo + 1e-6 * span, np.where(x0 >= hi, hi - 1e-6 * span, x0))
    scale = np.maximum(np.abs(x0), 1e-3 * span)
    sel = [np.flatnonzero(p.mask)[::decimation] for p in preps]
    n = sum(s.size for s in sel)
    if n < 10 * x0.size:
        raise FitError(f'only {n} samples for {x0.size} parameters')
    mixed = None                   # per recording: its fit samples alone, for the pointwise effects of a mixed fit
    if channel == 'mechanics' and all(c.pointwise for c in cands):     # evaluate on the fit samples only
        for p in preps:
            for c in cands:
                c.prime(p)
        preps = [p.subset(s) for p, s in zip(preps, sel)]
        sel = [np.arange(s.size) for s in sel]
    elif channel == 'mechanics' and split_pointwise:
        # the pointwise effects' deltas at the fit samples alone, the others' on the whole recording taken there:
        # each sample's value is the one of the whole-recording evaluation (`mechanics_force_at`)
        for p in preps:
            for c in cands:
                if c.pointwise:
                    c.prime(p)
        mixed = [p.subset(s) for p, s in zip(preps, sel)]

    def split(x):
        out, k = [], 0
        for s in sizes:
            out.append(x[k:k + s])
            k += s
        return out

    def resid(x):
        th = split(x)
        parts = []
        for i, (p, s) in enumerate(zip(preps, sel)):
            if mixed is not None:
                parts.append(mixed[i].force_n - mechanics_force_at(p, mixed[i], s, list(zip(cands, th))))
            else:
                f = model_force(p, spec, channel, list(zip(cands, th)))
                parts.append((p.force_n - f)[s])
        return np.concatenate(parts) * 1e-3        # kN: better conditioned

    last = cands[-1]
    if hasattr(last, 'initial'):   # a start from the residual the other effects leave (a located stretch)
        k0 = x0.size - last.n_params
        th = split(x0)
        rest = [(p.force_n - model_force(p, spec, channel, list(zip(cands[:-1], th[:-1]))))[s]
                for p, s in zip(preps, sel)]
        x0[k0:] = np.clip(last.initial(preps, rest, sel), lo[k0:], hi[k0:])
        scale = np.maximum(np.abs(x0), 1e-3 * span)
    if last.grid:                  # multi-start over the new effect's grid (non-convex: delay, deadband, ...)
        k0 = x0.size - last.n_params
        best = (float(np.sum(resid(x0) ** 2)), x0)
        for g in last.grid:
            xg = x0.copy()
            xg[k0:] = np.clip(np.asarray(g, dtype=float), lo[k0:], hi[k0:])
            cost = float(np.sum(resid(xg) ** 2))
            if cost < best[0]:
                best = (cost, xg)
        x0 = best[1]
        scale = np.maximum(np.abs(x0), 1e-3 * span)
    res = optimize.least_squares(resid, x0, bounds=(lo, hi), x_scale=scale, method='trf',
                                 max_nfev=max_nfev * x0.size, diff_step=1e-4)
    if uncertainty:
        cov, se = covariance(res.jac, res.fun, segments=[x.size for x in sel])
    else:
        cov, se = np.full((x0.size, x0.size), np.nan), np.full(x0.size, np.nan)
    xs, ses, k = [], [], 0
    perm = []
    for c, n in zip(cands, sizes):
        th, sd = c.canonical(res.x[k:k + n], se[k:k + n])
        xs.append(np.asarray(th, float))
        ses.append(np.asarray(sd, float))
        idx = np.arange(k, k + n)
        if n == 3 and res.x[k + 1] > res.x[k + 2] and th[1] <= th[2] and c.name.startswith('stretch_friction'):
            idx = idx[[0, 2, 1]]
        perm.extend(idx)
        k += n
    perm = np.asarray(perm)
    cov = cov[np.ix_(perm, perm)]
    r = res.fun
    n_eff = min(effective_sample_size(r, 100), float(r.size)) if r.size > 20 else float(r.size)
    return FitResult(xs, ses, float(r @ r) * 1e6, int(r.size), float(n_eff), cov, res.jac, r,
                     tuple(x.size for x in sel))


def hac_bandwidth(scores, segments) -> int:
    """Andrews' (1991) AR(1) plug-in bandwidth of the Bartlett kernel for the score series `scores` (rows:
    samples, columns: parameters), its AR(1) coefficients estimated within the segments (no lag across two
    recordings): L = 1.1447 (alpha n)^(1/3), alpha = sum 4 rho^2 s^4 / ((1-rho)^6 (1+rho)^2) /
    sum s^4 / (1-rho)^4; capped at the longest segment."""
    g = np.asarray(scores, dtype=float)
    n, k = g.shape
    num = den = 0.0
    for a in range(k):
        x0, x1 = [], []
        i = 0
        for m in segments:
            x = g[i:i + m, a]
            i += m
            if m > 2:
                x0.append(x[:-1])
                x1.append(x[1:])
        if not x0:
            continue
        x0, x1 = np.concatenate(x0), np.concatenate(x1)
        xx = float(x0 @ x0)
        if xx <= 0.0:
            continue
        rho = min(max(float(x0 @ x1) / xx, -0.99), 0.99)
        s2 = float(np.mean((x1 - rho * x0) ** 2))
        num += 4.0 * rho * rho * s2 * s2 / ((1.0 - rho) ** 6 * (1.0 + rho) ** 2)
        den += s2 * s2 / (1.0 - rho) ** 4
    alpha = num / den if den > 0.0 else 0.0
    return int(min(max(segments) - 1, math.ceil(1.1447 * (alpha * n) ** (1.0 / 3.0))))


def hac_meat(scores, segments, bandwidth: int) -> np.ndarray:
    """Newey-West long-run covariance of the scores: sum over segments of sum_{|l| <= L} (1 - |l|/(L+1)) Gamma_l,
    Gamma_l = sum_t g_t g_{t+l}^T within the segment (lags never cross from one recording into the next)."""
    g = np.asarray(scores, dtype=float)
    k = g.shape[1]
    S = np.zeros((k, k))
    i = 0
    for m in segments:
        x = g[i:i + m]
        i += m
        S += x.T @ x
        for lag in range(1, min(bandwidth, m - 1) + 1):
            w = 1.0 - lag / (bandwidth + 1.0)
            G = x[:-lag].T @ x[lag:]
            S += w * (G + G.T)
    return S


def fixed_b_scale(bandwidth: int, segment_rows: float) -> float:
    """(c(b) / 1.96)^2: the factor that makes +-1.96 se of a Bartlett HAC covariance the 95 % interval of
    fixed-b inference (Kiefer & Vogelsang 2005, the Bartlett kernel's two-sided 5 % critical value
    c(b) = 1.96 + 2.9694 b + 0.4160 b^2 - 0.5324 b^3, b = M / T with M = L + 1 the kernel's width and T the rows
    of a segment). The plain 1.96 takes the HAC estimate as exact, which under-covers when the bandwidth is a
    sizeable part of the recording (persistent scores: the case of an equation-error residual)."""
    b = min(1.0, (bandwidth + 1.0) / max(float(segment_rows), 1.0))
    c = 1.96 + 2.9694 * b + 0.4160 * b * b - 0.5324 * b ** 3
    return (c / 1.96) ** 2


def covariance(jac, resid, scale=None, segments=None):
    """(cov, se) of a least-squares fit from its Jacobian and residual (the residual's unit squared times the
    parameters' per unit). The residual of an equation-error fit is correlated in time (the smoothing window,
    the slow structure a misspecified model leaves) and it is not independent of the regressors, so the naive
    s^2 (J^T J)^-1 is far too narrow (a recovery study covered the truth 32 % of the time with it): the
    covariance is the HAC (Newey-West) sandwich (J^T J)^-1 S (J^T J)^-1, S the Bartlett-weighted long-run
    covariance of the scores g_t = J_t r_t within each segment (`segments`: the rows per recording, in order;
    default one), bandwidth by Andrews' AR(1) plug-in (`hac_bandwidth`), times n / (n - k), scaled so that
    +-1.96 se is the fixed-b 95 % interval (`fixed_b_scale`; the covariance's correlations are unchanged). A parameter the
    data do not determine (zero Jacobian column, e.g. at a bound) gets se = inf. ``scale``: the parameters'
    typical sizes (e.g. their bound widths); the inverse and the zero-column test are taken in the parameters
    divided by them, so that parameters in units of very different size (s beside Pa) are neither taken for
    undetermined nor cut by the pseudo-inverse's cut-off."""
    r = np.asarray(resid, dtype=float)
    J = np.asarray(jac, dtype=float)
    k = J.shape[1]
    n = r.size
    segments = [n] if segments is None else [int(m) for m in segments]
    if sum(segments) != n:
        raise FitError(f'segments {segments} do not add up to the {n} residual rows')
    sc = np.ones(k) if scale is None else np.asarray(scale, dtype=float)
    try:
        Js = J * sc                                       # in the scaled parameters theta / scale
        jtj = Js.T @ Js
        bread = np.linalg.pinv(jtj)
        g = Js * r[:, None]
        L = hac_bandwidth(g, segments)
        S = hac_meat(g, segments, L) * n / max(1, n - k)
        cov = bread @ S @ bread * np.outer(sc, sc) * fixed_b_scale(L, n / len(segments))
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
        d = np.diag(jtj)
        weak = d <= 1e-12 * max(float(np.max(d)), 1e-300)
        se[weak] = np.inf
        cov[weak, :] = np.nan
        cov[:, weak] = np.nan
    except np.linalg.LinAlgError:
        cov = np.full((k, k), np.nan)
        se = np.full(k, np.nan)
    return cov, se
