"""The two residual channels and their statistics.

Mechanics: r_m = F_meas - F_inv(q, v, a). F_meas = p_A A_A - p_B A_B (eq. 2.5) from the chamber
pressures; F_inv is the detailed inverse dynamics (clamp_plant.reduced.InverseModel, eq. 4.2 corrected)
for the measured motion (v, a by Savitzky-Golay of the sampled position; the force is smoothed by the
same filter so both sides see the same zero-phase smoothing).

Actuator: r_a = F_meas - F_act(u). The thesis actuator (Fig 2-15, Table 2-2) gives
F_act[k] = gain(diff[k - d]) * clip(u[k - d], 10 V) with d = output + input delay periods of the
sidecar io_timing (the command of row k reaches the valve at tick k+1 and the force it causes is
sampled one tick after that; docs/DESIGN.md tick schedule).

Statistics: RMS, NRMSE (||r|| / ||F - mean F||, MATLAB's fit measure), whiteness (autocorrelation with
the 99 % band +-2.576/sqrt(N), as MATLAB's resid), cross-correlation with the input, residual by phase
and by position along the stroke, correlation with candidate regressors.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .conditioning import consistent_derivatives, consistent_lowpass, savgol_equivalent_cutoff_hz
from .errors import AnalysisError

Z99 = 2.5758
SIGN_BANDWIDTH_FACTOR = 4.0      # the velocity a dry friction takes the sign of: low-passed at 4 f_c (`prepare`)


@dataclass
class Prepared:
    """One recording conditioned for the residual analysis (all arrays of equal length, SI)."""

    recording_id: str
    t_s: np.ndarray
    q_m: np.ndarray
    v_mps: np.ndarray
    a_mps2: np.ndarray
    force_n: np.ndarray              # measured cylinder force, smoothed
    valve_v: np.ndarray
    differential_on: np.ndarray
    phase: np.ndarray
    p_a_pa: np.ndarray | None
    p_b_pa: np.ndarray | None
    mold_mass_kg: float
    clamp_percent: float
    command_delay: int               # samples between command row and force row
    inverse: object                  # clamp_plant InverseModel
    comps: dict                      # InverseModel.components + x_lsp_m, dj_per_m
    force_model_n: np.ndarray        # baseline inverse dynamics
    force_actuator_n: np.ndarray     # baseline thesis actuator response
    mask: np.ndarray                 # samples used for fitting/statistics
    fs_hz: float = 1000.0
    extra: dict = field(default_factory=dict)

    def smooth(self, x):
        """The zero-phase low-pass S applied to the measured force and to the motion whose derivatives the
        inverse dynamics takes (`conditioning.consistent_derivatives`): a model force compared with the
        measured one goes through it too (the fit mask leaves the filter's edge transients out)."""
        return consistent_lowpass(x, self.fs_hz, self.extra['cutoff_hz'])

    MEMO_SIZE = 24

    def memo(self, key, make):
        """make(), kept on this recording for the last `MEMO_SIZE` keys used (least recently used dropped): for
        the whole-series values a fit evaluates again and again at the same parameters
        (`candidates.whole_series_delta`). The key must hold everything the value depends on beyond this
        recording; the value is returned read-only."""
        cache = self.extra.setdefault('memo', {})
        x = cache.pop(key, None)
        if x is None:
            x = np.asarray(make())
            x.flags.writeable = False
            if len(cache) >= self.MEMO_SIZE:
                cache.pop(next(iter(cache)))
        cache[key] = x
        return x

    def subset(self, idx):
        """The recording at the samples `idx` only (all of them used): for effects that act sample by sample
        (`Candidate.pointwise`), a fit on it is the fit on those samples of the whole, at their cost only."""
        from dataclasses import replace
        take = lambda a: None if a is None else np.asarray(a)[idx]
        return replace(self, t_s=take(self.t_s), q_m=take(self.q_m), v_mps=take(self.v_mps), a_mps2=take(self.a_mps2),
                       force_n=take(self.force_n), valve_v=take(self.valve_v),
                       differential_on=take(self.differential_on), phase=take(self.phase), p_a_pa=take(self.p_a_pa),
                       p_b_pa=take(self.p_b_pa), comps={k: (np.asarray(v)[idx] if np.ndim(v) else v)
                                                        for k, v in self.comps.items()},
                       force_model_n=take(self.force_model_n), force_actuator_n=take(self.force_actuator_n),
                       mask=np.ones(len(idx), dtype=bool),
                       extra={**{k: v for k, v in self.extra.items() if k != 'memo'}, 'subset': True})

    @property
    def residual_mechanics_n(self):
        return self.force_n - self.force_model_n

    @property
    def residual_actuator_n(self):
        return self.force_n - self.force_actuator_n


def delayed(x, d: int):
    x = np.asarray(x)
    if d <= 0:
        return x.copy()
    return np.concatenate([np.repeat(x[:1], d), x[:x.size - d]])


def thesis_actuator_force(spec, valve_v, differential_on, delay_samples: int):
    """F = gain(diff) clip(u, +-10 V) of the thesis actuator, with the command delayed (Table 2-2)."""
    cyl = spec.cylinder
    u = np.clip(delayed(valve_v, delay_samples), -cyl.input_limit_v, cyl.input_limit_v)
    dif = delayed(np.asarray(differential_on, dtype=bool), delay_samples)
    return u * np.where(dif, cyl.gain_differential_n_per_v, cyl.gain_n_per_v)


def prepare(meas, spec, window_s: float = 0.051, order: int = 3, edge_s: float = 0.06) -> Prepared:
    """Condition one Measurement: derivatives, smoothed force, baseline model forces.

    One zero-phase low-pass S (Butterworth, 4th order, run forwards and backwards) at the bandwidth of a
    Savitzky-Golay filter of `window_s` and `order` (`savgol_equivalent_cutoff_hz`): v and a are the central
    differences of S q, the measured force is S F. S commutes with d/dt, so for the terms of the equation of
    motion that are linear in the motion (M a, the force) both sides see the same filter; Savitzky-Golay's
    smoothing and 2nd-derivative filters have different responses at the force's frequencies, which biased
    a fitted mass by 10-15 % on the synthetic machines (reports/validation_recovery/recovery.md)."""
    from clamp_plant.reduced import InverseModel

    fs = meas.sample_rate_hz
    if meas.n_samples < 4 * int(window_s * fs):
        raise AnalysisError(f'recording {meas.recording_id}: {meas.n_samples} samples is too short')
    fc = savgol_equivalent_cutoff_hz(window_s, fs, order)
    q = meas.crosshead_position_m.astype(float)
    if meas.force_is_period_mean:
        # the force of row k is that of the period [t_{k-1}, t_k]: the motion it balances is the one at its middle,
        # (q_{k-1} + q_k) / 2 (half a sample back; left as it is, the half-sample lag between the force and the
        # acceleration biased a fitted LSP mass error by -1 % on a noise-free machine, -45 kg on 3.4-5.1 t,
        # reports/validation_recovery/mass_bias.md)
        q = np.concatenate([q[:1], 0.5 * (q[1:] + q[:-1])])
    _, v, a = consistent_derivatives(q, fs, fc)
    f_s = consistent_lowpass(meas.cylinder_force_n, fs, fc)
    inv = InverseModel(spec, meas.mold_mass_kg, meas.clamp_percent)
    comps = inv.components(q, v, a)
    terms = inv.terms(q)
    comps['x_lsp_m'] = terms['x_lsp_m']
    comps['dj_per_m'] = terms['dj_per_m']
    # the velocity whose sign a dry friction takes: S v leads the true breakaway and lags the stop (zero
    # phase, ~1 / (2 f_c)), so sign(S v) switches too early and S(sign(S v)) misses the measured S(sign v) by
    # the friction force over ~50 ms at every start and stop; a wider low-pass follows the breakaway closer,
    # its larger noise at rest averages out in S (candidates: S(tanh(v_sign / v_eps)))
    comps['v_sign_mps'] = consistent_derivatives(q, fs, min(SIGN_BANDWIDTH_FACTOR * fc, 0.45 * fs))[1]
    # the clamp term is a nonlinear function of the (raw) position: the force it adds to the measured one went
    # through S with it, so the model's goes through S too (the linear inertia and velocity terms take the
    # filtered motion: S commutes with them up to the slow variation of M(q))
    f_model = (-(comps['inertia_n'] + comps['velocity_n'] + comps['friction_n'])
               + consistent_lowpass(comps['clamp_n'] + comps['effects_n'], fs, fc))
    d = int(meas.output_delay_periods + meas.input_delay_periods)
    f_act = consistent_lowpass(thesis_actuator_force(spec, meas.valve_command_v, meas.differential_on, d), fs, fc)
    mask = np.ones(q.size, dtype=bool)
    e = max(int(edge_s * fs), int(1.5 * fs / fc))      # the low-pass's edge transient (~1.5 / f_c) left out
    mask[:e] = False
    mask[-e:] = False
    return Prepared(meas.recording_id, meas.t_s, q, v, a, f_s, meas.valve_command_v, meas.differential_on,
                    meas.phase, meas.p_a_pa, meas.p_b_pa, meas.mold_mass_kg, meas.clamp_percent, d, inv,
                    comps, f_model, f_act, mask, fs, {'window_s': window_s, 'order': order, 'cutoff_hz': fc})


def quantisation_step(x) -> float:
    """A quantised signal's step, read off the data: its smallest non-zero sample-to-sample change (0 when
    constant). For recordings whose sidecar does not declare its ADC steps (the synthetic ones)."""
    dx = np.abs(np.diff(np.asarray(x, dtype=float)))
    dx = dx[dx > 0.0]
    return float(dx.min()) if dx.size else 0.0


def sensor_steps(meas) -> dict:
    """The ADC steps of a recording's sensors [SI]: `position_m`, and `p_a_pa`, `p_b_pa` (recordings with chamber
    pressures) or `force_n`. From the sidecar's `sensors` block where it declares them, else from the data."""
    sc = (meas.sidecar or {}).get('sensors', {}) if isinstance(meas.sidecar, dict) else {}
    pos = sc.get('position', {}).get('adc_step_m')
    out = {'position_m': float(pos) if pos else quantisation_step(meas.crosshead_position_m)}
    if meas.p_a_pa is not None:
        for key, sensor, x in (('p_a_pa', 'pressure_A', meas.p_a_pa), ('p_b_pa', 'pressure_B', meas.p_b_pa)):
            st = sc.get(sensor, {}).get('adc_step_bar')
            out[key] = float(st) * 1e5 if st else quantisation_step(x)
    else:
        out['force_n'] = quantisation_step(meas.cylinder_force_n)
    return out


def requantised(meas, seed: int = 0):
    """`meas` with one more independent draw of its sensors' quantisation error added (uniform +-step / 2 on the
    position and on the force, or on both chamber pressures and the force made from them, eq. 2.5; steps:
    `sensor_steps`). Prepared like the recording, the difference of its residual from the recording's is the
    residual a quantisation error of that size makes through the conditioning: the recording's own noise floor
    (`validate`: a residual several times it is no noise, white or not). White uniform error is an upper bound for
    a slowly moving signal's (whose quantisation error is smaller and correlated)."""
    from dataclasses import replace
    rng = np.random.default_rng(seed)
    st = sensor_steps(meas)
    n = meas.n_samples
    u = lambda step: rng.uniform(-0.5 * step, 0.5 * step, n)
    q = meas.crosshead_position_m + u(st['position_m'])
    if meas.p_a_pa is not None:
        pa, pb = meas.p_a_pa + u(st['p_a_pa']), meas.p_b_pa + u(st['p_b_pa'])
        return replace(meas, crosshead_position_m=q, p_a_pa=pa, p_b_pa=pb,
                       cylinder_force_n=pa * meas.area_a_m2 - pb * meas.area_b_m2, extra={})
    return replace(meas, crosshead_position_m=q, cylinder_force_n=meas.cylinder_force_n + u(st['force_n']),
                   extra={})


# ---------------------------------------------------------------------------------------------- statistics
def rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else float('nan')


def nrmse(residual, measured) -> float:
    measured = np.asarray(measured, dtype=float)
    den = float(np.sqrt(np.mean((measured - measured.mean()) ** 2)))
    return rms(residual) / den if den > 0.0 else float('nan')


def autocorrelation(x, max_lag: int, center: bool = True) -> np.ndarray:
    """Normalised autocorrelation r(0..max_lag) (r(0) = 1); `center=False` keeps the mean (an offset is structure)."""
    x = np.asarray(x, dtype=float)
    if center:
        x = x - np.mean(x)
    n = x.size
    den = float(np.dot(x, x))
    if den == 0.0:
        return np.zeros(max_lag + 1)
    return np.array([np.dot(x[:n - k], x[k:]) / den for k in range(max_lag + 1)])


def whiteness(x, max_lag: int = 25, decimation: int = 10, fraction: float = 0.05) -> dict:
    """MATLAB resid-style whiteness test on the decimated residual: lags 1..max_lag vs the 99 % band."""
    xd = np.asarray(x, dtype=float)[::max(1, decimation)]
    r = autocorrelation(xd, max_lag, center=False)     # a residual offset is model error, not noise
    band = Z99 / np.sqrt(max(xd.size, 1))
    outside = int(np.sum(np.abs(r[1:]) > band))
    return {'acf': r, 'band': float(band), 'lags_outside': outside,
            'white': bool(outside <= fraction * max_lag), 'decimation': decimation}


def cross_correlation(x, u, max_lag: int, decimation: int = 10) -> dict:
    """Normalised cross-correlation of the residual x with the input u at lags -max_lag..max_lag."""
    xd = np.asarray(x, dtype=float)[::decimation]
    ud = np.asarray(u, dtype=float)[::decimation]
    xd = xd - xd.mean()
    ud = ud - ud.mean()
    den = float(np.sqrt(np.dot(xd, xd) * np.dot(ud, ud)))
    n = xd.size
    lags = np.arange(-max_lag, max_lag + 1)
    c = np.array([np.dot(xd[max(0, -k):n - max(0, k)], ud[max(0, k):n - max(0, -k)]) for k in lags])
    c = c / den if den > 0 else c * 0.0
    return {'lags': lags, 'ccf': c, 'band': float(Z99 / np.sqrt(max(n, 1)))}


def by_phase(residual, phase) -> dict:
    out = {}
    for p in np.unique(phase):
        m = phase == p
        out[str(p)] = {'rms_n': rms(residual[m]), 'mean_n': float(np.mean(residual[m])), 'samples': int(m.sum())}
    return out


def by_position(residual, q, bins: int = 12) -> dict:
    edges = np.linspace(float(np.min(q)), float(np.max(q)) + 1e-9, bins + 1)
    idx = np.clip(np.digitize(q, edges) - 1, 0, bins - 1)
    return {'edges_m': edges.tolist(),
            'mean_n': [float(np.mean(residual[idx == i])) if np.any(idx == i) else None for i in range(bins)],
            'rms_n': [rms(residual[idx == i]) if np.any(idx == i) else None for i in range(bins)]}


def regressor_correlations(prep: Prepared, residual) -> dict:
    """Correlation of the residual with physically motivated regressors (which structure it carries)."""
    v, a, j = prep.v_mps, prep.a_mps2, prep.comps['j']
    regs = {'v': v, 'a': a, 'sign_v': np.tanh(v / 0.01), 'v_abs_v': v * np.abs(v), 'n_x': j,
            'n_sign_v': j * np.tanh(j * v / 0.01), 'u': delayed(prep.valve_v, prep.command_delay),
            'clamp_force': prep.comps['clamp_force_n'], 'q': prep.q_m}
    if prep.p_a_pa is not None:
        regs['p_a'] = prep.p_a_pa
        regs['p_b'] = prep.p_b_pa
    m = prep.mask
    out = {}
    r = residual[m] - residual[m].mean()
    for k, x in regs.items():
        x = np.asarray(x, dtype=float)[m]
        x = x - x.mean()
        den = float(np.sqrt(np.dot(x, x) * np.dot(r, r)))
        out[k] = float(np.dot(x, r) / den) if den > 0 else 0.0
    return out


def effective_sample_size(residual, max_lag: int = 200) -> float:
    """N_eff = N / (1 + 2 sum rho_k) (Bartlett), summing the autocorrelation until it first drops below 0."""
    x = np.asarray(residual, dtype=float)
    n = x.size
    r = autocorrelation(x, min(max_lag, n - 1))
    s = 0.0
    for rk in r[1:]:
        if rk <= 0.0:
            break
        s += rk
    return max(2.0, n / (1.0 + 2.0 * s))


def channel_summary(preps, residuals_by_rec, channel: str, max_lag=25, decimation=10, fraction=0.05) -> dict:
    """RMS, NRMSE and whiteness over several recordings (masked samples concatenated)."""
    rs, fs = [], []
    white = []
    for p in preps:
        r = residuals_by_rec[p.recording_id]
        rs.append(r[p.mask])
        fs.append(p.force_n[p.mask])
        white.append(whiteness(r[p.mask], max_lag, decimation, fraction)['white'])
    r = np.concatenate(rs)
    f = np.concatenate(fs)
    return {'channel': channel, 'rms_n': rms(r), 'nrmse': nrmse(r, f), 'white': bool(all(white))}
