"""Control report of issue 4, must-show 1-4, regenerated on our plant (in-process runs).

    .venv/bin/python benchmarks/control_report.py [--fresh] [--mc N] [--only 1,2,3,4]

Incremental: every computed row is cached as reports/control/<key>.json, so an interrupted run
resumes where it stopped (--fresh deletes the cache). Prints markdown tables on stdout (progress on
stderr) and writes reports/control/report.md and reports/control/c2c_margins.png.

1. thesis tables 4-2 / 4-4, empty mold: closing 1.62245 -> 0.00283 m, opening 0.00512 -> 1.61178 m,
   PID only -> PID+FF -> PID+FF+C2C (C2C: clamp_harness.tune with cycle variation; the table row is a
   run without variation at the tuned points, like the other rows).
2. per mold mass 0 / 5 / 10 / 15 t: C2C cycles to convergence, violations, final margins; then
   Monte-Carlo cycles at the tuned points (friction +-10 %, LSP+mold mass +-5 %, position noise
   0.1 mm): violations, cycle-time spread, lock position (closing with a 1 s hold).
3. PID effort (RMS u_pid, u_ff) and RMS velocity error, FF off vs on, per mold mass.
4. velocity-estimation study: delay of the true crosshead velocity behind the reference over the
   closing stroke (cross-correlation), PID+FF as in the thesis's Figs 4-6..4-8, for svf2 (eq. F.6/F.7)
   at 10 / 50 / 100 Hz x 12 / 16 / 20-bit ADC and the Stork method.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from clamp_harness.loop import run_in_process
from clamp_harness.scenarios import RunOptions
from clamp_harness.summary import run_summary, run_trace
from clamp_harness.tune import deceleration_time_s, measure, monte_carlo, tune

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / 'reports' / 'control'
CLOSE_FROM_M, CLOSE_TO_M = 1.62245, 0.00283
OPEN_FROM_M, OPEN_TO_M = 0.00512, 1.61178
MASSES_KG = (0.0, 5000.0, 10000.0, 15000.0)
THESIS = {'closing': (2.58868, 2.54274, 2.33681, 1.7, 9.7), 'opening': (2.365, 2.3175, 2.1669, 2.0, 8.3)}


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def cached(key: str, fn, cache_dir: Path | None = None):
    """The row of ``key`` from ``cache_dir`` (default reports/control), computed by ``fn`` and stored if absent."""
    path = (cache_dir or CACHE) / f'{key}.json'
    if path.exists():
        return json.loads(path.read_text())
    t0 = time.time()
    row = fn()
    row['_wall_s'] = time.time() - t0
    path.write_text(json.dumps(row, indent=1, default=float))
    log(f'{key}: {row["_wall_s"]:.1f} s')
    return row


def t_dec1_for(mass_kg: float) -> float:
    return deceleration_time_s(mass_kg)


def opts_for(scenario: str, mass_kg: float, ff: bool, reference: dict | None = None, stock_pid: bool = False,
             **kw) -> RunOptions:
    """Run options of every row: one profile per mold mass (dec1_overlap on, t_dec1_for(mass));
    ``stock_pid``: the stock controller's volt-continuous PID at the differential switch (the baseline)."""
    ov = {'plant': {'initial_position_m': CLOSE_FROM_M if scenario == 'closing' else OPEN_FROM_M}}
    if stock_pid:
        ov['controller'] = {'force_continuous_switch': False}
    ref = {'dec1_overlap': 1.0, 't_dec1': t_dec1_for(mass_kg), **(reference or {})}
    if scenario == 'opening':
        ref['q_open'] = OPEN_TO_M
    if ref:
        ov['reference'] = ref
    return RunOptions(overrides=ov, mold_mass_kg=mass_kg, use_ff=ff, **kw)


def end_of(scenario: str):
    return CLOSE_TO_M if scenario == 'closing' else None


def det_row(scenario, mass_kg, ff, points=None, **kw) -> dict:
    kw.setdefault('stock_pid', not ff)
    result = run_in_process(scenario, opts_for(scenario, mass_kg, ff, points, **kw))
    s = measure(result, end_of(scenario))
    keep = ('duration_s', 'margins_m', 'rms_velocity_error_mps', 'max_velocity_error_mps', 'rms_pid_v',
            'rms_ff_v', 'rms_valve_v', 'limit_violations', 'failure', 'lock_position_m')
    return {k: s.get(k) for k in keep}


