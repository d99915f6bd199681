"""Recovery study (issue 14, must-show 1, a start): synthetic machines with 2-3 simultaneous mechanical
effects, seeded, each run through the validation loop; is the right set of effects named, are the
parameters recovered, do the 95 % intervals cover the truth, is any value non-physical?

A machine (seed s): 2 or 3 effects drawn without replacement from the effect types below, magnitudes drawn
uniformly in physical ranges at >= 3x the synthetic recording's force noise floor (12-bit force over
+-2 MN: step 977 N, RMS ~280 N). Its four recordings are those of the analysis tests (tests/analysis/
sim_helpers: the plant with the effects, a P velocity loop on a closing stroke, 1 + 1 ms I/O delay, 12-bit
position and force; the stroke speeds jittered +-10 % per machine): three fit, one held out. What this is not yet (stated in the report): the hydraulic
actuator, the stock controller in closed loop, the sidecars' noise, effects of the actuator channel,
effects outside the library.

    nice .venv/bin/python benchmarks/recovery_study.py [--machines 5] [--out reports/validation_recovery]
"""
import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests' / 'analysis'))      # the tests' synthetic machine (one copy)

import sim_helpers as h                                   # noqa: E402
from clamp_analysis import candidates as cm               # noqa: E402
from clamp_analysis.validate import ValidationSettings, run_validation   # noqa: E402
from clamp_harness.outputs import write_json              # noqa: E402
from clamp_plant.kinematics import Kinematics             # noqa: E402

SPEC = h.SPEC
G = SPEC.friction.g_mps2
M_LSP = SPEC.bodies.lsp.mass_kg
KIN = Kinematics(SPEC.geometry)
SETTINGS = ValidationSettings(savgol_window_s=0.065, hydraulic_channel=False)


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


def machine(seed, null=False):
    if null:                       # a machine with none of the library's mechanical effects
        return []
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.integers(2, 4))
    kinds = [str(k) for k in rng.choice(KINDS, size=n, replace=False)]
    return [draw_effect(k, rng) for k in kinds]


def run_machine(seed, log, null=False):
    effects = machine(seed, null)
    jit = np.random.default_rng(5000 + seed).uniform(0.9, 1.1, len(h.CONDITIONS))   # each machine its own runs
    recs = []
    for i, ((mold, v), jv) in enumerate(zip(h.CONDITIONS, jit)):
        recs.append(h.make_measurement(f's{seed}r{i}', [mk(mold) for _, _, mk in effects], mold, v * jv))
    t0 = time.perf_counter()
    s = run_validation(recs[:-1], recs[-1:], log=lambda m: None, settings=SETTINGS)
    wall = time.perf_counter() - t0
    lib = {c.name: c for c in cm.library(SPEC)}
    named = {e['name']: e for e in s['effects_added'] if e['category'] != 'unexplained'}
    truth = {k: p for k, p, _ in effects}
    params = []
    nonphysical = []
    for name, e in named.items():
        c = lib.get(name)
        for k, v in e['parameters'].items():
            if isinstance(v, str) or c is None:
                continue
            i = c.param_names.index(k)
            if not (c.lower[i] - 1e-9 <= v <= c.upper[i] + 1e-9):
                nonphysical.append(f'{name}.{k} = {v}')
    for name, tp in truth.items():
        if name not in named:
            continue
        e = named[name]
        for k, tv in tp.items():
            v = e['parameters'][k]
            ci = (e.get('ci95') or {}).get(k)
            tol = ABS_TOL.get(k)
            ok = abs(v - tv) <= (tol if tol is not None else 0.10 * abs(tv))
            params.append({'effect': name, 'parameter': k, 'true': tv, 'fitted': v, 'ci95': ci,
                           'within_tolerance': bool(ok), 'covered': (ci is not None and ci[0] <= tv <= ci[1]),
                           'relative_width': (None if ci is None or tv == 0 else (ci[1] - ci[0]) / abs(tv))})
    tp_ = len(set(named) & set(truth))
    # a true effect missed but listed among a named one's `alternatives` (the data cannot tell them apart)
    alt_of = {a['name']: e['name'] for e in s['effects_added'] for a in e.get('alternatives') or ()}
    ambiguous = {t: alt_of[t] for t in set(truth) - set(named) if t in alt_of}
    out = {'seed': seed, 'null_machine': null, 'true_effects': truth, 'named': {k: e['parameters'] for k, e in named.items()},
           'true_positive': tp_, 'false_positive': len(set(named) - set(truth)),
           'false_negative': len(set(truth) - set(named)), 'ambiguous_with': ambiguous,
           'parameters': params, 'nonphysical': nonphysical,
           'holdout_before_n': s['holdout']['rms_force_residual_before_n'],
           'holdout_after_n': s['holdout']['rms_force_residual_after_n'],
           'trade_offs': s['joint']['trade_offs'], 'unexplained': [e for e in s['effects_added']
                                                                  if e['category'] == 'unexplained'],
           'wall_s': wall}
    log(f'machine {seed}: true {sorted(truth)}; named {sorted(named)}; '
        + ', '.join(f"{p['effect']}.{p['parameter']} {p['fitted']:.4g} (true {p['true']:.4g})"
                    + ('' if p['within_tolerance'] else ' OUT') for p in params)
        + f"; held out {out['holdout_before_n']:.0f} -> {out['holdout_after_n']:.0f} N; {wall:.0f} s")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--machines', type=int, default=20)
    ap.add_argument('--null-machines', type=int, default=20, help='machines without any library effect')
    ap.add_argument('--out', default='reports/validation_recovery')
    a = ap.parse_args(argv)
    results = []
    nulls = []
    complete = False
    log = lambda m: print(m, flush=True)
    try:
        for seed in range(a.machines):
            results.append(run_machine(seed, log))
            write_json(Path(a.out) / 'recovery.json', {'machines': results}, False, force=True)
        for seed in range(a.null_machines):
            nulls.append(run_machine(100 + seed, log, null=True))
            write_json(Path(a.out) / 'recovery.json', {'machines': results, 'null_machines': nulls}, False,
                       force=True)
        complete = True
    except KeyboardInterrupt:
        print('interrupted: the machines finished so far are written', file=sys.stderr)
    tp = sum(r['true_positive'] for r in results)
    fp = sum(r['false_positive'] for r in results)
    fn = sum(r['false_negative'] for r in results)
    ps = [p for r in results for p in r['parameters']]
    widths = [p['relative_width'] for p in ps if p['relative_width'] is not None]
    amb = sum(len(r['ambiguous_with']) for r in results)
    summary = {'machines': len(results), 'precision': tp / (tp + fp) if tp + fp else None,
               'recall': tp / (tp + fn) if tp + fn else None,
               'missed_but_named_as_an_equivalent_alternative': amb,
               'parameters_within_tolerance': f"{sum(p['within_tolerance'] for p in ps)} of {len(ps)}",
               'ci95_coverage': (sum(p['covered'] for p in ps) / len(ps)) if ps else None,
               'median_relative_ci_width': float(np.median(widths)) if widths else None,
               'nonphysical_values': sum(len(r['nonphysical']) for r in results),
               'tolerance': '10 % relative; absolute ' + json.dumps(ABS_TOL),
               'null_machines': len(nulls),
               'null_machines_with_an_effect_added': sum(1 for r in nulls if r['false_positive'] > 0),
               'null_false_effects': sorted({n for r in nulls for n in r['named']})}
    write_json(Path(a.out) / 'recovery.json', {'summary': summary, 'machines': results, 'null_machines': nulls},
               complete, force=True)
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
