"""Recovery study (issue 14, must-show 1 and 2): synthetic machines with 2-3 simultaneous mechanical effects,
seeded, each run through the validation loop; is the right set of effects named, are the parameters
recovered, do the 95 % intervals cover the truth, is any value non-physical? Plus machines with none of the
library's effects (false positives) and machines with an effect outside the library (reported as
unexplained, with where and when, or misattributed?).

A machine (seed s): 2 or 3 effects drawn without replacement from the effect types below, magnitudes drawn
uniformly in physical ranges and redrawn until the effect's force (RMS over the fit samples of its
generalized force on the machine's motion) is >= 3x the noise floor: the RMS equation-error residual of the
same recordings without any effect (12-bit position over 2 m and force over +-2 MN, the conditioning of
`SETTINGS`). Its four recordings are those of the analysis tests (tests/analysis/sim_helpers: the plant with
the effects, a P velocity loop on a closing stroke, 1 + 1 ms I/O delay, 12-bit position and force; the stroke
speeds jittered +-10 % per machine): three fit, one held out.

Judged: precision and recall of the named effects; every recovered parameter within 10 % of its true value
(or the absolute tolerance of `ABS_TOL`); the 95 % interval of each parameter covering the truth; pairs that
trade off (|correlation| > 0.8 in the joint covariance, `joint.trade_offs`) judged as the pair: covered when
the truth lies in their joint 95 % ellipse, within tolerance when the force the pair predicts is within 10 %
(RMS) of the force the true pair makes (both figures beside the strict per-parameter ones).

What this is not (stated in the report): the hydraulic actuator, the stock controller in closed loop, the
sidecars' noise, effects of the actuator channel.

    nice .venv/bin/python benchmarks/recovery_study.py [--machines 20] [--null-machines 20] [--outside-machines 5]
        [--out reports/validation_recovery]
On a loaded machine in shards (each its own process; `--shard i/n` runs every n-th machine from the i-th),
then merged (the report, recovery.json and recovery.md, written from the shards' files):
    nice .venv/bin/python benchmarks/recovery_study.py --shard 0/3 --out /tmp/rs0   (and 1/3, 2/3)
    .venv/bin/python benchmarks/recovery_study.py --merge /tmp/rs0 /tmp/rs1 /tmp/rs2 --out reports/validation_recovery
"""
import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests' / 'analysis'))      # the tests' synthetic machine (one copy)

import sim_helpers as h                                   # noqa: E402
from clamp_analysis import candidates as cm               # noqa: E402
from clamp_analysis.residuals import prepare, rms         # noqa: E402
from clamp_analysis.validate import CHI2_2DOF_95, ValidationSettings, run_validation   # noqa: E402
from clamp_harness.outputs import write_json              # noqa: E402
from clamp_plant.kinematics import Kinematics             # noqa: E402

SPEC = h.SPEC
G = SPEC.friction.g_mps2
M_LSP = SPEC.bodies.lsp.mass_kg
KIN = Kinematics(SPEC.geometry)
# the conditioning low-pass at ~9.8 Hz (the Savitzky-Golay bandwidth of a 65 ms window): over 5 / 10 / 20 Hz
# the 10 Hz one left the smallest residual of a mass-error machine with the 12-bit position (546 N against
# 1244 / 3531 N); the default 51 ms window (12.6 Hz) suits the development recordings' finer position
SETTINGS = ValidationSettings(savgol_window_s=0.065, hydraulic_channel=False)
SNR_MIN = 3.0                  # effect force RMS >= 3x the noise floor
LIB = {c.name: c for c in cm.library(SPEC)}