def tune_row(scenario, mass_kg) -> dict:
    return tune(scenario, opts_for(scenario, mass_kg, True), 10, log=log, seed=int(mass_kg) + 1,
                end_position_m=end_of(scenario))


def pct(base, x):
    return 100.0 * (base - x) / base


# ------------------------------------------------------------------------------------ section 1
def section1(out):
    out.append('## 1. Thesis tables 4-2 / 4-4 on our plant (empty mold)\n')
    out.append('The project\'s controller (mass-scheduled Kp, clamp-load term) and profile (dec1_overlap, t_dec1 per mass); '
               'the PID-only rows also switch force_continuous_switch off. Not like for like with the thesis: that is '
               'reports/thesis/report.md (benchmarks/thesis_report.py: the thesis mode of the controller, one change '
               'per row, the thesis\'s margins).\n')
    out.append('| movement | situation | duration [s] | reduction | thesis duration [s] | thesis reduction | '
               'violations | RMS v-error [m/s] | margins [mm] |')
    out.append('|---|---|---|---|---|---|---|---|---|')
    for sc in ('closing', 'opening'):
        pid = cached(f'{sc}_m0_pid', lambda: det_row(sc, 0.0, False))
        ff = cached(f'{sc}_m0_ff', lambda: det_row(sc, 0.0, True))
        tr = cached(f'{sc}_m0_tune', lambda: tune_row(sc, 0.0))
        pts = tr['final_decel_points_m']
        c2c = cached(f'{sc}_m0_c2c', lambda: det_row(sc, 0.0, True, pts))
        th = THESIS[sc]
        for name, row, thd, thr in (('PID only', pid, th[0], '-'), ('PID+FF', ff, th[1], f'{th[3]} %'),
                                    ('PID+FF+C2C', c2c, th[2], f'{th[4]} %')):
            red = '-' if row is pid else f'{pct(pid["duration_s"], row["duration_s"]):.1f} %'
            m = ', '.join(f'{k[:2]} {1e3 * v:.0f}' for k, v in row['margins_m'].items())
            out.append(f'| {sc} | {name} | {row["duration_s"]:.4f} | {red} | {thd} | {thr} | '
                       f'{len(row["limit_violations"])} | {row["rms_velocity_error_mps"]:.4f} | {m} |')
        out.append(f'\n{sc} C2C: {len(tr["cycles"])} cycles (converged: {tr["converged"]}), '
                   f'{tr["violations"]} violations, points {json.dumps({k: round(v, 4) for k, v in pts.items()})}, '
                   f'tuning-cycle durations {tr["baseline_duration_s"]:.4f} -> {tr["final_duration_s"]:.4f} s '
                   f'({tr["reduction_percent"]:.1f} %, with cycle variation)\n')


