"""Issue 14, must-show 3, from the two splits' reports of benchmarks/validate_measurements.py: the held-out
residual cut on the mechanics channel (target >= 75 %) and on the actuator channel against the untuned
hydraulic model (target >= 60 %), each beside the noise floor of synthetic recordings with the sidecars'
quantisation and noise and no model error (benchmarks/noise_floor.py: the split's fitted plant makes every recording
again, the split's effects are refitted on the synthetic fit recordings, the held-out residual is the floor), and
whether the parameters both splits fitted agree within their joint intervals.

The intervals: each split's `joint` block of summary.json (validate's joint refit, HAC / Newey-West covariance with
the fixed-b scale, candidates.covariance), se its standard error; "+-" in the table is 1.96 se, the split's own 95 %
interval. The splits are fitted on disjoint recordings, so their estimates are independent: A and B agree when
|a - b| <= 1.96 sqrt(se_a^2 + se_b^2) (the 95 % interval of the difference). The parameters of one block are
correlated, so beside the per-parameter verdicts every block (mechanics; actuator, thesis; actuator, hydraulic) is
tested as a whole: d^T (C_A + C_B)^-1 d against the chi^2 95 % quantile with as many degrees of freedom as the block
has shared, determined parameters. The two splits' hydraulic channels did not select the same parameters (A adds the
oil's bulk modulus, B the valve flow scale), so a shared hydraulic parameter is conditional on different models; the
like-for-like check refits the union of both splits' hydraulic parameters on each split's fit recordings
(hydraulic_channel.joint_fit on the chamber pressures, the covariance as validate takes it) and compares those.

Writes must_show3.json and .md into the --reports folder.

    .venv/bin/python benchmarks/must_show3.py [--reports reports/validation_current] [--seed 0]
"""
import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parent))
import noise_floor                                        # noqa: E402   the synthetic recordings' floor


def block_tests(sums, shared_rows):
    """Per block of `joint` (its channel label), the shared determined parameters tested together:
    d^T (C_A + C_B)^-1 d <= chi^2_k(0.95)."""
    out = []
    J = {k: v['joint'] for k, v in sums.items()}
    idx = {k: {lab: i for i, lab in enumerate(j['parameters'])} for k, j in J.items()}
    ok = {r['parameter'] for r in shared_rows if r['agree'] is not None}
    blocks = {}
    for lab in sorted(ok):
        ca, cb = J['A']['channels'][idx['A'][lab]], J['B']['channels'][idx['B'][lab]]
        if ca == cb:
            blocks.setdefault(ca, []).append(lab)
    for ch, labs in blocks.items():
        cov = lambda k: np.array([[J[k]['covariance'][idx[k][a]][idx[k][b]] for b in labs] for a in labs], float)
        d = np.array([J['A']['values'][idx['A'][x]] - J['B']['values'][idx['B'][x]] for x in labs])
        c = cov('A') + cov('B')
        m2 = float(d @ np.linalg.pinv(c) @ d)
        q = float(stats.chi2.ppf(0.95, len(labs)))
        out.append({'block': ch, 'parameters': labs, 'mahalanobis2': m2, 'chi2_95': q, 'dof': len(labs),
                    'agree': m2 <= q})
    return out