def draw_effect(kind, rng):
    """(candidate name, truth {parameter: value}, effect dicts per mold mass) of one effect type."""
    if kind == 'coulomb_lsp':
        mu = rng.uniform(0.03, 0.12)
        return kind, {'friction_coefficient': mu}, lambda mold: {
            'class': 'CoulombFriction', 'parameters': {'body': 'lsp', 'force_n': mu * (M_LSP + mold) * G}}
    if kind == 'coulomb_crosshead':
        f = rng.uniform(10e3, 40e3)
        return kind, {'force_n': f}, lambda mold: {'class': 'CoulombFriction',
                                                   'parameters': {'body': 'crosshead', 'force_n': f}}
    if kind == 'viscous_lsp':
        c = rng.uniform(2e4, 8e4)
        return kind, {'coefficient_ns_per_m': c}, lambda mold: {
            'class': 'ViscousFriction', 'parameters': {'body': 'lsp', 'coefficient_ns_per_m': c}}
    if kind == 'mass_error':
        dm = rng.uniform(2000.0, 9000.0)
        return kind, {'crosshead_kg': 0.0, 'lsp_kg': dm}, lambda mold: {
            'class': 'MassError', 'parameters': {'crosshead_kg': 0.0, 'lsp_kg': dm}}
    if kind == 'stretch_friction_lsp':
        f = rng.uniform(15e3, 40e3)
        q0 = rng.uniform(0.5, 1.1)
        x0, x1 = KIN.lsp_position(q0), KIN.lsp_position(q0 + rng.uniform(0.2, 0.35))
        return kind, {'force_n': f, 'x_from_m': x0, 'x_to_m': x1}, lambda mold: {
            'class': 'StretchFriction', 'parameters': {'coordinate': 'lsp', 'force_n': f, 'x_from_m': x0,
                                                       'x_to_m': x1}}
    raise ValueError(kind)


KINDS = ('coulomb_lsp', 'coulomb_crosshead', 'viscous_lsp', 'mass_error', 'stretch_friction_lsp')
# absolute tolerances for parameters whose true value is small or zero
ABS_TOL = {'crosshead_kg': 300.0, 'x_from_m': 0.01, 'x_to_m': 0.01}


def recordings(seed, effects, extra_force=None):
    jit = np.random.default_rng(5000 + seed).uniform(0.9, 1.1, len(h.CONDITIONS))   # each machine its own runs
    return [h.make_measurement(f's{seed}r{i}', [mk(mold) for _, _, mk in effects], mold, v * jv,
                               extra_force=extra_force)
            for i, ((mold, v), jv) in enumerate(zip(h.CONDITIONS, jit))]


def theta_of(name, truth):
    return np.array([truth[k] for k in LIB[name].param_names], dtype=float)


def effect_force(preps, name, truth):
    """The effect's generalized force on the recordings' motion (the candidate's own law, true parameters)."""
    return [LIB[name].delta(p, theta_of(name, truth)) for p in preps]


class Floor:
    """The noise floor of a machine's recordings: the RMS mechanics residual of the same runs (speeds, molds)
    without any effect, and their prepared motion (to size an effect before its machine is simulated)."""

    def __init__(self, seed):
        recs = recordings(seed, [])[:-1]
        self.preps = [prepare(m, SPEC, SETTINGS.savgol_window_s) for m in recs]
        self.rms_n = rms(np.concatenate([p.residual_mechanics_n[p.mask] for p in self.preps]))

    def snr(self, name, truth):
        d = effect_force(self.preps, name, truth)
        return rms(np.concatenate([x[p.mask] for x, p in zip(d, self.preps)])) / self.rms_n


def machine(seed, floor=None, null=False):
    """[(kind, truth, maker)], [snr per effect]: magnitudes redrawn (seeded) until >= SNR_MIN x the floor."""
    if null:                       # a machine with none of the library's mechanical effects
        return [], []
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.integers(2, 4))
    kinds = [str(k) for k in rng.choice(KINDS, size=n, replace=False)]
    out, snrs = [], []
    for k in kinds:
        for _ in range(50):
            e = draw_effect(k, rng)
            s = floor.snr(k, e[1]) if floor is not None else float('nan')
            if floor is None or s >= SNR_MIN:
                break
        out.append(e)
        snrs.append(s)
    return out, snrs


def outside_effect(seed):
    """An effect outside the library: a force ripple (pump pulsation, a structural mode) of 3-6 Hz on the
    measured cylinder force during 0.5 s of the stroke (a burst: it has a where and a when)."""
    rng = np.random.default_rng(3000 + seed)
    amp = rng.uniform(8e3, 15e3)
    f_hz = rng.uniform(3.0, 6.0)
    t0 = rng.uniform(0.4, 0.9)
    win = (t0, t0 + 0.5)

    def extra(t):
        on = (t >= win[0]) & (t < win[1])
        return np.where(on, amp * np.sin(2.0 * np.pi * f_hz * (t - t0)), 0.0)
    return {'amplitude_n': amp, 'frequency_hz': f_hz, 'acts_s': list(win)}, extra