# ------------------------------------------------------------------------------------ section 2
def section2(out, n_mc):
    out.append(f'## 2. Per mold mass: C2C (closing) and {n_mc} Monte-Carlo cycles at the tuned points\n')
    out.append('| mold [kg] | PID only [s] | PID+FF [s] | PID+FF+C2C [s] | reduction | C2C cycles | converged | '
               'tuning violations | final robust (measured) margins mp / dk [mm] | q_dec1 / q_dec2 [m] | MC violations | '
               'MC duration mean +- std (min..max) [s] | MC lock mean (min..max) [mm] | MC min margins [mm] |')
    out.append('|---|---|---|---|---|---|---|---|---|---|---|---|---|---|')
    tunes = {}
    for m in MASSES_KG:
        tag = f'closing_m{int(m)}'
        pid = cached(f'{tag}_pid', lambda: det_row('closing', m, False))
        ff = cached(f'{tag}_ff', lambda: det_row('closing', m, True))
        tr = cached(f'{tag}_tune', lambda: tune_row('closing', m))
        tunes[m] = tr
        pts = tr['final_decel_points_m']
        c2c = cached(f'{tag}_c2c', lambda: det_row('closing', m, True, pts))
        mc = cached(f'{tag}_mc{n_mc}', lambda: monte_carlo(
            'closing', opts_for('closing', m, True, {'t_settle': 1.0}), pts, n_mc, seed=100 + int(m),
            end_position_m=CLOSE_TO_M))
        last = tr['cycles'][-1].get('robust_margins_m', tr['cycles'][-1]['margins_m'])
        meas = tr['cycles'][-1]['margins_m']
        mm = mc['margin_min_m']
        out.append(f'| {m:.0f} | {pid["duration_s"]:.4f} | {ff["duration_s"]:.4f} | {c2c["duration_s"]:.4f} | '
                   f'{pct(pid["duration_s"], c2c["duration_s"]):.1f} % | {len(tr["cycles"])} | {tr["converged"]} | '
                   f'{tr["violations"]} | {1e3 * last["mold_protection"]:.1f} / {1e3 * last["die_kiss"]:.1f} '
                   f'({1e3 * meas["mold_protection"]:.1f} / {1e3 * meas["die_kiss"]:.1f}) | '
                   f'{pts["q_dec1"]:.4f} / {pts["q_dec2"]:.4f} | {mc["violations"]} | '
                   f'{mc["duration_mean_s"]:.4f} +- {mc["duration_std_s"]:.4f} ({mc["duration_min_s"]:.4f}..'
                   f'{mc["duration_max_s"]:.4f}) | {1e3 * mc["lock_position_mean_m"]:.3f} '
                   f'({1e3 * mc["lock_position_min_m"]:.3f}..{1e3 * mc["lock_position_max_m"]:.3f}) | '
                   f'{1e3 * mm["mold_protection"]:.1f} / {1e3 * mm["die_kiss"]:.1f} |')
    out.append('')
    _plot_c2c(tunes)


def _plot_c2c(tunes):
    try:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
    for m, tr in tunes.items():
        c = [r['margins_m'] for r in tr['cycles']]
        ax[0].plot([1e3 * x['mold_protection'] for x in c], 'o-', label=f'{m / 1000:.0f} t')
        ax[1].plot([1e3 * x['die_kiss'] for x in c], 'o-', label=f'{m / 1000:.0f} t')
    for a, t, tgt in ((ax[0], 'mold protection margin', 30), (ax[1], 'die-kiss margin', 20)):
        a.axhline(tgt, color='k', lw=0.8)
        a.axhspan(tgt - 2, tgt + 2, color='0.9')
        a.set(title=t, xlabel='cycle index', ylabel='mm')
        a.legend()
    fig.tight_layout()
    fig.savefig(CACHE / 'c2c_margins.png', dpi=100)
    plt.close(fig)


# ------------------------------------------------------------------------------------ section 3
def section3(out):
    out.append('## 3. PID effort and velocity tracking, FF off vs on (closing, stock points)\n')
    out.append('| mold [kg] | FF | RMS u_pid [V] | RMS u_ff [V] | RMS valve [V] | RMS v-error [m/s] | max v-error [m/s] |')
    out.append('|---|---|---|---|---|---|---|')
    for m in MASSES_KG:
        for ff in (False, True):
            r = cached(f'closing_m{int(m)}_{"ff" if ff else "pid"}', lambda: det_row('closing', m, ff))
            out.append(f'| {m:.0f} | {"on" if ff else "off"} | {r["rms_pid_v"]:.3f} | {r["rms_ff_v"]:.3f} | '
                       f'{r["rms_valve_v"]:.3f} | {r["rms_velocity_error_mps"]:.4f} | {r["max_velocity_error_mps"]:.4f} |')
    out.append('')


