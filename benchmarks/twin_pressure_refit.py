#!/usr/bin/env python3
"""The twin's supply droop and differential changeover refitted on the chamber pressures, one split at a time
(issue 13 must-show 1: the closed-loop speeds at 0.41 / 0.27 m).

    .venv/bin/python benchmarks/twin_pressure_refit.py [--out reports/stock_replica/pressure_twin]

Why. `clamp validate` fits the hydraulic actuator on the force channel, F = p_A A_A - p_B A_B of the measured
pressures against the replay. In the 200 ms after the differential switch (closing, the valve still open 2-4 V,
the pump flow the motion needs at or above the pump's 900 l/min) the replay's p_A is 1-2.5 bar and its p_B 2-4.5
bar above the measured ones on every recording, and the two errors cancel in the force (A_A dp_A ~ A_B dp_B): the
force channel fits the changeover time constant (0.061 s) so that a too slow changeover (p_B high) makes up for a
supply that does not droop enough (p_A high). In closed loop the twin then pushes ~1 kN harder than the machine
there and passes 0.41 m faster. The pressures, measured one by one, separate the two.

What. For each split S (A: fitted on M01, M03, M05; B: on M02, M04; the twin each recording of the other split is
judged on), starting from S's fitted model (`reports/validation/split_S/fitted_model.json`), the two hydraulic
parameters that the force confounds, the differential changeover time constant
(HydraulicParams.differential_changeover_time_constant_s) and the pump compensator's band (compensator_band_pa,
the supply droop), are fitted jointly by bounded least squares on the chamber pressures p_A, p_B [bar] of S's
recordings only (the hydraulic channel's replay, clamp_analysis.hydraulic_channel, on the measured motion and
recorded command, the same mask and 5-row decimation as `clamp validate`). Every other parameter stays as S's
file has it. The recordings of the other split are not used in the fit; they are judged afterwards:

1. the chamber pressure RMS of every recording, fitted and held out, before / after;
2. the mean pressure residual over the 200 ms after the differential switch, and the force-channel RMS there
   (the force is what validate fitted: it is expected to get no better); and the mean pressure residual against
   the pump flow over all rows of every recording (twin_high_flow_evidence.pressure_residual_bins);
3. the same fit with a third parameter (spool lag, bulk modulus, valve flow scale, pump flow): the gain on the
   held-out pressures, to show the two are the ones the data ask for (not used to choose anything);
4. the closed-loop speed residual by position (twin - recorded when passing 0.50 ... 0.25 m while closing) on
   the twin the recording is judged on, before / after, with the pump flow the recorded motion needs there;
5. the sensitivity of the speed checks at 0.41 / 0.27 m (refit twin): the reference's closing triggers
   (q_dec1, q_diff_off, q_dec2) moved by +-0.7 mm, one tick of motion at ~0.7 m/s (diagnostic runs, not a fit).

Writes `split_A/fitted_model.json`, `split_B/fitted_model.json` (S's file with the two effects replaced by the
refit values, provenance names the source file and its sha256), refit.md, refit.json and refit.png to --out.
Each file is written to a temporary name and renamed: a file present is complete. The closed-loop benchmarks
(stock_closed_loop.py, stock_closed_loop_misses.py) judge on these files.
"""
import argparse
import datetime
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stock_closed_loop import (FITTED_ON_A, FITTED_ON_B, MEASUREMENTS, ROOT, VALIDATE_MODEL_A,  # noqa: E402
                               VALIDATE_MODEL_B, lock_lead_fits, run_twin)
from stock_closed_loop_diagnosis import speed  # noqa: E402
from twin_high_flow_evidence import pressure_residual_bins, theta_of  # noqa: E402

from clamp_analysis import hydraulic_channel as hc  # noqa: E402
from clamp_analysis.measurement import load_measurement  # noqa: E402
from clamp_analysis.residuals import delayed, effective_sample_size, prepare  # noqa: E402
from clamp_plant.spec import MachineSpec  # noqa: E402