def judge_pairs(s, truth, named, params):
    """Trade-off pairs (|r| > 0.8) between parameters of correctly named effects, each parameter in one pair
    at most (the strongest first): covered when the truth lies in the pair's joint 95 % ellipse (Mahalanobis^2
    <= chi^2_2(0.95)); within tolerance when the pair's force is within 10 % RMS of the true pair's."""
    J = s['joint']
    labels = J['parameters']
    idx = {lab: i for i, lab in enumerate(labels)}
    C = np.array([[np.nan if x is None else x for x in row] for row in J['covariance']], dtype=float)
    vals = np.array(J['values'], dtype=float)
    used = set()
    pairs = []
    for t in sorted(J['trade_offs'], key=lambda t: -abs(t['correlation'])):
        a, b = t['a'], t['b']
        ea, pa = a.split('.', 1)
        eb, pb = b.split('.', 1)
        if a in used or b in used or ea not in truth or eb not in truth or ea not in named or eb not in named:
            continue
        ia, ib = idx[a], idx[b]
        d = vals[[ia, ib]] - np.array([truth[ea][pa], truth[eb][pb]])
        c2 = C[np.ix_([ia, ib], [ia, ib])]
        if not np.all(np.isfinite(c2)):
            continue
        m2 = float(d @ np.linalg.pinv(c2) @ d)
        pairs.append({'a': a, 'b': b, 'correlation': t['correlation'], 'mahalanobis2': m2,
                      'covered': m2 <= CHI2_2DOF_95})
        used |= {a, b}
    return pairs


def pair_force_error(preps, pair, truth, named):
    """RMS of (the force of the pair's fitted effects - the true effects' force) / RMS of the true force."""
    effs = sorted({pair['a'].split('.', 1)[0], pair['b'].split('.', 1)[0]})
    fit = [sum(x) for x in zip(*[effect_force(preps, e, {**truth[e], **{k: v for k, v in named[e].items()
                                                                         if not isinstance(v, str)}})
                                 for e in effs])]
    true = [sum(x) for x in zip(*[effect_force(preps, e, truth[e]) for e in effs])]
    num = rms(np.concatenate([(f - t)[p.mask] for f, t, p in zip(fit, true, preps)]))
    den = rms(np.concatenate([t[p.mask] for t, p in zip(true, preps)]))
    return num / den if den > 0 else float('inf')


