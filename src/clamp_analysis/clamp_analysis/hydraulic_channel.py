"""Actuator channel with the plant's HydraulicActuator: replay of the valve + chambers + pump for the
measured motion and the recorded valve command.

The mechanics drive the chambers through the measured crosshead position and velocity (dV_A/dt = -A_A v,
dV_B/dt = A_B v); the hydraulic states (spool, p_A, p_B, p_pump) are integrated with the actuator's own
right-hand side (clamp_plant.hydraulics.hydraulic_rhs) by the plant's integrator (clamp_plant.plant.PlantKernel,
driven: the measured q and v held over each sample), classical RK4, `substeps` per 1 ms sample (the fastest
mode, the pump line, has tau ~ 0.2 ms). The command reaches the valve `command_delay`
samples after its row (io_timing), plus an optional extra transport delay and a spool overlap (deadband)
applied to the command, as the plant's TransportDelay / ValveDeadband effects would.

Output: the modelled cylinder force F = p_A A_A - p_B A_B (eq. 2.5) and the chamber pressures.
"""
from __future__ import annotations

import numpy as np

from .residuals import delayed


def replay(prep, spec, params=None, extra_delay_s: float = 0.0, deadband_v: float = 0.0,
           substeps: int = 5, flow_scale: float = 1.0, pump_max_flow_m3s: float | None = None):
    """(force_n, p_a_pa, p_b_pa) of the hydraulic actuator replayed on one Prepared recording."""
    from dataclasses import replace
    from clamp_plant.hydraulics import HydraulicActuator, HydraulicParams
    from clamp_plant.plant import PlantKernel, PlantModel

    p = params if params is not None else HydraulicParams()
    if prep.p_a_pa is not None:           # start from the measured chamber pressures
        p = replace(p, holding_pressure_a_pa=float(np.clip(prep.p_a_pa[0], 0.0, 140e5)))
    if flow_scale != 1.0 or pump_max_flow_m3s is not None:
        h = spec.hydraulics
        h = replace(h, valve_nominal_flow_m3s={k: v * flow_scale for k, v in h.valve_nominal_flow_m3s.items()},
                    pump_max_flow_m3s=h.pump_max_flow_m3s if pump_max_flow_m3s is None else pump_max_flow_m3s)
        spec = spec.with_changes(hydraulics=h)
    act = HydraulicActuator(spec, p)
    n = prep.q_m.size
    u = delayed(prep.valve_v, prep.command_delay).astype(float)
    if extra_delay_s > 0.0:
        k = np.arange(n, dtype=float)
        u = np.interp(k - extra_delay_s * prep.fs_hz, k, u)
    if deadband_v > 0.0:
        a = np.abs(u)
        fs = spec.cylinder.input_limit_v
        u = np.where(a <= deadband_v, 0.0, np.sign(u) * (a - deadband_v) * fs / (fs - deadband_v))
    dif = delayed(np.asarray(prep.differential_on, bool), prep.command_delay)
    q, v = prep.q_m, prep.v_mps
    # the plant's kernel, driven: the measured (q, v) are held inputs, only the actuator states are integrated
    model = PlantModel(spec, actuator=act)
    kernel = PlantKernel(model, 'hydraulic', driven=True)
    nb = model.n_base
    x = [0.0] * model.n_states
    x[nb:nb + act.n_states] = act.initial_state(float(q[0]), 0.0)
    if prep.p_b_pa is not None:
        x[nb + 2] = float(prep.p_b_pa[0])
    h = 1e-3 / substeps
    f_out = np.empty(n)
    pa = np.empty(n)
    pb = np.empty(n)
    for k in range(n):
        qk, vk = float(q[k]), float(v[k])
        x[0] = qk
        x[1] = vk
        x = kernel.step(x, float(u[k]), bool(dif[k]), 0.0, h, substeps)
        pa[k], pb[k] = act.pressures(qk, vk, x[nb:])
        f_out[k] = pa[k] * act.area_a_m2 - pb[k] * act.area_b_m2
    return f_out, pa, pb