DEFAULT_OUT = ROOT / 'reports' / 'stock_replica' / 'pressure_twin'
KEY_TAU = 'differential_changeover_time_constant_s'
KEY_BAND = 'compensator_band_pa'
FIT_KEYS = (KEY_TAU, KEY_BAND)
# the effect entry each refit parameter goes into (name, contract category), as clamp validate names them
EFFECT_OF = {KEY_TAU: ('differential_changeover', 'differential_circuit_gain'),
             KEY_BAND: ('pump_droop', 'pump_flow_limit')}
EXTRA_KEYS = ('spool_time_constant_s', 'bulk_modulus_pa', 'flow_scale', 'pump_max_flow_m3s')
DEFAULTS = {KEY_BAND: 3.0e5, 'bulk_modulus_pa': 1.0e9, 'flow_scale': 1.0, 'pump_max_flow_m3s': 0.015}
SPLITS = {'A': (VALIDATE_MODEL_A, FITTED_ON_A, FITTED_ON_B), 'B': (VALIDATE_MODEL_B, FITTED_ON_B, FITTED_ON_A)}
SWITCH_WINDOW_ROWS = 200
DECIMATION = 5
POINTS_M = (0.50, 0.47, 0.45, 0.43, 0.41, 0.39, 0.37, 0.35, 0.30, 0.27, 0.25)


def bounds(key):
    return {'flow_scale': (0.3, 2.0)}.get(key) or next(b for _, _, k, _, b in hc.HYDRAULIC_CANDIDATES if k == key)


def pressure_residuals(spec, preps, theta, decimation=DECIMATION):
    """[(recording id, measured - replayed p_A [bar], the same for p_B, measured - replayed force [N])] over
    each recording's fit mask, every ``decimation``-th row."""
    params, kw = hc._kwargs(theta)
    out = []
    for p in preps:
        f, pa, pb = hc.replay(p, spec, params, **kw)
        m = p.mask
        out.append((p.recording_id, ((p.p_a_pa - pa) / 1e5)[m][::decimation],
                    ((p.p_b_pa - pb) / 1e5)[m][::decimation], (p.force_n - p.smooth(f))[m][::decimation]))
    return out


def fit(spec, preps, theta0, keys):
    """Bounded least squares of ``keys`` on the pressures of ``preps`` from ``theta0``: (theta, 1-sigma per key,
    the number of model evaluations). The standard errors from the Jacobian, s^2 inflated by N / N_eff."""
    from scipy import optimize
    lo = np.array([bounds(k)[0] for k in keys])
    hi = np.array([bounds(k)[1] for k in keys])
    x0 = np.clip([theta0.get(k, DEFAULTS.get(k, 0.0)) for k in keys], lo, hi)

    def resid(x):
        return np.concatenate([np.concatenate([ra, rb]) for _, ra, rb, _ in
                               pressure_residuals(spec, preps, {**theta0, **dict(zip(keys, x))})])

    res = optimize.least_squares(resid, x0, bounds=(lo, hi), x_scale=hi - lo, diff_step=1e-3, max_nfev=40)
    r = res.fun
    s2 = float(r @ r) / max(1, r.size - len(keys))
    infl = max(1.0, r.size / effective_sample_size(r, 100))
    try:
        cov = np.linalg.inv(res.jac.T @ res.jac) * s2 * infl
        se = {k: float(np.sqrt(cov[i, i])) for i, k in enumerate(keys)}
    except np.linalg.LinAlgError:
        se = {k: None for k in keys}
    return {**theta0, **{k: float(v) for k, v in zip(keys, res.x)}}, se, int(res.nfev)


def rms_table(spec, preps, theta):
    """{recording id: (p_A RMS, p_B RMS [bar], force RMS [kN])} over the fit mask (all rows)."""
    return {rid: (float(np.sqrt(np.mean(ra ** 2))), float(np.sqrt(np.mean(rb ** 2))),
                  float(np.sqrt(np.mean(rf ** 2))) / 1e3)
            for rid, ra, rb, rf in pressure_residuals(spec, preps, theta, decimation=1)}