def run_machine(seed, log, kind='library'):
    floor = Floor(seed)
    effects, snrs = machine(seed, floor, null=(kind != 'library'))
    extra, outside = None, None
    if kind == 'outside':
        outside, extra = outside_effect(seed)
    recs = recordings(seed, effects, extra)
    t0 = time.perf_counter()
    s = run_validation(recs[:-1], recs[-1:], log=lambda m: None, settings=SETTINGS)
    wall = time.perf_counter() - t0
    preps = [prepare(m, SPEC, SETTINGS.savgol_window_s) for m in recs[:-1]]
    named = {e['name']: e['parameters'] for e in s['effects_added'] if e['category'] != 'unexplained'}
    entries = {e['name']: e for e in s['effects_added'] if e['category'] != 'unexplained'}
    truth = {k: p for k, p, _ in effects}
    params = []
    nonphysical = []
    for name, e in entries.items():
        c = LIB.get(name)
        for k, v in e['parameters'].items():
            if isinstance(v, str) or c is None:
                continue
            i = c.param_names.index(k)
            if not (c.lower[i] - 1e-9 <= v <= c.upper[i] + 1e-9):
                nonphysical.append(f'{name}.{k} = {v}')
    for name, tp in truth.items():
        if name not in entries:
            continue
        e = entries[name]
        for k, tv in tp.items():
            v = e['parameters'][k]
            ci = (e.get('ci95') or {}).get(k)
            tol = ABS_TOL.get(k)
            ok = abs(v - tv) <= (tol if tol is not None else 0.10 * abs(tv))
            params.append({'effect': name, 'parameter': k, 'true': tv, 'fitted': v, 'ci95': ci,
                           'within_tolerance': bool(ok), 'covered': (ci is not None and ci[0] <= tv <= ci[1]),
                           'relative_width': (None if ci is None or tv == 0 else (ci[1] - ci[0]) / abs(tv))})
    pairs = judge_pairs(s, truth, named, params)
    for pr in pairs:
        pr['force_error'] = pair_force_error(preps, pr, truth, named)
        pr['within_tolerance'] = bool(pr['force_error'] <= 0.10)
    tp_ = len(set(named) & set(truth))
    # a true effect missed but listed among a named one's `alternatives` (the data cannot tell them apart)
    alt_of = {a['name']: e['name'] for e in s['effects_added'] for a in e.get('alternatives') or ()}
    ambiguous = {t: alt_of[t] for t in set(truth) - set(named) if t in alt_of}
    unexplained = [e for e in s['effects_added'] if e['category'] == 'unexplained']
    out = {'seed': seed, 'kind': kind, 'null_machine': kind == 'null', 'true_effects': truth,
           'snr': dict(zip(truth, snrs)), 'noise_floor_n': floor.rms_n,
           'named': named, 'true_positive': tp_, 'false_positive': len(set(named) - set(truth)),
           'false_negative': len(set(truth) - set(named)), 'ambiguous_with': ambiguous,
           'parameters': params, 'pairs': pairs, 'nonphysical': nonphysical,
           'simplified': s.get('simplified', []), 'pruned': s.get('pruned', []),
           'holdout_before_n': s['holdout']['rms_force_residual_before_n'],
           'holdout_after_n': s['holdout']['rms_force_residual_after_n'],
           'trade_offs': s['joint']['trade_offs'], 'unexplained': unexplained, 'wall_s': wall}
    if outside is not None:
        out['outside_effect'] = outside
        mech = [u for u in unexplained if u['channel'] == 'mechanics']
        out['reported_unexplained'] = bool(mech)
        out['misattributed_to'] = sorted(named)
        if mech:
            w = mech[0]['parameters'].get('dominant_time_s')
            out['unexplained_when_s'] = w
            out['when_overlaps_truth'] = bool(w and w[0] < outside['acts_s'][1] and w[1] > outside['acts_s'][0])
    log(f'machine {seed} ({kind}): true ' + ', '.join(f'{k} (SNR {x:.1f})' for k, x in zip(truth, snrs)) + '; '
        f'named {sorted(named)}; '
        + ', '.join(f"{p['effect']}.{p['parameter']} {p['fitted']:.4g} (true {p['true']:.4g})"
                    + ('' if p['within_tolerance'] else ' OUT') + ('' if p['covered'] else ' uncovered')
                    for p in params)
        + (f"; unexplained {[u['channel'] for u in unexplained]}" if unexplained else '')
        + f"; held out {out['holdout_before_n']:.0f} -> {out['holdout_after_n']:.0f} N; {wall:.0f} s")
    return out


