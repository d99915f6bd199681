"""The thesis's chapter-4 tables and figures reproduced like for like (issue 19) -> reports/thesis/.

    .venv/bin/python benchmarks/thesis_report.py [--fresh] [--only tables,switches,figs,c2c,s0212010,linkage,errata]

One command writes reports/thesis/report.md (every table: thesis value, project value, difference) and the
figures reports/thesis/fig4_*.png. Every run is in process on the thesis actuator; each computed row is cached
as reports/thesis/cache/<key>.json, so an interrupted run resumes where it stopped (--fresh deletes the cache;
progress on stderr). Total time from an empty cache: 137 s wall on the shared 2-core host on 2026-12-22
14:56 UTC, load average 18 (about 150 in-process runs, C2C tuning without the robust band; allow 1-5 minutes); with the
cache, seconds.

Settings of every "thesis" row (the departures are listed in the report itself):
* controller ``control_law = thesis`` (clamp_controller.params.thesis_law): fixed segment gains, no
  model-scheduled Kp, eq. 4.3-4.4 only with use_ff, no clamp-load term without it, no PID rescale at the
  differential switch; one Kp (the criterion's) in every segment. The project's controller (``control_law =
  project``) is reported beside it in its own column, same profile, same tuner.
* Tables 4-2 / 4-4: one change per row (PID -> +FF -> +FF+C2C); the project's stock profile (the parameter
  table defaults; the thesis gives only the zone limits and the start / end positions), 12-bit ADC (section
  2.6.2), the stock estimator; C2C to the thesis's margins: closing 30 / 20 mm, opening 45 mm.
* Figs 4-5 to 4-8: feedback only (use_ff off), svf2 (eq. F.6/F.7, zeta 0.7) at the thesis's bandwidth and ADC
  bits, Kp from one stated criterion (loop_analysis: the largest Kp with phase margin >= 45 deg and gain margin
  >= 6 dB at every point of the analysis grid).
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from clamp_controller.loop_analysis import ANALYSIS_POSITIONS_M, margin_table
from clamp_harness.loop import run_in_process
from clamp_harness.scenarios import RunOptions, node_values
from clamp_harness.summary import _first_crossing, run_summary, run_trace
from clamp_harness.tune import NO_VARIATION, OPEN_LIMIT_FACTOR, measure, tune
from clamp_controller.params import PARAMS as CONTROLLER_PARAMS
from clamp_reference.params import PARAM_TABLE as REFERENCE_PARAMS, PROFILE_TABLE, profile_values
from clamp_reference.profile import ProfileParams
from clamp_io.converters import MAX_BITS
from clamp_io.paramtable import table_by_name

sys.path.insert(0, str(Path(__file__).resolve().parent))
from control_report import align_delay_s, cached as report_cached, log  # noqa: E402  (one definition each)

U_MAX_V = table_by_name(CONTROLLER_PARAMS)['u_max_v'].default
ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / 'reports' / 'thesis'
CACHE = OUT / 'cache'
LAWS = ('thesis', 'project')

# ---- the thesis's numbers (section 4.5, 4.7.1, 4.8) --------------------------------------------------
CLOSE_FROM_M, CLOSE_TO_M = 1.62245, 0.00283            # S0212003 (Table 4-2)
OPEN_FROM_M, OPEN_TO_M = 0.00512, 1.61178              # S0212005 (Table 4-4)
S10_FROM_M, S10_TO_M = 1.7649, 0.00301                 # S0212010 (Table 4-3)
F416_FROM_M, F416_TO_M = 1.59395, 0.002                # Fig 4-16 / Table 4-1
THESIS_T42 = (2.58868, 2.54274, 2.33681)               # Figs 4-20, 4-21, 4-22 [s]
THESIS_T44 = (2.365, 2.3175, 2.1669)                   # Figs 4-29, 4-30, 4-31 [s]
THESIS_T43 = (2.883558, 2.568641)                      # Figs 4-24, 4-26 [s]
THESIS_T43_PRINTED = '311 ms / 10.79 %'
THESIS_T41_MS = (2175.599, 2147.572, 2127.142)         # Table 4-1, runs 1-3, time to the 2 mm position
THESIS_F416_S = 2.179088
CLOSE_TARGETS_M = (0.030, 0.020)                       # section 4.8.1: "changed to 30 mm and 20 mm"
OPEN_TARGET_M = 0.045                                  # section 4.8.2: "still reached 45 mm too early"
OPEN_REACHED_TOLERANCE = OPEN_LIMIT_FACTOR - 1.0              # "reached" = |v| <= 1.5 v_open_low (tune.OPEN_LIMIT_FACTOR)
C2C_CYCLES = 12
LATE_SHIFTS_M = (0.03, 0.04, 0.05, 0.06, 0.08)         # Table 4-1 run 3: the tuned points moved later by the first
                                                       # of these that violates a zone limit (the thesis gives none)

FIGS = {   # figure -> (estimator, svf_hz, adc_bits, mold_kg, thesis delay text, extra plant / options)
    '4-5': ('svf2', 200.0, 24, 15000.0, 'velocity error <= 1.4 mm/s (0.14 %)', {'gain_scale': 2.0}),
    '4-6': ('svf2', 10.0, 12, 0.0, 'delay 78 ms', {}),
    '4-7': ('svf2', 100.0, 20, 0.0, 'delay 16 ms', {}),
    '4-8': ('svf2', 50.0, 16, 0.0, 'delay 30 ms accelerating / 12 ms decelerating (lower Kp)', {}),
}
KP_GRID = np.round(np.arange(1.0, 60.01, 0.5), 2)
CRITERION_POSITIONS_M = ANALYSIS_POSITIONS_M + (0.2,)    # + the die-kiss zone: the lightest point before contact
PM_MIN_DEG, GM_MIN_DB = 45.0, 6.0


def cached(key: str, fn):
    CACHE.mkdir(parents=True, exist_ok=True)
    return report_cached(key, fn, CACHE)


def profit(base_s: float, x_s: float) -> tuple[float, float]:
    """(reduction [ms], reduction [% of base]) of a duration against the base row (thesis Tables 4-2..4-4)."""
    return 1e3 * (base_s - x_s), 100.0 * (base_s - x_s) / base_s


def ref_default(name: str) -> float:
    return table_by_name(REFERENCE_PARAMS)[name].default


def options(scenario: str, law: str, ff: bool, start_m: float, open_to_m: float | None = None,
            reference: dict | None = None, controller: dict | None = None, plant: dict | None = None,
            **kw) -> RunOptions:
    """Run options of a thesis row: stock profile (table defaults) unless ``reference`` changes it."""
    gains = table_gains() if law == 'thesis' else {}
    ov = {'plant': {'initial_position_m': start_m, **(plant or {})},
          'controller': {'control_law': law, **gains, **(controller or {})}, 'reference': dict(reference or {})}
    if open_to_m is not None:
        ov['reference']['q_open'] = open_to_m
    return RunOptions(overrides=ov, use_ff=ff, adc_bits=kw.pop('adc_bits', 12), **kw)


def table_gains() -> dict:
    """Thesis-mode Kp of the table rows (closing, mold-protection and opening segments): the criterion of
    :func:`criterion_kp` for the stock estimator (the parameter table's), empty mold."""
    est = table_by_name(CONTROLLER_PARAMS)['estimator'].default
    hz = table_by_name(CONTROLLER_PARAMS)['svf_hz'].default
    kp = cached('kp_tables', lambda: criterion_kp(est, hz, 0.0))['kp']
    return segment_kps(kp)


def segment_kps(kp: float) -> dict:
    """One Kp (the criterion's) in every segment of the thesis mode: closing, mold protection, clamping, opening
    (the integral times stay the parameter table's: 0.25 s, clamping 0.05 s)."""
    return {f'{seg}_kp': kp for seg in ('closing', 'mold_protection', 'clamping', 'opening')}


def open_limit_mps() -> float:
    return (1.0 + OPEN_REACHED_TOLERANCE) * ref_default('v_open_low')


def summary_row(result, end_m) -> dict:
    s = measure(result, end_m, open_limit_mps() if result.scenario == 'opening' else None)
    keep = ('duration_s', 'margins_m', 'rms_velocity_error_mps', 'max_velocity_error_mps', 'rms_pid_v', 'rms_ff_v',
            'limit_violations', 'failure', 'speed_at_mold_protection_mps', 'speed_at_die_kiss_mps')
    row = {k: s.get(k) for k in keep}
    tr = run_trace(result)
    row['min_position_m'] = float(np.min(tr.q_m))                 # the lock overshoot (plant range ends at -15 mm)
    row['final_position_m'] = float(tr.q_m[-1])
    row['valve_saturated_ticks'] = int(np.sum(np.abs(tr.valve_v) >= 0.999 * U_MAX_V))
    return row


def c2c_row(scenario, law, start_m, end_m, open_to_m=None, mold_kg=0.0) -> dict:
    """C2C as the thesis did it (section 4.7.1): deterministic cycles on the model (no band, no variation),
    margins steered to the thesis's targets; then the row is a run at the tuned points."""
    opts = options(scenario, law, True, start_m, open_to_m, mold_mass_kg=mold_kg)
    tr = tune(scenario, opts, C2C_CYCLES, log=log, targets=CLOSE_TARGETS_M, open_target_m=OPEN_TARGET_M,
              variation=NO_VARIATION, band=None, end_position_m=end_m,
              open_limit_mps=open_limit_mps() if scenario == 'opening' else None)
    pts = tr['final_decel_points_m']
    row = summary_row(run_in_process(scenario, options(scenario, law, True, start_m, open_to_m, reference=pts,
                                                       mold_mass_kg=mold_kg)), end_m)
    cyc = tr['cycles']
    stuck = (not tr['converged'] and len(cyc) >= 3
             and all(c['decel_points_m'] == cyc[-1]['decel_points_m'] for c in cyc[-3:]))
    row.update(points=pts, cycles=len(tr['cycles']), converged=tr['converged'], tune_violations=tr['violations'],
               stuck_at_profile_bound=stuck,
               start_margins_m=tr['cycles'][0]['margins_m'] if tr['cycles'] else {})
    return row


def movement_rows(tag, scenario, start_m, end_m, open_to_m=None, mold_kg=0.0) -> dict:
    out = {}
    for law in LAWS:
        out[law] = {
            'pid': cached(f'{tag}_{law}_pid', lambda: summary_row(run_in_process(
                scenario, options(scenario, law, False, start_m, open_to_m, mold_mass_kg=mold_kg)), end_m)),
            'ff': cached(f'{tag}_{law}_ff', lambda: summary_row(run_in_process(
                scenario, options(scenario, law, True, start_m, open_to_m, mold_mass_kg=mold_kg)), end_m)),
            'c2c': cached(f'{tag}_{law}_c2c', lambda: c2c_row(scenario, law, start_m, end_m, open_to_m, mold_kg)),
        }
    return out


def _mm(margins: dict) -> str:
    return ', '.join(f'{k.replace("_", " ")} {1e3 * v:.0f}' for k, v in (margins or {}).items())


def _pos(row) -> str:
    """Lowest and end crosshead position of a run [mm] (closing: the lock overshoot; the plant's range ends at
    -15 mm)."""
    return f'{1e3 * row["min_position_m"]:.2f} / {1e3 * row["final_position_m"]:.2f}'


def movement_table(out, title, thesis_s, rows, figure_names):
    out.append(f'### {title}\n')
    out.append('| situation | thesis [s] | thesis profit (from its durations) | project, thesis mode [s] | profit | difference to the '
               'thesis [s] | project controller [s] | profit | zone violations (thesis mode / project) | '
               'margins [mm] (thesis mode) | lowest / end position [mm] (thesis mode) | valve saturated [ticks] (thesis '
               'mode / project) |')
    out.append('|---|---|---|---|---|---|---|---|---|---|---|---|')
    base = {law: rows[law]['pid']['duration_s'] for law in LAWS}
    failures = []
    for i, (key, name) in enumerate((('pid', 'PID only'), ('ff', '+ FF'), ('c2c', '+ FF + C2C'))):
        th = thesis_s[i] if i < len(thesis_s) else math.nan
        th_p = '-' if i == 0 or not math.isfinite(th) else '%.1f ms / %.2f %%' % profit(thesis_s[0], th)
        th_txt = f'{th:.5f}' if math.isfinite(th) else '-'
        r = {law: rows[law][key] for law in LAWS}
        p = {law: '-' if i == 0 else '%.1f ms / %.2f %%' % profit(base[law], r[law]['duration_s']) for law in LAWS}
        diff = f'{r["thesis"]["duration_s"] - th:+.4f}' if math.isfinite(th) else '-'
        viol = ' / '.join(str(sum(v['kind'] != 'run_failed' for v in r[law]['limit_violations'])) for law in LAWS)
        fails = [f'{law}: {r[law]["failure"]}' for law in LAWS if r[law].get('failure')]
        if fails:
            failures.append(f'{name}: ' + '; '.join(fails))
        out.append(f'| {name} ({figure_names[i]}) | {th_txt} | {th_p} | {r["thesis"]["duration_s"]:.4f} | '
                   f'{p["thesis"]} | {diff} | {r["project"]["duration_s"]:.4f} | {p["project"]} | {viol} | '
                   f'{_mm(r["thesis"]["margins_m"])} | {_pos(r["thesis"])} | '
                   f'{r["thesis"]["valve_saturated_ticks"]} / {r["project"]["valve_saturated_ticks"]} |')
    for law in LAWS:
        pid, ff = rows[law]['pid'], rows[law]['ff']
        if ff['duration_s'] > pid['duration_s']:
            dm = {k: 1e3 * (ff['margins_m'][k] - pid['margins_m'].get(k, math.nan)) for k in ff['margins_m']}
            out.append(f'\n{law} controller: + FF is {1e3 * (ff["duration_s"] - pid["duration_s"]):.1f} ms slower than PID '
                       f'only; with FF the crosshead reaches the low speed earlier ('
                       + ', '.join(f'{k.replace("_", " ")} margin {v:+.0f} mm' for k, v in dm.items())
                       + ' against PID only: the feedback-only crosshead lags the deceleration and arrives sooner), '
                       f'while FF tracks better (RMS velocity error {ff["rms_velocity_error_mps"]:.4f} against '
                       f'{pid["rms_velocity_error_mps"]:.4f} m/s).')
    if failures:
        out.append('\nRuns that failed after the timed end position (the duration is to the end position; the '
                   'failure is listed, not hidden): ' + ' | '.join(failures))
    for law in LAWS:
        c = rows[law]['c2c']
        why = ' (the points stopped moving: the profile validation refused every further step)' \
            if c.get('stuck_at_profile_bound') else ''
        out.append(f'\nC2C, {law} controller: {c["cycles"]} cycles (converged: {c["converged"]}{why}), '
                   f'{c["tune_violations"]} violations while tuning, start margins {_mm(c["start_margins_m"])} mm, '
                   f'tuned points {json.dumps({k: round(v, 4) for k, v in c["points"].items()})}, final margins '
                   f'{_mm(c["margins_m"])} mm; RMS velocity error PID / +FF: '
                   f'{rows[law]["pid"]["rms_velocity_error_mps"]:.4f} / {rows[law]["ff"]["rms_velocity_error_mps"]:.4f} m/s')
    out.append('')


# ------------------------------------------------------------------------------------ Tables 4-2, 4-4
def section_tables(out):
    out.append('## Tables 4-2 and 4-4: PID -> +FF -> +FF+C2C, one change per row (empty mold)\n')
    out.append(f'Thesis mode (control_law thesis) and the project controller (control_law project), each with the '
               f'same stock profile, 12-bit ADC and stock estimator in every row; only use_ff and then the tuned '
               f'deceleration points change. C2C: `clamp_harness.tune` without variation and without the robust band '
               f'(the thesis tuned on the deterministic model), at most {C2C_CYCLES} cycles, targets closing '
               f'{1e3 * CLOSE_TARGETS_M[0]:.0f} / {1e3 * CLOSE_TARGETS_M[1]:.0f} mm, opening '
               f'{1e3 * OPEN_TARGET_M:.0f} mm, tolerance 2 mm. Opening margin: the position-triggered S-curve ends at '
               f'v_open_low exactly at q_open - d_pos_open, so "reached" is taken at |v| <= '
               f'{1 + OPEN_REACHED_TOLERANCE:.2f} v_open_low = {open_limit_mps():.3f} m/s; margin = q_open - d_pos_open '
               f'minus that position. Profit = reduction against the PID-only row of the same column.\n')
    closing = movement_rows('t42', 'closing', CLOSE_FROM_M, CLOSE_TO_M)
    movement_table(out, f'Table 4-2, closing {CLOSE_FROM_M} -> {CLOSE_TO_M} m (S0212003)', THESIS_T42, closing,
                   ('Fig 4-20', 'Fig 4-21', 'Fig 4-22'))
    die_kiss_rule(out, closing['thesis']['c2c'])
    opening = movement_rows('t44', 'opening', OPEN_FROM_M, None, OPEN_TO_M)
    movement_table(out, f'Table 4-4, opening {OPEN_FROM_M} -> {OPEN_TO_M} m (S0212005)', THESIS_T44, opening,
                   ('Fig 4-29', 'Fig 4-30', 'Fig 4-31'))
    return closing


def die_kiss_rule(out, c2c):
    """Round one's C2C stopped at a 24 mm die-kiss margin at a rule of the profile check: which rule, and the
    bound on q_dec2 (at the tuned q_dec1) of the old rule, of today's rule and of the physics (the ramp fitting
    before the clamping trigger)."""
    base = node_values('closing', options('closing', 'thesis', True, CLOSE_FROM_M))['reference']
    v_mp, v_dk, t_dec2 = base['v_mp'], base['v_dk'], base['t_dec2']
    ramp_m = 0.5 * (v_mp + v_dk) * t_dec2
    lim = ProfileParams.from_values(profile_values(base)).limits
    trigger_m = base['q_contact'] + base['clamp_margin']

    def accepted(q):
        try:
            ProfileParams.from_values(profile_values({**base, 'q_dec1': c2c['points']['q_dec1'], 'q_dec2': q}))
            return True
        except ValueError:
            return False
    qs = np.arange(lim.x_dk_m + ramp_m, trigger_m, -1e-4)          # from the old bound down (later)
    bound = next((float(qs[i - 1]) for i, q in enumerate(qs) if i and not accepted(q)), math.nan)
    out.append(f'**The die-kiss bound of the profile check** (round one: the thesis-mode C2C stopped at a 24 mm die-kiss '
               f'margin against 20 +- 2). The rule that stopped it was `t_dec2` of ProfileParams\' distance checks: the '
               f'ramp to v_dk must END before the die-kiss position, (v_mp + v_dk) / 2 t_dec2 = {1e3 * ramp_m:.1f} mm <= '
               f'q_dec2 - {lim.x_dk_m} m, i.e. q_dec2 >= {lim.x_dk_m + ramp_m:.4f} m, where the tuner had put it. That is '
               f'a project convention, not physics: the zone is a speed limit ({lim.v_dk_limit_mps} m/s from '
               f'{lim.x_dk_m} m, section 2.2.2; the reference ends at v_dk = {v_dk} m/s, below it), the mold protection '
               f'zone\'s rule already allowed its ramp to finish inside the zone at or below the limit, and the '
               f'physical bound, the ramp fitting before the clamping trigger q_contact + clamp_margin = {trigger_m:.4f} '
               f'm, is q_dec2 >= {trigger_m + ramp_m:.4f} m. The rule is now one rule for both zones (the reference at '
               f'or below the zone\'s limit speed where the zone starts) plus that physical bound; at the tuned q_dec1 '
               f'= {c2c["points"]["q_dec1"]:.4f} m the check now accepts q_dec2 down to {bound:.4f} m '
               f'({1e3 * (lim.x_dk_m + ramp_m - bound):.1f} mm later than before). The C2C rows above ran with it.\n')


def section_s0212010(out):
    lim = 1.7
    out.append('## Table 4-3 (S0212010): not reproducible as printed; the nearest run\n')
    out.append(f'S0212010 starts at {S10_FROM_M} m (Fig 4-25: 1.764913 m); the machine spec\'s crosshead range ends at '
               f'{lim} m (plant parameter initial_position_m, range 0..1.7; the cylinder stroke of the spec), so the '
               f'run cannot start there. Nearest reproducible run: the same movement from {lim} m to {S10_TO_M} m, '
               f'{1e3 * (S10_FROM_M - lim):.1f} mm shorter at the start (at v_fast = {ref_default("v_fast")} m/s about '
               f'{1e3 * (S10_FROM_M - lim) / ref_default("v_fast"):.0f} ms of the fast plateau). The thesis\'s profit is '
               f'misprinted: {THESIS_T43[0]} - {THESIS_T43[1]} s = {profit(*THESIS_T43)[0]:.1f} ms / '
               f'{profit(*THESIS_T43)[1]:.2f} % (printed {THESIS_T43_PRINTED}; docs/errata.md).\n')
    rows = movement_rows('t43', 'closing', lim, S10_TO_M)
    movement_table(out, f'Table 4-3, closing {lim} -> {S10_TO_M} m (nearest to S0212010)',
                   (THESIS_T43[0], math.nan, THESIS_T43[1]), rows, ('Fig 4-24', '-', 'Fig 4-26'))


def _rescaled(opts: RunOptions) -> RunOptions:
    """The same thesis-mode run with the project's rescale of the PID output at the circuit switch: control_law
    project with thesis_law's other switches set by hand (no scheduled Kp, clamp-load term only with FF)."""
    ctl = {**opts.overrides['controller'], 'control_law': 'project', 'velocity_crossover_rad_s': 0.0,
           'clamp_ff': bool(opts.use_ff), 'force_continuous_switch': True}
    return replace(opts, overrides={**opts.overrides, 'controller': ctl})


def section_switches(out):
    """The differential circuit in thesis mode, measured: Table 4-2's PID-only and +FF rows with Kp fixed in volts
    (kp_differential_factor 1, the thesis to the letter) and with the project's PID rescale at the switch."""
    out.append('## The differential circuit in thesis mode, measured (Table 4-2, closing S0212003)\n')
    out.append('The tables run the thesis mode with Kp x 2.22 while the differential circuit is on and no rescaling of '
               'the PID output at the switch (departures above). Here the rows of Table 4-2 with Kp fixed in volts '
               '(`kp_differential_factor` 1: the thesis to the letter) and with the project\'s rescale '
               '(`force_continuous_switch` on, which the report used before). Same criterion gains, same stock '
               'profile.\n')
    out.append('| variant | PID only [s] | margins [mm] | zone violations | lowest / end [mm] | failure | + FF [s] | '
               'margins [mm] | zone violations | FF profit |')
    out.append('|---|---|---|---|---|---|---|---|---|---|')
    variants = (('as the tables: Kp x 2.22 while on, no rescale', {}, False),
                ('Kp fixed in volts (the thesis to the letter)', {'kp_differential_factor': 1.0}, False),
                ('Kp x 2.22 while on + the project\'s rescale', {}, True),
                ('Kp fixed in volts + the project\'s rescale', {'kp_differential_factor': 1.0}, True))
    for i, (name, ctl, rescale) in enumerate(variants):
        rows = {}
        for ff in (False, True):
            key = f't42_thesis_{"ff" if ff else "pid"}' if i == 0 else f'circuit{i}_{"ff" if ff else "pid"}'

            def one(ff=ff, ctl=ctl, rescale=rescale):
                opts = options('closing', 'thesis', ff, CLOSE_FROM_M, controller=ctl)
                return summary_row(run_in_process('closing', _rescaled(opts) if rescale else opts), CLOSE_TO_M)
            rows[ff] = cached(key, one)
        p, f = rows[False], rows[True]
        nviol = {ff: sum(v['kind'] != 'run_failed' for v in rows[ff]['limit_violations']) for ff in rows}
        out.append(f'| {name} | {p["duration_s"]:.4f} | {_mm(p["margins_m"])} | {nviol[False]} | {_pos(p)} | '
                   f'{p["failure"] or "-"} | {f["duration_s"]:.4f} | {_mm(f["margins_m"])} | {nviol[True]} | '
                   f'{"%.1f ms / %.2f %%" % profit(p["duration_s"], f["duration_s"])} |')
    out.append('\nA negative margin: the crosshead reached the zone\'s speed that far inside the zone (a violation; nan: '
               'never reached before the zone\'s end). With Kp fixed in volts the loop gain halves while the circuit is '
               'on (the fast stroke), and the crosshead overshoots the plateau as the mass seen at the cylinder falls; '
               'the thesis\'s feedback-only run (Fig 4-20) reaches the lower speeds "very early", so its loop was not '
               'this one with these gains (the thesis gives no gains). The rescale makes the PID force continuous at '
               'the switch (0.45 m, 40 mm before the mold-protection zone); without it the volts stay and the force '
               'steps by 31300 / 14100 = 2.2, with it the feedback-only crosshead arrives earlier and FF no longer '
               'saves time: the previous report\'s negative FF profit came from it.\n')


# ------------------------------------------------------------------------------------ Fig 4-16, Table 4-1
def time_to_s(result, position_m) -> float:
    tr = run_trace(result)
    moving = np.nonzero(np.abs(tr.v_ref_mps) > 0.0)[0]
    t0 = float(tr.t_s[moving[0]]) if moving.size else 0.0
    hit = np.nonzero(tr.q_m <= position_m)[0]
    if not hit.size:
        return math.nan
    i = int(hit[0])
    t = tr.t_s + 1e-3                      # state rows hold q(t_{k+1})
    if i == 0:
        return float(t[0] - t0)
    f = (tr.q_m[i - 1] - position_m) / (tr.q_m[i - 1] - tr.q_m[i])
    return float(t[i - 1] + f * 1e-3 - t0)


def later_points(points: dict, shift_m: float) -> dict:
    """The closing points moved later (towards the zones) by ``shift_m`` each, with the zone rules of the profile
    check waived (reference ``allow_zone_violation`` = 1, the explicit override: refused otherwise)."""
    return {**{k: v - shift_m for k, v in points.items()}, 'allow_zone_violation': 1.0}


def section_c2c(out, figs_dir):
    out.append('## Fig 4-16 and Table 4-1: three deceleration points, time to the 2 mm position\n')
    out.append(f'Closing {F416_FROM_M} -> {F416_TO_M} m, empty mold, thesis mode with FF (section 4.7 follows 4.6). '
               'The thesis does not give its three deceleration points; here run 1 = the stock points (Fig 4-16: '
               '"the limitation level is reached too early"), run 2 = the C2C-tuned points (30 / 20 mm), run 3 = '
               f'the tuned points moved later (the low speed reached too late).\n')
    tuned = cached('t41_tune', lambda: c2c_row('closing', 'thesis', F416_FROM_M, F416_TO_M))
    def one(p):
        res = run_in_process('closing', options('closing', 'thesis', True, F416_FROM_M, reference=p))
        r = summary_row(res, F416_TO_M)
        r['time_to_2mm_s'] = time_to_s(res, F416_TO_M)
        r['points'] = p
        return r
    pts = {'run 1': None, 'run 2': tuned['points']}
    rows = {name: cached(f't41_{name.replace(" ", "")}', lambda: one(p)) for name, p in pts.items()}
    tried = []
    for shift in LATE_SHIFTS_M:                 # run 3: the first shift that violates a zone limit
        p = later_points(tuned['points'], shift)
        r = cached(f't41_run3_{1e3 * shift:.0f}mm', lambda: one(p))
        tried.append((shift, r))
        if r['limit_violations']:
            break
    pts['run 3'], rows['run 3'] = p, r
    shift_m = tried[-1][0]
    base = node_values('closing', options('closing', 'thesis', True, F416_FROM_M))['reference']
    late = {k: v for k, v in pts['run 3'].items() if k != 'allow_zone_violation'}
    try:
        ProfileParams.from_values(profile_values({**base, **late}))
        refused = 'accepted them (the override was not needed)'
    except ValueError as exc:
        refused = f'refuses them: "{exc}"'
    earlier = '; '.join(f'{1e3 * sh:.0f} mm: margins {_mm(r["margins_m"])} mm, {len(r["limit_violations"])} violations'
                        for sh, r in tried[:-1])
    out.append(f'Run 3 = run 2\'s points each moved {1e3 * shift_m:.0f} mm later, the first shift of '
               f'{", ".join(f"{1e3 * x:.0f}" for x in LATE_SHIFTS_M)} mm that violates a zone limit'
               + (f' ({earlier}: with FF the crosshead leads the reference, so a margin falls by less than the shift)'
                  if earlier else '') + ', run with the zone rules of the profile check waived: '
               'reference parameter `allow_zone_violation` = 1, the explicit override for a deliberately bad profile '
               f'(default 0 in simulate and launch, refused by tune). Without it clamp_reference.profile.ProfileParams '
               f'{refused}. The thesis does not give by how much its run 3 was late.\n')
    out.append('| run | thesis [ms] | project, thesis mode [ms] | difference [ms] | q_dec1 / q_dec2 [m] | margins '
               '[mm] | violations |')
    out.append('|---|---|---|---|---|---|---|')
    for i, (name, r) in enumerate(rows.items()):
        p = r['points'] or {'q_dec1': ref_default('q_dec1'), 'q_dec2': ref_default('q_dec2')}
        waived = ' (allow_zone_violation = 1)' if p.get('allow_zone_violation') else ''
        kinds = ', '.join(f'{v["kind"]} {v["speed_mps"]:.3f} m/s > {v["limit_mps"]:.2f} from q = {v["position_m"]:.3f} m'
                          if 'speed_mps' in v else v['kind'] for v in r['limit_violations'])
        out.append(f'| {name}{waived} | {THESIS_T41_MS[i]:.3f} | {1e3 * r["time_to_2mm_s"]:.1f} | '
                   f'{1e3 * r["time_to_2mm_s"] - THESIS_T41_MS[i]:+.1f} | {p["q_dec1"]:.4f} / {p["q_dec2"]:.4f} | '
                   f'{_mm(r["margins_m"])} | {len(r["limit_violations"])}{": " + kinds if kinds else ""} |')
    d12 = 1e3 * (rows['run 1']['time_to_2mm_s'] - rows['run 2']['time_to_2mm_s'])
    d23 = 1e3 * (rows['run 2']['time_to_2mm_s'] - rows['run 3']['time_to_2mm_s'])
    out.append(f'\nThesis: run 2 -> 3 saves {THESIS_T41_MS[1] - THESIS_T41_MS[2]:.1f} ms at the price of the violation; '
               f'here {d23:.1f} ms.')
    out.append(f'\nThesis: run 1 -> 2 saves {THESIS_T41_MS[0] - THESIS_T41_MS[1]:.1f} ms; here {d12:.1f} ms (the '
               'stock points are much earlier than the thesis\'s run 1, which was "a little too early"). Fig 4-16: '
               f'thesis {THESIS_F416_S} s, here run 1 {rows["run 1"]["time_to_2mm_s"]:.4f} s.\n')
    _plot_f416(figs_dir, pts)
    out.append('![Fig 4-16 / 4-17](fig4_16_17.png)\n')


def _plot_f416(figs_dir, pts):
    plt = _pyplot()
    if plt is None:
        return
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    for name, p in pts.items():
        tr = run_trace(run_in_process('closing', options('closing', 'thesis', True, F416_FROM_M, reference=p)))
        sel = tr.phase == 'closing'
        ax[0].plot(tr.t_s[sel], -tr.v_mps[sel], label=name)
        ax[1].plot(tr.q_m[sel], -tr.v_mps[sel], label=name)
    for a in ax:
        a.set_ylabel('crosshead speed [m/s]')
        a.legend()
    ax[0].set_xlabel('t [s]')
    ax[1].set_xlabel('crosshead position [m]')
    ax[1].set_xlim(0.8, 0.1)
    ax[1].step([0.8, 0.41, 0.27, 0.1], [2.0, 0.68, 0.24, 0.24], 'k--', where='post', lw=0.8, label='limit')
    ax[1].set_ylim(0, 1.4)
    fig.suptitle(f'Fig 4-16/4-17 like for like: closing {F416_FROM_M} -> {F416_TO_M} m, thesis mode + FF')
    fig.tight_layout()
    fig.savefig(figs_dir / 'fig4_16_17.png', dpi=100)
    plt.close(fig)


# ------------------------------------------------------------------------------------ Figs 4-5 .. 4-8
def loop_gains(gain_scale: float) -> dict:
    """The controller's cylinder gains (eq. 4.4) for a plant whose actuator gain is scaled (Fig 4-5)."""
    c = table_by_name(CONTROLLER_PARAMS)
    return {'cylinder_gain_n_per_v': c['cylinder_gain_n_per_v'].default * gain_scale,
            'cylinder_gain_differential_n_per_v': c['cylinder_gain_differential_n_per_v'].default * gain_scale}


def criterion_kp(estimator, hz, mold_kg, gain_scale: float = 1.0) -> dict:
    """The largest Kp of KP_GRID (closing and mold-protection segments) whose linearised loop (loop_analysis,
    thesis mode) keeps PM >= 45 deg and GM >= 6 dB at every position of CRITERION_POSITIONS_M."""
    best = None
    for kp in KP_GRID:
        vals = {'control_law': 'thesis', 'estimator': estimator, 'svf_hz': hz, 'closing_kp': float(kp),
                'mold_protection_kp': float(kp), **loop_gains(gain_scale)}
        pts = margin_table(controller_values=vals, positions=CRITERION_POSITIONS_M, molds=(mold_kg,))
        pm = min(p.phase_margin_deg for p in pts)
        gm = min(p.gain_margin_db for p in pts)
        if pm >= PM_MIN_DEG and gm >= GM_MIN_DB:
            best = {'kp': float(kp), 'min_pm_deg': pm, 'min_gm_db': gm}
    return best or {'kp': float(KP_GRID[0]), 'min_pm_deg': math.nan, 'min_gm_db': math.nan}


def fig_run(fig):
    est, hz, bits, mold, _, plant = FIGS[fig]
    scale = plant.get('gain_scale', 1.0)
    kp = cached(f'kp_{fig}', lambda: criterion_kp(est, hz, mold, scale))
    return run_in_process('closing', options(
        'closing', 'thesis', False, CLOSE_FROM_M, plant=plant,
        controller={**segment_kps(kp['kp']), **loop_gains(scale)},
        adc_bits=bits, velocity_estimator=est, svf_hz=hz, mold_mass_kg=mold)), kp


SWEEP_KP = (3.0, 4.5, 6.0, 8.0, 10.0)
NO_STOP_S = table_by_name(CONTROLLER_PARAMS)['plausibility_time_s'].high


def no_plausibility_stop(fig) -> dict:
    """The figure's run (criterion Kp) with the supervisor's plausibility stop out of reach (plausibility_time_s at
    its table maximum): what the thesis's structure, which has no supervisor, does after the stall."""
    est, hz, bits, mold, _, plant = FIGS[fig]
    scale = plant.get('gain_scale', 1.0)
    kp = cached(f'kp_{fig}', lambda: criterion_kp(est, hz, mold, scale))['kp']
    res = run_in_process('closing', options(
        'closing', 'thesis', False, CLOSE_FROM_M, plant=plant,
        controller={**segment_kps(kp), **loop_gains(scale), 'plausibility_time_s': NO_STOP_S},
        adc_bits=bits, velocity_estimator=est, svf_hz=hz, mold_mass_kg=mold, max_duration_s=8.0))
    s = run_summary(res, end_position_m=CLOSE_TO_M)
    tr = run_trace(res)
    return {'failure': res.failure, 'duration_s': s['duration_s'], 'margins_m': s['margins_m'],
            'violations': len(s['limit_violations']), 'min_position_m': float(np.min(tr.q_m)),
            'stopped': bool(s.get('stopped')), **stall_ms(tr)}


def no_stop_text(r) -> str:
    where = ('then left the plant\'s range through the lock (lowest position '
             f'{1e3 * r["min_position_m"]:.1f} mm; the lock approach meets the late estimate)'
             if 'assembled range' in (r['failure'] or '') else (r['failure'] or 'completed'))
    return (f'the crosshead recovers from the stall and reaches the end position after {r["duration_s"]:.4f} s '
            f'(margins {_mm(r["margins_m"])} mm, {r["violations"]} zone violations), {where}.'
            if math.isfinite(r['duration_s']) else f'it does not reach the end position: {r["failure"]}.')


def kp_sweep(fig) -> list:
    """A figure run whose criterion Kp does not complete, run at other Kp (every segment): does any complete?"""
    est, hz, bits, mold, _, plant = FIGS[fig]
    scale = plant.get('gain_scale', 1.0)
    rows = []
    for kp in SWEEP_KP:
        res = run_in_process('closing', options(
            'closing', 'thesis', False, CLOSE_FROM_M, plant=plant, controller={**segment_kps(kp), **loop_gains(scale)},
            adc_bits=bits, velocity_estimator=est, svf_hz=hz, mold_mass_kg=mold, max_duration_s=6.0))
        s = run_summary(res, end_position_m=CLOSE_TO_M)
        tr = run_trace(res)
        rows.append({'kp': kp, 'failure': res.failure, 'stopped': bool(s.get('stopped')), **stall_ms(tr),
                     'margins_m': s['margins_m'], 'min_position_m': float(np.min(tr.q_m)),
                     'max_speed_mps': float(np.max(np.abs(tr.v_mps)))})
    return rows


def crossing_delay_s(tr, level_mps: float, rising: bool) -> float:
    """Time from the reference's closing speed crossing ``level_mps`` (first upward crossing, or the first downward
    one after it) to the true crosshead speed's same crossing: the horizontal distance between the two curves at
    mid-ramp, as read off the thesis's plots."""
    t = tr.t_s
    ref, true = -tr.v_ref_mps, -tr.v_at_tick_mps
    times = []
    for x in (ref, true):
        t_up, i_up = _first_crossing(t, x, level_mps, below=False)        # up the acceleration ramp
        if rising:
            times.append(t_up)
            continue
        t_dn, _ = _first_crossing(t, x, level_mps, below=True, start=i_up or 0) if i_up is not None else (math.nan, None)
        times.append(t_dn)
    return times[1] - times[0]


PLAUSIBILITY = {n: table_by_name(CONTROLLER_PARAMS)[n].default
                for n in ('plausibility_reference_speed_mps', 'plausibility_min_speed_mps', 'plausibility_time_s')}


def _longest_run(mask) -> int:
    best = cur = 0
    for m in mask:
        cur = cur + 1 if m else 0
        best = max(best, cur)
    return best


def stall_ms(tr) -> dict:
    """The supervisor's plausibility condition (|v_ref| above its reference speed, speed below its minimum: the
    controller parameter table's values) held on the ESTIMATE (what the supervisor sees) and on the TRUE crosshead
    speed (what a lag-free estimator would see): the longest stretch of each [ms, 1 ms ticks]."""
    asks = np.abs(tr.v_ref_mps) > PLAUSIBILITY['plausibility_reference_speed_mps']
    low = PLAUSIBILITY['plausibility_min_speed_mps']
    return {'stall_estimate_ms': _longest_run(asks & (np.abs(tr.v_est_mps) < low)),
            'stall_true_ms': _longest_run(asks & (np.abs(tr.v_at_tick_mps) < low))}


def decel_offset(tr) -> dict:
    """The crosshead's excess speed over the reference where the first deceleration ramp starts, and its share of
    the decelerating delay: excess / the ramp's peak slope (2 (v_fast - v_mp) / t_dec1, the slope at mid-ramp)."""
    speed = np.abs(tr.v_ref_mps)
    falling = np.nonzero((tr.phase == 'closing') & (np.gradient(speed) < -1e-6) & (np.arange(tr.n) > np.argmax(speed)))[0]
    if not falling.size:
        return {'dec_excess_mps': math.nan, 'dec_excess_delay_s': math.nan}
    i = int(falling[0]) - 1
    excess = float(np.abs(tr.v_at_tick_mps[i]) - speed[i])
    slope = 2.0 * (ref_default('v_fast') - ref_default('v_mp')) / ref_default('t_dec1')
    return {'dec_excess_mps': excess, 'dec_excess_delay_s': excess / slope}


def fig_variant(fig, use_ff=False, kp_factor=1.0, io=None) -> dict:
    """The figure's closing with one change: FF on (same Kp), Kp x ``kp_factor``, or I/O rack values ``io``."""
    est, hz, bits, mold, _, plant = FIGS[fig]
    scale = plant.get('gain_scale', 1.0)
    kp = cached(f'kp_{fig}', lambda: criterion_kp(est, hz, mold, scale))['kp'] * kp_factor
    opts = options('closing', 'thesis', use_ff, CLOSE_FROM_M, plant=plant,
                   controller={**segment_kps(kp), **loop_gains(scale)}, adc_bits=bits, velocity_estimator=est,
                   svf_hz=hz, mold_mass_kg=mold, max_duration_s=6.0)
    if io:
        opts = replace(opts, overrides={**opts.overrides, 'io_rack': dict(io)})
    res = run_in_process('closing', opts)
    tr = run_trace(res)
    s = run_summary(res, end_position_m=CLOSE_TO_M)
    dspeed = np.gradient(np.abs(tr.v_ref_mps))
    plateau = (tr.phase == 'closing') & (np.abs(dspeed) <= 1e-9) & (np.abs(tr.v_ref_mps) > 0.5)   # as fig_numbers
    err = tr.v_at_tick_mps - tr.v_ref_mps
    pts = margin_table(controller_values={'control_law': 'thesis', 'estimator': est, 'svf_hz': hz, 'closing_kp': kp,
                                          'mold_protection_kp': kp, **loop_gains(scale)},
                       positions=CRITERION_POSITIONS_M, molds=(mold,))
    return {'kp': kp, 'failure': res.failure, 'duration_s': s['duration_s'],
            'min_pm_deg': min(p.phase_margin_deg for p in pts), 'min_gm_db': min(p.gain_margin_db for p in pts),
            'cross_acc_s': crossing_delay_s(tr, 0.5 * ref_default('v_fast'), rising=True),
            'cross_dec_s': crossing_delay_s(tr, 0.5 * (ref_default('v_fast') + ref_default('v_mp')), rising=False),
            'max_error_plateau_mps': float(np.max(np.abs(err[plateau]))) if plateau.any() else math.nan,
            'valve_saturated_ticks': int(np.sum(np.abs(tr.valve_v) >= 0.999 * U_MAX_V)), **decel_offset(tr)}


def fig_numbers(fig) -> dict:
    result, kp = fig_run(fig)
    tr = run_trace(result)
    closing = tr.phase == 'closing'
    dspeed = np.gradient(np.abs(tr.v_ref_mps))
    acc, dec = closing & (dspeed > 1e-6), closing & (dspeed < -1e-6)
    plateau = closing & (np.abs(dspeed) <= 1e-9) & (np.abs(tr.v_ref_mps) > 0.5)
    err = tr.v_at_tick_mps - tr.v_ref_mps
    s = run_summary(result, end_position_m=CLOSE_TO_M)
    v_fast, v_mp = ref_default('v_fast'), ref_default('v_mp')
    return {'kp': kp, **stall_ms(tr), **decel_offset(tr), 'cross_acc_s': crossing_delay_s(tr, 0.5 * v_fast, rising=True),
            'cross_dec_s': crossing_delay_s(tr, 0.5 * (v_fast + v_mp), rising=False),
            'delay_acc_s': align_delay_s(tr.v_ref_mps, tr.v_at_tick_mps, acc),
            'delay_dec_s': align_delay_s(tr.v_ref_mps, tr.v_at_tick_mps, dec),
            'delay_est_s': align_delay_s(tr.v_at_tick_mps, tr.v_est_mps, closing),
            'max_error_plateau_mps': float(np.max(np.abs(err[plateau]))) if plateau.any() else math.nan,
            'rms_error_mps': s['rms_velocity_error_mps'], 'max_error_mps': s['max_velocity_error_mps'],
            'duration_s': s['duration_s'], 'violations': len(s['limit_violations']),
            'min_position_m': float(np.min(tr.q_m)), 'final_position_m': float(tr.q_m[-1]), 'failure': result.failure,
            'stopped': bool(s.get('stopped')), 'controller_events': list(s.get('controller_events') or [])}


def section_figs(out, figs_dir):
    out.append('## Figs 4-5 to 4-8: feedback only, like for like (closing 1.62245 m -> 0.00283 m)\n')
    out.append(f'Thesis mode, use_ff off, svf2 (eq. F.6/F.7, zeta 0.7) at the figure\'s bandwidth and ADC bits. The '
               f'thesis gives no velocity-loop gains (only the chapter-3 position loop Kp 25, tau_i 0.25 s, tau_d '
               f'0.28 s). Gains here: tau_i = 0.25 s, tau_d = 0, beta = 0.1 (the segment defaults; tau_i as the '
               f'chapter-3 loop), and Kp = the largest value in {KP_GRID[0]}..{KP_GRID[-1]} V/(m/s) (step 0.5) for '
               f'which the linearised loop (clamp_controller.loop_analysis: plant mass M(q), 1 + 1 ms I/O delay, the '
               f'estimator, the PI) keeps phase margin >= {PM_MIN_DEG:.0f} deg and gain margin >= {GM_MIN_DB:.0f} '
               f'dB at all {len(CRITERION_POSITIONS_M)} positions {CRITERION_POSITIONS_M} m (the analysis grid plus the '
               f'die-kiss zone, the lightest point before contact) with the figure\'s mold and actuator gain. This '
               'one criterion gives the Kp cut of Fig 4-8 (50 Hz against 100 Hz). Two delay measures: mid-ramp = time '
               'from the reference to the true crosshead speed crossing the middle of the acceleration ramp (v_fast / 2) '
               'and of the first deceleration ramp ((v_fast + v_mp) / 2), as read off the thesis\'s plots; aligned = the '
               'time shift that best aligns the true velocity with the reference (least squares) over all acceleration '
               'and over all deceleration ramps of the stroke (it also weighs the overshoot before the ramp). Estimate '
               'lag = estimate behind the true velocity. Errors: true velocity minus reference. The same Kp in every '
               'segment (clamping included).\n')
    out.append('| figure | estimator | ADC bits | mold [kg] | Kp [V/(m/s)] (min PM / GM) | thesis | mid-ramp delay acc / '
               'dec [ms] | aligned delay acc / dec [ms] | estimate lag [ms] | max error on the plateau [mm/s] | RMS error [mm/s] | duration [s] '
               '| violations | lowest / end position [mm] |')
    out.append('|---|---|---|---|---|---|---|---|---|---|---|---|---|---|')
    notes = []
    for fig, (est, hz, bits, mold, thesis, plant) in FIGS.items():
        r = cached(f'fig{fig}', lambda: fig_numbers(fig))
        k = r['kp']
        out.append(f'| {fig} | {est} {hz:.0f} Hz | {bits} | {mold:.0f} | {k["kp"]:.1f} ({k["min_pm_deg"]:.0f} deg / '
                   f'{k["min_gm_db"]:.1f} dB) | {thesis} | {1e3 * r["cross_acc_s"]:.1f} / {1e3 * r["cross_dec_s"]:.1f} | '
                   f'{1e3 * r["delay_acc_s"]:.1f} / {1e3 * r["delay_dec_s"]:.1f} | '
                   f'{1e3 * r["delay_est_s"]:.1f} | {1e3 * r["max_error_plateau_mps"]:.1f} | '
                   f'{1e3 * r["rms_error_mps"]:.1f} | {r["duration_s"]:.4f} | {r["violations"]} | {_pos(r)} |')
        if r.get('failure'):
            stop = (f'the supervisor stopped it ({", ".join(r["controller_events"])}) at q = '
                    f'{r["final_position_m"]:.3f} m; ' if r.get('stopped') else '')
            sweep = cached(f'kp_sweep_{fig}', lambda: {'runs': kp_sweep(fig)})['runs']
            outcome = '; '.join(f'Kp {x["kp"]:g}: ' + ('supervisor stop' if x['stopped'] else
                                                       'left the plant\'s range' if 'assembled range' in (x['failure'] or '')
                                                       else (x['failure'] or 'completed'))
                                + f' (peak speed {x["max_speed_mps"]:.2f} m/s, mold protection margin '
                                  f'{1e3 * x["margins_m"].get("mold_protection", math.nan):.0f} mm, plausibility '
                                  f'condition held {x["stall_estimate_ms"]} ms on the estimate / {x["stall_true_ms"]} ms '
                                  f'on the true speed)' for x in sweep)
            free = cached(f'no_stop_{fig}', lambda: no_plausibility_stop(fig))
            stall = (f'The stop is not a false trip of the estimator\'s lag: the plausibility condition (|v_ref| > '
                     f'{PLAUSIBILITY["plausibility_reference_speed_mps"]} m/s, speed < '
                     f'{PLAUSIBILITY["plausibility_min_speed_mps"]} m/s, trips after '
                     f'{1e3 * PLAUSIBILITY["plausibility_time_s"]:.0f} ms) held {r["stall_estimate_ms"]} ms on the '
                     f'estimate and {r["stall_true_ms"]} ms on the TRUE crosshead speed: the crosshead really stood '
                     '(it had reversed and crept back at 0.01-0.03 m/s, valve near 0 V: the PI\'s integral, wound up '
                     'by the overshoot, cancelled the proportional part) while the reference asked for 0.3-0.45 m/s, so '
                     'a lag-free estimator trips as well; widening the window by the estimator\'s lag (2 zeta / w = '
                     f'{1e3 * 1.4 / (2 * math.pi * FIGS[fig][1]):.0f} ms) would not have kept it ({r["stall_estimate_ms"]} '
                     f'ms > {1e3 * PLAUSIBILITY["plausibility_time_s"] + 1e3 * 1.4 / (2 * math.pi * FIGS[fig][1]):.0f} '
                     'ms). The supervisor is left as it is: it stopped a machine that did not follow. '
                     f'The same run without that stop (controller plausibility_time_s = {NO_STOP_S:g} s, the table\'s '
                     'maximum; the thesis has no supervisor): ' + no_stop_text(free) + ' ')
            notes.append(f'Fig {fig}: {stop}{r["failure"]}. {stall}The delays and errors above are measured before the stop '
                         f'(nan: after it). The same figure at other Kp (every segment, 6 s): {outcome}; a run that left '
                         'the range did so through the lock, after die-kiss (q < 0 lies past the lock position): the '
                         'lock approach of the stock profile (k_lock 20 1/s: a 50 ms approach) meets an estimate about 24 ms late. No '
                         'Kp on this grid gives a complete feedback-only closing with the 10 Hz estimator.')
        _plot_fig(figs_dir, fig, r)
    for n in notes:
        out.append(f'\n{n} With the 10 Hz estimator the criterion allows Kp 4.5 only; the crosshead overshoots the '
                   'plateau as the mass seen at the cylinder falls (the thesis: "the velocity ... can wander away from the '
                   'reference velocity"), the PID brakes hard, and the braking force doubles when the differential circuit '
                   'switches off at 0.45 m without the rescale: the crosshead reverses, and the supervisor\'s plausibility '
                   'check (reference above 0.3 m/s, estimate below 0.02 m/s for 20 ms) stops the run as a sensor fault. '
                   'The thesis has no supervisor; this run shows what its structure does with this estimator and gain.')
    k7, k8 = (cached(f'fig{f}', lambda: fig_numbers(f))['kp']['kp'] for f in ('4-7', '4-8'))
    out.append(f'\nThe Kp cut of Fig 4-8 by the criterion: svf2 100 Hz -> 50 Hz lowers Kp from {k7:.1f} to {k8:.1f} '
               f'V/(m/s) ({100 * (k8 - k7) / k7:+.0f} %); the thesis says "a little lower" and gives no number.')
    out.append('\n### Why the decelerating delay is longer than the accelerating one (Fig 4-8: thesis 12 ms)\n')
    out.append('The crosshead enters the first deceleration ramp faster than the reference (feedback only: on the '
               'plateau the PI at the criterion\'s Kp cannot hold off the inertia force of the falling M(q), the '
               'plateau errors above). That excess speed has to be braked off before the crosshead crosses mid-ramp: '
               'at the ramp\'s mid-ramp slope 2 (v_fast - v_mp) / t_dec1 = '
               f'{2 * (ref_default("v_fast") - ref_default("v_mp")) / ref_default("t_dec1"):.2f} m/s^2 it costs '
               'excess / slope on top of the loop\'s own lag, measured by the accelerating delay. Then the same '
               'figure with FF on (eq. 4.3-4.4, same Kp): the model-known forces no longer reach the PI.\n')
    out.append('| figure | Kp | excess speed at the ramp start [mm/s] | excess / slope [ms] | mid-ramp delay acc [ms] | '
               'acc + excess / slope [ms] | mid-ramp delay dec, measured [ms] | with FF: excess [mm/s] | with FF: delay '
               'acc / dec [ms] | thesis |')
    out.append('|---|---|---|---|---|---|---|---|---|---|')
    for fig in ('4-7', '4-8'):
        r = cached(f'fig{fig}', lambda: fig_numbers(fig))
        f = cached(f'fig{fig}_ff', lambda: fig_variant(fig, use_ff=True))
        out.append(f'| {fig} | {r["kp"]["kp"]:.1f} | {1e3 * r["dec_excess_mps"]:+.1f} | {1e3 * r["dec_excess_delay_s"]:.1f} | '
                   f'{1e3 * r["cross_acc_s"]:.1f} | {1e3 * (r["cross_acc_s"] + r["dec_excess_delay_s"]):.1f} | '
                   f'{1e3 * r["cross_dec_s"]:.1f} | {1e3 * f["dec_excess_mps"]:+.1f} | {1e3 * f["cross_acc_s"]:.1f} / '
                   f'{1e3 * f["cross_dec_s"]:.1f} | {FIGS[fig][4]} |')
    out.append('\nThe decelerating delay is the loop\'s lag plus the plateau excess braked off at the ramp\'s slope '
               '(the sum is within a few ms of the measured delay); the thesis\'s 12 ms (shorter than its 30 ms '
               'accelerating) needs a crosshead at or below the reference when the ramp starts, which a feedback-only '
               'loop with this plant and these gains does not give; with FF the excess and the delays vanish. Not '
               'reproduced, explained.\n')
    out.append('\nFig 4-5 departures: the thesis\'s controller knows the true velocity at once and its hydraulics '
               'have no force limit. Here the 1 + 1 ms I/O delay stays (DESIGN tick schedule), the velocity comes '
               'from svf2 at 200 Hz (group delay 2 zeta / omega = 1.1 ms; the forward-Euler SVF2 is unstable above 2 zeta / (2 pi T) = 223 Hz) on a 24-bit ADC, and the actuator gain '
               'is doubled (plant gain_scale 2.0, its maximum; the controller\'s cylinder gains and the criterion '
               'know it) with the valve limit kept at 10 V; the mold is the '
               'maximum 15 t (thesis: "maximum LSP weight"). The doubled gain does not buy tracking: the criterion halves Kp '
               'for it, since what limits the loop gain is the phase margin at the light die-kiss end of the stroke, set '
               'by the 1 + 1 ms I/O delay and the estimator, not the valve.\n')
    variants = (('as the figure (24-bit ADC, 12-bit DAC)', {}, 1.0),
                (f'+ {MAX_BITS}-bit DAC (no quantisation)', {'dac_bits': MAX_BITS}, 1.0),
                (f'+ {MAX_BITS}-bit DAC, rack sample_rate_hz 10 kHz', {'dac_bits': MAX_BITS, 'sample_rate_hz': 1e4}, 1.0),
                (f'+ {MAX_BITS}-bit DAC, Kp x 2', {'dac_bits': MAX_BITS}, 2.0),
                (f'+ {MAX_BITS}-bit DAC, Kp x 4', {'dac_bits': MAX_BITS}, 4.0))
    rows = [cached(f'fig4-5_io{i}', lambda: fig_variant('4-5', kp_factor=factor, io=io))
            for i, (_, io, factor) in enumerate(variants)]
    same = ('the same run to the last digit' if all(rows[1][k] == rows[2][k] for k in
                                                     ('duration_s', 'max_error_plateau_mps', 'valve_saturated_ticks'))
            else 'it differs')
    out.append('### Fig 4-5 with the rack\'s ideal options\n')
    out.append('The thesis\'s Fig 4-5 is a loop without I/O effects. The rack\'s options for that: ADC and DAC at '
               f'their maximum resolution ({MAX_BITS} bits; no quantisation to speak of); a delay option it has not: '
               'the 1 + 1 ms is the tick schedule (DESIGN), and the in-process loop runs at the plant\'s period, so '
               f'the rack\'s sample_rate_hz is not a way around it (row 3: {same}). The rows: '
               'the report\'s Fig 4-5 run, each with one change.\n')
    out.append('| variant | Kp [V/(m/s)] | min PM / GM of the linearised loop (1 + 1 ms delay, estimator) | max error on '
               'the plateau [mm/s] | duration [s] | valve saturated [ticks] | failure |')
    out.append('|---|---|---|---|---|---|---|')
    for (name, _, _), r in zip(variants, rows):
        out.append(f'| {name} | {r["kp"]:.1f} | {r["min_pm_deg"]:.0f} deg / {r["min_gm_db"]:.1f} dB | '
                   f'{1e3 * r["max_error_plateau_mps"]:.1f} | {r["duration_s"]:.4f} | '
                   f'{r["valve_saturated_ticks"]} | {r["failure"] or "-"} |')
    out.append(f'\nNo quantisation changes the plateau error ({1e3 * rows[0]["max_error_plateau_mps"]:.1f} -> '
               f'{1e3 * rows[1]["max_error_plateau_mps"]:.1f} mm/s): it is the PI\'s answer to the inertia force of '
               'the falling M(q), which falls with the loop gain (Kp x 2: '
               f'{1e3 * rows[3]["max_error_plateau_mps"]:.1f} mm/s), and the loop gain is bounded by the 1 + 1 ms '
               f'delay and the estimator (Kp x 4: gain margin {rows[4]["min_gm_db"]:.1f} dB, '
               f'{rows[4]["failure"] or "completes"}, valve saturated {rows[4]["valve_saturated_ticks"]} ticks). The thesis\'s 1.4 mm/s is a loop without that delay (and, in its words, the velocity known at '
               'once): it cannot be built from the rack\'s options. Not reproduced, the reason measured.\n')
    for fig in FIGS:
        out.append(f'![Fig {fig}](fig{fig.replace("-", "_")}.png)')
    out.append('')


def _plot_fig(figs_dir, fig, numbers):
    plt = _pyplot()
    if plt is None:
        return
    result, _ = fig_run(fig)
    tr = run_trace(result)
    sel = np.isin(tr.phase, ('closing', 'clamping'))
    fig_, ax = plt.subplots(figsize=(8, 3.8))
    ax.plot(tr.t_s[sel], -tr.v_ref_mps[sel], 'k', lw=1.0, label='reference')
    ax.plot(tr.t_s[sel], -tr.v_at_tick_mps[sel], label='crosshead (true)')
    ax.plot(tr.t_s[sel], -tr.v_est_mps[sel], lw=0.7, alpha=0.8, label='estimate (SVF)')
    v_fast, v_mp = ref_default('v_fast'), ref_default('v_mp')
    for key, level, rising in (('cross_acc_s', 0.5 * v_fast, True), ('cross_dec_s', 0.5 * (v_fast + v_mp), False)):
        d = numbers[key]
        t_up, i_up = _first_crossing(tr.t_s, -tr.v_ref_mps, level, below=False)
        t_mark = t_up if rising else _first_crossing(tr.t_s, -tr.v_ref_mps, level, below=True, start=i_up or 0)[0]
        if not (math.isfinite(d) and math.isfinite(t_mark)):
            continue
        ax.annotate('', xy=(t_mark + d, level), xytext=(t_mark, level), arrowprops={'arrowstyle': '<->', 'color': 'r'})
        ax.text(t_mark + d + 0.02, level, f'{1e3 * d:.0f} ms', color='r', va='center')
    est, hz, bits, mold, thesis, _ = FIGS[fig]
    ax.set(xlabel='t [s]', ylabel='closing speed -dq/dt [m/s]',
           title=f'Fig {fig} like for like: {est} {hz:.0f} Hz, {bits}-bit ADC, Kp {numbers["kp"]["kp"]:.1f}, '
                 f'mold {mold / 1e3:.0f} t (thesis: {thesis})')
    ax.title.set_fontsize(8)
    ax.legend(fontsize=8)
    fig_.tight_layout()
    fig_.savefig(figs_dir / f'fig{fig.replace("-", "_")}.png', dpi=100)
    plt.close(fig_)


def _pyplot():
    try:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        return plt
    except ImportError:
        return None


SECTIONS = ('tables', 'switches', 'figs', 'c2c', 's0212010', 'linkage', 'errata')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 epilog='About 1-5 min from an empty cache (shared 2-core host); resumable: '
                                        'cached rows in reports/thesis/cache are reused.')
    ap.add_argument('--fresh', action='store_true', help='delete the cache first')
    ap.add_argument('--only', default=','.join(SECTIONS), help=f'sections, comma separated: {",".join(SECTIONS)} '
                    '(a subset is printed, not written to report.md)')
    args = ap.parse_args(argv)
    sections = [s.strip() for s in args.only.split(',') if s.strip()]
    bad = [s for s in sections if s not in SECTIONS]
    if bad:
        print(f'thesis_report: unknown section {bad[0]!r}; choose from {", ".join(SECTIONS)}', file=sys.stderr)
        return 2
    if args.fresh and CACHE.exists():
        shutil.rmtree(CACHE)
    CACHE.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    out = ['# The thesis\'s chapter-4 results reproduced like for like (issue 19)\n',
           'Generated by `.venv/bin/python benchmarks/thesis_report.py` (in process, thesis actuator, on a shared 2-core '
           'host; the durations are simulated time and do not depend on the host). Each table: the thesis\'s value, '
           'this project\'s value in the thesis mode of the controller, their difference, and the project\'s own '
           'controller beside it.\n']
    section_departures(out)
    run = {'tables': section_tables, 'switches': section_switches, 's0212010': section_s0212010, 'c2c': lambda o: section_c2c(o, OUT),
           'figs': lambda o: section_figs(o, OUT), 'linkage': section_linkage, 'errata': section_errata}
    for name in ('tables', 'switches', 's0212010', 'c2c', 'figs', 'linkage', 'errata'):     # the report's order
        if name in sections:
            run[name](out)
    out.append(f'(assembled in {time.time() - t0:.0f} s wall, cached rows reused)')
    text = '\n'.join(out)
    if set(sections) == set(SECTIONS):
        tmp = OUT / 'report.md.tmp'
        tmp.write_text(text + '\n')
        tmp.replace(OUT / 'report.md')
        write_readme_block(readme_linkage_text(cached('linkage', linkage_numbers)))
    else:
        log('--only: a partial report, printed only (reports/thesis/report.md is written by a run of every section)')
    print(text)
    return 0


