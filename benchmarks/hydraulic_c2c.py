#!/usr/bin/env python3
"""Must-show 4 of issue 13: C2C on the hydraulic plant (the fitted twin) against the sidecar profile, on the
flow-valve controller; an ideal follower at the same margins; a Monte-Carlo of the tuned settings.

    nice .venv/bin/python benchmarks/hydraulic_c2c.py [--fitted-model reports/validation_current/split_A/fitted_model.json]
        [--molds 0 5000 10000 15000] [--cycles 10] [--mc 50] [--out reports/hydraulic_tune] [--fresh]
        [--scenarios closing opening] [--band full|reduced|hydraulic] [--mc-from I --mc-step N]

Per mold and scenario (closing, opening):
* baseline: one nominal run (no variation) of the sidecar profile as the hydraulic runs plan it
  (clamp_reference defaults + scenarios.HYDRAULIC_PROFILE: v_fast 1.1, q_dec1 0.85, q_dec2 0.5, q_open_dec 1.35; the
  sidecars' q_dec1 0.75 rang to 0.70 m/s at the mold-protection zone on an earlier twin) with the tuning profile on
  top (tune.tuning_profile: t_dec1 for the mold mass, tune.hydraulic_deceleration_time_s, and dec1_overlap), so that
  baseline, tuning and ideal follower share every profile value; the stock-profile run (t_dec1 0.35 s, what
  `clamp simulate` runs without a params file) is recorded beside it and shown;
* C2C: `clamp_harness.tune.tune` as `clamp tune SCENARIO --actuator hydraulic --fitted-model FILE --cycles N` runs
  it (project margins: 30 / 20 / 20 mm on the worst of the cycle and the band corners), the tuned params file
  written (`tune.tuned_params`: the deployed cycle, its nominal run);
* ideal follower: the same reference generator driven by a perfect tracker (q_k = q_{k-1} + v_ref T, no lag,
  no delay), its points solved so that its margins (the same definition, on its v = v_ref) are exactly the targets.
  Solved per mold, on that mold's profile (its t_dec1), the values the baseline and the tuning run (checked per row:
  pass 'same_profile'). Its gain = the stock points' time to the end of the decelerations (closing: clamping starts at q_contact +
  clamp_margin; opening: the final positioning at q_open - d_pos_open) minus the solved points' time; after that
  both runs are the same.
Criteria (printed with the figures): closing reduction >= 10 % and real cut >= 0.8 x the ideal cut (seconds),
opening >= 5 %, zero violations in the tuning cycles; the Monte-Carlo: ``--mc`` cycles (scenario cycle: the tuned
closing and opening points of each mold, molds in turn) with friction +-10 %, LSP + mold mass +-5 %, valve flow
+-10 %, spool lag +-30 %, pump flow +-5 %, bulk modulus -30 / +20 %, position-sensor noise 0.1 mm (Gaussian;
the rack has no pressure-noise parameter), zero violations.

Resumable: each finished piece is a JSON file under OUT/runs/ (complete flag); a rerun skips the complete ones
(--fresh: redo). Ctrl-C: the finished pieces stay; the table is written from what exists. Progress on stderr.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODEL = ROOT / 'reports' / 'validation_current' / 'split_A' / 'fitted_model.json'   # today's clamp validate twin
SCENARIOS = ('closing', 'opening')
CLOSING_MIN_PERCENT, OPENING_MIN_PERCENT, IDEAL_FRACTION = 10.0, 5.0, 0.8
#: the profile values the ideal follower and the real tuning share (shown per row)
IDEAL_PROFILE_KEYS = ('v_fast', 't_dec1', 'v_mp', 't_dec2', 'v_dk', 'dec1_overlap', 'v_open', 'v_open_low')


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _write(path: Path, data: dict, complete: bool) -> None:
    from clamp_harness.outputs import write_json
    write_json(path, data, complete, force=True, what='benchmark result')


def _done(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if data.get('complete') else None


def _opts(mold_kg: float, model: Path, reference: dict | None = None, profile: dict | None = None):
    from clamp_harness.scenarios import RunOptions
    return RunOptions(actuator='hydraulic', fitted_model=str(model), mold_mass_kg=mold_kg,
                      overrides={'reference': {**(profile or {}), **(reference or {})}})


# ------------------------------------------------------------------------------------- real runs
def baseline(scenario: str, mold_kg: float, model: Path, profile: dict | None = None) -> dict:
    """The stock points on the profile the tuning runs (tune.tuning_profile: t_dec1 for the mold mass, dec1_overlap)
    -- the criterion's baseline: the same profile values as the tuning and the ideal follower; and, for the record,
    the stock run as `clamp simulate SCENARIO --actuator hydraulic` makes it (scenarios.HYDRAULIC_PROFILE)."""
    from clamp_harness.loop import run_in_process
    from clamp_harness.tune import measure, tuning_profile
    t0 = time.perf_counter()
    result = run_in_process(scenario, _opts(mold_kg, model, tuning_profile(mold_kg, 'hydraulic'), profile))
    s = measure(result, None)
    ref = result.values['reference']
    plain = measure(run_in_process(scenario, _opts(mold_kg, model, profile=profile)), None)
    return {'duration_s': s['duration_s'], 'violations': len(s['limit_violations']), 'margins_m': s['margins_m'],
            'decel_points_m': {k: ref[k] for k in ('q_dec1', 'q_dec2', 'q_open_dec')},
            'reference': dict(ref), 'stock_profile_run': {'duration_s': plain['duration_s'],
                                                           'violations': len(plain['limit_violations']),
                                                           'margins_m': plain['margins_m']},
            'wall_s': time.perf_counter() - t0}


def c2c(scenario: str, mold_kg: float, model: Path, cycles: int, params_out: Path, band_kind: str = 'full',
        profile: dict | None = None) -> dict:
    from clamp_harness.tune import RobustBand, tune, tuned_params, tuning_profile, write_tuned_params, TuneError
    from clamp_harness.scenarios import PROVENANCE_SECTION
    opts = _opts(mold_kg, model, tuning_profile(mold_kg, 'hydraulic'), profile)
    t0 = time.perf_counter()
    band = {'full': RobustBand(), 'reduced': RobustBand(gain_fraction=0.0),           # reduced: 4 corners, not 8
            'hydraulic': RobustBand(gain_fraction=0.0, valve_flow_fraction=0.10)}[band_kind]
    summary = tune(scenario, opts, cycles, log=lambda m: log(f'  [{scenario} {mold_kg / 1000:.0f} t] {m}'), band=band)
    wall = time.perf_counter() - t0
    out = {'summary': summary, 'tune_wall_s': wall, 'band': band_kind}
    try:
        doc = tuned_params(scenario, opts, summary)
    except TuneError as exc:
        out['deploy_error'] = str(exc)
        return out
    write_tuned_params(params_out, doc, force=True)
    out['params_file'] = str(params_out)
    out['provenance'] = doc[PROVENANCE_SECTION]['ros__parameters']
    out['reference'] = doc['reference']['ros__parameters']
    return out


# --------------------------------------------------------------------------------- ideal follower
def follow(reference: dict, scenario: str, points: dict | None = None) -> dict:
    """The reference generator driven by a perfect tracker: time to the end of the decelerations, margins."""
    from clamp_plant.spec import MachineSpec
    from clamp_reference.margins import closing_margins, opening_margin
    from clamp_reference.params import profile_values
    from clamp_reference.profile import MachineLimits, ProfileGenerator, ProfileParams
    from clamp_harness.tune import PROJECT_MARGINS
    spec = MachineSpec.load()
    values = {**reference, **(points or {}), 'scenario': scenario}
    p = ProfileParams.from_values(profile_values(values), MachineLimits.from_spec(spec))
    gen = ProfileGenerator(p, scenario)
    period = 1.0 / spec.io.sample_rate_hz
    q = p.q_lock if scenario == 'opening' else p.q_open
    end = (p.q_contact + p.clamp_margin) if scenario == 'closing' else (p.q_open - p.d_pos_open)
    ts, qs, vs = [], [], []
    for k in range(int(20.0 / period)):
        t = k * period
        r = gen.step(t, q)
        ts.append(t), qs.append(q), vs.append(r.v_ref_mps)
        q = q + r.v_ref_mps * period
        if (scenario == 'closing' and q <= end) or (scenario == 'opening' and q >= end):
            break
    t_end = (len(ts)) * period
    t, qa, va = np.array(ts), np.array(qs), np.array(vs)
    if scenario == 'closing':
        lim = spec.profile
        m = closing_margins(t, qa, va, lim.mold_protection_start_m, lim.mold_protection_speed_mps,
                            lim.die_kiss_position_m, lim.die_kiss_speed_mps)
        margins = {'mold_protection': m.margin_mp_m, 'die_kiss': m.margin_dk_m}
    else:
        qa = np.append(qa, q)
        va = np.append(va, va[-1])
        t = np.append(t, t_end)
        m = opening_margin(t, qa, va, end, PROJECT_MARGINS.opening_limit_mps(p.v_open_low))
        margins = {'opening': m.margin_m}
    return {'time_to_end_s': t_end, 'margins_m': margins, 'points': {k: values[k] for k in
                                                                     ('q_dec1', 'q_dec2', 'q_open_dec')}}


def ideal(reference_stock: dict, reference_tuning: dict, scenario: str) -> dict:
    """The ideal follower's stock time, its points solved to the targets (brentq per point, alternated), its gain."""
    from scipy.optimize import brentq
    from clamp_harness.tune import POINTS, PROJECT_MARGINS, SCENARIO_POINTS
    reference_tuning = {**reference_stock, **reference_tuning}     # the same die-kiss contact for both
    stock = follow(reference_stock, scenario)
    points = {n: reference_tuning[n] for n in SCENARIO_POINTS[scenario]}

    def margin(name, q):
        try:
            return follow(reference_tuning, scenario, {**points, name: q})['margins_m'][POINTS[name][0]] \
                - PROJECT_MARGINS.target(POINTS[name][0])
        except ValueError:                   # the profile refuses the point (ramps do not fit)
            return math.nan
    for _ in range(3):                   # alternate: a point's margin may depend on the other (dec1_overlap)
        for n in points:
            later = POINTS[n][1]
            q, f = points[n], margin(n, points[n])
            step = 0.002 if f > 0 else -0.002         # towards the zone while the margin is above the target
            while True:
                q_next = q + later * step
                f_next = margin(n, q_next)
                if not math.isfinite(f_next):          # the profile refuses it: the ideal follower stops there too
                    break
                if f_next * f <= 0.0:
                    q = float(brentq(lambda x: margin(n, x), min(q, q_next), max(q, q_next), xtol=1e-6))
                    break
                q, f = q_next, f_next
            points[n] = q
    tuned = follow(reference_tuning, scenario, points)
    return {'stock': stock, 'tuned': tuned, 'gain_s': stock['time_to_end_s'] - tuned['time_to_end_s']}