def switch_window(spec, p, theta):
    """Means of measured - replayed p_A, p_B [bar] and the force RMS [kN] over the 200 ms after the differential
    switch (closing), the mean pump flow the recorded motion needs there [l/min] (A_A |v|, an upper bound: what B
    still returns through the changeover is not subtracted)."""
    params, kw = hc._kwargs(theta)
    f, pa, pb = hc.replay(p, spec, params, **kw)
    d = delayed(np.asarray(p.differential_on, bool), p.command_delay)
    k0 = int(np.flatnonzero(~d & (np.arange(d.size) > 100))[0])
    w = slice(k0, k0 + SWITCH_WINDOW_ROWS)
    rf = (p.force_n - p.smooth(f))[w]
    return {'p_a_bar': float(np.mean((p.p_a_pa - pa)[w]) / 1e5), 'p_b_bar': float(np.mean((p.p_b_pa - pb)[w]) / 1e5),
            'force_rms_kn': float(np.sqrt(np.mean(rf ** 2)) / 1e3),
            'pump_flow_lpm': float(np.mean(spec.cylinder.area_a_m2 * np.abs(p.v_mps[w])) * 6e4),
            'trace': ((p.p_a_pa - pa)[k0 - 50:k0 + 300] / 1e5, (p.p_b_pa - pb)[k0 - 50:k0 + 300] / 1e5)}


def refit_model_file(source: Path, theta: dict, se: dict, train, out: Path, source_sha: str):
    """S's fitted-model file with the effects of FIT_KEYS replaced by the refit values; written atomically."""
    doc = json.loads(source.read_text())
    doc['effects'] = [e for e in doc['effects'] if not set(e.get('hydraulic_parameters') or {}) & set(FIT_KEYS)]
    for key in FIT_KEYS:
        name, cat = EFFECT_OF[key]
        doc['effects'].append({'name': name, 'category': cat, 'channel': 'actuator', 'actuator': 'hydraulic',
                               'class': None, 'parameters': {key: theta[key]}, 'fitted_parameters': {key: theta[key]},
                               'uncertainty': {key: se.get(key)}, 'hydraulic_parameters': {key: theta[key]}})
    prov = dict(doc['provenance'])
    prov.update({'command': 'benchmarks/twin_pressure_refit.py: ' + ', '.join(FIT_KEYS) + ' refitted on the chamber '
                            f'pressures of {", ".join(train)}',
                 'date': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
                 'derived_from': {'path': str(source.relative_to(ROOT)), 'sha256': source_sha},
                 'refit': {'parameters': list(FIT_KEYS), 'criterion': 'chamber pressures p_A, p_B [bar], hydraulic '
                           'channel replay (clamp_analysis.hydraulic_channel), fit mask, every 5th row',
                           'recordings': list(train)},
                 'complete': True, 'interrupted': False})
    doc['provenance'] = prov
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix('.tmp')
    tmp.write_text(json.dumps(doc, indent=1) + '\n')
    tmp.replace(out)


TRIGGER_SHIFT_M = 0.0007
TRIGGERS = ('q_dec1', 'q_diff_off', 'q_dec2')