def section_departures(out):
    c = table_by_name(CONTROLLER_PARAMS)
    g = table_gains()
    out.append('## Departures from the thesis (every row below)\n')
    out.append(
        f'* **Controller, thesis mode** (`control_law: thesis`, `clamp_controller.params.thesis_law`): the segment PID '
        f'with fixed gains (no Kp scheduled from m_act(q)), eq. 4.3-4.4 only with use_ff, no clamp-load term without '
        f'it. The thesis gives no velocity-loop gains: Kp = {g["closing_kp"]:.1f} V/(m/s) (closing, mold protection, '
        f'opening and clamping: one Kp in every segment) from the stated criterion (Figs section), tau_i = '
        f'{c["closing_tau_i_s"].default} s (the chapter-3 loop\'s; clamping {c["clamping_tau_i_s"].default} s, the '
        f'table\'s), tau_d = 0 (the thesis: "a little bit of D"), beta = {c["closing_beta"].default}. The clamping '
        f'segment had the table\'s Kp {c["clamping_kp"].default} before: feedback only, the PI then carried the whole '
        f'chain load in its integral, and when the load collapsed at the stretched toggle it drove the crosshead through '
        f'the lock out of the plant\'s range (-15 mm) after the timed end; with the criterion\'s Kp every thesis-mode '
        f'row ends at the lock (the lowest position and the end position of each run are in the tables).\n'
        f'* **The differential circuit in thesis mode**: no rescaling of the PID output at the circuit switch '
        f'(`force_continuous_switch` off: not in the thesis, whose PID "adjusts the valve opening", Fig 4-4). Kept, an '
        f'argued gain choice: Kp x {c["kp_differential_factor"].default:.3f} while the circuit is on '
        f'(`kp_differential_factor`): the thesis gives no loop gains and models the circuit as a change of the cylinder '
        f'gain (section 2.5, Table 2-2; eq. 4.4 divides the feed-forward by 14100 or 31300 N/V), so the gain chosen is '
        f'the loop gain Kp x cylinder gain, the same in both circuit states. Measured in the section "The '
        f'differential circuit in thesis mode": with Kp fixed in volts too (the letter) the feedback-only closing '
        f'violates both zones, where the thesis\'s Fig 4-20 reaches the lower speeds early. Also kept, not in the '
        f'thesis: anti-windup `{c["anti_windup"].default}` (valve saturated ticks are in the tables), the position '
        f'loops of the lock and the opening, the supervisor.\n'
        '* **Profile**: the thesis gives only the zone limits (0.41 m / 0.68 m/s, 0.27 m / 0.24 m/s) and the start '
        'and end positions; every other value is the project\'s stock profile (the reference parameter table\'s '
        'defaults, `docs/parameters.md`), unchanged between rows except the tuned deceleration points: '
        + ', '.join(f'{p.name} {p.default:g} {p.unit}' for p in PROFILE_TABLE if p.name not in ('q_open',)) + '.\n'
        f'* **Estimator and I/O in the tables**: the stock estimator (`{c["estimator"].default}`), 12-bit ADC (section '
        '2.6.2), the 1 + 1 ms I/O scheme; section 4.8 names no estimator.\n'
        '* **C2C**: `clamp_harness.tune` on the deterministic model (no cycle variation, no robust band) in place of '
        'the thesis\'s engineer; margins as `clamp_reference.margins` (closing) and 1.5 v_open_low (opening).\n'
        '* **Plant**: this project\'s plant with the thesis actuator (rigid linkage except the clamp chain: the '
        'measured effect of the left-out Table 3-1 terms is the last section), the corrected eq. 4.3 (erratum 1).\n')


