"""Actuator channel with the plant's HydraulicActuator: replay of the valve + chambers + pump for the
measured motion and the recorded valve command.

The mechanics drive the chambers through the measured crosshead position and velocity (dV_A/dt = -A_A v,
dV_B/dt = A_B v); the hydraulic states (spool, p_A, p_B, p_pump) are integrated with the actuator's own
right-hand side (clamp_plant.hydraulics.hydraulic_rhs) by the plant's integrator (clamp_plant.plant.PlantKernel,
driven: the measured q and v held over each sample), classical RK4, `substeps` per 1 ms sample (the fastest
mode, the pump line, has tau ~ 0.2 ms). The command reaches the valve `command_delay`
samples after its row (io_timing), plus an optional extra transport delay and a spool overlap (deadband)
applied to the command, as the plant's TransportDelay / ValveDeadband effects would. The differential
circuit's changeover time (HydraulicParams.differential_changeover_time_constant_s) is one of the candidates.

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
    dif = delayed(np.asarray(prep.differential_on, bool), prep.command_delay).astype(float)
    q = np.ascontiguousarray(prep.q_m, dtype=float)
    v = np.ascontiguousarray(prep.v_mps, dtype=float)
    # the plant's kernel, driven: the measured (q, v) are held inputs, only the actuator states are integrated,
    # the whole recording in one call (PlantKernel.drive)
    model = PlantModel(spec, actuator=act)
    kernel = PlantKernel(model, 'hydraulic', driven=True)
    nb = model.n_base
    ns = model.n_states
    x = [0.0] * ns
    x[nb:nb + act.n_states] = act.initial_state(float(q[0]), 0.0)
    if prep.p_b_pa is not None:
        x[nb + 2] = float(prep.p_b_pa[0])
    out = np.empty(n * ns)
    kernel.drive(x, q, v, np.ascontiguousarray(u, dtype=float), np.ascontiguousarray(dif), 1e-3 / substeps,
                 substeps, out)
    states = out.reshape(n, ns)
    fl = act.floor                                   # HydraulicActuator.pressures, over arrays
    pa = np.maximum(states[:, nb + 1], fl)
    pb = np.maximum(states[:, nb + 2], fl)
    f_out = pa * act.area_a_m2 - pb * act.area_b_m2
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
    # the differential circuit's changeover time (first order, HydraulicParams; 0 = the instantaneous switch)
    ('differential_changeover', 'differential_circuit_gain', 'differential_changeover_time_constant_s', 's',
     (0.0, 0.2)),
    # the pump compensator's droop: supply pressure p_s - band Q_pump / Q_max (HydraulicParams; the recordings'
    # chamber pressures at full opening fall below the 3 bar default's line as the pump flow rises,
    # benchmarks/twin_high_flow_evidence.py)
    ('pump_droop', 'pump_flow_limit', 'compensator_band_pa', 'Pa', (1.0e5, 20.0e5)),
    # laminar cross-port leakage past the piston, Q = G (p_A - p_B) (HydraulicParams; the oil column's damping)
    ('piston_leakage', 'hydraulic_compliance', 'leakage_conductance_m3_per_s_pa', 'm^3/(s Pa)', (0.0, 1.0e-10)),
)
PARAM_FIELDS = ('spool_time_constant_s', 'bulk_modulus_pa', 'differential_changeover_time_constant_s',
                'compensator_band_pa', 'leakage_conductance_m3_per_s_pa')


def _kwargs(theta: dict):
    from clamp_plant.hydraulics import HydraulicParams
    params = HydraulicParams(**{k: v for k, v in theta.items() if k in PARAM_FIELDS})
    kw = {k: v for k, v in theta.items() if k not in PARAM_FIELDS}
    return params, kw


# What the channel's fits compare. 'pressures' (the default of `clamp validate`): the replayed chamber pressures
# p_A and p_B against the measured ones, both chambers stacked, in bar (output error on the channel's own outputs).
# 'force': the modelled force F = p_A A_A - p_B A_B (eq. 2.5) against the measured one, in N. The force is one
# combination of the two pressures: a p_A error and a p_B error with A_A dp_A = A_B dp_B cancel in it, so two
# parameters that move p_A and p_B that way (the supply droop, compensator_band_pa, and the differential
# changeover, differential_changeover_time_constant_s, on the recordings M01-M05: reports/stock_replica/
# pressure_twin/refit.md) are confounded on the force and separated on the pressures.
CRITERIA = ('pressures', 'force')
PRESSURE_UNIT_PA = 1.0e5               # the pressure criterion's residuals in bar
CRITERION_UNIT = {'pressures': 'bar', 'force': 'N'}


def _check_criterion(criterion):
    if criterion not in CRITERIA:
        raise ValueError(f'hydraulic channel criterion must be one of {CRITERIA}, got {criterion!r}')


REPLAY_CACHE_SIZE = 32


def cached_replay(p, spec, theta: dict):
    """replay(p, spec, **theta), kept on the recording for the last `REPLAY_CACHE_SIZE` parameter sets: the
    search scores a candidate's optimum again on the fit recordings (its curvature, the summaries) at values the
    1-D minimisation already replayed. The key is the exact parameter values (and the spec object), so a hit is
    the replay it stands for."""
    cache = p.extra.setdefault('replay_cache', {})
    key = (id(spec), tuple(sorted((k, float(v)) for k, v in theta.items())))
    hit = cache.get(key)
    if hit is not None and hit[0] is spec:
        return hit[1]
    params, kw = _kwargs(theta)
    out = replay(p, spec, params, **kw)
    for a in out:
        a.flags.writeable = False
    if len(cache) >= REPLAY_CACHE_SIZE:
        cache.pop(next(iter(cache)))
    cache[key] = (spec, out)
    return out


def recording_residuals(p, spec, theta: dict):
    """(force residual [N], p_A residual [bar], p_B residual [bar]) of one Prepared recording over its fit mask,
    measured - replayed, from one replay."""
    f, pa, pb = cached_replay(p, spec, theta)
    m = p.mask
    return ((p.force_n - p.smooth(f))[m], ((p.p_a_pa - pa) / PRESSURE_UNIT_PA)[m],
            ((p.p_b_pa - pb) / PRESSURE_UNIT_PA)[m])


def channel_residuals(preps, spec, theta: dict, criterion: str = 'force'):
    """Per recording, the residual the criterion compares: the force [N] over the fit mask, or the p_A rows
    followed by the p_B rows [bar]; plus the (force, p_A, p_B) residuals of every recording (one replay each)."""
    _check_criterion(criterion)
    rs, parts = [], []
    for p in preps:
        rf, ra, rb = recording_residuals(p, spec, theta)
        parts.append((rf, ra, rb))
        rs.append(rf if criterion == 'force' else np.concatenate([ra, rb]))
    return rs, parts


def channel_sse(preps, spec, theta: dict, decimation: int = 5, criterion: str = 'force'):
    """(SSE, N, residuals) of the hydraulic actuator channel over recordings: the force [N] (criterion 'force')
    or both chamber pressures [bar] (criterion 'pressures'), every `decimation`-th row of each."""
    rs, parts = channel_residuals(preps, spec, theta, criterion)
    sse, n = 0.0, 0
    for rf, ra, rb in parts:
        for r in ((rf,) if criterion == 'force' else (ra, rb)):
            d = r[::decimation]
            sse += float(d @ d)
            n += d.size
    return sse, n, rs


def figures(preps, spec, theta: dict) -> dict:
    """RMS over the recordings' fit masks of the force [N] and of p_A, p_B [bar] residuals (one replay each)."""
    if not preps:
        return {'force_rms_n': None, 'p_a_rms_bar': None, 'p_b_rms_bar': None, 'pressure_rms_bar': None}
    _, parts = channel_residuals(preps, spec, theta)
    rf, ra, rb = (np.concatenate([x[i] for x in parts]) for i in range(3))
    return {'force_rms_n': float(np.sqrt(np.mean(rf ** 2))), 'p_a_rms_bar': float(np.sqrt(np.mean(ra ** 2))),
            'p_b_rms_bar': float(np.sqrt(np.mean(rb ** 2))),
            'pressure_rms_bar': float(np.sqrt(0.5 * (np.mean(ra ** 2) + np.mean(rb ** 2))))}