def closed_loop_speeds(meas, model, margin, trigger_shift_m: float = 0.0):
    """{q: (twin - recorded speed [m/s] when passing q while closing, the pump flow the recorded motion needs
    there [l/min], crossing time twin - recorded [ms])} of the replica on the twin ``model``;
    ``trigger_shift_m``: DIAGNOSTIC, the reference's closing triggers moved by it (section 5)."""
    over = None
    if trigger_shift_m:
        from clamp_reference.params import from_sidecar_profile
        ref = from_sidecar_profile(meas.sidecar['profile'], hold_by_controller=True)
        over = {'reference': {k: ref[k] + trigger_shift_m for k in TRIGGERS}}
    twin, failure, _ = run_twin(meas, model, over, {'stock_d_lock_lead_m': margin})
    q_rec = meas.crosshead_position_m
    end = int(np.flatnonzero(np.asarray(meas.phase) == 'clamping')[0])
    v_rec = speed(q_rec)
    qt = np.nan_to_num(twin['position_m'], nan=np.inf)
    v_t = speed(qt)
    out = {}
    for x in POINTS_M:
        k = int(np.flatnonzero(q_rec[:end] <= x)[0])
        kt = np.flatnonzero(qt <= x)
        out[x] = (float(v_t[kt[0]] - v_rec[k]) if kt.size else None,
                  float(meas.area_a_m2 * v_rec[k] * 6e4), (int(kt[0]) - k) if kt.size else None)
    return out, failure


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--out', type=Path, default=DEFAULT_OUT)
    ap.add_argument('--no-extra', action='store_true', help='skip section 3 (the third-parameter check)')
    args = ap.parse_args(argv)
    t_start = time.monotonic()
    spec = MachineSpec.load()
    ids = sorted(FITTED_ON_A + FITTED_ON_B)
    meas = {r: load_measurement(MEASUREMENTS / f'{r}.csv', spec) for r in ids}
    preps = {r: prepare(m, spec) for r, m in meas.items()}
    result = {'fit_keys': list(FIT_KEYS), 'splits': {}}
    for s, (source, train, judged) in SPLITS.items():
        theta0 = theta_of(source)
        print(f'split {s}: refit {", ".join(FIT_KEYS)} on the pressures of {", ".join(train)} '
              f'({time.monotonic() - t_start:.0f} s)', file=sys.stderr, flush=True)
        theta1, se, nfev = fit(spec, [preps[r] for r in train], theta0, FIT_KEYS)
        sha = hashlib.sha256(source.read_bytes()).hexdigest()
        model_out = args.out / f'split_{s}' / 'fitted_model.json'
        refit_model_file(source, theta1, se, train, model_out, sha)
        entry = {'source': str(source.relative_to(ROOT)), 'source_sha256': sha, 'train': list(train),
                 'judged': list(judged), 'model': str(model_out.relative_to(ROOT) if model_out.is_relative_to(ROOT)
                                                       else model_out),
                 'before': {k: theta0.get(k) for k in FIT_KEYS}, 'after': {k: theta1[k] for k in FIT_KEYS},
                 'stderr': se, 'nfev': nfev,
                 'rms': {lab: rms_table(spec, [preps[r] for r in ids], th) for lab, th in
                         (('before', theta0), ('after', theta1))},
                 'switch': {lab: {r: switch_window(spec, preps[r], th) for r in ids} for lab, th in
                            (('before', theta0), ('after', theta1))}}
        if not args.no_extra:
            extra = {}
            base_sse = sum(float(ra @ ra + rb @ rb) for _, ra, rb, _ in
                           pressure_residuals(spec, [preps[r] for r in judged], theta1))
            for key in EXTRA_KEYS:
                th3, _, _ = fit(spec, [preps[r] for r in train], theta1, FIT_KEYS + (key,))
                sse = sum(float(ra @ ra + rb @ rb) for _, ra, rb, _ in
                          pressure_residuals(spec, [preps[r] for r in judged], th3))
                extra[key] = {'value': th3[key], 'heldout_gain': 1.0 - sse / base_sse,
                              'fit': {k: th3[k] for k in FIT_KEYS}}
                print(f'  + {key} = {th3[key]:.4g}: held-out pressure gain {1.0 - sse / base_sse:+.4f}',
                      file=sys.stderr, flush=True)
            entry['extra'] = extra
        result['splits'][s] = entry
        print(f'  {", ".join(f"{k} {theta0.get(k)} -> {theta1[k]:.4g}" for k in FIT_KEYS)}', file=sys.stderr)
    held_out = {'A': VALIDATE_MODEL_A, 'B': VALIDATE_MODEL_B}
    refit_models = {s: args.out / f'split_{s}' / 'fitted_model.json' for s in SPLITS}
    all_preps = [preps[r] for r in ids]
    result['flow_bins'] = {'before': pressure_residual_bins(spec, all_preps, held_out),
                           'after': pressure_residual_bins(spec, all_preps, refit_models)}
    print(f'closed loop, before / after ({time.monotonic() - t_start:.0f} s)', file=sys.stderr, flush=True)
    lead = lock_lead_fits(meas)
    cl = {}
    for rid in ids:
        s = 'B' if rid in FITTED_ON_A else 'A'
        margin = lead[rid][0]['stock_d_lock_lead_m']
        cl[rid] = {}
        for lab, model in (('before', SPLITS[s][0]), ('after', args.out / f'split_{s}' / 'fitted_model.json')):
            cl[rid][lab], failure = closed_loop_speeds(meas[rid], model, margin)
            if failure:
                cl[rid][f'{lab}_failure'] = failure
        print(f'  {rid}: speed at 0.41 m {cl[rid]["before"][0.41][0]:+.4f} -> {cl[rid]["after"][0.41][0]:+.4f} m/s',
              file=sys.stderr, flush=True)
    print(f'sensitivity: the closing triggers moved by +-{TRIGGER_SHIFT_M * 1e3:.1f} mm '
          f'({time.monotonic() - t_start:.0f} s)', file=sys.stderr, flush=True)
    sens = {}
    for rid in ids:
        s = 'B' if rid in FITTED_ON_A else 'A'
        margin = lead[rid][0]['stock_d_lock_lead_m']
        sens[rid] = {}
        for dq in (-TRIGGER_SHIFT_M, TRIGGER_SHIFT_M):
            sp, _ = closed_loop_speeds(meas[rid], args.out / f'split_{s}' / 'fitted_model.json', margin, dq)
            sens[rid][dq] = {x: sp[x][0] for x in (0.41, 0.27)}
    result['trigger_sensitivity'] = {rid: {str(dq): {str(x): v for x, v in d.items()} for dq, d in r.items()}
                                     for rid, r in sens.items()}
    result['closed_loop_speed'] = {rid: {lab: {str(x): v for x, v in d.items()} if isinstance(d, dict) else d
                                         for lab, d in r.items()} for rid, r in cl.items()}
    args.out.mkdir(parents=True, exist_ok=True)
    write(args.out, result, cl, sens)
    plot(args.out / 'refit.png', result, cl)
    tmp = args.out / 'refit.json.tmp'
    tmp.write_text(json.dumps(_jsonable(result), indent=1) + '\n')
    tmp.replace(args.out / 'refit.json')
    print(f'wrote {args.out}/refit.md, refit.json, refit.png, split_A|B/fitted_model.json '
          f'({time.monotonic() - t_start:.0f} s wall, shared host)', file=sys.stderr)
    return 0


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items() if k != 'trace'}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