def bearing_closed_loop(bearing) -> dict:
    """The APL bearing as a term of the plant: the chain's x stiffness scaled by delta0 / (delta0 + dx) (the
    bearing's shortening dx is linear in the force to first order), as a spec change of a model file
    (compliance.linear_stiffness_scale: the plant is built on the scaled chain); the mold height is re-adjusted for the set clamp force (as the machine's
    is), so the closing in closed loop shows what remains: the contact earlier, the force need and the build-up."""
    from clamp_plant.model_file import save_fitted_model
    from clamp_plant.spec import default_spec_path
    scale = bearing.chain_interference_m / (bearing.chain_interference_m + bearing.dx_at_rigid_force_m)
    path = save_fitted_model(CACHE / 'apl_bearing_model.json', default_spec_path(), [{
        'name': 'apl_bearing_y', 'class': None, 'category': 'stiffness_error', 'parameters': {}, 'uncertainty': {},
        'spec_changes': {'compliance.linear_stiffness_scale': scale}}],
        {'recordings': [], 'command': 'benchmarks/thesis_report.py (must-show 5)', 'date': 'generated'})
    out = {'stiffness_scale': scale}
    for name, plant in (('rigid', {}), ('bearing', {'fitted_model': str(path)})):
        res = run_in_process('closing', RunOptions(overrides={'reference': {'t_settle': 0.5}, 'plant': plant}))
        tr = run_trace(res)
        s = run_summary(res)
        apl = np.array([p[2] for _, p in res.recording.rows['/plant/forces']])[:tr.n]
        clamp = tr.clamp_force_n
        i0 = int(np.argmax(clamp > 0.0))
        i90 = int(np.argmax(clamp >= 0.9 * s['clamp_force_settled_n']))
        out[name] = {'duration_s': s['duration_s'], 'clamp_settled_n': s['clamp_force_settled_n'],
                     'contact_q_m': float(tr.q_m[i0]), 'build_up_s': 1e-3 * (i90 - i0),
                     'peak_cylinder_clamping_n': float(np.max(np.abs(tr.cylinder_force_n[i0:]))),
                     'apl_peak_n': float(np.max(apl)), 'lock_m': s['lock_position_m'],
                     'violations': len(s['limit_violations']), 'failure': res.failure}
    return out