# ------------------------------------------------------------------------ the written file, nominal
def deployed_stretches(scenario: str, params_file: str) -> dict:
    """The written params file run once as `clamp simulate SCENARIO --params FILE` does: must-show 3's tracking
    criterion (every constant-reference stretch >= 100 ms: 5-30 Hz RMS of v - v_ref < 5 mm/s) on the tuned setting."""
    from clamp_harness.loop import run_in_process
    from clamp_harness.scenarios import RunOptions
    from clamp_harness.summary import run_trace
    from clamp_harness.tracking import constant_reference_stretches
    r = run_in_process(scenario, RunOptions(params_file=params_file))
    st = constant_reference_stretches(run_trace(r))
    return {'stretches': [{'phase': x.phase, 'start_s': x.start_s, 'end_s': x.end_s, 'band_rms_mps': x.band_rms_mps}
                          for x in st],
            'worst_band_rms_mps': max((x.band_rms_mps for x in st), default=0.0), 'limit_mps': 5e-3}


# ---------------------------------------------------------------------------------- Monte-Carlo
def mc_cycle(i: int, mold_kg: float, points: dict, reference: dict, model: Path, seed: int, folder: Path) -> dict:
    from clamp_harness.loop import run_in_process
    from clamp_harness.scenarios import RunOptions
    from clamp_harness.tune import (CycleVariation, HydraulicVariation, centred_mold_mass_kg, measure,
                                    varied_model_file)
    rng = np.random.default_rng([seed, i])
    mech = CycleVariation(friction_fraction=0.10, gain_fraction=0.0, mass_fraction=0.05, position_noise_m=1e-4)
    over = mech.draw(rng)
    scales = HydraulicVariation().draw(rng)
    varied = varied_model_file(model, scales, folder / f'model_{i:03d}.json')
    over['plant'].update(fitted_model=str(varied))
    over['controller'] = {'ff_model_file': str(model)}
    over['reference'] = {**reference, **points}
    centre = centred_mold_mass_kg(mold_kg, mech.mass_fraction)
    t0 = time.perf_counter()
    s = measure(run_in_process('cycle', RunOptions(actuator='hydraulic', mold_mass_kg=centre, overrides=over)), None)
    varied.unlink()
    return {'cycle': i + 1, 'mold_mass_kg': centre, 'duration_s': s['duration_s'],
            'violations': len(s['limit_violations']), 'violation_details': s['limit_violations'],
            'margins_m': s['margins_m'], 'lock_position_m': s.get('lock_position_m', math.nan),
            'plant': {k: float(v) for k, v in over['plant'].items() if k != 'fitted_model'},
            'hydraulic_scales': {k: float(v) for k, v in scales.items()}, 'wall_s': time.perf_counter() - t0}