def write(out, result, cl, sens):
    ids = sorted(cl)
    L = ['# Supply droop and differential changeover refitted on the chamber pressures, one split at a time', '',
         'Generated by `.venv/bin/python benchmarks/twin_pressure_refit.py` (the model files first, then this report '
         'and refit.png; refit.json last: the run is complete when refit.json is present). Each split\'s two '
         'parameters are fitted on its own recordings\' p_A and p_B only (hydraulic channel replay on the '
         'measured motion and recorded command); the other '
         'split\'s recordings are judged. Every other parameter is the `clamp validate` file\'s.', '',
         '## The refit', '', '| split | fitted on | judged | parameter | clamp validate (force) | refit (pressures) '
         '| 1-sigma |', '|---|---|---|---|---|---|---|']
    for s, e in result['splits'].items():
        for k in FIT_KEYS:
            b, sd = e['before'][k], e['stderr'][k]
            before = '3e+05 (the default: not selected)' if b is None else f'{b:.4g}'
            sigma = '-' if sd is None else f'{sd:.2g}'
            L.append(f'| {s} | {", ".join(e["train"])} | {", ".join(e["judged"])} | {k} | {before} | '
                     f'{e["after"][k]:.4g} | {sigma} |')
    L += ['', '## 1. Chamber pressure RMS over the fit mask [bar], before / after (force RMS [kN])', '',
          '| recording | twin | role | p_A | p_B | force |', '|---|---|---|---|---|---|']
    for rid in ids:
        s = 'B' if rid in FITTED_ON_A else 'A'
        for split in ('A', 'B'):
            e = result['splits'][split]
            role = 'fitted' if rid in e['train'] else '**held out**'
            if split != s and role != 'fitted':
                continue
            b, a = e['rms']['before'][rid], e['rms']['after'][rid]
            L.append(f'| {rid} | {split} | {role} | {b[0]:.2f} / {a[0]:.2f} | {b[1]:.2f} / {a[1]:.2f} | '
                     f'{b[2]:.2f} / {a[2]:.2f} |')
    L += ['', f'## 2. The {SWITCH_WINDOW_ROWS} ms after the differential switch (closing), on the twin each recording '
          'is judged on', '', 'Mean measured - replayed pressure [bar], before / after; the force channel\'s RMS '
          'there [kN] (what validate fitted); the mean pump flow the recorded motion needs (A_A |v|, upper bound).',
          '', '| recording | twin | pump flow [l/min] | p_A | p_B | force RMS |', '|---|---|---|---|---|---|']
    for rid in ids:
        s = 'B' if rid in FITTED_ON_A else 'A'
        sw = result['splits'][s]['switch']
        b, a = sw['before'][rid], sw['after'][rid]
        L.append(f'| {rid} | {s} (held out) | {b["pump_flow_lpm"]:.0f} | {b["p_a_bar"]:+.2f} / {a["p_a_bar"]:+.2f} | '
                 f'{b["p_b_bar"]:+.2f} / {a["p_b_bar"]:+.2f} | {b["force_rms_kn"]:.2f} / {a["force_rms_kn"]:.2f} |')
    L += ['', 'Mean measured - replayed pressure [bar] against the pump flow the measured motion needs, over all rows '
          'of every recording on the twin it is judged on (the bins of reports/validation/twin_high_flow/'
          'twin_high_flow.md section 1), before / after:', '']
    for kind in ('closing', 'opening'):
        L += [f'{kind}:', '', '| pump flow [l/min] | rows | p_A | p_B |', '|---|---|---|---|']
        after = {b[0]: b for b in result['flow_bins']['after'][kind]}
        for b in result['flow_bins']['before'][kind]:
            a = after[b[0]]
            L.append(f'| {b[0]} | {b[1]} | {b[2]:+.2f} / {a[2]:+.2f} | {b[3]:+.2f} / {a[3]:+.2f} |')
        L.append('')
    if all('extra' in e for e in result['splits'].values()):
        L += ['', '## 3. A third parameter fitted with the two (not used: the held-out pressure gain it would '
              'bring)', '', '| split | parameter | value | held-out pressure SSE gain |', '|---|---|---|---|']
        for s, e in result['splits'].items():
            for k, x in e['extra'].items():
                L.append(f'| {s} | {k} | {x["value"]:.4g} | {x["heldout_gain"]:+.3f} |')
    L += ['', '## 4. Closed-loop speed residual by position (replica on the twin the recording is judged on)', '',
          'Twin - recorded speed [m/s] when passing q while closing (line through the ADC positions +-10 ms, '
          'as stock_closed_loop.py), before / after; the pump flow the recorded motion needs there (A_A |v| '
          '[l/min]); target at 0.41 and 0.27 m: 0.02 m/s.', '',
          '| q [m] | ' + ' | '.join(f'{rid} flow | {rid} before / after' for rid in ids) + ' |',
          '|---' * (1 + 2 * len(ids)) + '|']
    for x in POINTS_M:
        cells = []
        for rid in ids:
            b, a = cl[rid]['before'][x], cl[rid]['after'][x]
            mark = ' **' if x in (0.41, 0.27) else ''
            cells += [f'{b[1]:.0f}', f'{mark}{b[0]:+.4f} / {a[0]:+.4f}{mark}']
        L.append(f'| {x} | ' + ' | '.join(cells) + ' |')
    L += ['', 'The speed at a position in the deceleration from v_mp to v_dk (0.50 -> ~0.38 m, |dv/dq| up to ~10 1/s) '
          'moves by ~0.004 m/s per ms of crossing time; the ADC step (0.49 mm) makes the line-fit speed move in '
          'steps of ~0.002 m/s.', '',
          f'## 5. Sensitivity of the speed checks (refit twin; DIAGNOSTIC runs)', '',
          f'The reference\'s closing triggers ({", ".join(TRIGGERS)}) moved by -{TRIGGER_SHIFT_M * 1e3:.1f} / 0 / '
          f'+{TRIGGER_SHIFT_M * 1e3:.1f} mm (one tick of motion at ~0.7 m/s; the project\'s tick schedule gives the '
          'controller the reference one tick later than the machine, docs/stock_controller.md): twin - recorded '
          'speed [m/s].', '', '| recording | at 0.41 m | at 0.27 m |', '|---|---|---|']
    for rid in ids:
        cells = []
        for x in (0.41, 0.27):
            vals = [sens[rid][-TRIGGER_SHIFT_M][x], cl[rid]['after'][x][0], sens[rid][TRIGGER_SHIFT_M][x]]
            cells.append(' / '.join('-' if v is None else f'{v:+.4f}' for v in vals))
        L.append(f'| {rid} | ' + ' | '.join(cells) + ' |')
    L.append('')
    (out / 'refit.md').write_text('\n'.join(L) + '\n')