def linkage_numbers() -> dict:
    """Must-show 5: the Table 3-1 dampers and the APL bearing's y spring on a recorded clamping (project
    controller, closing at 100 %, the stock profile): clamp_analysis.linkage."""
    from clamp_analysis.linkage import (chain_elements, chain_interference_m, clamp_force_with_apl_bearing_n,
                                        kelvin_voigt_chain_force, negligible_terms)
    from clamp_plant.contact import ClampContact
    from clamp_plant.kinematics import Kinematics
    from clamp_plant.spec import MachineSpec
    spec = MachineSpec.load()
    result = run_in_process('closing', RunOptions(overrides={'reference': {'t_settle': 0.5}}))
    tr = run_trace(result)
    apl = np.array([p[2] for _, p in result.recording.rows['/plant/forces']])[:tr.n] \
        if '/plant/forces' in result.recording.rows else np.full(tr.n, math.nan)
    t = tr.t_s + 1e-3
    delta, contact = chain_interference_m(spec, Kinematics, ClampContact, tr.q_m)
    springs = delta / contact.b if contact.a == 0.0 else np.array([contact.elastic_force(d) for d in delta])
    elements = chain_elements(spec.compliance)
    kv = kelvin_voigt_chain_force(t, delta, elements)
    i0 = int(np.argmax(delta > 0.0))
    f_set = contact.clamp_force_setpoint_n

    def t_reach(f, level):
        idx = np.nonzero(f >= level)[0]
        return float(t[idx[0]]) if idx.size else math.nan
    d = kv - springs
    i_peak = int(np.argmax(np.abs(d)))
    bearing = clamp_force_with_apl_bearing_n(spec, Kinematics, f_set, spec.clamping.lock_position_m)
    neg = negligible_terms(spec, table_by_name(REFERENCE_PARAMS)['v_dk'].default)
    closed = bearing_closed_loop(bearing)
    return {'elements': [(e.name, e.stiffness_n_per_m, e.damping_ns_per_m, e.time_constant_s) for e in elements],
            'contact_t_s': float(t[i0]), 'clamp_set_n': f_set,
            'recorded_final_n': float(tr.clamp_force_n[-1]), 'springs_final_n': float(springs[-1]),
            'kv_final_n': float(kv[-1]), 'max_diff_n': float(d[i_peak]), 'max_diff_t_s': float(t[i_peak]),
            'max_diff_rel_to_force': float(d[i_peak] / max(springs[i_peak], 1.0)),
            'max_hunt_crossley_n': float(np.max(np.abs(tr.clamp_force_n - springs))),
            't90_springs_s': t_reach(springs, 0.9 * f_set), 't90_kv_s': t_reach(kv, 0.9 * f_set),
            'apl_final_n': float(apl[-1]), 'apl_peak_n': float(np.nanmax(apl)),
            'bearing': {'theta4_deg': bearing.theta4_deg, 'k_y': bearing.apl_y_stiffness_n_per_m,
                        'dy_m': bearing.dy_at_rigid_force_m, 'dx_m': bearing.dx_at_rigid_force_m,
                        'interference_m': bearing.chain_interference_m, 'force_n': bearing.clamp_force_with_bearing_n,
                        'change_percent': bearing.change_percent},
            'negligible': neg, 'closed_loop': closed,
            'trace': {'t': t[i0 - 20:].tolist(), 'springs': springs[i0 - 20:].tolist(), 'kv': kv[i0 - 20:].tolist(),
                      'recorded': tr.clamp_force_n[i0 - 20:].tolist()}}