def search(preps, hpreps, spec, log=print, min_gain: float = 0.02, max_effects: int = 4,
           criterion: str = 'pressures', candidates=HYDRAULIC_CANDIDATES, drop_loss: float | None = None):
    """Forward selection of hydraulic parameters: each candidate's parameter is fitted (bounded 1-D
    minimisation of the fit-recording SSE of `criterion`, the accepted ones held), the best is added when it
    lowers the held-out SSE (fit SSE without hold-out recordings) by more than `min_gain`; 95 % CIs from the SSE
    curvature, s^2 inflated by N / N_eff (residual autocorrelation). The result's `baseline` / `final` and each
    effect carry the force RMS [N] and the chamber pressure RMS [bar] whatever the criterion. `candidates`: rows
    of HYDRAULIC_CANDIDATES (default all). `drop_loss`: a candidate whose held-out gain (the selection's
    criterion) was below -drop_loss in a round is not tried in the later rounds (None: every round tries every
    candidate; each candidate's fit is independent of the others', so the rest are fitted exactly as without)."""
    from scipy import optimize
    from .residuals import effective_sample_size

    _check_criterion(criterion)
    unit = CRITERION_UNIT[criterion]
    sse_of = lambda ps, th: channel_sse(ps, spec, th, criterion=criterion)
    theta = {}
    score_set = hpreps or preps
    cur_fit = sse_of(preps, theta)[0]
    cur_score = sse_of(hpreps, theta)[0] if hpreps else cur_fit

    def summary_of(th):
        f, h = figures(preps, spec, th), (figures(hpreps, spec, th) if hpreps else None)
        return {'fit_rms_n': f['force_rms_n'], 'holdout_rms_n': h['force_rms_n'] if h else None,
                'fit_pressure_rms_bar': f['pressure_rms_bar'],
                'holdout_pressure_rms_bar': h['pressure_rms_bar'] if h else None,
                'fit_figures': f, 'holdout_figures': h}

    base = summary_of(theta)
    log(f'hydraulic actuator channel (criterion: {criterion}), untuned HydraulicActuator: fit RMS '
        f'{base["fit_rms_n"]:.4g} N, p_A/p_B {base["fit_pressure_rms_bar"]:.3g} bar'
        + (f'; held out {base["holdout_rms_n"]:.4g} N, {base["holdout_pressure_rms_bar"]:.3g} bar' if hpreps else ''))
    added = []
    dropped = set()
    while len(added) < max_effects:
        trials = []
        for name, cat, key, u, (lo, hi) in candidates:
            if key in theta or name in dropped:
                continue
            fun = lambda x, key=key: sse_of(preps, {**theta, key: float(x)})[0]
            res = optimize.minimize_scalar(fun, bounds=(lo, hi), method='bounded',
                                           options={'xatol': 5e-3 * (hi - lo), 'maxiter': 10})
            gain_fit = 1.0 - res.fun / cur_fit
            sc = sse_of(score_set, {**theta, key: float(res.x)})[0] if hpreps else res.fun
            gain = 1.0 - sc / cur_score
            log(f'  hydraulic candidate {name:15s} {key} = {res.x:.4g} {u}: fit gain {gain_fit:+.4f}, '
                f'held-out gain {gain:+.4f} ({criterion})')
            trials.append((gain, name, cat, key, u, float(res.x), res.fun, sc, (lo, hi)))
        if not trials:
            break
        if drop_loss is not None:
            for t in trials:
                if t[0] < -drop_loss:
                    dropped.add(t[1])
                    log(f'  hydraulic candidate {t[1]} not tried again: held-out gain {t[0]:+.4f} < {-drop_loss:+.4f}')
        trials.sort(key=lambda t: -t[0])
        gain, name, cat, key, u, x, sse_fit, sc, (lo, hi) = trials[0]
        if gain < min_gain:
            log('  no hydraulic candidate improves the held-out error enough: stop')
            break
        # CI from the curvature of the fit SSE (cov = 2 s^2 / SSE''), inflated for correlated residuals
        step = 0.02 * max(abs(x), 0.01 * (hi - lo))
        sp = sse_of(preps, {**theta, key: min(x + step, hi)})[0]
        sm = sse_of(preps, {**theta, key: max(x - step, lo)})[0]
        h2 = (sp - 2.0 * sse_fit + sm) / step ** 2
        _, n, rs = sse_of(preps, {**theta, key: x})
        r = np.concatenate(rs)
        infl = r.size / effective_sample_size(r[::5], 100) / 5.0
        s2 = sse_fit / max(1, n - len(theta) - 1)
        se = float(np.sqrt(2.0 * s2 * max(infl, 1.0) / h2)) if h2 > 0 else float('inf')
        theta[key] = x
        cur_fit, cur_score = sse_fit, sc
        now = summary_of(theta)
        entry = {'name': name, 'category': cat, 'channel': 'actuator', 'actuator': 'hydraulic',
                 'parameters': {key: x}, 'stderr': {key: se if np.isfinite(se) else None},
                 'ci95': {key: [x - 1.96 * se, x + 1.96 * se] if np.isfinite(se) else None},
                 'units': {key: u}, 'rms_residual_n': now['fit_rms_n'], 'rms_holdout_residual_n': now['holdout_rms_n'],
                 'rms_pressure_residual_bar': now['fit_pressure_rms_bar'],
                 'rms_holdout_pressure_residual_bar': now['holdout_pressure_rms_bar'],
                 'heldout_gain': gain, 'criterion': criterion}
        added.append(entry)
        log(f'added hydraulic {name} ({cat}): {key} = {x:.4g} +- {1.96 * se:.2g} {u}; RMS {now["fit_rms_n"]:.4g} N, '
            f'p_A/p_B {now["fit_pressure_rms_bar"]:.3g} bar'
            + (f'; held out {now["holdout_rms_n"]:.4g} N, {now["holdout_pressure_rms_bar"]:.3g} bar' if hpreps else ''))
    return {'baseline': base, 'final': summary_of(theta), 'effects': added, 'theta': theta, 'criterion': criterion,
            'unit': unit, 'not_retried': sorted(dropped)}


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