def plot(path, result, cl):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    ids = sorted(cl)
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.6))
    t = np.arange(-50, 300)
    for rid in ids:
        s = 'B' if rid in FITTED_ON_A else 'A'
        sw = result['splits'][s]['switch']
        for lab, ls in (('before', ':'), ('after', '-')):
            ra, rb = sw[lab][rid]['trace']
            axes[0].plot(t[:ra.size], ra, ls, lw=0.9, color=f'C{ids.index(rid)}',
                         label=f'{rid} {lab}' if lab == 'after' or rid == ids[0] else None)
            axes[1].plot(t[:rb.size], rb, ls, lw=0.9, color=f'C{ids.index(rid)}')
    for ax, name in zip(axes[:2], ('p_A', 'p_B')):
        ax.axhline(0.0, color='k', lw=0.5)
        ax.set_xlabel('ms from the differential switch')
        ax.set_ylabel(f'measured - replayed {name} [bar]')
        ax.set_title(f'{name} residual after the switch\n(dotted: validate twin, solid: refit)', fontsize=10)
    axes[0].legend(fontsize=7)
    ax = axes[2]
    for rid in ids:
        for lab, ls in (('before', ':'), ('after', '-')):
            xs = [x for x in POINTS_M if cl[rid][lab][x][0] is not None]
            ax.plot(xs, [cl[rid][lab][x][0] for x in xs], ls + 'o', ms=3, color=f'C{ids.index(rid)}',
                    label=f'{rid}' if lab == 'after' else None)
    for y in (-0.02, 0.02):
        ax.axhline(y, color='r', lw=0.6)
    for x in (0.41, 0.27):
        ax.axvline(x, color='k', lw=0.4, ls='--')
    ax.invert_xaxis()
    ax.set_xlabel('crosshead position [m] (closing)')
    ax.set_ylabel('closed loop: twin - recorded speed [m/s]')
    ax.set_title('closed-loop speed residual by position\n(dotted: validate twin, solid: refit)', fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