def section_linkage(out):
    r = cached('linkage', linkage_numbers)
    b, n = r['bearing'], r['negligible']
    out.append('## The rigid-linkage simplification, measured (must-show 5)\n')
    out.append('The plant\'s clamp chain is the tie bars in series with the four toggle-bar x springs (clamp_plant.contact, '
               'section 2.4.3) with a Hunt-Crossley contact damping; the bars are rigid otherwise. Table 3-1 has more. '
               'Their effect, measured on a recorded closing at 100 % (project controller, stock profile; '
               '`clamp_analysis.linkage`; open loop: the same crosshead motion drives the chain with and without the '
               'term, so the figures are the first-order effect):\n')
    out.append('| Table 3-1 term | modelled? | effect on the clamp force | effect on the APL force |')
    out.append('|---|---|---|---|')
    taus = ', '.join(f'{name} R/K = {1e3 * tau:.3f} ms' for name, _, _, tau in r['elements'])
    out.append(f'| dampers of the chain springs (tie bars 60 MNs/m, bars x 1 MNs/m; {taus}) | no (loaded, unused) | '
               f'while the force builds up: {r["max_diff_n"] / 1e3:+.0f} kN ({100 * r["max_diff_rel_to_force"]:+.1f} % '
               f'of the force then) at t = {r["max_diff_t_s"]:.3f} s; 90 % of the set force at {r["t90_kv_s"]:.3f} s '
               f'instead of {r["t90_springs_s"]:.3f} s; at rest {r["kv_final_n"] / 1e3 - r["springs_final_n"] / 1e3:+.2f} kN '
               f'(a damper carries no static force) | the same (the chain force acts on the APL through L4: in clamping '
               f'the APL force is the chain force; recorded APL force {r["apl_final_n"] / 1e3:.0f} kN at rest) |')
    out.append(f'| APL bearing y spring ({b["k_y"] / 1e6:.0f} MN/m, eq. 2.3) | not in the default plant (now parsed into the spec; run as a term in closed loop below) | '
               f'at L4 = {b["theta4_deg"]:.1f} deg the bearing moves {1e3 * b["dy_m"]:.2f} mm at 12000 kN and the chain '
               f'shortens by {1e3 * b["dx_m"]:.3f} mm in x (of {1e3 * b["interference_m"]:.2f} mm interference): at the '
               f'same mold height {b["force_n"] / 1e3:.0f} kN instead of {r["clamp_set_n"] / 1e3:.0f} kN '
               f'({b["change_percent"]:+.1f} %); the mold height adjustment (clamp_percent) takes it back | the same '
               f'change (the APL carries the chain force) plus a y load of sin(theta4) F on the bearings |')
    out.append(f'| bar y springs (3.5 / 8 / 8 GN/m) | no | a two-force bar carries no transverse load at rest; its '
               f'weight plus 10 m/s^2 of inertia on the heaviest bar (L6) is {n["bar_transverse_load_n"] / 1e3:.1f} kN, '
               f'{1e6 * n["bar_transverse_deflection_m"]:.1f} um on 8 GN/m: negligible | negligible |')
    out.append(f'| die-kiss damping (1 kNs/m) | no (Hunt-Crossley instead) | {n["die_kiss_damper_force_n"]:.0f} N at '
               f'v_dk: negligible (the plant\'s Hunt-Crossley damping departs from the elastic chain by at most '
               f'{r["max_hunt_crossley_n"] / 1e3:.0f} kN over the run) | negligible |')
    out.append(f'\nRecorded clamp force at rest {r["recorded_final_n"] / 1e3:.1f} kN; the elastic chain from the '
               f'recorded motion {r["springs_final_n"] / 1e3:.1f} kN (the same chain: a check of the interference). '
               f'The plant\'s own contact damping is not Table 3-1\'s: its Hunt-Crossley term (beta 7.5 s/m, '
               f'clamp_plant.contact) departs from the elastic chain by up to {r["max_hunt_crossley_n"] / 1e3:.0f} kN, '
               f'the Table 3-1 dampers would by {abs(r["max_diff_n"]) / 1e3:.0f} kN: the plant damps the build-up '
               f'more than the thesis\'s model. '
               'Statement for README: the plant is rigid except for the clamp chain\'s springs; the Table 3-1 dampers '
               'of that chain change the clamp force only while it builds up (the figures above) and the APL bearing\'s '
               'y spring lowers the clamp force at a given mold height by the percentage above, which the mold height '
               'adjustment removes; the bars\' y springs and the die-kiss damper are negligible.\n')
    cl = r['closed_loop']
    a, b_ = cl['rigid'], cl['bearing']
    out.append(f'The APL bearing as a term of the plant, in closed loop (project controller, closing at 100 %): the '
               f'chain\'s x stiffness x {cl["stiffness_scale"]:.4f} (spec change compliance.linear_stiffness_scale of a model file, '
               f'`reports/thesis/cache/apl_bearing_model.json`), the mold height re-adjusted for 12000 kN as the '
               f'machine\'s is:\n')
    out.append('| chain | clamp force settled [kN] | die-kiss contact at q [mm] | build-up to 90 % [ms] | peak cylinder '
               'force while clamping [kN] | peak APL force [kN] | lock [mm] | closing [s] | violations |')
    out.append('|---|---|---|---|---|---|---|---|---|')
    for name, x in (('rigid bearing (the plant)', a), ('with the APL bearing y spring', b_)):
        out.append(f'| {name} | {x["clamp_settled_n"] / 1e3:.1f} | {1e3 * x["contact_q_m"]:.1f} | '
                   f'{1e3 * x["build_up_s"]:.0f} | {x["peak_cylinder_clamping_n"] / 1e3:.1f} | {x["apl_peak_n"] / 1e3:.0f} | '
                   f'{1e3 * x["lock_m"]:.3f} | {x["duration_s"]:.4f} | {x["violations"]} |')
    out.append('')
    _plot_linkage(r)
    out.append('![clamp force with the Table 3-1 dampers](linkage_clamp_force.png)\n')