# ------------------------------------------------------------------------------------------ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--fitted-model', type=Path, default=DEFAULT_MODEL)
    ap.add_argument('--molds', type=float, nargs='+', default=[0.0, 5000.0, 10000.0, 15000.0])
    ap.add_argument('--cycles', type=int, default=10)
    ap.add_argument('--mc', type=int, default=50)
    ap.add_argument('--seed', type=int, default=13)
    ap.add_argument('--out', type=Path, default=ROOT / 'reports' / 'hydraulic_tune')
    ap.add_argument('--fresh', action='store_true')
    ap.add_argument('--band', choices=('full', 'reduced', 'hydraulic'), default='full',
                    help='robust band corners: full = friction +-10 %% x mass +-5 %% x supply +-2 %% (8, the project '
                         'definition); reduced = without the supply axis (4); hydraulic = friction x mass x valve flow '
                         '+-10 %% (8, the supply axis replaced by the valve flow)')
    ap.add_argument('--scenarios', nargs='+', choices=SCENARIOS, default=list(SCENARIOS),
                    help='the scenarios this process tunes (split over processes; the ideal follower and the '
                         'Monte-Carlo need both: run them in a process with both once the pieces exist)')
    ap.add_argument('--profile', nargs='+', default=[], metavar='KEY=VALUE',
                    help='reference profile settings on top of the hydraulic profile for the baseline and the tuning '
                         '(not deceleration points; e.g. t_dec1=0.28)')
    ap.add_argument('--no-tune', action='store_true',
                    help='run no missing baseline / C2C piece (use the finished ones: e.g. the Monte-Carlo cycles of '
                         'the molds whose tunings are done while another mold still tunes)')
    ap.add_argument('--mc-from', type=int, default=0, help='first Monte-Carlo cycle (index) this process runs')
    ap.add_argument('--mc-step', type=int, default=1, help='run every N-th Monte-Carlo cycle (split over processes)')
    a = ap.parse_args(argv)
    profile = {}
    for item in a.profile:
        key, _, value = item.partition('=')
        try:
            profile[key] = float(value)
        except ValueError:
            print(f'--profile {item!r}: expected KEY=NUMBER', file=sys.stderr)
            return 2
        if key in ('q_dec1', 'q_dec2', 'q_open_dec'):
            print(f'--profile {key}: a deceleration point is what C2C moves, not a profile setting', file=sys.stderr)
            return 2
    runs = a.out / 'runs'
    runs.mkdir(parents=True, exist_ok=True)
    (a.out / 'params').mkdir(exist_ok=True)
    model = a.fitted_model.resolve()
    t_start = time.perf_counter()
    pieces = {}
    try:
        for mold in a.molds:
            for sc in a.scenarios:
                tag = f'{sc}_{mold / 1000:.0f}t'
                for kind, fn in (('baseline', lambda: baseline(sc, mold, model, profile)),
                                 ('c2c', lambda: c2c(sc, mold, model, a.cycles, a.out / 'params' / f'{tag}.yaml', a.band,
                                                     profile))):
                    path = runs / f'{kind}_{tag}.json'
                    done = None if a.fresh else _done(path)
                    if done is None and a.no_tune:
                        log(f'{kind} {tag}: not done, not run (--no-tune)')
                        continue
                    if done is None:
                        log(f'{kind} {tag} ...')
                        done = fn()
                        interrupted = bool(done.get('summary', {}).get('interrupted'))
                        _write(path, done, not interrupted)
                        if interrupted:
                            raise KeyboardInterrupt
                    else:
                        log(f'{kind} {tag}: done before ({path.name})')
                    pieces[(kind, sc, mold)] = done
        for mold in a.molds:            # per mold: the profile (t_dec1) follows the mold mass
            for sc in a.scenarios:
                tag = f'{sc}_{mold / 1000:.0f}t'
                path = runs / f'ideal_{tag}.json'
                done = None if a.fresh else _done(path)
                if done is None and (a.no_tune or ('baseline', sc, mold) not in pieces
                                     or ('c2c', sc, mold) not in pieces):
                    continue
                if done is None:
                    base = pieces[('baseline', sc, mold)]['reference']
                    tuned = pieces[('c2c', sc, mold)].get('reference') or {**base, 'dec1_overlap': 1.0}
                    done = ideal(base, tuned, sc)
                    done['profile'] = {k: tuned.get(k) for k in IDEAL_PROFILE_KEYS}
                    _write(path, done, True)
                pieces[('ideal', sc, mold)] = done
                log(f'ideal follower {tag}: {done["stock"]["time_to_end_s"]:.4f} -> '
                    f'{done["tuned"]["time_to_end_s"]:.4f} s (gain {done["gain_s"]:.4f} s), points '
                    f'{done["tuned"]["points"]}')
        for mold in a.molds:            # must-show 3's ripple criterion on each written file (one nominal run)
            for sc in a.scenarios:
                tag = f'{sc}_{mold / 1000:.0f}t'
                c = pieces.get(('c2c', sc, mold)) or {}
                path = runs / f'ripple_{tag}.json'
                done = None if a.fresh else _done(path)
                if done is None and 'params_file' in c and not a.no_tune:
                    done = deployed_stretches(sc, c['params_file'])
                    _write(path, done, True)
                if done is not None:
                    pieces[('ripple', sc, mold)] = done
                    log(f'ripple {tag}: worst stretch {1e3 * done["worst_band_rms_mps"]:.2f} mm/s')
        mc_rows, mc_folder = [], runs / 'mc'
        mc_folder.mkdir(exist_ok=True)
        for i in range(a.mc_from, a.mc if len(a.scenarios) == len(SCENARIOS) else 0, a.mc_step):
            mold = a.molds[i % len(a.molds)]
            path = mc_folder / f'cycle_{i + 1:03d}.json'
            done = None if a.fresh else _done(path)
            if done is None:
                c, o = pieces.get(('c2c', 'closing', mold), {}), pieces.get(('c2c', 'opening', mold), {})
                if 'provenance' not in c or 'provenance' not in o:
                    log(f'mc {i + 1}: no deployable tuning at {mold:.0f} kg; skipped')
                    continue
                points = {**c['provenance']['decel_points_m'], **o['provenance']['decel_points_m']}
                deployed = {k: c['reference'][k] for k in ('t_dec1', 'dec1_overlap')}   # the closing file's profile
                done = mc_cycle(i, mold, points, {**profile, **deployed}, model, a.seed, mc_folder)
                _write(path, done, True)
            mc_rows.append(done)
            log(f'mc {i + 1}/{a.mc}: {mold / 1000:.0f} t, {done["duration_s"]:.4f} s, violations {done["violations"]}, '
                f'{done["wall_s"]:.1f} s wall')
    except KeyboardInterrupt:
        log('interrupted: the finished pieces are kept; the table holds what exists')
        report(a, pieces, locals().get('mc_rows', []), time.perf_counter() - t_start, complete=False)
        return 1
    return report(a, pieces, mc_rows, time.perf_counter() - t_start, complete=True)