def like_for_like_hydraulic(sums, reports: Path, log):
    """The union of both splits' hydraulic parameters refitted on each split's fit recordings (on the chamber
    pressures, validate's joint refit and covariance), from each split's values (the other's where it has none)."""
    from clamp_analysis import hydraulic_channel as hc
    from clamp_analysis.candidates import covariance
    from clamp_analysis.measurement import load_measurement
    from clamp_analysis.residuals import prepare
    from clamp_analysis.validate import ValidationSettings
    from clamp_plant.spec import MachineSpec
    spec = MachineSpec.load()
    st = ValidationSettings()
    theta = {}
    for k in ('A', 'B'):
        theta[k] = {key: v for e in sums[k]['effects_added'] if e.get('actuator_model') == 'hydraulic'
                    for key, v in e['parameters'].items()}
    union = sorted(set(theta['A']) | set(theta['B']))
    out = {'parameters': union, 'splits': {}}
    for k in ('A', 'B'):
        other = 'B' if k == 'A' else 'A'
        start = {key: theta[k].get(key, theta[other].get(key)) for key in union}
        preps = [prepare(load_measurement(noise_floor.must_show4.MEASUREMENTS / f'{r}.csv', spec), spec,
                         st.savgol_window_s) for r in sums[k]['recordings']]
        log(f'must_show3: split {k}: refitting the hydraulic parameters {union} on {sums[k]["recordings"]}')
        th, names, Jac, r, segs = hc.joint_fit(preps, spec, start, criterion=st.hydraulic_refit_criterion)
        cov, se = covariance(Jac, r, [np.subtract(*hc.bounds_of(n)[::-1]) for n in names],
                             segments=segs if sum(segs) == r.size else None)
        out['splits'][k] = {'values': th, 'stderr': dict(zip(names, (float(x) for x in se))),
                            'covariance': np.asarray(cov).tolist(), 'names': names,
                            'fit_pressure_rms_bar': hc.figures(preps, spec, th)['pressure_rms_bar']}
    rows = []
    A, B = out['splits']['A'], out['splits']['B']
    for n in union:
        va, vb, sa, sb = A['values'][n], B['values'][n], A['stderr'][n], B['stderr'][n]
        fin = math.isfinite(sa) and math.isfinite(sb)
        lim = 1.96 * math.sqrt(sa * sa + sb * sb) if fin else None
        rows.append({'parameter': n, 'A': va, 'se_A': sa, 'B': vb, 'se_B': sb, 'difference': va - vb,
                     'limit_95': lim, 'agree': (abs(va - vb) <= lim) if fin else None})
    d = np.array([A['values'][n] - B['values'][n] for n in union])
    c = np.asarray(A['covariance']) + np.asarray(B['covariance'])
    m2 = float(d @ np.linalg.pinv(c) @ d)
    q = float(stats.chi2.ppf(0.95, len(union)))
    out.update(rows=rows, block={'mahalanobis2': m2, 'chi2_95': q, 'dof': len(union), 'agree': m2 <= q})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--reports', default='reports/validation_current')
    ap.add_argument('--seed', type=int, default=0, help='the synthetic recordings\' noise seed')
    a = ap.parse_args(argv)
    d = Path(a.reports)
    log = lambda m: print(m, file=sys.stderr, flush=True)
    t0, load = time.perf_counter(), os.getloadavg()
    splits, sums = {}, {}
    for name in ('A', 'B'):
        s = json.loads((d / f'split_{name}' / 'summary.json').read_text())
        sums[name] = s
        m = s['channels']['mechanics']
        act = s['channels']['actuator']
        hb, ha = act.get('holdout_untuned_hydraulic'), act.get('holdout_after')
        splits[name] = {
            'fit': s['recordings'], 'holdout': s['holdout_recordings'],
            'mechanics_holdout_before_n': m['holdout_before'], 'mechanics_holdout_after_n': m['holdout_after'],
            'mechanics_cut_percent': 100.0 * (1.0 - m['holdout_after'] / m['holdout_before']),
            'actuator_model': act.get('model'),
            'actuator_holdout_untuned_hydraulic_n': hb, 'actuator_holdout_after_n': ha,
            'actuator_cut_percent': (100.0 * (1.0 - ha / hb)) if hb and ha is not None else None,
            'effects': [(e['name'], e['channel'], e.get('actuator_model')) for e in s['effects_added']],
            'joint': {p: (v, se) for p, v, se in zip(s['joint']['parameters'], s['joint']['values'],
                                                     s['joint']['stderr'])},
            'complete': s.get('complete')}
    ja, jb = splits['A']['joint'], splits['B']['joint']
    shared = []
    for p in sorted(set(ja) & set(jb)):
        (va, sa), (vb, sb) = ja[p], jb[p]
        if sa is None or sb is None:
            shared.append({'parameter': p, 'A': va, 'B': vb, 'agree': None, 'note': 'undetermined in a split'})
            continue
        lim = 1.96 * math.sqrt(sa * sa + sb * sb)
        shared.append({'parameter': p, 'A': va, 'se_A': sa, 'B': vb, 'se_B': sb, 'difference': va - vb,
                       'limit_95': lim, 'agree': abs(va - vb) <= lim,
                       'z': abs(va - vb) / math.sqrt(sa * sa + sb * sb)})
    blocks = block_tests(sums, shared)
    like = like_for_like_hydraulic(sums, d, log)
    floor = noise_floor.floors(d, a.seed, log)
    for k, v in splits.items():
        f, fi = floor[k], floor['ideal_sensors'][k]
        v['noise_floor'] = {'mechanics_holdout_n': f['mechanics']['holdout_floor_n'],
                            'actuator_holdout_n': f['actuator_hydraulic']['holdout_floor_n'],
                            'mechanics_holdout_ideal_sensors_n': fi['mechanics']['holdout_floor_n'],
                            'actuator_holdout_ideal_sensors_n': fi['actuator_hydraulic']['holdout_floor_n']}
    out = {'splits': {k: {kk: vv for kk, vv in v.items() if kk != 'joint'} for k, v in splits.items()},
           'shared_parameters': shared, 'block_tests': blocks, 'hydraulic_like_for_like': like,
           'noise_floor': floor, 'seed': a.seed, 'load_average_start': list(load),
           'wall_s': time.perf_counter() - t0,
           'targets': {'mechanics_cut_percent': 75.0, 'actuator_cut_percent': 60.0}}
    (d / 'must_show3.json').write_text(json.dumps(out, indent=2, default=float))
    L = ['# Issue 14 must-show 3: held-out cuts on M01-M05, both splits, beside the noise floor', '',
         f'Generated by `.venv/bin/python benchmarks/must_show3.py' + (f' --seed {a.seed}' if a.seed else '')
         + '` from the split reports of `nice .venv/bin/python benchmarks/validate_measurements.py` '
         f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {out['wall_s']:.0f} s, load average "
         + ', '.join(f'{x:.1f}' for x in load) + ' at the start, 2-core host).', '',
         '| split | fit / held out | mechanics held out (N) | cut | floor (N) | actuator held out: untuned hydraulic -> '
         'fitted (N) | cut | floor (N) |',
         '|---|---|---|---|---|---|---|---|']
    for k, v in splits.items():
        nf = v['noise_floor']
        L.append(f"| {k} | {', '.join(v['fit'])} / {', '.join(v['holdout'])} | {v['mechanics_holdout_before_n']:.0f} -> "
                 f"{v['mechanics_holdout_after_n']:.0f} | {v['mechanics_cut_percent']:.1f} % (target >= 75) | "
                 f"{nf['mechanics_holdout_n']:.0f} | "
                 f"{v['actuator_holdout_untuned_hydraulic_n']:.0f} -> {v['actuator_holdout_after_n']:.0f} | "
                 f"{v['actuator_cut_percent']:.1f} % (target >= 60) | {nf['actuator_holdout_n']:.0f} |")
    L += ['', '## The noise floor', '',
          'benchmarks/noise_floor.py (called from here): each split\'s fitted plant (its fitted_model.json, hydraulic '
          'actuator) makes every recording of the split again, driven open loop by the recorded valve command, then '
          'the sidecars\' sensors: position sensor resolution 40 um, Gaussian noise, 12-bit ADC (0.488 mm); p_A, '
          'p_B Gaussian noise and 12-bit ADC (0.061 bar). The sidecars declare no noise level: it is estimated from '
          'each measured recording\'s hold phase (std of the sample differences / sqrt 2, less the ADC\'s step^2 / '
          '12): ' + '; '.join(f"{r} p_A {x['p_a']['noise_bar']:.3f} / p_B {x['p_b']['noise_bar']:.3f} bar, position "
                              f"{x['position']['noise_m'] * 1e6:.1f} um" for r, x in floor['A']['sensors'].items())
          + ' (the position hardly toggles at rest: its noise is below the ADC step). The split\'s accepted '
          'effects are refitted on the synthetic fit recordings (the selection is not redone) and the held-out '
          'synthetic recordings\' RMS residual is the floor. "ideal sensors": the same without any noise or '
          'quantisation: what remains is the analysis\'s own model against the plant (the hydraulic replay driven by '
          'the conditioned motion, the inverse dynamics), no sensor\'s.', '',
          '| split | channel | measured held out, after the fit (N) | floor: sidecar sensors (N) | floor: ideal sensors (N) | generating values, no refit (N) |',
          '|---|---|---|---|---|---|']
    for k, v in splits.items():
        f, fi = floor[k], floor['ideal_sensors'][k]
        L.append(f"| {k} | mechanics | {v['mechanics_holdout_after_n']:.0f} | {f['mechanics']['holdout_floor_n']:.0f} | "
                 f"{fi['mechanics']['holdout_floor_n']:.0f} | {f['mechanics']['holdout_generating_values_n']:.0f} |")
        L.append(f"| {k} | actuator (hydraulic) | {v['actuator_holdout_after_n']:.0f} | "
                 f"{f['actuator_hydraulic']['holdout_floor_n']:.0f} | {fi['actuator_hydraulic']['holdout_floor_n']:.0f} | "
                 f"{f['actuator_hydraulic']['holdout_generating_values_n']:.0f} |")
    L += ['', 'Where the residual lives, held out, RMS by phase [N] (measured after the fit / floor with the sidecar sensors):', '',
          '| split | channel | ' + ' | '.join(('closing', 'clamping', 'hold', 'easing', 'opening')) + ' |',
          '|---|---|---|---|---|---|---|']
    for k in splits:
        f = floor[k]
        for ch, mk, fk in (('mechanics', 'mechanics_by_phase_n', 'mechanics'),
                           ('actuator (hydraulic)', 'actuator_hydraulic_by_phase_n', 'actuator_hydraulic')):
            me, fl = f['measured_holdout'][mk], f[fk]['holdout_floor_by_phase_n']
            cell = lambda ph: (f"{me[ph]:.0f} / {fl[ph]:.0f}" if ph in me and ph in fl else '-')
            L.append(f"| {k} | {ch} | " + ' | '.join(cell(ph) for ph in ('closing', 'clamping', 'hold', 'easing', 'opening')) + ' |')
    L += ['', '## Parameters both splits fitted', '',
          '"+-": 1.96 se, each split\'s own 95 % interval (validate\'s joint refit, HAC covariance, fixed-b scale). '
          'Agree: |A - B| <= 1.96 sqrt(se_A^2 + se_B^2), the 95 % interval of the difference of two independent '
          'estimates (disjoint recordings); z = |A - B| / sqrt(se_A^2 + se_B^2).', '',
          '| parameter | A | B | |A - B| vs 1.96 sqrt(se_A^2 + se_B^2) | z | agree |',
          '|---|---|---|---|---|---|']
    for r in shared:
        if r['agree'] is None:
            L.append(f"| {r['parameter']} | {r['A']:.4g} | {r['B']:.4g} | {r['note']} | - | - |")
        else:
            L.append(f"| {r['parameter']} | {r['A']:.4g} +- {1.96 * r['se_A']:.2g} | {r['B']:.4g} +- "
                     f"{1.96 * r['se_B']:.2g} | {abs(r['difference']):.3g} vs {r['limit_95']:.3g} | {r['z']:.2f} | "
                     f"{'yes' if r['agree'] else 'NO'} |")
    L += ['', 'Each block\'s shared parameters together (their correlations within a split taken into account): '
          'd^T (C_A + C_B)^-1 d against chi^2_k(0.95):', '', '| block | parameters | d^T C^-1 d | chi^2 95 % | agree |',
          '|---|---|---|---|---|']
    for b in blocks:
        L.append(f"| {b['block']} | {', '.join(b['parameters'])} | {b['mahalanobis2']:.2f} | {b['chi2_95']:.2f} (k = {b['dof']}) | "
                 f"{'yes' if b['agree'] else 'NO'} |")
    L += ['', '### The hydraulic parameters like for like', '',
          f"The splits' hydraulic channels selected different sets (A: "
          + ', '.join(e[0] for e in splits['A']['effects'] if e[2] == 'hydraulic') + '; B: '
          + ', '.join(e[0] for e in splits['B']['effects'] if e[2] == 'hydraulic') + '), so a shared parameter is '
          'conditional on a different model in each. Here the union (' + ', '.join(like['parameters'])
          + ') is refitted on each split\'s fit recordings (chamber pressures, validate\'s joint refit and covariance):', '',
          '| parameter | A | B | |A - B| vs limit | z | agree |', '|---|---|---|---|---|---|']
    for r in like['rows']:
        if r['agree'] is None:
            L.append(f"| {r['parameter']} | {r['A']:.4g} | {r['B']:.4g} | undetermined | - | - |")
        else:
            z = abs(r['difference']) / math.sqrt(r['se_A'] ** 2 + r['se_B'] ** 2)
            L.append(f"| {r['parameter']} | {r['A']:.4g} +- {1.96 * r['se_A']:.2g} | {r['B']:.4g} +- {1.96 * r['se_B']:.2g} | "
                     f"{abs(r['difference']):.3g} vs {r['limit_95']:.3g} | {z:.2f} | {'yes' if r['agree'] else 'NO'} |")
    b = like['block']
    L += ['', f"All {b['dof']} together: d^T (C_A + C_B)^-1 d = {b['mahalanobis2']:.2f} against chi^2 95 % "
          f"{b['chi2_95']:.2f}: {'agree' if b['agree'] else 'DISAGREE'}. Fit pressure RMS with the union: A "
          f"{like['splits']['A']['fit_pressure_rms_bar']:.3f} bar, B {like['splits']['B']['fit_pressure_rms_bar']:.3f} bar.", '']
    (d / 'must_show3.md').write_text('\n'.join(L) + '\n')
    print('\n'.join(L))
    return 0


if __name__ == '__main__':
    sys.exit(main())