def summarise(results, nulls, outsides):
    tp = sum(r['true_positive'] for r in results)
    fp = sum(r['false_positive'] for r in results)
    fn = sum(r['false_negative'] for r in results)
    ps = [p for r in results for p in r['parameters']]
    widths = [p['relative_width'] for p in ps if p['relative_width'] is not None]
    # pair-judged: a parameter of a trade-off pair is judged with its partner (one item per pair)
    in_pair = {(r['seed'], lab) for r in results for pr in r['pairs'] for lab in (pr['a'], pr['b'])}
    singles = [p for r in results for p in r['parameters']
               if (r['seed'], f"{p['effect']}.{p['parameter']}") not in in_pair]
    prs = [pr for r in results for pr in r['pairs']]
    n_items = len(singles) + len(prs)
    snr = [x for r in results for x in r['snr'].values()]
    return {
        'machines': len(results), 'precision': tp / (tp + fp) if tp + fp else None,
        'recall': tp / (tp + fn) if tp + fn else None,
        'true_effects': tp + fn, 'named_correctly': tp, 'named_wrongly': fp, 'missed': fn,
        'effects_below_3x_noise_floor': sum(1 for x in snr if x < SNR_MIN),
        'min_effect_snr': min(snr) if snr else None,
        'missed_but_named_as_an_equivalent_alternative': sum(len(r['ambiguous_with']) for r in results),
        'parameters_within_tolerance': f"{sum(p['within_tolerance'] for p in ps)} of {len(ps)}",
        'parameters_within_tolerance_pairs_judged_as_pairs':
            f"{sum(p['within_tolerance'] for p in singles) + sum(pr['within_tolerance'] for pr in prs)} of {n_items}",
        'ci95_coverage': (sum(p['covered'] for p in ps) / len(ps)) if ps else None,
        'ci95_coverage_pairs_judged_as_pairs':
            ((sum(p['covered'] for p in singles) + sum(pr['covered'] for pr in prs)) / n_items) if n_items else None,
        'trade_off_pairs_judged': len(prs),
        'median_relative_ci_width': float(np.median(widths)) if widths else None,
        'nonphysical_values': sum(len(r['nonphysical']) for r in results),
        'tolerance': '10 % relative; absolute ' + json.dumps(ABS_TOL),
        'noise_floor_n_median': float(np.median([r['noise_floor_n'] for r in results])) if results else None,
        'library_machines_with_an_unexplained_entry': sum(1 for r in results if r['unexplained']),
        'null_machines': len(nulls),
        'null_machines_with_an_unexplained_entry': sum(1 for r in nulls if r['unexplained']),
        'null_machines_with_an_effect_added': sum(1 for r in nulls if r['false_positive'] > 0),
        'null_false_positive_rate': (sum(1 for r in nulls if r['false_positive'] > 0) / len(nulls)) if nulls else None,
        'null_false_effects': sorted({n for r in nulls for n in r['named']}),
        'outside_machines': len(outsides),
        'outside_reported_unexplained': sum(1 for r in outsides if r.get('reported_unexplained')),
        'outside_misattributed': sum(1 for r in outsides if r['named']),
        'outside_when_found': sum(1 for r in outsides if r.get('when_overlaps_truth')),
        'wall_s_total': sum(r['wall_s'] for r in results + nulls + outsides),
    }