def report(a, pieces, mc_rows, wall_s, complete) -> int:
    rows, ok_all = [], True
    for mold in a.molds:
        for sc in SCENARIOS:
            b, c, idl = pieces.get(('baseline', sc, mold)), pieces.get(('c2c', sc, mold)), pieces.get(('ideal', sc, mold))
            if b is None or c is None:
                continue
            prov = c.get('provenance') or {}
            tuned_s = prov.get('nominal_duration_s', math.nan)
            cut = b['duration_s'] - tuned_s
            pct = 100.0 * cut / b['duration_s']
            ideal_gain = idl['gain_s'] if idl else math.nan
            s = c['summary']
            need = CLOSING_MIN_PERCENT if sc == 'closing' else OPENING_MIN_PERCENT
            passes = {'reduction': pct >= need, 'violations': s['violations'] == 0 and prov.get('nominal_violations') == 0}
            if sc == 'closing':
                passes['ideal'] = cut >= IDEAL_FRACTION * ideal_gain
            # baseline, tuning and ideal follower on one profile (only the deceleration points and dec1_overlap,
            # which the tuner sets, may differ)
            tuned_ref = c.get('reference') or {}
            passes['same_profile'] = all(b['reference'].get(k) == tuned_ref.get(k, b['reference'].get(k))
                                         and (idl is None or idl.get('profile', {}).get(k, tuned_ref.get(k))
                                              == tuned_ref.get(k))
                                         for k in IDEAL_PROFILE_KEYS if k != 'dec1_overlap')
            ok_all &= all(passes.values())
            rip = pieces.get(('ripple', sc, mold))
            if rip is not None:
                passes['ripple'] = rip['worst_band_rms_mps'] < rip['limit_mps']
            plain_s = (b.get('stock_profile_run') or {}).get('duration_s', math.nan)
            rows.append({'scenario': sc, 'mold_kg': mold, 'baseline_s': b['duration_s'], 'tuned_s': tuned_s,
                         'stock_profile_s': plain_s,
                         'worst_stretch_band_rms_mps': rip['worst_band_rms_mps'] if rip else math.nan,
                         'reduction_vs_stock_profile_percent': 100.0 * (plain_s - tuned_s) / plain_s,
                         't_dec1_s': (c.get('reference') or {}).get('t_dec1'),
                         'cut_s': cut, 'reduction_percent': pct, 'ideal_gain_s': ideal_gain,
                         'ideal_fraction': cut / ideal_gain if ideal_gain else math.nan,
                         'cycles': len(s['cycles']), 'converged': s['converged'],
                         'violations_while_tuning': s['violations'],
                         'corner_violations_seen': int(sum(r.get('corner_violations') or 0 for r in s['cycles'])),
                         'baseline_points_m': b['decel_points_m'], 'tuned_points_m': prov.get('decel_points_m'),
                         'baseline_margins_m': b['margins_m'], 'margins_reached_m': prov.get('margins_reached_m'),
                         'tune_wall_s': c['tune_wall_s'], 'durations_per_cycle_s': [r['duration_s'] for r in s['cycles']],
                         'passes': passes, 'deploy_error': c.get('deploy_error')})
    mc = {'n': len(mc_rows), 'asked': a.mc, 'violations': int(sum(r['violations'] for r in mc_rows)),
          'wall_s': float(sum(r['wall_s'] for r in mc_rows)),
          'duration_min_s': min((r['duration_s'] for r in mc_rows), default=math.nan),
          'duration_max_s': max((r['duration_s'] for r in mc_rows), default=math.nan),
          'margin_min_m': {k: min(r['margins_m'].get(k, math.nan) for r in mc_rows)
                           for k in ('mold_protection', 'die_kiss', 'opening')} if mc_rows else {}}
    ok_all &= mc['violations'] == 0 and mc['n'] == a.mc
    out = {'fitted_model': str(a.fitted_model), 'molds_kg': a.molds, 'cycles': a.cycles, 'rows': rows,
           'ideal': {f'{sc}_{m / 1000:.0f}t': pieces.get(('ideal', sc, m)) for m in a.molds for sc in SCENARIOS},
           'monte_carlo': mc,
           'wall_s_this_invocation': wall_s, 'all_criteria_met': bool(ok_all),
           'command': 'nice .venv/bin/python benchmarks/hydraulic_c2c.py ' + ' '.join(sys.argv[1:])}
    from clamp_harness.outputs import write_json
    write_json(a.out / 'c2c.json', out, complete, force=True, what='benchmark table')
    md = [f'# C2C on the hydraulic twin ({a.fitted_model.name} of {a.fitted_model.parent.name}) vs the sidecar '
          f'profile, flow-valve controller', '',
          f'`{out["command"]}`' + ('' if complete else ' (INCOMPLETE: interrupted)'), '',
          f'C2C: {a.cycles} cycles per tuning, band corners ' + {
              'full': '8 (friction +-10 % x mass +-5 % x supply +-2 %, the project definition)',
              'reduced': '4 (REDUCED: friction +-10 % x mass +-5 %; the supply +-2 % axis of the project definition '
                         'dropped)',
              'hydraulic': '8 (friction +-10 % x mass +-5 % x valve flow +-10 %: the supply +-2 % axis of the project '
                           'definition replaced by the valve flow)'}[a.band] + '; per-cycle variation friction +-5 %, supply +-2 %, '
          'position noise 0.1 mm. Twin: the split-A fitted model (plant and feed-forward).'
          + (f' Profile settings on top of the hydraulic profile (baseline and tuning): {a.profile}.' if a.profile
             else ''), '',
          '| scenario | mold t | t_dec1 s | baseline s | tuned s | cut s | reduction % | ideal cut s | cut / ideal | '
          'cycles | violations (tuning) | points stock -> tuned [m] | stock margins, nominal [mm] | tuned margins, '
          'robust [mm] | tune wall s | pass | stock-profile run s (reduction %) | written file: worst 5-30 Hz stretch '
          'mm/s |',
          '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        pts = ', '.join(f'{k} {r["baseline_points_m"][k]:.3f}->{v:.3f}' for k, v in (r['tuned_points_m'] or {}).items())
        mg = ', '.join(f'{1e3 * v:.1f}' for v in (r['margins_reached_m'] or {}).values())
        mb = ', '.join(f'{1e3 * v:.1f}' for v in (r['baseline_margins_m'] or {}).values())
        md.append(f'| {r["scenario"]} | {r["mold_kg"] / 1000:.0f} | '
                  f'{r["t_dec1_s"] if r["scenario"] == "closing" else "-"} | {r["baseline_s"]:.4f} | {r["tuned_s"]:.4f} | '
                  f'{r["cut_s"]:.4f} | {r["reduction_percent"]:.2f} | {r["ideal_gain_s"]:.4f} | '
                  f'{r["ideal_fraction"]:.2f} | {r["cycles"]} | {r["violations_while_tuning"]} | {pts} | {mb} | {mg} | '
                  f'{r["tune_wall_s"]:.0f} | {"yes" if all(r["passes"].values()) else "NO " + str([k for k, v in r["passes"].items() if not v])} | '
                  f'{r["stock_profile_s"]:.4f} ({r["reduction_vs_stock_profile_percent"]:.2f}) | '
                  f'{1e3 * r["worst_stretch_band_rms_mps"]:.2f} |')
    md += ['', f'Criteria: closing reduction >= {CLOSING_MIN_PERCENT:.0f} % and cut >= {IDEAL_FRACTION} x the ideal '
           f'follower\'s cut; opening >= {OPENING_MIN_PERCENT:.0f} %; zero violations in the tuning cycles and in the '
           'nominal run of the written file. Baseline and tuned: nominal runs (no variation) of the stock points and '
           'the written settings, on one profile (the tuning profile: t_dec1 per mold mass, '
           'tune.hydraulic_deceleration_time_s; pass "same_profile" checks baseline, tuning and ideal follower share '
           'it). Last column: the stock points on the stock profile (t_dec1 0.35 s, `clamp simulate` without a params '
           'file) and the tuned setting\'s reduction against it (not the criterion). Written file: the params file run '
           'once as `clamp simulate SCENARIO --params FILE` (nominal twin), must-show 3\'s criterion: every '
           'constant-reference stretch >= 100 ms below 5 mm/s of 5-30 Hz RMS of v - v_ref (pass "ripple").', '']
    for sc, mold in ((sc, m) for m in a.molds for sc in SCENARIOS):
        idl = pieces.get(('ideal', sc, mold))
        if idl:
            md.append(f'Ideal follower {sc} {mold / 1000:.0f} t (profile {idl.get("profile")}): stock points '
                      f'{idl["stock"]["points"]}, margins '
                      f'{ {k: round(1e3 * v, 1) for k, v in idl["stock"]["margins_m"].items()} } mm -> points '
                      f'{ {k: round(v, 4) for k, v in idl["tuned"]["points"].items()} }, margins '
                      f'{ {k: round(1e3 * v, 1) for k, v in idl["tuned"]["margins_m"].items()} } mm; time to the end '
                      f'of the decelerations {idl["stock"]["time_to_end_s"]:.4f} -> {idl["tuned"]["time_to_end_s"]:.4f} s '
                      f'(cut {idl["gain_s"]:.4f} s).')
    md += ['', f'Monte-Carlo ({mc["n"]} of {mc["asked"]} cycles, scenario cycle, molds in turn): violations '
           f'{mc["violations"]}, durations {mc["duration_min_s"]:.4f}-{mc["duration_max_s"]:.4f} s, smallest margins '
           + ', '.join(f'{k} {1e3 * v:.1f} mm' for k, v in mc['margin_min_m'].items())
           + f'; wall {mc["wall_s"]:.0f} s ({mc["wall_s"] / max(mc["n"], 1):.1f} s per cycle).', '',
           f'All criteria met: {"yes" if ok_all else "NO"}.']
    (a.out / 'c2c.md').write_text('\n'.join(md) + '\n')
    plot(a, rows)
    print('\n'.join(md))
    return 0 if ok_all and complete else 1


def plot(a, rows) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, sc in zip(axes, SCENARIOS):
        for r in (r for r in rows if r['scenario'] == sc):
            d = r['durations_per_cycle_s']
            line, = ax.plot(range(1, len(d) + 1), d, marker='o', label=f'{r["mold_kg"] / 1000:.0f} t')
            ax.axhline(r['baseline_s'], color=line.get_color(), ls=':', lw=0.8)
        ax.set_title(f'{sc}: duration per C2C cycle (dotted: stock, nominal)')
        ax.set_xlabel('cycle')
        ax.set_ylabel('duration [s]')
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(a.out / 'c2c_durations.png', dpi=110)
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