# ------------------------------------------------------------------------------------ candidate search
# (name, contract category, replay keyword / HydraulicParams field, unit, (low, high))
HYDRAULIC_CANDIDATES = (
    ('spool_lag', 'actuator_lag', 'spool_time_constant_s', 's', (1e-3, 0.1)),
    ('command_delay', 'transport_delay', 'extra_delay_s', 's', (0.0, 0.05)),
    ('spool_overlap', 'valve_deadband', 'deadband_v', 'V', (0.0, 2.5)),
    ('oil_compliance', 'hydraulic_compliance', 'bulk_modulus_pa', 'Pa', (1.5e8, 2.0e9)),
    ('valve_flow', 'valve_pressure_flow', 'flow_scale', '1', (0.3, 2.0)),
    ('pump_flow', 'pump_flow_limit', 'pump_max_flow_m3s', 'm^3/s', (3e-3, 3e-2)),
)
PARAM_FIELDS = ('spool_time_constant_s', 'bulk_modulus_pa')


def _kwargs(theta: dict):
    from clamp_plant.hydraulics import HydraulicParams
    params = HydraulicParams(**{k: v for k, v in theta.items() if k in PARAM_FIELDS})
    kw = {k: v for k, v in theta.items() if k not in PARAM_FIELDS}
    return params, kw


def channel_sse(preps, spec, theta: dict, decimation: int = 5):
    """(SSE, N, residuals) of the hydraulic actuator channel (force, N) over recordings."""
    params, kw = _kwargs(theta)
    sse, n, rs = 0.0, 0, []
    for p in preps:
        f = p.smooth(replay(p, spec, params, **kw)[0])
        r = (p.force_n - f)[p.mask]
        rs.append(r)
        sse += float(r[::decimation] @ r[::decimation])
        n += r[::decimation].size
    return sse, n, rs