def write_markdown(path, data):
    """recovery.md: the summary, the per-machine table and the command."""
    sm = data['summary']
    L = ['# Recovery study (issue 14, must-show 1 and 2)', '',
         f"Generated by `{data['command']}` (benchmarks/recovery_study.py); "
         f"{'complete' if data.get('complete') else 'INCOMPLETE'}; load average at the start "
         + ', '.join(f'{x:.1f}' for x in data['load_average_start']) + '.', '',
         'Synthetic machines (tests/analysis/sim_helpers: thesis actuator, P velocity loop, 12-bit position and '
         'force, three fit recordings and one held out, speeds jittered +-10 %), 2-3 simultaneous mechanical '
         'effects each, magnitudes redrawn until the effect force is >= 3x the noise floor (the RMS equation-error '
         'residual of the same runs without effects). Not in this study: the hydraulic actuator, the stock '
         'controller in closed loop, the sidecars\' noise, actuator-channel effects.', '',
         '| figure | value | target |', '|---|---|---|']
    f = lambda x: 'n/a' if x is None else (f'{x:.3f}' if isinstance(x, float) else str(x))
    rows = [('precision', f(sm['precision']), '>= 0.9'), ('recall', f(sm['recall']), '>= 0.9'),
            ('effects named correctly / wrongly / missed', f"{sm['named_correctly']} / {sm['named_wrongly']} / "
             f"{sm['missed']} (of {sm['true_effects']})", ''),
            ('effects below 3x the noise floor (min SNR)', f"{sm['effects_below_3x_noise_floor']} ({f(sm['min_effect_snr'])})", '0'),
            ('noise floor (median RMS, N)', f(sm['noise_floor_n_median']), ''),
            ('parameters within tolerance, per parameter', sm['parameters_within_tolerance'], 'all'),
            ('parameters within tolerance, trade-off pairs judged as the pair', sm['parameters_within_tolerance_pairs_judged_as_pairs'], 'all'),
            ('95 % interval coverage, per parameter', f(sm['ci95_coverage']), '0.85-0.99'),
            ('95 % coverage, trade-off pairs judged jointly (ellipse)', f(sm['ci95_coverage_pairs_judged_as_pairs']), '0.85-0.99'),
            ('trade-off pairs judged', f(sm['trade_off_pairs_judged']), ''),
            ('median relative 95 % interval width', f(sm['median_relative_ci_width']), 'reported'),
            ('non-physical values', f(sm['nonphysical_values']), '0'),
            ('machines with an `unexplained` entry: library / null',
             f"{sm['library_machines_with_an_unexplained_entry']} of {sm['machines']} / "
             f"{sm['null_machines_with_an_unexplained_entry']} of {sm['null_machines']}", ''),
            ('null machines with an effect added (false-positive rate)',
             f"{sm['null_machines_with_an_effect_added']} of {sm['null_machines']} ({f(sm['null_false_positive_rate'])})", '0'),
            ('outside-library machines reported unexplained / misattributed / when found',
             f"{sm['outside_reported_unexplained']} / {sm['outside_misattributed']} / {sm['outside_when_found']} "
             f"of {sm['outside_machines']}", 'all / 0 / all')]
    L += [f'| {a} | {b} | {c} |' for a, b, c in rows]
    L += ['', f"Tolerance: {sm['tolerance']}. A trade-off pair (|r| > 0.8 in the joint covariance) is covered when "
          'the true pair lies in its joint 95 % ellipse and within tolerance when the force the fitted pair makes is '
          'within 10 % (RMS over the fit samples) of the true pair\'s force.', '',
          '## Machines', '', '| seed | true effects (SNR) | named | parameters (fitted / true; ok = within tolerance, '
          'c = covered) | held out RMS before -> after (N) |', '|---|---|---|---|---|']
    for r in data['machines'] + data['null_machines'] + data['outside_machines']:
        tr = ', '.join(f"{k} ({r['snr'].get(k, float('nan')):.0f})" for k in sorted(r['true_effects'])) or '-'
        if r.get('outside_effect'):
            o = r['outside_effect']
            tr = (f"outside: {o['amplitude_n'] / 1e3:.1f} kN, {o['frequency_hz']:.1f} Hz ripple at "
                  f"{o['acts_s'][0]:.2f}-{o['acts_s'][1]:.2f} s")
        nm = ', '.join(sorted(r['named'])) or '-'
        if r['unexplained']:
            nm += '; unexplained: ' + ', '.join(
                u['channel'] + (f" at {u['parameters']['dominant_time_s'][0]:.2f}-{u['parameters']['dominant_time_s'][1]:.2f} s"
                                if u['parameters'].get('dominant_time_s') else '') for u in r['unexplained'])
        ps = '; '.join(f"{p['effect']}.{p['parameter']} {p['fitted']:.4g} / {p['true']:.4g}"
                       f" ({'ok' if p['within_tolerance'] else 'OUT'}{', c' if p['covered'] else ''})"
                       for p in r['parameters'])
        for pr in r['pairs']:
            ps += (f"; pair {pr['a']} + {pr['b']} (r {pr['correlation']:+.2f}): force error "
                   f"{100 * pr['force_error']:.1f} %, {'covered' if pr['covered'] else 'not covered'} jointly")
        L.append(f"| {r['seed']} ({r['kind']}) | {tr} | {nm} | {ps or '-'} | "
                 f"{r['holdout_before_n']:.0f} -> {r['holdout_after_n']:.0f} |")
    L += ['', '![parameter errors](recovery.png)']
    Path(path).write_text('\n'.join(L) + '\n')