# ------------------------------------------------------------------------------------ section 4
def align_delay_s(x, y, mask, dt_s=1e-3, max_lag=150) -> float:
    """Delay of y behind x: the time shift k that best aligns them in the least-squares sense over the
    samples in ``mask``, sum_i (x[i] - y[i + k])^2 minimised over k in [-max_lag, max_lag] (both signs: with FF
    the crosshead may lead the reference), parabolic sub-sample refinement. Positive = y lags x."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    idx = np.nonzero(mask)[0]
    idx = idx[(idx >= max_lag) & (idx < len(y) - max_lag)]
    if idx.size < 10:
        return math.nan
    lags = np.arange(-max_lag, max_lag + 1)
    cost = np.array([np.mean((x[idx] - y[idx + k]) ** 2) for k in lags])
    j = int(np.argmin(cost))
    k = float(lags[j])
    if 0 < j < len(lags) - 1:
        a, b, d = cost[j - 1], cost[j], cost[j + 1]
        if a - 2 * b + d > 0:
            k += 0.5 * (a - d) / (a - 2 * b + d)
    return k * dt_s


def delay_row(estimator, hz, bits, ff) -> dict:
    result = run_in_process('closing', opts_for('closing', 0.0, ff, adc_bits=bits, velocity_estimator=estimator,
                                                svf_hz=hz))
    s = run_summary(result, end_position_m=CLOSE_TO_M)
    tr = run_trace(result)
    closing = tr.phase == 'closing'
    speed_ref = np.abs(tr.v_ref_mps)
    dspeed = np.gradient(speed_ref)
    acc = closing & (dspeed > 1e-6)            # |v_ref| rising: acceleration phase
    dec = closing & (dspeed < -1e-6)           # |v_ref| falling: the deceleration phases (dec1, dec2)
    return {'delay_acc_s': align_delay_s(tr.v_ref_mps, tr.v_at_tick_mps, acc),
            'delay_dec_s': align_delay_s(tr.v_ref_mps, tr.v_at_tick_mps, dec),
            'delay_true_est_s': align_delay_s(tr.v_at_tick_mps, tr.v_est_mps, closing),
            'duration_s': s['duration_s'], 'rms_velocity_error_mps': s['rms_velocity_error_mps'],
            'violations': len(s['limit_violations']), 'failure': result.failure}


def section4(out):
    out.append('## 4. Velocity estimation: delay of the true crosshead velocity behind the reference (empty mold)\n')
    out.append('delay = time shift that best aligns v_true(t) with v_ref (least squares, lags of both signs; positive = '
               'the crosshead lags), over the acceleration and over the deceleration phases of the closing stroke; '
               'true->est: estimate behind the true velocity over the stroke. svf2 = eqs. F.6/F.7, zeta 0.7. The project\'s '
               'controller: not comparable with the thesis\'s Figs 4-6 to 4-8 (feedback only, fixed gains); those are '
               'reproduced like for like in reports/thesis/report.md (benchmarks/thesis_report.py).\n')
    out.append('| estimator | f [Hz] | ADC bits | FF | delay acc [ms] | delay dec [ms] | delay true->est [ms] | '
               'RMS v-error [m/s] | duration [s] | violations |')
    out.append('|---|---|---|---|---|---|---|---|---|---|')
    cases = [('svf2', hz, bits) for hz in (10, 50, 100) for bits in (12, 16, 20)] + [('stork', None, 12)]
    for ff in (False, True):
        for est, hz, bits in cases:
            key = f'delay_{est}_{hz}_{bits}_{"ff" if ff else "pid"}'
            r = cached(key, lambda: delay_row(est, hz, bits, ff))
            out.append(f'| {est} | {hz or "40/40"} | {bits} | {"on" if ff else "off"} | '
                       f'{1e3 * r["delay_acc_s"]:.1f} | {1e3 * r["delay_dec_s"]:.1f} | {1e3 * r["delay_true_est_s"]:.1f} | '
                       f'{r["rms_velocity_error_mps"]:.4f} | {r["duration_s"]:.4f} | {r["violations"]} |')
    out.append('')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--fresh', action='store_true', help='delete the cache first')
    ap.add_argument('--mc', type=int, default=50, help='Monte-Carlo cycles per mold mass')
    ap.add_argument('--only', default='1,2,3,4', help='sections to run, e.g. 1,4')
    args = ap.parse_args(argv)
    if args.fresh and CACHE.exists():
        shutil.rmtree(CACHE)
    CACHE.mkdir(parents=True, exist_ok=True)
    sections = {s.strip() for s in args.only.split(',')}
    out = ['# Control report (issue 4)\n']
    t0 = time.time()
    if '1' in sections:
        section1(out)
    if '2' in sections:
        section2(out, args.mc)
    if '3' in sections:
        section3(out)
    if '4' in sections:
        section4(out)
    out.append(f'(report assembled in {time.time() - t0:.0f} s wall, cached rows reused)')
    text = '\n'.join(out)
    (CACHE / 'report.md').write_text(text + '\n')
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