README_BEGIN = '<!-- generated by benchmarks/thesis_report.py (the linkage statement): begin -->'
README_END = '<!-- generated by benchmarks/thesis_report.py: end -->'


def readme_linkage_text(r: dict) -> str:
    """README's statement of the rigid-linkage simplification with its measured effect (must-show 5), from the
    numbers of :func:`linkage_numbers` (written into README by this script, never by hand: must-show 7)."""
    b, n, cl = r['bearing'], r['negligible'], r['closed_loop']
    return (f'**The linkage is rigid** except for the clamp chain\'s springs (tie bars, toggle bars in x, the die-kiss '
            f'contact), measured in [reports/thesis/](reports/thesis/report.md): the Table 3-1 dampers of that chain '
            f'would change the clamp force, and with it the APL force (the APL carries the chain force when clamped), '
            f'only while it builds up ({r["max_diff_n"] / 1e3:+.0f} kN, {100 * r["max_diff_rel_to_force"]:.1f} % of the '
            f'force at that instant; none at rest); the APL bearing\'s y spring lowers both by '
            f'{-b["change_percent"]:.1f} % at a given mold height ({b["force_n"] / 1e3:.0f} instead of '
            f'{r["clamp_set_n"] / 1e3:.0f} kN), which the mold height adjustment takes back (then die-kiss comes '
            f'{1e3 * (cl["bearing"]["contact_q_m"] - cl["rigid"]["contact_q_m"]):.0f} mm of crosshead earlier, the peak '
            f'cylinder force while clamping rises from {cl["rigid"]["peak_cylinder_clamping_n"] / 1e3:.0f} to '
            f'{cl["bearing"]["peak_cylinder_clamping_n"] / 1e3:.0f} kN); the bars\' y springs '
            f'({1e6 * n["bar_transverse_deflection_m"]:.1f} um) and the die-kiss damping '
            f'({n["die_kiss_damper_force_n"]:.0f} N) are negligible.')