def plot(path, data):
    """recovery.png: every recovered parameter's error and 95 % interval relative to its true value (absolute
    for the small ones, in units of its tolerance), machine by machine; red: the interval misses the truth."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    ps = [(r['seed'], p) for r in data['machines'] for p in r['parameters']]
    if not ps:
        return
    fig, ax = plt.subplots(figsize=(12, 5))
    for i, (seed, p) in enumerate(ps):
        tol = ABS_TOL.get(p['parameter'])
        unit = tol / 0.10 if tol is not None else abs(p['true'])       # 0.1 on the axis = the tolerance
        e = (p['fitted'] - p['true']) / unit
        ci = p['ci95']
        col = 'tab:blue' if p['covered'] else 'tab:red'
        if ci is not None:
            ax.plot([i, i], [(ci[0] - p['true']) / unit, (ci[1] - p['true']) / unit], color=col, lw=1.5)
        ax.plot(i, e, 'o', color=col, ms=3)
    ax.axhline(0.0, color='k', lw=0.8)
    for y in (-0.1, 0.1):
        ax.axhline(y, color='grey', lw=0.8, ls='--')
    ax.set_ylim(-0.4, 0.4)
    ax.set_xticks(range(len(ps)))
    ax.set_xticklabels([f"{seed}:{p['effect'][:10]}.{p['parameter'][:8]}" for seed, p in ps], rotation=90, fontsize=6)
    ax.set_ylabel('(fitted - true) / true  (small ones: / (10 x abs. tolerance))')
    ax.set_title('Recovery study: parameter errors with 95 % intervals (dashed: the 10 % tolerance; red: not covered)')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--machines', type=int, default=20)
    ap.add_argument('--null-machines', type=int, default=20, help='machines without any library effect')
    ap.add_argument('--outside-machines', type=int, default=5, help='machines with an effect outside the library')
    ap.add_argument('--out', default='reports/validation_recovery')
    ap.add_argument('--shard', default='0/1', help='i/n: run every n-th machine from the i-th (a process each)')
    ap.add_argument('--merge', nargs='+', default=None, help='shard output directories to merge into --out')
    ap.add_argument('--seeds', default=None, help='comma-separated seeds to run (library 0.., null 100.., outside 200..)'
                                                 ' instead of --shard')
    a = ap.parse_args(argv)
    out = Path(a.out)
    argv_s = ' '.join(argv if argv is not None else sys.argv[1:])
    if a.merge:
        parts = [json.loads((Path(d) / 'recovery.json').read_text()) for d in a.merge]
        key = lambda r: r['seed']
        uniq = lambda rs: sorted({r['seed']: r for r in rs}.values(), key=key)     # a seed run twice: once
        results = uniq([r for p in parts for r in p['machines']])
        nulls = uniq([r for p in parts for r in p['null_machines']])
        outsides = uniq([r for p in parts for r in p['outside_machines']])
        complete = (len(results), len(nulls), len(outsides)) == (a.machines, a.null_machines, a.outside_machines)
        data = {'summary': summarise(results, nulls, outsides), 'machines': results, 'null_machines': nulls,
                'outside_machines': outsides, 'load_average_start': parts[0]['load_average_start'],
                'load_average_end': [p['load_average_now'] for p in parts],
                'command': ' ; '.join(p['command'] for p in parts) + f' ; merged: {argv_s}',
                'complete': complete}
        write_json(out / 'recovery.json', data, complete, force=True)
        write_markdown(out / 'recovery.md', data)
        plot(out / 'recovery.png', data)
        print(json.dumps(data['summary'], indent=1))
        return 0
    i_sh, n_sh = (int(x) for x in a.shard.split('/'))
    wanted = None if a.seeds is None else {int(x) for x in a.seeds.split(',')}
    mine = lambda k: (k % n_sh == i_sh) if wanted is None else (jobs[k][0] in wanted)
    results, nulls, outsides = [], [], []
    complete = False
    log = lambda m: print(m, flush=True)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    command = 'nice .venv/bin/python benchmarks/recovery_study.py ' + argv_s

    def save(done):
        data = {'summary': summarise(results, nulls, outsides), 'machines': results, 'null_machines': nulls,
                'outside_machines': outsides, 'load_average_start': load0, 'load_average_now': os.getloadavg(),
                'command': command, 'complete': done}
        write_json(out / 'recovery.json', data, done, force=True)
        if n_sh == 1:
            write_markdown(out / 'recovery.md', data)
            plot(out / 'recovery.png', data)
    jobs = ([(s, 'library') for s in range(a.machines)] + [(100 + s, 'null') for s in range(a.null_machines)]
            + [(200 + s, 'outside') for s in range(a.outside_machines)])
    try:
        for k, (seed, kind) in enumerate(jobs):
            if not mine(k):
                continue
            r = run_machine(seed, log, kind)
            {'library': results, 'null': nulls, 'outside': outsides}[kind].append(r)
            save(False)
        complete = True
    except KeyboardInterrupt:
        print('interrupted: the machines finished so far are written', file=sys.stderr)
    save(complete)
    print(json.dumps(summarise(results, nulls, outsides), indent=1))
    print(f'wall {time.perf_counter() - t0:.0f} s, load average {load0} -> {os.getloadavg()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