def bounds_of(key):
    for _, _, k, _, (lo, hi) in HYDRAULIC_CANDIDATES:
        if k == key:
            return lo, hi
    raise KeyError(key)


def joint_fit(preps, spec, theta: dict, decimation: int = 5, max_nfev: int = 40, criterion: str = 'pressures'):
    """Joint bounded least squares of every accepted hydraulic parameter (the greedy search held the earlier
    ones fixed): scipy.optimize.least_squares over the replay's residual of `criterion` (both chamber pressures
    [bar], or the force [kN]), every `decimation`-th row, started at `theta`.
    Returns (theta, names, J, residual, segments): the Jacobian [residual unit per parameter unit] and the
    residual at the optimum, and the rows of each contiguous series in it (per recording; per recording and
    chamber for the pressures), for the covariance's HAC segments (`validate._hydraulic_stage`)."""
    from scipy import optimize

    _check_criterion(criterion)
    names = list(theta)
    if not names:
        return {}, [], np.zeros((0, 0)), np.zeros(0), []
    lo = np.array([bounds_of(k)[0] for k in names])
    hi = np.array([bounds_of(k)[1] for k in names])
    x0 = np.clip(np.array([theta[k] for k in names], dtype=float), lo, hi)

    def pieces(x):
        _, parts = channel_residuals(preps, spec, dict(zip(names, x)), criterion)
        if criterion == 'force':
            return [rf[::decimation] * 1e-3 for rf, _, _ in parts]
        return [r[::decimation] for _, ra, rb in parts for r in (ra, rb)]

    res = optimize.least_squares(lambda x: np.concatenate(pieces(x)), x0, bounds=(lo, hi), x_scale=hi - lo,
                                 method='trf', diff_step=1e-3, max_nfev=max_nfev)
    segments = [r.size for r in pieces(res.x)]
    return dict(zip(names, (float(v) for v in res.x))), names, res.jac, res.fun, segments


def pressure_errors(preps, spec, theta: dict) -> dict:
    """RMS of the replayed chamber pressures against the measured ones [Pa] (per recording, over the fit mask):
    the hydraulic channel compared on its outputs p_A and p_B, beside the force."""
    params, kw = _kwargs(theta)
    out = {}
    for p in preps:
        _, pa, pb = replay(p, spec, params, **kw)
        m = p.mask
        out[p.recording_id] = {'p_a_rms_pa': float(np.sqrt(np.mean((pa - p.p_a_pa)[m] ** 2))),
                               'p_b_rms_pa': float(np.sqrt(np.mean((pb - p.p_b_pa)[m] ** 2)))}
    return out