def write_readme_block(text: str, readme: Path = ROOT / 'README.md') -> bool:
    """Replace the generated block of README.md (between README_BEGIN and README_END); False if the markers are
    missing (README left as it is)."""
    old = readme.read_text()
    i, j = old.find(README_BEGIN), old.find(README_END)
    if i < 0 or j < i:
        log(f'{readme}: no generated block ({README_BEGIN!r}): not updated')
        return False
    new = old[:i + len(README_BEGIN)] + '\n' + text + '\n' + old[j:]
    if new != old:
        tmp = readme.with_suffix('.md.tmp')
        tmp.write_text(new)
        tmp.replace(readme)
    return True


def _plot_linkage(r):
    plt = _pyplot()
    if plt is None:
        return
    tr = r['trace']
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(tr['t'], np.array(tr['springs']) / 1e3, label='springs only (the plant\'s elastic chain)')
    ax.plot(tr['t'], np.array(tr['kv']) / 1e3, '--', label='with the Table 3-1 dampers (Kelvin-Voigt)')
    ax.plot(tr['t'], np.array(tr['recorded']) / 1e3, ':', label='recorded (plant, Hunt-Crossley damping)')
    ax.set(xlabel='t [s]', ylabel='clamp force [kN]', title='Clamp force build-up, closing at 100 % (same motion)')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / 'linkage_clamp_force.png', dpi=100)
    plt.close(fig)