def search(preps, hpreps, spec, log=print, min_gain: float = 0.02, max_effects: int = 4):
    """Forward selection of hydraulic parameters: each candidate's parameter is fitted (bounded 1-D
    minimisation of the fit-recording SSE, the accepted ones held), the best is added when it lowers the
    held-out SSE (fit SSE without hold-out recordings) by more than `min_gain`; 95 % CIs from the SSE
    curvature, s^2 inflated by N / N_eff (residual autocorrelation)."""
    from scipy import optimize
    from .residuals import effective_sample_size, rms

    theta = {}
    score_set = hpreps or preps
    cur_fit = channel_sse(preps, spec, theta)[0]
    cur_score = channel_sse(score_set, spec, theta)[0] if hpreps else cur_fit
    base = {'fit_rms_n': float(np.sqrt(np.mean(np.concatenate(channel_sse(preps, spec, theta)[2]) ** 2))),
            'holdout_rms_n': (float(np.sqrt(np.mean(np.concatenate(channel_sse(hpreps, spec, theta)[2]) ** 2)))
                              if hpreps else None)}
    log(f'hydraulic actuator channel, untuned HydraulicActuator: fit RMS {base["fit_rms_n"]:.4g} N'
        + (f', held out {base["holdout_rms_n"]:.4g} N' if hpreps else ''))
    added = []
    while len(added) < max_effects:
        trials = []
        for name, cat, key, unit, (lo, hi) in HYDRAULIC_CANDIDATES:
            if key in theta:
                continue
            fun = lambda x, key=key: channel_sse(preps, spec, {**theta, key: float(x)})[0]
            res = optimize.minimize_scalar(fun, bounds=(lo, hi), method='bounded',
                                           options={'xatol': 1e-3 * (hi - lo), 'maxiter': 14})
            gain_fit = 1.0 - res.fun / cur_fit
            sc = channel_sse(score_set, spec, {**theta, key: float(res.x)})[0] if hpreps else res.fun
            gain = 1.0 - sc / cur_score
            log(f'  hydraulic candidate {name:15s} {key} = {res.x:.4g} {unit}: fit gain {gain_fit:+.4f}, '
                f'held-out gain {gain:+.4f}')
            trials.append((gain, name, cat, key, unit, float(res.x), res.fun, sc, (lo, hi)))
        if not trials:
            break
        trials.sort(key=lambda t: -t[0])
        gain, name, cat, key, unit, x, sse_fit, sc, (lo, hi) = trials[0]
        if gain < min_gain:
            log('  no hydraulic candidate improves the held-out error enough: stop')
            break
        # CI from the curvature of the fit SSE (cov = 2 s^2 / SSE''), inflated for correlated residuals
        step = 0.02 * max(abs(x), 0.01 * (hi - lo))
        sp = channel_sse(preps, spec, {**theta, key: min(x + step, hi)})[0]
        sm = channel_sse(preps, spec, {**theta, key: max(x - step, lo)})[0]
        h2 = (sp - 2.0 * sse_fit + sm) / step ** 2
        _, n, rs = channel_sse(preps, spec, {**theta, key: x})
        r = np.concatenate(rs)
        infl = r.size / effective_sample_size(r[::5], 100) / 5.0
        s2 = sse_fit / max(1, n - len(theta) - 1)
        se = float(np.sqrt(2.0 * s2 * max(infl, 1.0) / h2)) if h2 > 0 else float('inf')
        theta[key] = x
        cur_fit, cur_score = sse_fit, sc
        fit_rms = rms(r)
        hold_rms = float(np.sqrt(np.mean(np.concatenate(channel_sse(hpreps, spec, theta)[2]) ** 2))) if hpreps else None
        entry = {'name': name, 'category': cat, 'channel': 'actuator', 'actuator': 'hydraulic',
                 'parameters': {key: x}, 'stderr': {key: se if np.isfinite(se) else None},
                 'ci95': {key: [x - 1.96 * se, x + 1.96 * se] if np.isfinite(se) else None},
                 'units': {key: unit}, 'rms_residual_n': fit_rms, 'rms_holdout_residual_n': hold_rms,
                 'heldout_gain': gain}
        added.append(entry)
        log(f'added hydraulic {name} ({cat}): {key} = {x:.4g} +- {1.96 * se:.2g} {unit}; RMS {fit_rms:.4g} N'
            + (f', held out {hold_rms:.4g} N' if hpreps else ''))
    final = {'fit_rms_n': float(np.sqrt(np.mean(np.concatenate(channel_sse(preps, spec, theta)[2]) ** 2))),
             'holdout_rms_n': (float(np.sqrt(np.mean(np.concatenate(channel_sse(hpreps, spec, theta)[2]) ** 2)))
                               if hpreps else None)}
    return {'baseline': base, 'final': final, 'effects': added, 'theta': theta}


def model_file_entries(result) -> list:
    """Fitted-model file entries (actuator 'hydraulic') for a `search` result."""
    out = []
    for e in result['effects']:
        (key, x), = e['parameters'].items()
        d = {'name': e['name'], 'category': e['category'], 'channel': 'actuator', 'actuator': 'hydraulic',
             'class': None, 'parameters': {key: x}, 'fitted_parameters': {key: x},
             'uncertainty': {key: e['stderr'][key]}}
        if key in PARAM_FIELDS:
            d['hydraulic_parameters'] = {key: x}
        elif key == 'extra_delay_s':
            d['class'] = 'TransportDelay'
            d['parameters'] = {'delay_steps': int(round(x * 1000.0))}
        elif key == 'deadband_v':
            d['class'] = 'ValveDeadband'
            d['parameters'] = {'deadband_v': x}
        elif key == 'flow_scale':
            d['spec_changes'] = {'hydraulics.valve_flow_scale': x}
        elif key == 'pump_max_flow_m3s':
            d['spec_changes'] = {'hydraulics.pump_max_flow_m3s': x}
        out.append(d)
    return out
