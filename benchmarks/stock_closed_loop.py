#!/usr/bin/env python3
"""Closed loop on the twin with the replica of the sidecar stock controller, against each recording.

    .venv/bin/python benchmarks/stock_closed_loop.py [M01 ...] [--out reports/stock_replica/closed_loop]
                                                     [--model-a FILE] [--model-b FILE]

For each recording, the in-process loop (clamp_harness.loop.run_in_process, scenario cycle) runs the replica
(controller `control_law: sidecar_stock`, parameters from the recording's sidecar) on the hydraulic plant with a
fitted model of `clamp validate` with its differential changeover time and supply droop refitted on the chamber
pressures of the same split (reports/stock_replica/pressure_twin/split_A/fitted_model.json, fitted on M01, M03,
M05, for M02 and M04; split_B, fitted on M02 and M04, for M01, M03, M05: each recording against a twin it was not
fitted on; benchmarks/twin_pressure_refit.py writes them; --model-a/--model-b for others, e.g. validate's own),
driven by clamp_reference set to the recording's sidecar profile, with the recording's mold mass and clamp setting.
The hold is the replica's (its lock lead trigger, docs/stock_controller.md rule 14; the reference follows its
hold_request), with the trigger's margin fitted (stock.fit_lock_lead) on the recordings the twin was fitted on.

Compared with the recording, on the ADC-sampled signals of both sides (/io/measurement of the run, the CSV):
closing duration (closing command to the first ADC position <= 2 mm), opening duration (start of easing to
within 2 mm of q_open), RMS of the position, valve command and p_A / p_B over the common rows, speed when
passing 0.41 m and 0.27 m while closing (slope of a line through the ADC positions +-10 ms around the
crossing), and the time of each phase switch and of the differential switch. Targets (issue 13): durations
within 3 %, position 10 mm, valve 0.5 V, pressures 5 bar RMS, speeds 0.02 m/s, switches 20 ms.
Writes closed_loop.md, closed_loop.json and closed_loop.png (recorded vs closed loop) to --out.
The host is shared with other jobs: the wall time printed is not a benchmark of speed.
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from clamp_analysis.measurement import load_measurement
from clamp_controller.stock import sidecar_values
from clamp_harness.loop import run_in_process
from clamp_harness.scenarios import RunOptions
from clamp_io import topics
from clamp_reference.params import from_sidecar_profile
from clamp_reference.setpoint import SETPOINT_FIELDS

ROOT = Path(__file__).resolve().parents[1]
MEASUREMENTS = ROOT / 'data' / 'measurements'      # the shipped development recordings
VALIDATE_MODEL_A = ROOT / 'reports' / 'validation' / 'split_A' / 'fitted_model.json'    # fitted on M01, M03, M05
VALIDATE_MODEL_B = ROOT / 'reports' / 'validation' / 'split_B' / 'fitted_model.json'    # fitted on M02, M04
# the twins judged on: validate's files with the differential changeover and the supply droop refitted on the
# chamber pressures of the same split (benchmarks/twin_pressure_refit.py writes them)
MODEL_A = ROOT / 'reports' / 'stock_replica' / 'pressure_twin' / 'split_A' / 'fitted_model.json'
MODEL_B = ROOT / 'reports' / 'stock_replica' / 'pressure_twin' / 'split_B' / 'fitted_model.json'
FITTED_ON_A = ('M01', 'M03', 'M05')
FITTED_ON_B = ('M02', 'M04')
TARGETS = {'duration_rel': 0.03, 'position_m': 0.010, 'valve_v': 0.5, 'pressure_bar': 5.0, 'speed_mps': 0.02,
           'switch_s': 0.020}
PHASE_SWITCHES = ('clamping', 'hold', 'easing', 'opening')
SPEED_AT_M = (0.41, 0.27)
DEFAULT_OUT = ROOT / 'reports' / 'stock_replica' / 'closed_loop'
END_TOL_M = 0.002


def run_options(meas, model: Path, overrides: dict | None = None, controller: dict | None = None) -> RunOptions:
    """The run of a recording's set-up on a twin: the sidecar's controller values and profile (the hold at the
    replica's request: its lock lead trigger), the recording's mold and clamp setting (``controller``: values
    fitted on the other split on top, e.g. stock_d_lock_lead_m; ``overrides``: node -> values on top, diagnostics
    only)."""
    sc = meas.sidecar
    ov = {'plant': {'fitted_model': str(model)},
          'reference': from_sidecar_profile(sc['profile'], hold_by_controller=True),
          'controller': {**sidecar_values(sc), **(controller or {})}}
    for node, values in (overrides or {}).items():
        ov.setdefault(node, {}).update(values)
    return RunOptions(mold_mass_kg=meas.mold_mass_kg, clamp_percent=meas.clamp_percent, actuator='hydraulic',
                      max_duration_s=meas.n_samples / 1000.0 + 2.0, overrides=ov)


def with_changeover(model: Path, tau_s: float, out_dir: Path) -> Path:
    """DIAGNOSTIC: a copy of the fitted model file whose hydraulic actuator has the differential changeover time
    constant ``tau_s`` (the plant parameter HydraulicParams.differential_changeover_time_constant_s, on top of
    whatever the file fitted), written next to the diagnostic report; returns its path."""
    doc = json.loads(model.read_text())
    doc['effects'] = [e for e in doc['effects'] if 'differential_changeover_time_constant_s'
                      not in (e.get('hydraulic_parameters') or {})]
    doc['effects'].append({'name': 'differential_changeover', 'category': 'differential_circuit_gain',
                           'channel': 'actuator', 'actuator': 'hydraulic', 'class': None,
                           'parameters': {'differential_changeover_time_constant_s': tau_s},
                           'fitted_parameters': {}, 'uncertainty': {},
                           'hydraulic_parameters': {'differential_changeover_time_constant_s': tau_s}})
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f'{model.parent.name}_changeover_{tau_s:g}s.json'
    tmp = path.with_suffix('.tmp')
    tmp.write_text(json.dumps(doc, indent=1) + '\n')
    tmp.replace(path)
    return path


def lock_lead_fits(measurements: dict) -> dict:
    """The hold trigger's margin (stock_d_lock_lead_m) fitted per split (stock.fit_lock_lead on the recordings
    the split's twin was fitted on): {recording id: (the fit judged on it, the ids it was fitted on)}."""
    from clamp_controller.params import ControllerParams
    from clamp_controller.stock import fit_lock_lead
    out = {}
    for rid, meas in measurements.items():
        train = [r for r in (FITTED_ON_A if rid not in FITTED_ON_A else FITTED_ON_B)]
        recs = [load_measurement(MEASUREMENTS / f'{r}.csv') for r in train]
        params = ControllerParams(sidecar_values(meas.sidecar))
        out[rid] = (fit_lock_lead(params, [(m.crosshead_position_m, m.phase) for m in recs]), train)
    return out


class SameTickReference:
    """DIAGNOSTIC: the controller's reference input one tick earlier, the machine's timing (rule 1: the command of
    row k from the ADC position of row k-1 and the reference of row k). The project's tick schedule computes
    U_k = ctrl(M_{k-1}, R_{k-1}) with R_{k-1} = ref(M_{k-2}); relabelling each setpoint R_j (= ref(M_{j-1})) as
    tick j - 1 for the controller gives U_k = ctrl(M_{k-1}, ref(M_{k-1})). The recorded setpoints (phase, v_ref)
    keep their ticks. Wraps a ControllerStepper; the loop itself is not changed."""

    def __init__(self, inner):
        self.inner = inner

    def on_reference(self, data):
        shifted = list(data)
        shifted[1] = shifted[1] - 1
        return self.inner.on_reference(shifted)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def run_same_tick_reference(opts: RunOptions):
    """DIAGNOSTIC: the in-process cycle with the controller's reference one tick earlier (SameTickReference):
    (recording, failure), ending as run_in_process ends (the tick the reference reports done, a plant failure,
    max_duration_s)."""
    from clamp_harness.loop import InProcessGraph, Recording, shared_spec
    from clamp_harness.scenarios import node_values
    from clamp_plant.build import die_kiss_position
    first = node_values('cycle', opts)
    spec = shared_spec(first)
    graph = InProcessGraph(node_values('cycle', opts, die_kiss_position(first['plant'], spec)), spec=spec)
    graph.controller = SameTickReference(graph.controller)
    rec = Recording()
    done = topics.REFERENCE_FIELDS.index('done')
    for _ in range(int(round(opts.max_duration_s / graph.period_s))):
        try:
            _, setpoints, _ = graph.tick(rec)
        except ValueError as exc:
            return rec, f'plant: {exc}'
        if any(sp[done] > 0.5 for sp in setpoints):
            return rec, None
    return rec, f'scenario did not finish within {opts.max_duration_s:g} s'


def run_twin(meas, model: Path, overrides: dict | None = None, controller: dict | None = None,
             same_tick_reference: bool = False):
    """The replica in closed loop on the twin; ``overrides``, ``same_tick_reference``: diagnostics only."""
    opts = run_options(meas, model, overrides, controller)
    t0 = time.monotonic()
    if same_tick_reference:
        recording, failure = run_same_tick_reference(opts)
    else:
        res = run_in_process('cycle', opts)
        recording, failure = res.recording, res.failure
    wall = time.monotonic() - t0
    cols = loop_columns(recording)
    out = {'position_m': cols['crosshead_position_m'], 'p_a_bar': cols['p_a_pa'] / 1e5,
           'p_b_bar': cols['p_b_pa'] / 1e5, 'valve_v': cols['valve_v'],
           'differential_on': cols['differential_on'] > 0.5, 'v_ref_mps': cols['v_ref_mps'],
           'phase': np.array([topics.PHASE_NAMES[int(x)] for x in cols['phase_code']])}
    return out, failure, wall


def loop_columns(recording) -> dict[str, np.ndarray]:
    """The loop's signals of an in-process recording, one row per tick (NaN where a tick's message is missing):
    position and pressures of the measurement M_k, valve command and differential of the command U_k, reference
    velocity and phase code of the setpoint R_k, over the ticks all three topics cover."""
    rows = recording.rows
    m = np.array([p for _, p in rows[topics.IO_MEASUREMENT.name]])
    c = np.array([p for _, p in rows[topics.CONTROLLER_COMMAND.name]])
    s = np.array([p for _, p in rows[topics.REFERENCE_SETPOINT.name]])
    n = min(len(m), len(c), len(s))

    def by_tick(arr, fields, name):
        out = np.full(n, np.nan)
        ticks = arr[:, 1].astype(int)
        keep = (ticks >= 0) & (ticks < n)
        out[ticks[keep]] = arr[keep, fields.index(name)]
        return out
    return {name: by_tick(arr, fields, name) for arr, fields, names in (
        (m, topics.MEASUREMENT_FIELDS, ('crosshead_position_m', 'p_a_pa', 'p_b_pa')),
        (c, topics.COMMAND_FIELDS, ('valve_v', 'differential_on')),
        (s, SETPOINT_FIELDS, ('v_ref_mps', 'phase_code'))) for name in names}


def features(t_s, q, phase, diff):
    f = {}
    closing_end = np.flatnonzero(q <= END_TOL_M)
    f['closing_duration_s'] = float(t_s[closing_end[0]]) if closing_end.size else None
    easing = np.flatnonzero(phase == 'easing')
    if easing.size:
        q_open = 1.62
        opened = np.flatnonzero((np.arange(q.size) > easing[0]) & (q >= q_open - END_TOL_M))
        f['opening_duration_s'] = float(t_s[opened[0]] - t_s[easing[0]]) if opened.size else None
    else:
        f['opening_duration_s'] = None
    closing = np.flatnonzero(phase == 'closing')
    for x in SPEED_AT_M:
        k = np.flatnonzero((q <= x) & (np.arange(q.size) <= (closing[-1] if closing.size else -1)))
        if k.size and 10 <= k[0] < q.size - 10:
            w = slice(k[0] - 10, k[0] + 11)
            f[f'speed_at_{x}_mps'] = float(abs(np.polyfit(t_s[w], q[w], 1)[0]))
        else:
            f[f'speed_at_{x}_mps'] = None
    for ph in PHASE_SWITCHES:
        k = np.flatnonzero(phase == ph)
        f[f'switch_{ph}_s'] = float(t_s[k[0]]) if k.size else None
    diff = diff.astype(bool)
    on = np.flatnonzero(diff)
    k = np.flatnonzero(~diff & (np.arange(diff.size) > (on[0] if on.size else diff.size)))   # on -> off
    f['switch_differential_off_s'] = float(t_s[k[0]]) if k.size else None
    return f


def compare(meas, twin):
    n = min(meas.n_samples, twin['position_m'].size)
    t = np.arange(n) * 1e-3
    rec = {'position_m': meas.crosshead_position_m[:n], 'valve_v': meas.valve_command_v[:n],
           'p_a_bar': meas.p_a_pa[:n] / 1e5, 'p_b_bar': meas.p_b_pa[:n] / 1e5}
    rms = {}
    for key in rec:
        d = twin[key][:n] - rec[key]
        d = d[np.isfinite(d)]
        rms[key] = float(np.sqrt(np.mean(d * d))) if d.size else None
    f_rec = features(np.arange(meas.n_samples) * 1e-3, meas.crosshead_position_m, meas.phase, meas.differential_on)
    m = twin['position_m'].size
    f_twin = features(np.arange(m) * 1e-3, np.nan_to_num(twin['position_m'], nan=np.inf), twin['phase'],
                      twin['differential_on'])
    checks = {}
    for key in ('closing_duration_s', 'opening_duration_s'):
        a, b = f_rec[key], f_twin[key]
        checks[key] = None if a is None or b is None else {'recorded': a, 'twin': b, 'rel': (b - a) / a,
                                                           'met': abs(b - a) / a <= TARGETS['duration_rel']}
    for key, tol in (('position_m', 'position_m'), ('valve_v', 'valve_v'), ('p_a_bar', 'pressure_bar'),
                     ('p_b_bar', 'pressure_bar')):
        checks[f'rms_{key}'] = {'rms': rms[key], 'met': rms[key] is not None and rms[key] <= TARGETS[tol]}
    for x in SPEED_AT_M:
        key = f'speed_at_{x}_mps'
        a, b = f_rec[key], f_twin[key]
        checks[key] = None if a is None or b is None else {'recorded': a, 'twin': b, 'diff': b - a,
                                                           'met': abs(b - a) <= TARGETS['speed_mps']}
    for ph in PHASE_SWITCHES + ('differential_off',):
        key = f'switch_{ph}_s'
        a, b = f_rec[key], f_twin[key]
        checks[key] = None if a is None or b is None else {'recorded': a, 'twin': b, 'diff': b - a,
                                                           'met': abs(b - a) <= TARGETS['switch_s']}
    return checks, t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('recordings', nargs='*', default=['M01', 'M02', 'M03', 'M04', 'M05'])
    ap.add_argument('--measurements', type=Path, default=MEASUREMENTS)
    ap.add_argument('--out', type=Path, default=DEFAULT_OUT)
    ap.add_argument('--model-a', type=Path, default=MODEL_A, help='twin for the recordings split A holds out')
    ap.add_argument('--model-b', type=Path, default=MODEL_B, help='twin for the recordings split B holds out')
    ap.add_argument('--diagnostic-changeover-tau', type=float, default=None, metavar='TAU_S',
                    help='DIAGNOSTIC: the twin with the differential changeover time constant TAU_S (the plant '
                         'parameter '
                         'differential_changeover_time_constant_s, set in a copy of the model file); '
                         'writes to OUT/diagnostic_* and labels the report as a diagnostic')
    ap.add_argument('--diagnostic-reference', action='append', default=[], metavar='KEY=VALUE',
                    help='DIAGNOSTIC: a reference parameter on top of the sidecar profile (repeatable)')
    ap.add_argument('--diagnostic-same-tick-reference', action='store_true',
                    help="DIAGNOSTIC: the controller gets the reference one tick earlier (the machine's timing, "
                         'SameTickReference) instead of the project\'s tick schedule')
    args = ap.parse_args(argv)
    diag_overrides = {}
    label = []
    for item in args.diagnostic_reference:
        key, _, value = item.partition('=')
        if not value:
            ap.error(f'--diagnostic-reference {item!r}: expected KEY=VALUE')
        diag_overrides.setdefault('reference', {})[key] = float(value)
        label.append(f'reference {key} = {value}')
    if args.diagnostic_changeover_tau is not None:
        label.insert(0, f'differential changeover tau {args.diagnostic_changeover_tau:g} s')
    if args.diagnostic_same_tick_reference:
        label.append("the controller's reference one tick earlier (the machine's timing)")
    diagnostic = '; '.join(label)
    if diagnostic and args.out == DEFAULT_OUT:
        parts = ([f'changeover_{args.diagnostic_changeover_tau:g}s'] if args.diagnostic_changeover_tau is not None
                 else []) + [item.replace('=', '_') for item in args.diagnostic_reference] + (
                 ['same_tick_reference'] if args.diagnostic_same_tick_reference else [])
        args.out = DEFAULT_OUT / ('diagnostic_' + '_'.join(parts))
    results, traces = {}, {}
    measurements = {rid: load_measurement(args.measurements / f'{rid}.csv') for rid in args.recordings}
    lead = lock_lead_fits(measurements)
    for rid, meas in measurements.items():
        model = args.model_b if rid in FITTED_ON_A else args.model_a
        if args.diagnostic_changeover_tau is not None:
            model = with_changeover(model, args.diagnostic_changeover_tau, args.out / 'models')
        fit, train = lead[rid]
        controller = {'stock_d_lock_lead_m': fit['stock_d_lock_lead_m']}
        twin, failure, wall = run_twin(meas, model, diag_overrides, controller, args.diagnostic_same_tick_reference)
        checks, _ = compare(meas, twin)
        results[rid] = {'model': str(model.relative_to(ROOT) if model.is_relative_to(ROOT) else model),
                        'lock_lead_margin_m': fit['stock_d_lock_lead_m'], 'lock_lead_fitted_on': train,
                        'failure': failure, 'wall_s': wall, 'checks': checks}
        traces[rid] = (meas, twin)
        print(f'{rid} on {results[rid]["model"]} ({wall:.0f} s wall, shared host){": " + failure if failure else ""}')
        for key, c in checks.items():
            if c is None:
                print(f'  {key}: not reached')
                continue
            detail = '  '.join(f'{k} {v:.4g}' for k, v in c.items() if k != 'met' and isinstance(v, float))
            print(f'  {key:28s} {detail}  {"met" if c["met"] else "MISSED"}')
    write_report(args.out, results, traces, diagnostic)
    return 0


def write_report(out: Path, results: dict, traces: dict, diagnostic: str = ''):
    out.mkdir(parents=True, exist_ok=True)
    (out / 'closed_loop.json').write_text(json.dumps({'targets': TARGETS, 'diagnostic': diagnostic or None,
                                                      'recordings': results}, indent=1) + '\n')
    keys = sorted({k for r in results.values() for k in r['checks']})
    lines = ['# Replica of the stock controller in closed loop on the fitted twin, against the recordings', '']
    if diagnostic:
        lines += [f'**DIAGNOSTIC, not the reported result**: {diagnostic} (changes that the fitted twin / the '
                  'reference do not have; see ../diagnosis.md).', '']
    lines += ['Generated by `.venv/bin/python benchmarks/stock_closed_loop.py' + (' ' + ' '.join(sys.argv[1:]) if
              sys.argv[1:] else '') + '`. Each cell: twin value (recorded value); met / MISSED against the issue\'s '
              'target.', '',
             '| check | ' + ' | '.join(results) + ' |', '|---' * (len(results) + 1) + '|']
    for key in keys:
        cells = []
        for r in results.values():
            c = r['checks'].get(key)
            if c is None:
                cells.append('-')
            elif 'rms' in c:
                cells.append(f'{c["rms"]:.4g} {"met" if c["met"] else "MISSED"}')
            else:
                extra = f' ({c["rel"] * 100:+.1f} %)' if 'rel' in c else f' ({c["diff"]:+.4f})'
                cells.append(f'{c["twin"]:.4g} ({c["recorded"]:.4g}){extra} {"met" if c["met"] else "MISSED"}')
        lines.append(f'| {key} | ' + ' | '.join(cells) + ' |')
    lines += ['', 'Twins: ' + ', '.join(f'{rid}: {r["model"]}' for rid, r in results.items()), '']
    (out / 'closed_loop.md').write_text('\n'.join(lines))
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, len(traces), figsize=(4.2 * len(traces), 8), sharex='col', squeeze=False)
    for col, (rid, (meas, twin)) in enumerate(traces.items()):
        t_rec = np.arange(meas.n_samples) * 1e-3
        t_twin = np.arange(twin['position_m'].size) * 1e-3
        axes[0, col].plot(t_rec, meas.crosshead_position_m, label='recorded')
        axes[0, col].plot(t_twin, twin['position_m'], ls='--', label='closed loop')
        axes[0, col].set_title(rid)
        axes[1, col].plot(t_rec, meas.valve_command_v, lw=0.8)
        axes[1, col].plot(t_twin, twin['valve_v'], lw=0.8, ls='--')
        axes[2, col].plot(t_rec, meas.p_a_pa / 1e5, lw=0.8, label='p_A rec')
        axes[2, col].plot(t_twin, twin['p_a_bar'], lw=0.8, ls='--', label='p_A twin')
        axes[2, col].plot(t_rec, meas.p_b_pa / 1e5, lw=0.8, label='p_B rec')
        axes[2, col].plot(t_twin, twin['p_b_bar'], lw=0.8, ls='--', label='p_B twin')
        axes[2, col].set_xlabel('t [s]')
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel('q [m]')
    axes[1, 0].set_ylabel('valve [V]')
    axes[2, 0].set_ylabel('p [bar]')
    axes[0, 0].legend(fontsize=8)
    axes[2, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / 'closed_loop.png', dpi=80)
    plt.close(fig)
    print(f'wrote {out}/closed_loop.md, closed_loop.json, closed_loop.png')


if __name__ == '__main__':
    sys.exit(main())