def section_errata(out):
    from clamp_controller.estimators import Svf1, Svf2
    from clamp_controller.loop_analysis import ramp_lag_s
    out.append('## Errata found by the reproduction (docs/errata.md, each with its test)\n')
    out.append('Section 4.5: "100 Hz -> about 2.5 ms, 1 Hz -> about 25 ms". The delay of the project\'s estimators, '
               'measured (position a t^2 / 2, `loop_analysis.ramp_lag_s`), against 2 zeta / w (svf2, zeta 0.7) and '
               '1 / K (svf1):\n')
    out.append('| bandwidth [Hz] | thesis | svf2 measured [ms] | 2 zeta / w [ms] | svf1 measured [ms] | 1 / K [ms] |')
    out.append('|---|---|---|---|---|---|')
    for hz, printed in ((100.0, 'about 2.5 ms'), (10.0, '-'), (1.0, 'about 25 ms')):
        dur = 20.0 if hz < 5 else 3.0
        out.append(f'| {hz:.0f} | {printed} | {1e3 * ramp_lag_s(Svf2(1e-3, hz, 0.7), dur):.1f} | '
                   f'{1e3 * 1.4 / (2 * math.pi * hz):.1f} | {1e3 * ramp_lag_s(Svf1(1e-3, hz), dur):.1f} | '
                   f'{1e3 / (2 * math.pi * hz):.1f} |')
    ms, pct = profit(*THESIS_T43)
    out.append(f'\nTable 4-3: {THESIS_T43[0]} - {THESIS_T43[1]} s = {ms:.1f} ms / {pct:.2f} % (printed '
               f'{THESIS_T43_PRINTED}). Eq. 2.3 vs Table 3-1, section 4.2\'s mass range, section 4.8.2\'s "feed back" '
               'for Fig 4-30: docs/errata.md.\n')


if __name__ == '__main__':
    sys.exit(main())
